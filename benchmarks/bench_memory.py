"""Memory benchmark: retrieval accuracy of both descriptors, locate time, build time and size.

Prints figures; asserts nothing about time. Run: ``python benchmarks/bench_memory.py [--quick]``.

Scene: when ``vmserv.sim.scene`` is available and ``--scene default`` is given, ``vmserv scene
acquire``'s default scene; otherwise the synthetic planar scene of ``tests/python/planar_views``
(photographs on a 2.0 m x 1.6 m rectangle, K = [600 0 320; 0 600 240], 640x480, 0.8 m above).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "python"))
import planar_views as pv  # noqa: E402

from vmserv.memory.build import build_memory  # noqa: E402
from vmserv.memory.features import FeatureSettings  # noqa: E402
from vmserv.memory.matching import match_features  # noqa: E402
from vmserv.memory.retrieval import RetrievalIndex  # noqa: E402
from vmserv.memory.visual_memory import VisualMemory  # noqa: E402


def folder_size(p: Path) -> int:
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())


def random_queries(n: int, seed: int) -> list[np.ndarray]:
    """Random views over the textured area: position, yaw, height 0.7-0.9 m, small tilt."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        x, y = rng.uniform(-0.75, 0.75), rng.uniform(-0.55, 0.55)
        out.append(
            pv.down_pose(
                x, y, rng.uniform(0.7, 0.9), rng.uniform(-np.pi, np.pi), rng.uniform(-0.1, 0.1, 2)
            )
        )
    return out


def build(data: Path, out: Path, descriptor: str, pairs: str = "all") -> tuple[float, object]:
    t = time.perf_counter()
    rep = build_memory(data, out, feature_settings=FeatureSettings(descriptor=descriptor),
                       pairs=pairs, progress=False)  # fmt: skip
    return time.perf_counter() - t, rep


def retrieval_accuracy(mem: VisualMemory, scene, base_poses, queries) -> dict:
    top1 = top1_tol = verified_best = verified_tol = 0
    inliers, vote_ms, locate_ms = [], [], []
    for qi, wMq in enumerate(queries):
        img = scene.render(wMq, seed=10_000 + qi)
        ov = np.array([pv.overlap(None, wMq, P) for P in base_poses])
        best = f"{int(ov.argmax()):04d}.png"
        feats = mem.query_features(img)
        t = time.perf_counter()
        ranked = mem.index.rank(feats.descriptors, k=5)
        vote_ms.append(1e3 * (time.perf_counter() - t))
        t = time.perf_counter()
        loc = mem.locate(feats)
        locate_ms.append(1e3 * (time.perf_counter() - t))
        if ranked and ranked[0].name == best:
            top1 += 1
        if ranked and ov[int(ranked[0].name[:4])] >= 0.9 * ov.max():
            top1_tol += 1
        if loc.located and loc.best() == best:
            verified_best += 1
        if loc.located and ov[int(loc.best()[:4])] >= 0.9 * ov.max():
            verified_tol += 1
        pm = match_features(feats, mem.features(best), mem.match_settings)
        inliers.append(pm.num_matches)
    n = len(queries)
    return {
        "top1": top1 / n,
        "top1_within_90pct_overlap": top1_tol / n,
        "verified_best": verified_best / n,
        "verified_within_90pct": verified_tol / n,
        "median_inliers_with_best": float(np.median(inliers)),
        "mean_inliers_with_best": float(np.mean(inliers)),
        "vote_ms": float(np.median(vote_ms)),
        "locate_ms": float(np.median(locate_ms)),
    }


def index_timing(mem: VisualMemory, queries_desc: list[np.ndarray], copies: int) -> dict:
    """Voting time over `copies` x the base: each copy's descriptors perturbed (sigma 0.02,
    re-normalized) and counted as distinct images."""
    names, desc, owners = mem.store.all_descriptors()
    rng = np.random.default_rng(0)
    blocks, own, nm = [], [], []
    for c in range(copies):
        d = desc if c == 0 else desc + rng.normal(0, 0.02, desc.shape).astype(np.float32)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        blocks.append(d.astype(np.float32))
        own.append(owners + c * len(names))
        nm += [f"{c}:{n}" for n in names]
    all_desc, all_own = np.concatenate(blocks), np.concatenate(own)
    out = {"images": len(nm), "descriptors": len(all_desc)}
    for backend in ("flann", "exact"):
        t = time.perf_counter()
        idx = RetrievalIndex(nm, all_desc, all_own, backend=backend)
        out[f"{backend}_build_s"] = time.perf_counter() - t
        times = []
        for q in queries_desc:
            t = time.perf_counter()
            idx.rank(q, k=5)
            times.append(1e3 * (time.perf_counter() - t))
        out[f"{backend}_query_ms"] = float(np.median(times))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer queries, no 400-image build")
    ap.add_argument("--queries", type=int, default=100)
    ap.add_argument("--work", default=None, help="work folder (default: a temporary one)")
    args = ap.parse_args()
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    work = Path(args.work or tempfile.mkdtemp(prefix="vmserv-bench-"))
    nq = 20 if args.quick else args.queries
    scene = pv.default_scene()

    # Base of about 100 views: 11 x 9 grid, 0.17 m apart, random yaw.
    base100 = pv.grid_poses((-0.85, 0.85), (-0.68, 0.68), 0.17, yaw_jitter=np.pi, seed=1)
    data100 = work / "base100"
    if not (data100 / "poses.json").exists():
        pv.write_dataset(scene, base100, data100)
    queries = random_queries(nq, seed=7)
    print(f"# base: {len(base100)} views; {nq} random query views not in the base; work {work}")

    results = {}
    for descriptor in ("sift", "invariants"):
        mem_dir = work / f"mem100_{descriptor}"
        secs, rep = build(data100, mem_dir, descriptor)
        with VisualMemory.open(mem_dir) as mem:
            acc = retrieval_accuracy(mem, scene, base100, queries)
            results[descriptor] = (secs, rep, acc, folder_size(mem_dir))
        print(
            f"{descriptor:10s} build {secs:6.1f} s ({rep.candidate_pairs} pairs, "
            f"{rep.num_edges} edges), store {folder_size(mem_dir) / 1e6:.1f} MB | "
            f"top-1 {100 * acc['top1']:.0f}%, top-1 within 90% of the best overlap "
            f"{100 * acc['top1_within_90pct_overlap']:.0f}% | after geometric re-ranking: top-1 "
            f"{100 * acc['verified_best']:.0f}%, within 90% "
            f"{100 * acc['verified_within_90pct']:.0f}% | inliers with the best image: median "
            f"{acc['median_inliers_with_best']:.0f}, mean {acc['mean_inliers_with_best']:.0f} | "
            f"vote {acc['vote_ms']:.1f} ms, locate {acc['locate_ms']:.0f} ms"
        )

    with VisualMemory.open(work / "mem100_sift") as mem:
        qd = [mem.query_features(scene.render(q, seed=q_i)).descriptors
              for q_i, q in enumerate(queries[:20])]  # fmt: skip
        for copies in (1, 10):
            t = index_timing(mem, qd, copies)
            print(
                f"voting over {t['images']} images ({t['descriptors']} descriptors): FLANN kd-tree "
                f"{t['flann_query_ms']:.1f} ms a query (index build {t['flann_build_s']:.1f} s), "
                f"exact {t['exact_query_ms']:.1f} ms"
            )

    if not args.quick:
        base400 = pv.grid_poses((-0.85, 0.85), (-0.68, 0.68), 0.08, yaw_jitter=np.pi, seed=3)
        data400 = work / "base400"
        if not (data400 / "poses.json").exists():
            pv.write_dataset(scene, base400, data400)
        secs, rep = build(data400, work / "mem400_sift", "sift", pairs="shortlist")
        s100 = results["sift"][0]
        print(
            f"sift       {len(base400)} images, shortlist: build {secs:.1f} s "
            f"({rep.candidate_pairs} pairs, {rep.num_edges} edges), store "
            f"{folder_size(work / 'mem400_sift') / 1e6:.1f} MB; all pairs would be "
            f"{len(base400) * (len(base400) - 1) // 2} pairs, about "
            f"{s100 * (len(base400) / len(base100)) ** 2:.0f} s by the n^2 law from the 100-image "
            "build"
        )


if __name__ == "__main__":
    main()
