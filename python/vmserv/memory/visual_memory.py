"""The visual memory: offline construction of the base graph, and locating a query in it.

A memory is a folder (see ``vmserv.memory.store``): ``memory.sqlite`` and ``images/`` (grey PNG
copies of the base images, so that the memory does not depend on its source folder).

``build_memory(source, out)`` extracts the features of every image, matches pairs of images
robustly and stores the verified matches and the homography of each pair. It is resumable:
each image is committed with its features, pairs in small batches, and a re-run skips what is
done. ``VisualMemory.open(out)`` reads it back: names, camera, the graph (networkx, weight
1 / #matches), each image's features, and a k-NN retrieval index built on demand;
``VisualMemory.locate(image)`` finds the base images a query sees (Section II.B-C).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import networkx as nx
import numpy as np

from vmserv.memory.features import Features, FeatureSettings, as_grey, extract_features
from vmserv.memory.matching import (
    MatchSettings,
    PairMatch,
    build_graph,
    homography_overlap,
    match_features,
    pair_seed,
)
from vmserv.memory.retrieval import RetrievalIndex, Vote
from vmserv.memory.store import MemoryStore

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")
CAMERA_KEYS = ("px", "py", "u0", "v0", "width", "height")
# Above this many images, "auto" pairs switches from all pairs to the retrieval shortlist.
AUTO_SHORTLIST_ABOVE = 150


class NotLocatedError(ValueError):
    """A query image matches no base image robustly enough to be joined to the graph."""


@dataclass
class BuildReport:
    """What a build did.

    Attributes
    ----------
    num_images : int
        Images in the memory after the build.
    new_images, skipped_images : int
        Images whose features were computed now / found already done.
    failures : list of (str, str)
        (path, reason) of the images that could not be read (skipped).
    candidate_pairs, new_pairs : int
        Pairs to match, and pairs matched now (the rest were done).
    num_edges : int
        Edges of the graph.
    """

    num_images: int = 0
    new_images: int = 0
    skipped_images: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)
    candidate_pairs: int = 0
    new_pairs: int = 0
    num_edges: int = 0


def read_camera(path: str | Path) -> dict:
    """Intrinsics ``{"px", "py", "u0", "v0", "width", "height"}`` from a JSON file."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"camera intrinsics file not found: {path}")
    try:
        cam = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"camera intrinsics {path}: not valid JSON ({exc})") from exc
    missing = [k for k in CAMERA_KEYS if k not in cam]
    if missing:
        raise ValueError(f"camera intrinsics {path}: missing {', '.join(missing)}")
    out = {k: float(cam[k]) for k in ("px", "py", "u0", "v0")}
    out.update(width=int(cam["width"]), height=int(cam["height"]))
    return out


def list_images(source: str | Path) -> tuple[Path, list[Path]]:
    """(image folder, sorted image files) of a source: ``DIR/images/`` if present, else DIR."""
    source = Path(source)
    if not source.is_dir():
        raise FileNotFoundError(f"image folder not found: {source}")
    folder = source / "images" if (source / "images").is_dir() else source
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    return folder, files


def read_grey(data: bytes, path: Path, camera: dict) -> np.ndarray:
    """Decode image bytes to (H, W) uint8 grey; ValueError with the reason on failure."""
    if len(data) == 0:
        raise ValueError("empty file")
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise ValueError("not a decodable image")
    if img.shape != (camera["height"], camera["width"]):
        raise ValueError(
            f"size {img.shape[1]}x{img.shape[0]} differs from the camera's "
            f"{camera['width']}x{camera['height']}"
        )
    return img


def copy_path(image_dir: Path, name: str) -> Path:
    """Where the memory keeps its grey PNG copy of the base image ``name``."""
    return image_dir / (name if name.lower().endswith(".png") else name + ".png")


def _progress(iterable, total: int, desc: str, enabled: bool):
    if not enabled:
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit="", leave=False, file=sys.stderr)


def build_memory(
    source: str | Path,
    out: str | Path,
    *,
    camera: dict | None = None,
    feature_settings: FeatureSettings | None = None,
    match_settings: MatchSettings | None = None,
    pairs: str = "auto",
    shortlist_k: int = 10,
    batch_size: int = 32,
    progress: bool = False,
    report: Callable[[str], None] | None = None,
    _match: Callable[..., PairMatch] = match_features,
) -> BuildReport:
    """Build (or resume building) a memory from a folder of images.

    Parameters
    ----------
    source : str or Path
        A folder as ``vmserv scene acquire`` writes it (``images/`` and ``camera.json``), or any
        folder of images with a ``camera.json`` beside them.
    out : str or Path
        The memory folder (created if missing; resumed if it holds a store).
    camera : dict, optional
        Intrinsics; default: ``SOURCE/camera.json``.
    feature_settings, match_settings : optional
        Defaults of ``FeatureSettings`` and ``MatchSettings``. A resumed store must have been
        built with the same settings.
    pairs : str
        ``"all"`` (every pair), ``"shortlist"`` (each image with its ``shortlist_k`` most voted
        images) or ``"auto"`` (all up to ``AUTO_SHORTLIST_ABOVE`` images, else the shortlist).
    shortlist_k : int
        Candidates an image for the shortlist.
    batch_size : int
        Pairs a transaction.
    progress : bool
        Show tqdm progress bars.
    report : callable, optional
        Called with a line for each image that cannot be read (default: print to stderr).

    Returns
    -------
    BuildReport
    """
    fs = feature_settings or FeatureSettings()
    ms = match_settings or MatchSettings()
    if pairs not in ("auto", "all", "shortlist"):
        raise ValueError(f"memory build: pairs must be auto, all or shortlist, got {pairs!r}")
    source = Path(source)
    folder, files = list_images(source)
    if camera is None:
        cam_file = source / "camera.json"
        if not cam_file.exists():
            cam_file = folder / "camera.json"
        camera = read_camera(cam_file)
    say = report or (lambda line: print(line, file=sys.stderr))
    rep = BuildReport()

    store = MemoryStore(out, create=True)
    try:
        with store.transaction():
            for key, value in (
                ("camera", camera),
                ("feature_settings", fs.to_dict()),
                ("match_settings", ms.to_dict()),
            ):
                old = store.get_meta(key)
                if old is None:
                    store.set_meta(key, value)
                elif old != value:
                    raise ValueError(
                        f"memory build: the store {out} was built with another {key} "
                        f"({old}); build into a new folder"
                    )
        # 1. Features, one transaction an image.
        stored = store.image_rows()
        present = {p.name for p in files}
        with store.transaction():
            for name in sorted(set(stored) - present):
                store.delete_image(name)
                copy_path(store.image_dir, name).unlink(missing_ok=True)
        for path in _progress(files, len(files), "features", progress):
            data = path.read_bytes()
            sha = hashlib.sha256(data).hexdigest()
            name = path.name
            if name in stored and stored[name][1] == sha:
                rep.skipped_images += 1
                continue
            try:
                grey = read_grey(data, path, camera)
            except ValueError as exc:
                rep.failures.append((str(path), str(exc)))
                say(f"memory build: skipped {path}: {exc}")
                if name in stored:
                    with store.transaction():
                        store.delete_image(name)
                continue
            feats = extract_features(grey, fs)
            copy = copy_path(store.image_dir, name)
            tmp = copy.with_name(copy.name + ".tmp.png")
            cv2.imwrite(str(tmp), grey)
            tmp.replace(copy)
            with store.transaction():
                if name in stored:
                    store.delete_image(name)
                store.put_image(
                    name, str(path), (grey.shape[1], grey.shape[0]), sha, feats.points,
                    feats.descriptors,
                )  # fmt: skip
            rep.new_images += 1
        with store.transaction():
            store.set_failures(rep.failures)

        # 2. Pairs, in small transactions.
        rows = store.image_rows()
        names = sorted(rows)
        rep.num_images = len(names)
        use_shortlist = pairs == "shortlist" or (
            pairs == "auto" and len(names) > AUTO_SHORTLIST_ABOVE
        )
        if use_shortlist:
            candidates = _shortlist(store, shortlist_k)
        else:
            candidates = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
        rep.candidate_pairs = len(candidates)
        done = store.done_pairs()
        todo = [p for p in candidates if p not in done]
        cache: dict[str, Features] = {}

        def feats_of(n: str) -> Features:
            if n not in cache:
                if len(cache) > 256:
                    cache.clear()
                cache[n] = Features(*store.features(n))
            return cache[n]

        batch: list[tuple[tuple[int, int], PairMatch]] = []

        def flush() -> None:
            with store.transaction():
                for ids, pm in batch:
                    store.put_pair(ids, pm.num_putative, pm.pairs, pm.G, pm.rms_error_px)
            batch.clear()

        for a, b in _progress(todo, len(todo), "pairs", progress):
            pm = _match(feats_of(a), feats_of(b), ms, seed=pair_seed(a, b, ms.seed))
            batch.append(((rows[a][0], rows[b][0]), pm))
            rep.new_pairs += 1
            if len(batch) >= batch_size:
                flush()
        if batch:
            flush()
        rep.num_edges = len(store.edges(ms.min_matches))
    finally:
        store.close()
    return rep


def _shortlist(store: MemoryStore, k: int) -> list[tuple[str, str]]:
    """Pairs (a < b by name) of each image with its k most voted other images (the FLANN
    index is seeded, so that the shortlist, hence the memory, is repeatable)."""
    names, desc, owners = store.all_descriptors()
    index = RetrievalIndex(names, desc, owners, backend="flann")
    out: set[tuple[str, str]] = set()
    for i, n in enumerate(names):
        ranked = [v for v in index.rank(desc[owners == i], k=6) if v.index != i][:k]
        for v in ranked:
            out.add((min(n, v.name), max(n, v.name)))
    return sorted(out)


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
        self.camera: dict = cam
        self.feature_settings = FeatureSettings.from_dict(store.get_meta("feature_settings"))
        self.match_settings = MatchSettings.from_dict(store.get_meta("match_settings"))
        self.names: list[str] = store.image_names()
        self._graph: nx.Graph | None = None
        self._index: RetrievalIndex | None = None
        self._features: dict[str, Features] = {}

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
    def index(self) -> RetrievalIndex:
        """The k-NN retrieval index over all base descriptors (built on first use)."""
        if self._index is None:
            names, desc, owners = self.store.all_descriptors()
            self._index = RetrievalIndex(names, desc, owners)
        return self._index

    def features(self, name: str) -> Features:
        if name not in self._features:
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
        return PairMatch(r[1], r[2], r[0])

    def query_features(self, image: np.ndarray) -> Features:
        """Features of a query image, with the memory's settings."""
        return extract_features(as_grey(image), self.feature_settings)

    def locate(
        self,
        image: np.ndarray | Features,
        *,
        k: int = 5,
        candidates: int = 16,
        seed_name: str = "query",
    ) -> Location:
        """Rank the base images by k-NN votes, then verify the best ``candidates`` robustly.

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

        Returns
        -------
        Location
            ``status`` is ``"not_located"`` when no candidate is verified.
        """
        feats = image if isinstance(image, Features) else self.query_features(image)
        ranked = self.index.rank(feats.descriptors, k=k)
        verified: dict[str, PairMatch] = {}
        for v in ranked[:candidates]:
            base = self.features(v.name)
            pm = match_features(feats, base, self.match_settings, seed=pair_seed(seed_name, v.name))
            if pm.is_edge(self.match_settings.min_matches):
                verified[v.name] = pm
        w, h = int(self.camera["width"]), int(self.camera["height"])
        overlap = {n: homography_overlap(pm.G, w, h) for n, pm in verified.items()}
        return Location(ranked, verified, feats, overlap)


# --- the graph picture --------------------------------------------------------------------


def draw_graph(
    memory: VisualMemory,
    out: str | Path,
    path_names: list[str] | None = None,
    poses: dict | None = None,
) -> Path:
    """Draw the base graph to an image file; the image path, when given, highlighted.

    Nodes are placed at the ground-truth camera positions (x, y) when ``poses`` (as in
    ``poses.json``: name -> [tx, ty, tz, tux, tuy, tuz]) is given, used for the drawing only;
    else by a spring layout (seeded).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = memory.graph.copy()
    path_names = list(path_names or [])
    for n in path_names:
        if n not in g:
            g.add_node(n)
    if poses and all(n in poses for n in memory.names):
        pos = {n: (poses[n][0], poses[n][1]) for n in memory.names}
        extra = [n for n in g if n not in pos]
        if extra:  # query images: beside their path neighbour
            for n in extra:
                i = path_names.index(n) if n in path_names else -1
                nb = path_names[1] if i == 0 else path_names[-2] if i > 0 else None
                bx, by = pos.get(nb, (0.0, 0.0))
                pos[n] = (bx + 0.05, by + 0.05)
        layout = "ground-truth camera positions (drawing only)"
    else:
        pos = nx.spring_layout(g, seed=0, weight="matches")
        layout = "spring layout"
    fig, ax = plt.subplots(figsize=(8, 7))
    w = np.array([g.edges[e].get("matches", 1) for e in g.edges]) if g.edges else np.array([])
    widths = 0.3 + 2.5 * (w / w.max()) if len(w) else []
    nx.draw_networkx_edges(g, pos, ax=ax, width=widths, edge_color="0.7")
    nx.draw_networkx_nodes(g, pos, ax=ax, node_size=30, node_color="tab:blue")
    if len(path_names) >= 2:
        pe = list(zip(path_names[:-1], path_names[1:]))
        for a, b in pe:
            if not g.has_edge(a, b):
                g.add_edge(a, b)
        nx.draw_networkx_edges(g, pos, edgelist=pe, ax=ax, width=3.0, edge_color="tab:red")
        nx.draw_networkx_nodes(
            g, pos, nodelist=path_names, ax=ax, node_size=60, node_color="tab:red"
        )
        nx.draw_networkx_labels(
            g, pos, labels={path_names[0]: "initial", path_names[-1]: "desired"}, ax=ax,
            font_size=9,
        )  # fmt: skip
    ax.set_title(
        f"{memory.folder.name}: {g.number_of_nodes()} images, "
        f"{memory.graph.number_of_edges()} edges ({layout})"
    )
    if poses:
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    out = Path(out)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


# --- command line -------------------------------------------------------------------------


def _cmd_build(args: argparse.Namespace) -> int:
    fs = FeatureSettings(descriptor=args.descriptor, max_points=args.max_points)
    ms = MatchSettings(min_matches=args.min_matches)
    rep = build_memory(
        args.dir,
        args.out,
        feature_settings=fs,
        match_settings=ms,
        pairs=args.pairs,
        shortlist_k=args.shortlist_k,
        progress=not args.quiet,
    )
    print(
        f"memory {args.out}: {rep.num_images} images ({rep.new_images} new, "
        f"{rep.skipped_images} already done, {len(rep.failures)} unreadable), "
        f"{rep.candidate_pairs} pairs ({rep.new_pairs} matched now), {rep.num_edges} edges"
    )
    for path, reason in rep.failures:
        print(f"  skipped {path}: {reason}")
    return 0


def _cmd_locate(args: argparse.Namespace) -> int:
    img = cv2.imread(args.image, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise ValueError(f"cannot read image {args.image}")
    with VisualMemory.open(args.memory) as mem:
        loc = mem.locate(img, k=args.k, candidates=args.candidates)
    result = {
        "image": args.image,
        "status": loc.status,
        "ranked": [{"name": v.name, "votes": v.votes} for v in loc.ranked[: args.top]],
        "best": loc.best() if loc.located else None,
        "verified": [
            {"name": n, "matches": loc.verified[n].num_matches, "overlap": loc.overlap[n]}
            for n in loc.ranked_by_overlap()
        ],
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"{args.image}: {loc.status}" + (f", best {loc.best()}" if loc.located else ""))
        for v in loc.ranked[: args.top]:
            m = loc.verified.get(v.name)
            print(f"  {v.name}  {v.votes} votes" + (f", {m.num_matches} matches" if m else ""))
    return 0 if loc.located else 1


def _cmd_show(args: argparse.Namespace) -> int:
    path_names = None
    if args.path:
        from vmserv.memory.image_path import ImagePath

        path_names = ImagePath.load(args.path).names
    with VisualMemory.open(args.memory) as mem:
        poses = None
        src_poses = None
        if args.poses:
            src_poses = Path(args.poses)
        else:
            info = mem.store.image_info(mem.names[0]) if mem.names else None
            if info:
                src = Path(info["source_path"]).parent
                for cand in (src / "poses.json", src.parent / "poses.json"):
                    if cand.exists():
                        src_poses = cand
                        break
        if src_poses is not None and src_poses.exists():
            poses = json.loads(src_poses.read_text())
        out = draw_graph(mem, args.out, path_names, poses)
    print(f"wrote {out}")
    return 0


def register(subparsers) -> None:
    """Add ``vmserv memory build|locate|show``."""
    p = subparsers.add_parser(
        "memory", help="build, query and draw a visual memory", description=__doc__.split("\n")[0]
    )
    sub = p.add_subparsers(dest="memory_command", metavar="SUBCOMMAND", required=True)

    b = sub.add_parser(
        "build",
        help="build (or resume) a memory from a folder of images",
        description="Build a memory from DIR: DIR/images/*.png (or DIR/*.png etc.) and "
        "DIR/camera.json ({px, py, u0, v0, width, height}). Re-running resumes.",
    )
    b.add_argument("dir", help="image folder (as `vmserv scene acquire` writes it)")
    b.add_argument("--out", required=True, help="memory folder to write")
    b.add_argument("--descriptor", choices=("sift", "invariants"), default="sift")
    b.add_argument("--max-points", type=int, default=FeatureSettings.max_points)
    b.add_argument(
        "--min-matches",
        type=int,
        default=MatchSettings.min_matches,
        help="verified matches for an edge (default %(default)s; the paper: 4)",
    )
    b.add_argument(
        "--pairs",
        choices=("auto", "all", "shortlist"),
        default="auto",
        help=f"pairs to match (auto: all up to {AUTO_SHORTLIST_ABOVE} images, else shortlist)",
    )
    b.add_argument("--shortlist-k", type=int, default=10, help="candidates an image (shortlist)")
    b.add_argument("--quiet", action="store_true", help="no progress bars")
    b.set_defaults(func=_cmd_build)

    loc = sub.add_parser(
        "locate",
        help="rank the base images a query image sees (k-NN voting + robust check)",
        description="Exit status 0 when located, 1 when not located.",
    )
    loc.add_argument("memory", help="memory folder")
    loc.add_argument("image", help="query image file")
    loc.add_argument("--json", action="store_true", help="print JSON")
    loc.add_argument("--k", type=int, default=5, help="neighbours a descriptor votes for")
    loc.add_argument("--candidates", type=int, default=16, help="top images verified robustly")
    loc.add_argument("--top", type=int, default=10, help="ranked images printed")
    loc.set_defaults(func=_cmd_locate)

    s = sub.add_parser("show", help="draw the graph (and an image path) to a picture")
    s.add_argument("memory", help="memory folder")
    s.add_argument("--out", required=True, help="picture file (.png, .svg, .pdf)")
    s.add_argument("--path", help="an ImagePath .npz to highlight")
    s.add_argument(
        "--poses",
        help="poses.json for node placement (drawing only; default: beside the source images)",
    )
    s.set_defaults(func=_cmd_show)
