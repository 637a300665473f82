"""Memories at scale: 100, 1 000 and 10 000 images of the large generated floor.

Prints figures (and writes them as JSON beside the cache); asserts nothing about time.

    python benchmarks/bench_memory_scale.py acquire          # the 10 201-view floor, once
    python benchmarks/bench_memory_scale.py build  --size 10k  # a memory of a block of it, once
    python benchmarks/bench_memory_scale.py measure --size 10k # index query, locate, top-1
    python benchmarks/bench_memory_scale.py speedup          # the build on 1 and 2 workers
    python benchmarks/bench_memory_scale.py plot             # docs/memory/scale_locate.png

``--cache`` (default ``~/.cache/vmserv/scale``) holds the base (``floor10k/``), the blocks of it
(``base100``, ``base1k``: the 10 x 10 and 32 x 32 views at the floor's corner, as symbolic links)
and the memories (``mem100``, ``mem1k``, ``mem10k``). The floor is
``vmserv.sim.large_floor.large_floor_scene(15.9)`` acquired with ``large_floor_acquisition()``:
101 x 101 views 0.15 m apart, 0.8 m high, any yaw. Queries are views not in the base: a
position inside the block's grid, any yaw, height 0.7-0.9 m, tilt up to 0.1 rad; the correct
base image is the one that sees the largest fraction of the query (ground-truth poses, for
evaluation only).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from vmserv.geometry.poses import look_down_pose, pose_from_vector

ROOT = Path(__file__).resolve().parents[1]
SIDE_M = 15.9
GRID = 101
SIZES = {"100": 10, "1k": 32, "10k": GRID}  # block side, in views
K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])


def _image_from_plane(wMc: np.ndarray) -> np.ndarray:
    cMw = np.linalg.inv(wMc)
    return K @ np.column_stack([cMw[:3, 0], cMw[:3, 1], cMw[:3, 3]])


def overlaps(wMq: np.ndarray, bases: list[np.ndarray], step: int = 4) -> np.ndarray:
    """Fraction of the query's pixels (a grid, every ``step`` pixels) whose floor point each
    base view also sees. Views 0.15 m apart see fractions that differ by under 1%: a 32 px grid
    (300 pixels) ranks such near ties wrongly, a 4 px one (19 200 pixels) to within 0.1%."""
    u, v = np.meshgrid(np.arange(step // 2, 640, step), np.arange(step // 2, 480, step))
    pq = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    plane = np.linalg.inv(_image_from_plane(wMq)) @ pq
    out = np.zeros(len(bases))
    for i, wMb in enumerate(bases):
        pb = _image_from_plane(wMb) @ plane
        ub, vb = pb[0] / pb[2], pb[1] / pb[2]
        out[i] = np.mean((pb[2] > 0) & (ub >= 0) & (ub < 640) & (vb >= 0) & (vb < 480))
    return out


def cmd_acquire(cache: Path) -> None:
    from vmserv.sim.acquisition import acquire
    from vmserv.sim.large_floor import large_floor_acquisition, large_floor_scene

    out = cache / "floor10k"
    if (out / "acquisition.json").exists():
        print(f"{out}: already acquired")
        return
    t = time.perf_counter()
    scene = large_floor_scene(SIDE_M)
    res = acquire(scene, out, large_floor_acquisition(), overwrite=True, progress=True)
    print(
        f"acquired {len(res.images)} views ({res.skipped} skipped) "
        f"in {time.perf_counter() - t:.0f} s"
    )


def block(cache: Path, size: str) -> Path:
    """The folder of a block of the floor (symbolic links to the 10k base's images)."""
    full = cache / "floor10k"
    if size == "10k":
        return full
    side = SIZES[size]
    out = cache / f"base{size}"
    if (out / "poses.json").exists():
        return out
    acq = json.loads((full / "acquisition.json").read_text())
    poses = json.loads((full / "poses.json").read_text())
    (out / "images").mkdir(parents=True, exist_ok=True)
    sub = {}
    for rec in acq["views"]:
        if rec["row"] < side and rec["col"] < side:
            name = rec["image"]
            link = out / "images" / name
            if not link.exists():
                link.symlink_to(full / "images" / name)
            sub[name] = poses[name]
    shutil.copy(full / "camera.json", out / "camera.json")
    (out / "poses.json").write_text(json.dumps(sub))
    return out


def cmd_derive(cache: Path, size: str) -> None:
    """Start the memory of a block with the features the 10k build stored for its images (the
    same images, settings and code: what a build of the block would compute), so that the block's
    build (``build --size``) resumes at its index and pairs. The PNG copies are linked."""
    from vmserv.memory.store import MemoryStore

    base = block(cache, size)
    names = sorted(json.loads((base / "poses.json").read_text()))
    src, dst = cache / "mem10k", cache / f"mem{size}"
    with MemoryStore(src) as a, MemoryStore(dst, create=True) as b:
        stored = set(b.image_names())
        with b.transaction() as c:
            for key in ("camera", "feature_settings", "match_settings", "descriptor_codec"):
                b.set_meta(key, a.get_meta(key))
            cols = (
                "name, source_path, width, height, sha256, num_points, descriptor_dim, points, "
                "descriptors, descriptor_codec, descriptor_params"
            )
            n = 0
            for name in names:
                row = a.conn.execute(f"SELECT {cols} FROM images WHERE name = ?", (name,))
                row = row.fetchone()
                if row is None or name in stored:
                    continue
                c.execute(f"INSERT INTO images({cols}) VALUES ({', '.join('?' * 11)})", row)
                copy = dst / "images" / name
                if not copy.exists():
                    copy.symlink_to(src / "images" / name)
                n += 1
    print(f"mem{size}: {n} images' features taken from mem10k ({len(names)} in the block)")


def cmd_build(cache: Path, size: str, workers: int | None, index: str) -> dict:
    from vmserv.memory.build import build_memory
    from vmserv.memory.distributed_build import build_memory_distributed
    from vmserv.memory.store import MemoryStore

    base = block(cache, size)
    mem = cache / f"mem{size}"
    t = time.perf_counter()
    if workers:
        rep = build_memory_distributed(base, mem, workers=workers, progress=True, index=index)
    else:
        rep = build_memory(base, mem, progress=True, index=index)
    wall = time.perf_counter() - t
    with MemoryStore(mem) as s:
        sizes = s.size_bytes()
        n_pairs = s.num_pairs()
    copies = sum(f.stat().st_size for f in (mem / "images").iterdir())
    out = {
        "size": size,
        "images": rep.num_images,
        "pairs": n_pairs,
        "edges": rep.num_edges,
        "new_images": rep.new_images,
        "new_pairs": rep.new_pairs,
        "seconds": rep.seconds,
        "wall_s": wall,
        "store_bytes": sizes,
        "png_copies_bytes": copies,
    }
    _save(cache, f"build_{size}", out)
    f, p = rep.seconds.get("features", 0), rep.seconds.get("pairs", 0)
    print(
        f"build {size}: {rep.num_images} images, {n_pairs} pairs, {rep.num_edges} edges; "
        f"features {1e3 * f / max(rep.new_images, 1):.0f} ms an image, pairs "
        f"{1e3 * p / max(rep.new_pairs, 1):.1f} ms a pair (this run: {rep.new_images} images, "
        f"{rep.new_pairs} pairs, {wall:.0f} s); store {sizes['file'] / rep.num_images / 1e3:.1f}"
        f" KB an image (descriptors {sizes['descriptors'] / rep.num_images / 1e3:.1f}, points "
        f"{sizes['points'] / rep.num_images / 1e3:.1f}, matches "
        f"{sizes['matches'] / rep.num_images / 1e3:.1f}, index "
        f"{sizes['index'] / rep.num_images / 1e3:.1f}), PNG copies "
        f"{copies / rep.num_images / 1e3:.0f} KB an image"
    )
    return out


def queries_for(cache: Path, size: str, n: int, seed: int = 5) -> list[np.ndarray]:
    """Held-out query poses over the block (inside its grid of views)."""
    base = block(cache, size)
    poses = json.loads((base / "poses.json").read_text())
    xy = np.array([v[:2] for v in poses.values()])
    (x0, y0), (x1, y1) = xy.min(0), xy.max(0)
    rng = np.random.default_rng(seed)
    return [
        look_down_pose(
            rng.uniform(x0, x1),
            rng.uniform(y0, y1),
            rng.uniform(0.7, 0.9),
            rng.uniform(-np.pi, np.pi),
            tuple(rng.uniform(-0.1, 0.1, 2)),
        )  # fmt: skip
        for _ in range(n)
    ]


def cmd_measure(cache: Path, size: str, n: int, flann: bool) -> dict:
    from vmserv.memory.image_index import INDEX_NAME, VocabularyTreeIndex
    from vmserv.memory.retrieval import RetrievalIndex
    from vmserv.memory.visual_memory import SCALE_QUERY_POINTS, VisualMemory
    from vmserv.sim.large_floor import large_floor_scene

    base = block(cache, size)
    mem_dir = cache / f"mem{size}"
    poses = {
        k: pose_from_vector(v) for k, v in json.loads((base / "poses.json").read_text()).items()
    }
    names = sorted(poses)
    centres = np.array([poses[k][:2, 3] for k in names])
    scene = large_floor_scene(SIDE_M)
    qs = queries_for(cache, size, n)
    results = {}
    with VisualMemory.open(mem_dir) as mem:
        t = time.perf_counter()
        saved = mem.store.get_index(INDEX_NAME)
        fp_ok = saved is not None and saved[0] == mem.store.images_fingerprint()
        load_s = time.perf_counter() - t
        kinds = []
        if saved is not None and fp_ok:
            t = time.perf_counter()
            vocab = VocabularyTreeIndex.from_bytes(saved[1])
            load_s += time.perf_counter() - t
            kinds.append(("vocabulary", vocab, load_s))
        if flann or not kinds:
            t = time.perf_counter()
            nm, desc, own = mem.store.all_descriptors()
            fl = RetrievalIndex(nm, desc, own)
            kinds.append(("flann", fl, time.perf_counter() - t))
            del desc
        for kind, index, load in kinds:
            mem._index = index
            # the points a query image is described at by locate (fewer at scale)
            query_points = SCALE_QUERY_POINTS if mem.locates_at_scale else None
            qtimes, ltimes, ftimes, hits, in_short, located = [], [], [], 0, 0, 0
            qcpu, lcpu, fcpu = [], [], []  # CPU time of this process: less load-dependent
            rank_of_best, l8times, l8cpu, hits8, near_best = [], [], [], 0, 0
            for wMq in qs:
                img = scene.render(wMq)
                near = np.nonzero(np.linalg.norm(centres - wMq[:2, 3], axis=1) < 1.2)[0]
                ov = overlaps(wMq, [poses[names[i]] for i in near])
                best = names[near[int(ov.argmax())]]
                t, c = time.perf_counter(), time.process_time()
                feats = mem.query_features(img, query_points)
                ftimes.append(time.perf_counter() - t)
                fcpu.append(time.process_time() - c)
                t, c = time.perf_counter(), time.process_time()
                top = None if kind == "flann" else 64
                ranked = index.rank(feats.descriptors, k=5, top=top)
                qtimes.append(time.perf_counter() - t)
                qcpu.append(time.process_time() - c)
                in_short += best in [v.name for v in ranked[:16]]
                order = [v.name for v in ranked]
                rank_of_best.append(order.index(best) if best in order else len(order))
                t, c = time.perf_counter(), time.process_time()
                loc = mem.locate(img)
                ltimes.append(time.perf_counter() - t)
                lcpu.append(time.process_time() - c)
                located += loc.located
                hits += loc.located and loc.best() == best
                if loc.located:  # the chosen image sees >= 95% of what the best one sees
                    near_names = [names[i] for i in near]
                    chosen = loc.best()
                    near_best += chosen in near_names and (
                        ov[near_names.index(chosen)] >= 0.95 * ov.max()
                    )
                if kind == "vocabulary":  # fewer candidates verified: cheaper, top-1 measured
                    t, c = time.perf_counter(), time.process_time()
                    loc8 = mem.locate(feats, candidates=8)
                    l8times.append(time.perf_counter() - t + ftimes[-1])
                    l8cpu.append(time.process_time() - c + fcpu[-1])
                    hits8 += loc8.located and loc8.best() == best
            r = {
                "index": kind,
                "images": len(names),
                "queries": len(qs),
                "index_load_s": load,
                "index_query_ms_median": 1e3 * float(np.median(qtimes)),
                "locate_ms_median": 1e3 * float(np.median(ltimes)),
                "features_ms_median": 1e3 * float(np.median(ftimes)),
                "cpu_index_query_ms_median": 1e3 * float(np.median(qcpu)),
                "cpu_locate_ms_median": 1e3 * float(np.median(lcpu)),
                "cpu_features_ms_median": 1e3 * float(np.median(fcpu)),
                "load_average": os.getloadavg()[0],
                "top1": hits / len(qs),
                "top1_within_95pct_overlap": near_best / len(qs),
                "best_in_shortlist": in_short / len(qs),
                "located": located / len(qs),
                "candidates_8": {
                    "locate_ms_median": 1e3 * float(np.median(l8times)) if l8times else None,
                    "cpu_locate_ms_median": 1e3 * float(np.median(l8cpu)) if l8cpu else None,
                    "top1": hits8 / len(qs),
                },
                "best_in_top": {
                    str(c): float(np.mean(np.array(rank_of_best) < c)) for c in (1, 4, 8, 16, 32)
                },
            }
            results[kind] = r
            if kind == "vocabulary":
                c8 = r["candidates_8"]
                print(
                    f"  with 8 candidates: locate {c8['locate_ms_median']:.0f} ms (CPU "
                    f"{c8['cpu_locate_ms_median']:.0f} ms), top-1 {100 * c8['top1']:.0f}%; "
                    f"the best image ranked in the top 1/4/8/16/32: "
                    + "/".join(f"{100 * v:.0f}" for v in r["best_in_top"].values())
                    + " %"
                )
            print(
                f"{size} images ({len(names)}), {kind}: index ready in {load:.2f} s, query "
                f"{r['index_query_ms_median']:.1f} ms, locate {r['locate_ms_median']:.0f} ms "
                f"(medians; query features alone {r['features_ms_median']:.0f} ms), top-1 "
                f"{100 * r['top1']:.0f}% (chosen image within 95% of the best's overlap: "
                f"{100 * r['top1_within_95pct_overlap']:.0f}%), best image among "
                f"the 16 candidates {100 * r['best_in_shortlist']:.0f}%, located "
                f"{100 * r['located']:.0f}% ({len(qs)} queries, load average "
                f"{r['load_average']:.1f}); CPU time: query {r['cpu_index_query_ms_median']:.1f}"
                f" ms, locate {r['cpu_locate_ms_median']:.0f} ms, features "
                f"{r['cpu_features_ms_median']:.0f} ms"
            )
        if size == "10k":
            results["route"] = _route(mem, names, centres)
    # an index not measured this time keeps its figures of an earlier run
    earlier = cache / f"measure_{size}.json"
    if earlier.exists():
        results = {**json.loads(earlier.read_text()), **results}
    _save(cache, f"measure_{size}", results)
    return results


def _route(mem, names: list[str], centres: np.ndarray) -> dict:
    """Dijkstra between the two base images farthest apart: over the memory's graph, and over a
    graph of the same nodes joining each image to its 10 nearest (by ground-truth position, as
    the shortlist does), weighted 1 / matches with matches from 300 x the views' overlap (a
    stand-in when the memory's pairs are not all verified)."""
    import networkx as nx
    from scipy.spatial import cKDTree

    i, j = int(np.argmin(centres.sum(1))), int(np.argmax(centres.sum(1)))
    out = {}
    real = mem.graph
    _, nn = cKDTree(centres).query(centres, k=11)
    g = nx.Graph()
    g.add_nodes_from(names)
    for a, row in enumerate(nn):
        for b in row[1:]:
            d = np.linalg.norm(centres[a] - centres[b])
            g.add_edge(names[a], names[b], matches=max(12, round(300 * max(0.0, 1 - d / 0.64))))
    for e in g.edges.values():
        e["weight"] = 1.0 / e["matches"]
    for label, graph in (("memory graph", real), ("10-NN graph", g)):
        mem._graph, mem._csr = graph, None
        t = time.perf_counter()
        try:
            mem.shortest_route(names[i], names[j], [])  # the first builds the sparse matrix
        except nx.NetworkXNoPath:
            print(f"route over the {label}: no route (pairs not all verified)")
            continue
        first = time.perf_counter() - t
        times = []
        for _ in range(5):
            t = time.perf_counter()
            route, _ = mem.shortest_route(names[i], names[j], [])
            times.append(time.perf_counter() - t)
        t = time.perf_counter()
        nx.dijkstra_path(graph, names[i], names[j], weight="weight")
        nx_ms = 1e3 * (time.perf_counter() - t)
        r = {
            "nodes": graph.number_of_nodes(),
            "edges": graph.number_of_edges(),
            "route_images": len(route),
            "first_ms": 1e3 * first,
            "median_ms": 1e3 * float(np.median(times)),
            "networkx_ms": nx_ms,
        }
        out[label] = r
        print(
            f"route over the {label} ({r['nodes']} nodes, {r['edges']} edges): "
            f"{r['route_images']} images, {r['median_ms']:.1f} ms (median of 5; the first, "
            f"with the sparse matrix, {r['first_ms']:.0f} ms; networkx {nx_ms:.0f} ms)"
        )
    return out


def cmd_speedup(cache: Path, side: int, serial: bool) -> dict:
    """The build of a side x side block (shortlisted pairs through the vocabulary tree) on 1 and
    2 local workers, and serially with ``--serial`` (same run)."""
    from vmserv.memory.build import build_memory
    from vmserv.memory.distributed_build import build_memory_distributed

    full = cache / "floor10k"
    acq = json.loads((full / "acquisition.json").read_text())
    work = Path(tempfile.mkdtemp(prefix="vmserv-speedup-"))
    base = work / "base" / "images"
    base.mkdir(parents=True)
    for rec in acq["views"]:
        if rec["row"] < side and rec["col"] < side:
            (base / rec["image"]).symlink_to(full / "images" / rec["image"])
    shutil.copy(full / "camera.json", work / "base" / "camera.json")
    out = {"images": len(list(base.iterdir()))}
    opts = {"pairs": "shortlist", "index": "vocabulary"}
    runs = [
        ("1 worker", lambda m: build_memory_distributed(work / "base", m, workers=1, **opts)),
        ("2 workers", lambda m: build_memory_distributed(work / "base", m, workers=2, **opts)),
    ]
    if serial:
        runs.insert(0, ("serial", lambda m: build_memory(work / "base", m, **opts)))
    for label, run in runs:
        t = time.perf_counter()
        rep = run(work / label.replace(" ", "_"))
        out[label] = time.perf_counter() - t
        out["pairs"] = rep.candidate_pairs
        print(f"speed-up block: {out['images']} images, {rep.candidate_pairs} pairs, {label}: "
              f"{out[label]:.1f} s")  # fmt: skip
    out["speedup_1_to_2"] = out["1 worker"] / out["2 workers"]
    print(f"build speed-up from 1 to 2 workers: {out['speedup_1_to_2']:.2f}x (shared machine)")
    shutil.rmtree(work)
    _save(cache, "speedup", out)
    return out


def cmd_plot(cache: Path, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for kind, style, colour in (("vocabulary", "o-", "C0"), ("flann", "s--", "C3")):
        xs, loc, query = [], [], []
        for size in SIZES:
            f = cache / f"measure_{size}.json"
            if not f.exists():
                continue
            r = json.loads(f.read_text()).get(kind)
            if r and "cpu_locate_ms_median" in r:
                xs.append(r["images"])
                loc.append(r["cpu_locate_ms_median"])
                query.append(r["cpu_index_query_ms_median"])
        if xs:
            ax.plot(xs, loc, style, color=colour, label=f"locate, {kind} (features included)")
            ax.plot(xs, query, style, color=colour, alpha=0.45, label=f"index query, {kind}")
    for y, what in ((50, "locate target"), (5, "index query target")):
        ax.axhline(y, color="grey", lw=0.8, ls=":")
        ax.text(105, y * 1.08, what, fontsize=7, color="grey")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("base images")
    ax.set_ylabel("median CPU time of the locating process (ms)")
    ax.set_title("Locating a query in memories of the large floor")
    ax.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def cmd_table(cache: Path) -> None:
    """The markdown table of docs/memory.md, from the figures saved by the other commands."""

    def load(name: str) -> dict:
        f = cache / f"{name}.json"
        return json.loads(f.read_text()) if f.exists() else {}

    print("| images | index | index ready (s) | index query, median (CPU) | locate, median (CPU) "
          "| features alone (CPU) | top-1 | within 95% of the best overlap | best image among "
          "16 candidates | load average |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for size in SIZES:
        for kind, r in load(f"measure_{size}").items():
            if kind == "route":
                continue
            print(
                f"| {r['images']} | {kind} | {r['index_load_s']:.2f} | "
                f"{r['index_query_ms_median']:.1f} ms ({r.get('cpu_index_query_ms_median', 0):.1f})"
                f" | {r['locate_ms_median']:.0f} ms ({r.get('cpu_locate_ms_median', 0):.0f}) | "
                f"{r['features_ms_median']:.0f} ms ({r.get('cpu_features_ms_median', 0):.0f}) | "
                f"{100 * r['top1']:.0f}% | {100 * r.get('top1_within_95pct_overlap', 0):.0f}% | "
                f"{100 * r['best_in_shortlist']:.0f}% | {r['load_average']:.1f} |"
            )
    print()
    print(
        "| images | pairs | edges | features an image (of that run) | a pair "
        "| SQLite an image (descriptors + points, matches, index) | PNG copies an image |"
    )
    print("|---|---|---|---|---|---|---|")
    for size in SIZES:
        b = load(f"build_{size}")
        if not b:
            continue
        n, sb, sec = b["images"], b["store_bytes"], b["seconds"]
        f_ms = f"{1e3 * sec['features'] / b['new_images']:.0f} ms" if b["new_images"] else "-"
        p_ms = f"{1e3 * sec['pairs'] / b['new_pairs']:.1f} ms" if b["new_pairs"] else "-"
        print(
            f"| {n} | {b['pairs']} | {b['edges']} | {f_ms} | {p_ms} | "
            f"{sb['file'] / n / 1e3:.1f} KB ({(sb['descriptors'] + sb['points']) / n / 1e3:.1f}, "
            f"{sb['matches'] / n / 1e3:.1f}, {sb['index'] / n / 1e3:.1f}) | "
            f"{b['png_copies_bytes'] / n / 1e3:.0f} KB |"
        )


def _save(cache: Path, name: str, data: dict) -> None:
    (cache / f"{name}.json").write_text(json.dumps(data, indent=1, default=float))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    commands = ("acquire", "derive", "build", "measure", "speedup", "plot", "table")
    ap.add_argument("command", choices=commands)
    ap.add_argument("--cache", default=os.path.expanduser("~/.cache/vmserv/scale"))
    ap.add_argument("--size", choices=tuple(SIZES), default="1k")
    ap.add_argument("--queries", type=int, default=100)
    ap.add_argument("--flann", action="store_true", help="also measure FLANN votes")
    ap.add_argument("--workers", type=int, default=None, help="build on a local Dask cluster")
    ap.add_argument("--index", default="vocabulary", help="build: the index (auto, flann...)")
    ap.add_argument("--side", type=int, default=12, help="speed-up block side (views)")
    ap.add_argument("--serial", action="store_true", help="speedup: also the serial build")
    ap.add_argument("--out", default=str(ROOT / "docs" / "memory" / "scale_locate.png"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    if args.command == "acquire":
        cmd_acquire(cache)
    elif args.command == "derive":
        cmd_derive(cache, args.size)
    elif args.command == "build":
        cmd_build(cache, args.size, args.workers, args.index)
    elif args.command == "measure":
        cmd_measure(cache, args.size, args.queries, args.flann)
    elif args.command == "speedup":
        cmd_speedup(cache, args.side, args.serial)
    elif args.command == "table":
        cmd_table(cache)
    else:
        cmd_plot(cache, Path(args.out))


if __name__ == "__main__":
    sys.exit(main())
