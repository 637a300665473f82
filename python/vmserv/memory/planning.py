"""The image path (Section II.C): from an initial and a desired image to an ``ImagePath``.

Both query images are located in the memory (k-NN voting, then robust matching with the best
candidates) and joined to the base graph as new nodes; Dijkstra's algorithm (networkx) finds the
lightest route (weights 1 / #matches). psi_0 is the initial image itself, psi_N the desired
image itself, the images between come from the base.

On the route, the matches of each consecutive pair are verified again and its homography
re-estimated (seeded RANSAC, then least squares over the inliers); the point identities are
chained by a union-find (networkx's) over these matches, so that a 3D point seen in several
consecutive path images has one id. Every interest point of a path image is kept; a point
matched with neither neighbour has an id of its own.

Each edge of the path keeps the model that verified it (``ImagePath.edge_models``: homography or
fundamental matrix, chosen by GRIC, see ``two_view_geometry``). When any edge is not a
homography, the path's local 3D structure is reconstructed (``path_structure``: poses from the
essential matrices, scale chained along the path, depths of the points); the matches of each
edge are then those consistent with its epipolar geometry (a homography edge of a non-planar
path verified the points of one plane only), and the ids are chained by them. An
all-homography path has no structure, and is exactly the planar path.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection

import networkx as nx
import numpy as np
from networkx.utils import UnionFind

from vmserv.memory.features import Features, as_grey
from vmserv.memory.image_path import ImagePath
from vmserv.memory.matching import (
    MatchSettings,
    PairMatch,
    match_descriptors,
    match_features,
    pair_seed,
    verify_matches,
)
from vmserv.memory.path_structure import PathStructure, reconstruct_path_structure
from vmserv.memory.two_view_geometry import fit_fundamental
from vmserv.memory.visual_memory import PUTATIVE_SHARE, NotLocatedError, VisualMemory


class NoPathError(ValueError):
    """The initial and desired images lie in parts of the graph that no edge joins."""


def chain_point_ids(num_points: list[int], matches: list[np.ndarray]) -> list[np.ndarray]:
    """Global point ids chained along a path by union-find over consecutive matches.

    Parameters
    ----------
    num_points : list of int
        n_i, the number of points of each of the N + 1 images.
    matches : list of ndarray
        N arrays (m_i, 2) of point indices (in image i, in image i + 1).

    Returns
    -------
    list of ndarray
        Per image, (n_i,) int64 ids, numbered 0, 1, ... in order of first appearance along the
        path. Matched points share an id; ids are unique within an image.
    """
    uf = UnionFind()
    for i, m in enumerate(matches):
        for a, b in np.asarray(m, np.int64).reshape(-1, 2):
            uf.union((i, int(a)), (i + 1, int(b)))
    next_id = 0
    root_id: dict = {}
    out = []
    for i, n in enumerate(num_points):
        ids = np.empty(n, np.int64)
        for j in range(n):
            r = uf[(i, j)]
            if r not in root_id:
                root_id[r] = next_id
                next_id += 1
            ids[j] = root_id[r]
        if len(np.unique(ids)) != n:  # two points of one image merged: split them apart
            seen: set[int] = set()
            for j in range(n):
                if int(ids[j]) in seen:
                    ids[j] = next_id
                    next_id += 1
                seen.add(int(ids[j]))
        out.append(ids)
    return out


def _flip(pm: PairMatch) -> PairMatch:
    G = None if pm.G is None else np.linalg.inv(pm.G)
    if G is not None:
        G = G / np.linalg.norm(G)
    F = None if pm.fundamental is None else pm.fundamental.T.copy()
    return PairMatch(pm.pairs[:, ::-1].copy(), G, pm.num_putative, pm.rms_error_px, pm.model, F)


def _epipolar_matches(
    a: Features, b: Features, verified: np.ndarray, settings: MatchSettings, seed: int
) -> np.ndarray:
    """The matches of a path edge for its 3D structure: the descriptor matches consistent with
    the edge's fundamental matrix, when they outnumber the verified ones (a homography edge of
    a non-planar path verified only the points of one plane); else the verified matches."""
    putative = match_descriptors(a.descriptors, b.descriptors, settings.ratio, settings.mutual)
    if len(putative) <= len(verified):
        return verified
    fit = fit_fundamental(
        a.points[putative[:, 0]], b.points[putative[:, 1]], settings.threshold_px,
        max_iterations=settings.max_iterations, seed=seed,
    )  # fmt: skip
    if fit is None or fit.inliers.sum() <= len(verified):
        return verified
    return putative[fit.inliers]


def plan_path(
    memory: VisualMemory,
    initial_image: np.ndarray,
    desired_image: np.ndarray,
    *,
    initial_name: str = "initial",
    desired_name: str = "desired",
    k: int = 5,
    candidates: int = 16,
    include_images: bool = True,
    excluded_edges: Collection[tuple[str, str]] = (),
) -> ImagePath:
    """Plan the image path from an initial to a desired image through the memory.

    Parameters
    ----------
    memory : VisualMemory
        An open memory.
    initial_image, desired_image : ndarray
        (H, W) uint8 grey images (BGR is converted), taken by the memory's camera.
    initial_name, desired_name : str
        Names of the two query images in the path (must differ from the base names).
    k, candidates : int
        k-NN votes a descriptor, and top-voted base images verified for each query.
    include_images : bool
        Put the grey images in ``ImagePath.images``.
    excluded_edges : collection of (str, str)
        Edges the route may not take (pairs of names, either order): edges of the memory's
        graph, or joins of the two query images by their names (``(initial_name, base)``,
        ``(base, desired_name)``); a run that replans passes the edges that failed.

    Returns
    -------
    ImagePath
        names [initial, base..., desired]; points in pixels (u, v); chained ids; collineations
        iG_{i+1} (p_i ~ iG_{i+1} p_{i+1}); the memory's camera; ``meta`` with the route's
        matches and votes.

    Raises
    ------
    NotLocatedError
        A query image matches no base image.
    NoPathError
        No route joins the two (the message names both images).
    """
    grey = _checked_queries(memory, initial_image, desired_image, initial_name, desired_name)
    memory.check_locate_options(k, candidates)
    start = time.perf_counter()
    feats: dict[str, Features] = {n: memory.query_features(img) for n, img in grey.items()}
    joins, links, locations, times = _join_queries(
        memory, feats, initial_name, desired_name, k, candidates
    )
    t = time.perf_counter()
    route, route_weight = _route(memory, initial_name, desired_name, joins, excluded_edges)
    times["route"] = 1e3 * (time.perf_counter() - t)

    def features_of(n: str) -> Features:
        return feats[n] if n in feats else memory.features(n)

    points = [features_of(n).points for n in route]
    matches, collineations, per_pair, edge_models = _route_edges(memory, route, points, links)
    ids, structure = _route_points(
        memory, route, points, features_of, matches, per_pair, edge_models
    )
    images = []
    if include_images:
        images = [grey[n] if n in grey else memory.image(n) for n in route]
    times["total"] = 1e3 * (time.perf_counter() - start)
    meta = _plan_meta(memory, route_weight, per_pair, locations, candidates, times, excluded_edges)
    return ImagePath(
        names=list(route),
        points=points,
        point_ids=ids,
        collineations=collineations,
        camera=dict(memory.camera),
        images=images,
        meta=meta,
        edge_models=edge_models,
        structure=structure,
    )


def _plan_meta(
    memory: VisualMemory,
    route_weight: float,
    per_pair: list[dict],
    locations: dict,
    candidates: int,
    times: dict[str, float],
    excluded_edges: Collection[tuple[str, str]],
) -> dict:
    """The plan's record: the memory, the route's weight and edges, each query's votes and
    verified images, the times, and the edges the route could not take."""
    meta = {
        "memory": str(memory.folder),
        "route_weight": route_weight,
        "pairs": per_pair,
        "votes": {
            n: [[v.name, v.votes] for v in locations[n].ranked[:candidates]] for n in locations
        },
        "links": {n: sorted(locations[n].verified) for n in locations},
        # Milliseconds: each query's locate, the route (Dijkstra), the whole plan.
        "time_ms": times,
    }
    if excluded_edges:
        meta["excluded_edges"] = sorted(sorted(e) for e in excluded_edges)
    return meta


def _checked_queries(
    memory: VisualMemory,
    initial_image: np.ndarray,
    desired_image: np.ndarray,
    initial_name: str,
    desired_name: str,
) -> dict[str, np.ndarray]:
    """The two query images, grey, by name; ``ValueError`` for names or sizes that cannot be."""
    if initial_name == desired_name:
        raise ValueError("plan: the initial and desired names must differ")
    for n in (initial_name, desired_name):
        if n in memory.names:
            raise ValueError(f"plan: query name {n!r} is also a base image name")
    grey = {initial_name: as_grey(initial_image), desired_name: as_grey(desired_image)}
    memory.check_image_size(grey[initial_name], "plan: the initial image")
    memory.check_image_size(grey[desired_name], "plan: the desired image")
    return grey


def _join_queries(
    memory: VisualMemory,
    feats: dict[str, Features],
    initial_name: str,
    desired_name: str,
    k: int,
    candidates: int,
) -> tuple[list[tuple[str, str, int]], dict[tuple[str, str], PairMatch], dict, dict[str, float]]:
    """Each query located in the memory, and the two matched with each other: the edges joining
    them to the graph (in order, with their matches), the oriented (query, base) pairs, the
    locations and the locate times (ms). ``NotLocatedError`` when a query matches no base image."""
    unfinished = f"; {memory.incomplete}" if memory.incomplete else ""
    ms = memory.match_settings
    times: dict[str, float] = {}
    joins: list[tuple[str, str, int]] = []
    links: dict[tuple[str, str], PairMatch] = {}
    locations = {}
    for role, n in (("initial", initial_name), ("desired", desired_name)):
        t = time.perf_counter()
        # every verified candidate is a join: below the scale all are verified (the half-the-best
        # rule of locate dropped joins that vmserv reproduce's default path goes through)
        share = PUTATIVE_SHARE if memory.locates_at_scale else 0.0
        loc = memory.locate(feats[n], k=k, candidates=candidates, seed_name=n, putative_share=share)
        times[f"locate_{role}"] = 1e3 * (time.perf_counter() - t)
        locations[n] = loc
        if not loc.located:
            top = ", ".join(f"{v.name} ({v.votes} votes)" for v in loc.ranked[:3]) or "none"
            raise NotLocatedError(
                f"plan: the {role} image {n!r} is not located in the memory: none of its "
                f"{candidates} most voted base images ({top}) matches it robustly{unfinished}"
            )
        for base, pm in loc.verified.items():
            joins.append((n, base, pm.num_matches))
            links[(n, base)] = pm
    direct = match_features(
        feats[initial_name], feats[desired_name], ms, seed=pair_seed(initial_name, desired_name)
    )
    if direct.is_edge(ms.min_matches):
        joins.append((initial_name, desired_name, direct.num_matches))
        links[(initial_name, desired_name)] = direct
    return joins, links, locations, times


def _route(
    memory: VisualMemory,
    initial_name: str,
    desired_name: str,
    joins: list[tuple[str, str, int]],
    excluded_edges: Collection[tuple[str, str]],
) -> tuple[list[str], float]:
    """The shortest route between the two queries joined to the graph, and its weight;
    ``NoPathError`` naming both when none joins them."""
    try:
        return memory.shortest_route(initial_name, desired_name, joins, excluded_edges)
    except nx.NetworkXNoPath:
        without = f" ({len(excluded_edges)} edges excluded)" if excluded_edges else ""
        if memory.incomplete:
            raise NoPathError(
                f"plan: no image path between the initial image {initial_name!r} and the "
                f"desired image {desired_name!r} yet: {memory.incomplete}"
            ) from None
        raise NoPathError(
            f"plan: no image path between the initial image {initial_name!r} and the desired "
            f"image {desired_name!r}: they are joined to parts of the memory's graph that no "
            f"chain of matched images connects{without}"
        ) from None


def _route_edges(
    memory: VisualMemory,
    route: list[str],
    points: list[np.ndarray],
    links: dict[tuple[str, str], PairMatch],
) -> tuple[list[np.ndarray], list[np.ndarray], list[dict], list[str]]:
    """Each edge of the route re-verified on the path's points (the stored or the query's
    verified model kept when the re-estimate fails): its matches, its collineation iG_{i+1}
    (normalised), its summary and its model."""
    ms = memory.match_settings

    def stored(a: str, b: str) -> PairMatch:
        if (a, b) in links:
            return links[(a, b)]
        if (b, a) in links:
            return _flip(links[(b, a)])
        pm = memory.pair(a, b)
        if pm is None:  # cannot happen for a graph edge
            raise RuntimeError(f"plan: edge {a} - {b} has no stored matches")
        return pm

    matches, collineations, per_pair, edge_models = [], [], [], []
    for i in range(len(route) - 1):
        a, b = route[i], route[i + 1]
        pm = stored(a, b)
        re = verify_matches(points[i], points[i + 1], pm.pairs, ms, seed=pair_seed(a, b, 1))
        if re.G is None:  # the re-estimate failed: keep the stored verified model
            re = pm
        matches.append(re.pairs)
        collineations.append(re.G / re.G[2, 2] if abs(re.G[2, 2]) > 1e-12 else re.G)
        edge_models.append(re.model)
        per_pair.append(
            {
                "from": a,
                "to": b,
                "matches": re.num_matches,
                "rms_error_px": re.rms_error_px,
                "model": re.model,
            }
        )
    return matches, collineations, per_pair, edge_models


def _route_points(
    memory: VisualMemory,
    route: list[str],
    points: list[np.ndarray],
    features_of: Callable[[str], Features],
    matches: list[np.ndarray],
    per_pair: list[dict],
    edge_models: list[str],
) -> tuple[np.ndarray, PathStructure | None]:
    """The path's chained point ids and, on a route with a non-planar edge, its local 3D
    structure (every match off the plane too: ``matches`` and ``per_pair`` gain them)."""
    ms = memory.match_settings
    nonplanar = any(m != "homography" for m in edge_models)
    if nonplanar:  # the 3D structure wants every match off the plane too
        for i in range(len(route) - 1):
            matches[i] = _epipolar_matches(
                features_of(route[i]), features_of(route[i + 1]), matches[i], ms,
                seed=pair_seed(route[i], route[i + 1], 2),
            )  # fmt: skip
            per_pair[i]["structure_matches"] = len(matches[i])
    ids = chain_point_ids([len(p) for p in points], matches)
    structure = None
    if nonplanar:
        structure = reconstruct_path_structure(points, ids, matches, memory.camera, names=route)
    return ids, structure


def summary(path: ImagePath) -> str:
    """A readable summary: images, points, |M_i| per consecutive pair, the planning time."""
    lines = [f"image path: {path.num_images} images, {path.num_images - 1} steps"]
    t = path.meta.get("time_ms") if isinstance(path.meta, dict) else None
    if isinstance(t, dict) and "total" in t:
        lines.append(
            f"  planned in {t['total']:.0f} ms (locate {t.get('locate_initial', 0):.0f} + "
            f"{t.get('locate_desired', 0):.0f} ms, route {t.get('route', 0):.1f} ms)"
        )
    for i, n in enumerate(path.names):
        role = "initial" if i == 0 else "desired" if i == path.num_images - 1 else "base"
        lines.append(f"  psi_{i}: {n} ({role}), {len(path.points[i])} points")
        if i < path.num_images - 1:
            rms = path.meta.get("pairs", [{}] * path.num_images)[i].get("rms_error_px")
            rms_s = f", rms {rms:.2f} px" if isinstance(rms, float) and np.isfinite(rms) else ""
            lines.append(f"      |M_{i}| = {len(path.matching_set(i))}{rms_s}")
    return "\n".join(lines)


__all__ = ["NoPathError", "NotLocatedError", "chain_point_ids", "plan_path", "summary"]
