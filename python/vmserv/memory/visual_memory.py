"""The visual memory opened for reading, and locating a query image in it (Section II.B-C).

A memory is a folder (see ``vmserv.memory.store``) written by ``vmserv.memory.build``.
``VisualMemory.open(folder)`` reads it back: names, camera, the graph (networkx, weight
1 / #matches), each image's features, and a k-NN retrieval index built on demand;
``VisualMemory.locate(image)`` finds the base images a query sees.
"""

from __future__ import annotations

import logging
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import networkx as nx
import numpy as np

from vmserv.geometry.camera import Camera
from vmserv.memory.features import Features, FeatureSettings, as_grey, extract_features
from vmserv.memory.image_index import INDEX_NAME, VocabularyTreeIndex
from vmserv.memory.matching import (
    MatchSettings,
    PairMatch,
    build_graph,
    homography_overlap,
    match_descriptors,
    match_descriptors_by_node,
    pair_seed,
    verify_matches,
)
from vmserv.memory.retrieval import MAX_VOTE_K, RetrievalIndex, Vote
from vmserv.memory.store import MemoryStore, StoreError, copy_path
from vmserv.schema import check_int, check_number

__all__ = ["Location", "NotLocatedError", "VisualMemory"]

_log = logging.getLogger(__name__)

#: The largest memory routed by networkx's Dijkstra (above: SciPy's compiled one).
ROUTE_NETWORKX_UP_TO = 1000
#: Base images a vocabulary-tree index ranks for a query (at least the candidates verified).
RANKED_KEPT = 64
#: Base images whose features an opened memory keeps (a 10 000-image memory's would fill GBs).
FEATURES_CACHED = 2048
#: Locating at scale (:meth:`VisualMemory.locate`): the strongest points a query image is
#: described at (on the 10 000-image memory: top-1 60 of 60 from 300 down to 150 points; 200
#: keep four times the matches an edge needs at the least, docs/memory.md).
SCALE_QUERY_POINTS = 200
#: Locating at scale with DoG points: the query's pyramid starts from the image halved, not from
#: the image doubled as the memory's own images' (``DogSettings.first_octave``): a sixteenth of
#: the detector's cost, which was 85% of a locate; on the 1 681-image floor the same top-1 and
#: the same best image as from the image doubled, 28 ms of CPU a locate instead of 47 from the
#: image itself and 132 from the image doubled, and at 0.5x, 2x and 30 degrees of tilt as many
#: located (docs/perception.md). A view whose coarser octaves hold fewer than the points asked
#: for (the default scene's photographs on a bare floor: about 130 of 200) is described from the
#: image itself (octave 0) instead.
SCALE_QUERY_FIRST_OCTAVE = 1
#: A candidate with fewer than this share of the best candidate's putative matches is not
#: verified (:meth:`VisualMemory.locate`, at every size: it sees too little of the query to be
#: the best).
PUTATIVE_SHARE = 0.5


class NotLocatedError(ValueError):
    """A query image matches no base image robustly enough to be joined to the graph."""


@dataclass
class Location:
    """Where a query image lies in the memory.

    Attributes
    ----------
    ranked : list of Vote
        Base images by votes (most first).
    verified : dict
        ``{base name: PairMatch}`` of the candidates robustly matched to the query, oriented
        query (a) to base (b): p_query ~ G p_base.
    features : Features
        The query's features.
    overlap : dict
        ``{base name: fraction}`` of the query's frame that each verified base image sees,
        estimated through the verified homography.
    """

    ranked: list[Vote]
    verified: dict[str, PairMatch]
    features: Features
    overlap: dict[str, float] = field(default_factory=dict)

    @property
    def located(self) -> bool:
        return bool(self.verified)

    @property
    def status(self) -> str:
        return "located" if self.located else "not_located"

    def best(self) -> str:
        """The verified base image that sees most of the query (geometric re-ranking of the
        voted candidates by the overlap their homography gives; NotLocatedError when none)."""
        if not self.verified:
            raise NotLocatedError("not located: the query matches no base image")
        return max(self.verified, key=lambda n: (self.overlap.get(n, 0.0), n))

    def ranked_by_overlap(self) -> list[str]:
        """Verified base images, most overlap first."""
        return sorted(self.verified, key=lambda n: (-self.overlap.get(n, 0.0), n))


class VisualMemory:
    """A memory opened for reading (retrieval, graph, planning).

    Use ``VisualMemory.open(folder)``.
    """

    def __init__(self, store: MemoryStore) -> None:
        self.store = store
        self.folder = store.folder
        cam = store.get_meta("camera")
        if cam is None:
            raise ValueError(f"memory {self.folder}: no camera intrinsics (an empty store?)")
        try:
            self.camera: dict = Camera.from_dict(cam).to_dict()
        except ValueError as exc:
            raise StoreError(f"memory store {self.folder} is damaged: {exc}") from None
        try:
            self.feature_settings = FeatureSettings.from_dict(store.get_meta("feature_settings"))
            self.match_settings = MatchSettings.from_dict(store.get_meta("match_settings"))
        except (TypeError, ValueError) as exc:
            raise StoreError(
                f"memory store {self.folder} is damaged: its settings cannot be read "
                f"({' '.join(str(exc).split())})"
            ) from None
        self.names: list[str] = store.image_names()
        #: "this memory's build is incomplete (...): resume it with ..." or None.
        self.incomplete: str | None = store.incomplete_message()
        if self.incomplete:
            _log.warning("memory %s: %s", self.folder, self.incomplete)
        self._graph: nx.Graph | None = None
        self._index: RetrievalIndex | None = None
        self._features: dict[str, Features] = {}
        self._csr: tuple[dict[str, int], np.ndarray] | None = None
        self._planar: bool | None = None
        self._fundamental_images: set[str] | None = None

    @classmethod
    def open(cls, folder: str | Path) -> VisualMemory:
        return cls(MemoryStore(folder))

    def close(self) -> None:
        self.store.close()

    def __enter__(self) -> VisualMemory:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def graph(self) -> nx.Graph:
        """The base graph: nodes are image names, edges carry weight 1 / #matches."""
        if self._graph is None:
            self._graph = build_graph(self.names, self.store.edges(self.match_settings.min_matches))
        return self._graph

    @property
    def index(self) -> RetrievalIndex | VocabularyTreeIndex:
        """The retrieval index: the vocabulary tree saved in the store when it holds one made
        from its current images, else the k-NN voting index over all base descriptors (FLANN,
        built on first use)."""
        if self._index is None:
            saved = self.store.get_index(INDEX_NAME)
            if saved is not None and saved[0] == self.store.images_fingerprint():
                try:
                    index = VocabularyTreeIndex.from_bytes(saved[1])
                    if index.names != self.names:
                        raise ValueError(
                            f"vocabulary index: its {len(index.names)} image names are not the "
                            f"store's {len(self.names)}"
                        )
                except ValueError as exc:
                    raise StoreError(f"memory store {self.folder} is damaged: {exc}") from None
                self._index = index
            else:
                if saved is not None:
                    _log.warning(
                        "memory %s: its saved retrieval index is stale (made from other images):"
                        " using FLANN votes; resume the build to index it again",
                        self.folder,
                    )
                names, desc, owners = self.store.all_descriptors()
                self._index = RetrievalIndex(names, desc, owners)
        return self._index

    def shortest_route(
        self,
        source: str,
        target: str,
        joins: list[tuple[str, str, int]],
        excluded: Collection[tuple[str, str]] = (),
    ) -> tuple[list[str], float]:
        """The lightest route from ``source`` to ``target`` through the base graph completed by
        ``joins`` (``(new node or base image, other, matches)`` edges, weight 1 / matches,
        added in their order), and its weight; without the ``excluded`` edges (pairs of names,
        either order: base edges or joins), as when a run replans around the edges that failed.

        Up to ``ROUTE_NETWORKX_UP_TO`` base images: networkx's Dijkstra on a copy of the graph
        (ties broken as networkx breaks them). Above: SciPy's Dijkstra (``scipy.sparse.csgraph``,
        compiled) on the graph's sparse matrix, kept between calls, with the few new nodes
        appended: the same shortest routes, without copying a graph of thousands of nodes.

        Raises
        ------
        networkx.NetworkXNoPath
            No route joins them.
        """
        drop = {frozenset(e) for e in excluded}
        joins = [j for j in joins if frozenset(j[:2]) not in drop]
        if len(self.names) <= ROUTE_NETWORKX_UP_TO:
            graph = self.graph.copy()
            graph.remove_edges_from(tuple(e) for e in drop if len(e) == 2)
            for a, b, m in joins:
                graph.add_edge(a, b, weight=1.0 / m, matches=m)
            graph.add_nodes_from((source, target))
            route = nx.dijkstra_path(graph, source, target, weight="weight")
            return route, float(nx.path_weight(graph, route, weight="weight"))
        return self._csgraph_route(source, target, joins, drop)

    def _csgraph_route(
        self,
        source: str,
        target: str,
        joins: list[tuple[str, str, int]],
        drop: set[frozenset[str]] = frozenset(),
    ) -> tuple[list[str], float]:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra

        if self._csr is None:
            order = {n: i for i, n in enumerate(self.names)}
            e = [
                (order[a], order[b], 1.0 / d["matches"]) for a, b, d in self.graph.edges(data=True)
            ]
            self._csr = (order, np.array(e, np.float64).reshape(-1, 3))
        order, base = self._csr
        if drop:
            pairs = {frozenset(e) for e in drop if len(e) == 2 and all(n in order for n in e)}
            if pairs:
                index = {frozenset((order[a], order[b])) for a, b in map(tuple, pairs)}
                keep = [frozenset((int(r[0]), int(r[1]))) not in index for r in base]
                base = base[np.asarray(keep, bool)]
        nodes = dict(order)
        for a, b, _ in joins:
            for n in (a, b):
                nodes.setdefault(n, len(nodes))
        for n in (source, target):
            nodes.setdefault(n, len(nodes))
        extra = np.array([(nodes[a], nodes[b], 1.0 / m) for a, b, m in joins], np.float64)
        e = np.vstack([base, extra.reshape(-1, 3)])
        n = len(nodes)
        # Both directions; a repeated pair keeps its lightest weight.
        rows = np.concatenate([e[:, 0], e[:, 1]]).astype(np.int64)
        cols = np.concatenate([e[:, 1], e[:, 0]]).astype(np.int64)
        w = np.concatenate([e[:, 2], e[:, 2]])
        keep = np.lexsort((w, cols, rows))
        rows, cols, w = rows[keep], cols[keep], w[keep]
        first = np.ones(len(rows), bool)
        first[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
        m = coo_matrix((w[first], (rows[first], cols[first])), shape=(n, n)).tocsr()
        s, t = nodes[source], nodes[target]
        dist, pred = dijkstra(m, directed=True, indices=s, return_predecessors=True)
        if not np.isfinite(dist[t]):
            raise nx.NetworkXNoPath(f"no route from {source} to {target}")
        names = {i: k for k, i in nodes.items()}
        route = [t]
        while route[-1] != s:
            route.append(int(pred[route[-1]]))
        return [names[i] for i in reversed(route)], float(dist[t])

    def features(self, name: str) -> Features:
        """A base image's stored features (the last ``FEATURES_CACHED`` read are kept)."""
        if name not in self._features:
            if len(self._features) >= FEATURES_CACHED:  # the oldest read goes first
                del self._features[next(iter(self._features))]
            self._features[name] = Features(*self.store.features(name))
        return self._features[name]

    def image(self, name: str) -> np.ndarray:
        """The (H, W) uint8 grey base image."""
        path = copy_path(self.store.image_dir, name)
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise FileNotFoundError(f"memory {self.folder}: image file missing: {path}")
        return img

    def pair(self, name_a: str, name_b: str) -> PairMatch | None:
        """The stored verified matches of two base images, oriented a to b (None if the pair
        was not matched or is not an edge)."""
        r = self.store.pair(name_a, name_b)
        if r is None or r[2] is None or len(r[1]) < self.match_settings.min_matches:
            return None
        model, F = self.store.pair_model(name_a, name_b)
        return PairMatch(r[1], r[2], r[0], model=model, fundamental=F)

    def check_locate_options(self, k: int, candidates: int) -> None:
        """``ValueError`` naming ``k`` or ``candidates`` when out of range (``k`` at most
        ``MAX_VOTE_K``: beyond it the votes tie and no longer rank the base images)."""
        check_int(k, "k", 1, MAX_VOTE_K)
        check_int(candidates, "candidates", 1)

    def check_image_size(self, image: np.ndarray, what: str) -> None:
        """``ValueError`` naming ``what`` when an image is not of the memory camera's size."""
        shape = np.shape(image)
        w, h = int(self.camera["width"]), int(self.camera["height"])
        if len(shape) < 2 or shape[:2] != (h, w):
            size = f"{shape[1]}x{shape[0]}" if len(shape) >= 2 else f"of shape {shape}"
            raise ValueError(
                f"{what}: the image is {size}, the memory's camera takes {w}x{h} images"
            )

    def query_features(
        self, image: np.ndarray, max_points: int | None = None, at_scale: bool = False
    ) -> Features:
        """Features of a query image, with the memory's settings (at most ``max_points``
        points, the strongest, when given; ``at_scale``: as :meth:`locate` describes a query at
        scale, a DoG pyramid from octave ``SCALE_QUERY_FIRST_OCTAVE``, or from octave 0 when
        that one finds fewer than the points asked for)."""
        settings = self.feature_settings
        if max_points is not None:
            settings = settings.replace(max_points=int(max_points))
        grey = as_grey(image)
        if at_scale and settings.detector.kind == "dog":
            # the coarser octaves first; from the image itself when they hold too few points
            first = SCALE_QUERY_FIRST_OCTAVE
            for octave in range(first, -1, -1) if first >= 0 else [first]:
                coarse = settings.replace(detector=settings.detector.replace(first_octave=octave))
                feats = extract_features(grey, coarse)
                if len(feats) >= settings.max_points:
                    break
            return feats
        return extract_features(grey, settings)

    @property
    def locates_at_scale(self) -> bool:
        """Whether queries are located through the vocabulary tree's direct index (a memory
        with a saved index of format 2: above 500 images by default), see :meth:`locate`."""
        index = self.index
        return isinstance(index, VocabularyTreeIndex) and index.has_direct_index

    @property
    def fundamental_images(self) -> set[str]:
        """The base images with an edge verified by a fundamental matrix: where the scene is not
        planar, as far as the memory's pairs tell (:meth:`locate` fits a fundamental matrix to
        a query's matches with these images only)."""
        if self._fundamental_images is None:
            min_matches = self.match_settings.min_matches
            self._fundamental_images = self.store.fundamental_images(min_matches)
        return self._fundamental_images

    @property
    def planar(self) -> bool:
        """Whether every edge of the memory is a homography (no pair chose a fundamental
        matrix): its scene is a plane, as far as its pairs tell."""
        if self._planar is None:
            self._planar = self.store.num_fundamental_edges(self.match_settings.min_matches) == 0
        return self._planar

    def locate(
        self,
        image: np.ndarray | Features,
        *,
        k: int = 5,
        candidates: int = 16,
        seed_name: str = "query",
        query_points: int | None = None,
        putative_share: float = PUTATIVE_SHARE,
    ) -> Location:
        """Rank the base images by k-NN votes, then verify the best ``candidates`` robustly.

        A memory with a saved vocabulary tree and its direct index (:attr:`locates_at_scale`)
        locates as DBoW2 does: the query's words rank the images, and its putative matches with
        a candidate are sought among the descriptors of a shared node (the words' parents), not
        among all pairs; a query given as an image is described there at its
        ``SCALE_QUERY_POINTS`` strongest points (``query_points``), measured on 10 000 images
        (``docs/memory.md``), DoG points from the pyramid's octave 0
        (``SCALE_QUERY_FIRST_OCTAVE``). At every size a candidate with fewer than
        ``putative_share`` (``PUTATIVE_SHARE``) of the best candidate's putative matches is not
        verified: it sees too little of the query to be the best (the planner, which joins the
        query to every verified image, verifies all the candidates of a memory below the scale,
        ``putative_share=0``: fewer joins change its paths), and a fundamental matrix is fitted
        beside the homography only for a candidate with a fundamental-matrix edge in the memory
        (:attr:`fundamental_images`: where its scene is not planar); the others, all of a
        :attr:`planar` memory's, are verified by a homography alone (docs/perception.md).

        Parameters
        ----------
        image : ndarray or Features
            (H, W) uint8 grey query image, or its features.
        k : int
            Neighbours each query descriptor votes for.
        candidates : int
            Top-voted images matched robustly against the query.
        seed_name : str
            Name used to seed RANSAC for the query's pairs.
        query_points : int, optional
            A query image is described at its ``query_points`` strongest points (default: the
            memory's count, ``SCALE_QUERY_POINTS`` at scale); features given are kept whole.
        putative_share : float
            In [0, 1]: the share of the best candidate's putative matches a candidate needs to be
            verified (0: every candidate is).

        Returns
        -------
        Location
            ``status`` is ``"not_located"`` when no candidate is verified.
        """
        self.check_locate_options(k, candidates)
        if query_points is not None:
            check_int(query_points, "query_points", 1)
        check_number(putative_share, "putative_share", 0.0, 1.0)
        if not isinstance(image, Features):
            self.check_image_size(image, "query image")
        if self.locates_at_scale:
            if not isinstance(image, Features):
                image = self.query_features(
                    image, query_points or SCALE_QUERY_POINTS, at_scale=True
                )
            feats, ranked, putative = image, *self._rank_by_words(image, candidates)
        else:
            if not isinstance(image, Features):
                image = self.query_features(image, query_points)
            feats, ranked, putative = image, *self._rank_by_votes(image, k, candidates)
        best = max((len(p) for p in putative.values()), default=0)
        putative = {n: p for n, p in putative.items() if len(p) >= putative_share * best}
        verified = self._verified(feats, putative, seed_name)
        w, h = int(self.camera["width"]), int(self.camera["height"])
        overlap = {n: homography_overlap(pm.G, w, h) for n, pm in verified.items()}
        return Location(ranked, verified, feats, overlap)

    def _rank_by_votes(
        self, feats: Features, k: int, candidates: int
    ) -> tuple[list[Vote], dict[str, np.ndarray]]:
        """The images ranked by the k-NN votes of the query's descriptors, and the putative
        matches of the best ``candidates`` (all pairs of descriptors)."""
        s = self.match_settings
        # FLANN votes rank every voted image; a vocabulary tree without its direct index
        # (format 1) ranks thousands, of which the best few are kept.
        index = self.index
        top = None if isinstance(index, RetrievalIndex) else max(candidates, RANKED_KEPT)
        ranked = index.rank(feats.descriptors, k=k, top=top)
        putative = {
            v.name: match_descriptors(
                feats.descriptors, self.features(v.name).descriptors, s.ratio, s.mutual
            )
            for v in ranked[:candidates]
        }
        return ranked, putative

    def _verified(
        self, feats: Features, putative: dict[str, np.ndarray], seed_name: str
    ) -> dict[str, PairMatch]:
        """The candidates whose putative matches are verified robustly into an edge: by a
        homography, and a fundamental matrix beside it where the candidate has a
        fundamental-matrix edge (:attr:`fundamental_images`)."""
        s = self.match_settings
        fundamental = self.fundamental_images
        verified: dict[str, PairMatch] = {}
        for name, pairs in putative.items():
            base = self.features(name)
            seed = pair_seed(seed_name, name)
            pm = verify_matches(
                feats.points, base.points, pairs, s, seed,
                fundamental=name in fundamental, camera=self.camera,
            )  # fmt: skip
            if pm.is_edge(s.min_matches):
                verified[name] = pm
        return verified

    def _rank_by_words(
        self, feats: Features, candidates: int
    ) -> tuple[list[Vote], dict[str, np.ndarray]]:
        """The images ranked by the query's words, and the putative matches of the best
        ``candidates`` within the words' parent nodes (the direct index)."""
        index = self.index
        s = self.match_settings
        level = max(1, len(index.levels) - 1)
        words = index.words(feats.descriptors)
        ranked = index.rank_words(words, top=max(candidates, RANKED_KEPT))
        q_nodes = index.nodes(words, level)
        putative = {}
        for v in ranked[:candidates]:
            b_nodes = index.nodes(index.image_words(v.index), level)
            base = self.features(v.name).descriptors
            putative[v.name] = match_descriptors_by_node(
                feats.descriptors, q_nodes, base, b_nodes, s.ratio, s.mutual
            )
        return ranked, putative
