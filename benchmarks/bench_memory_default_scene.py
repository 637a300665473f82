"""Memory on the default scene: ``vmserv scene acquire default``, build, locate, plan.

Prints figures; asserts nothing about time.
Run: ``python benchmarks/bench_memory_default_scene.py [--descriptor invariants]``.
Queries are random views over the textured area (coverage >= 0.5) not in the base: position,
yaw in [-pi, pi], height 0.7-0.9 m, tilt up to 0.1 rad. The correct neighbour is the base image
that sees the largest fraction of the query (from poses.json, ground truth for evaluation only).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "python"))
import planar_views as pv  # noqa: E402

from vmserv.geometry.poses import look_down_pose, pose_from_vector  # noqa: E402
from vmserv.memory.build import build_memory  # noqa: E402
from vmserv.memory.planning import plan_path, summary  # noqa: E402
from vmserv.memory.visual_memory import VisualMemory  # noqa: E402
from vmserv.sim.scene import Scene  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--queries", type=int, default=100)
    ap.add_argument("--descriptor", default="sift", choices=("sift", "invariants"))
    ap.add_argument("--work", default=None)
    args = ap.parse_args()
    work = Path(args.work or tempfile.mkdtemp(prefix="vmserv-bench-default-"))
    data = work / "base"
    if not (data / "poses.json").exists():
        subprocess.run([sys.executable, "-m", "vmserv.cli", "scene", "acquire", "default",
                        "--out", str(data), "--quiet"], check=True)  # fmt: skip
    from vmserv.memory.features import FeatureSettings

    t = time.perf_counter()
    rep = build_memory(data, work / f"mem_{args.descriptor}",
                       feature_settings=FeatureSettings(descriptor=args.descriptor))  # fmt: skip
    build_s = time.perf_counter() - t
    poses = {
        n: pose_from_vector(v) for n, v in json.loads((data / "poses.json").read_text()).items()
    }
    names = sorted(poses)
    scene = Scene.default()
    x0, y0, x1, y1 = scene.bounds()
    rng = np.random.default_rng(11)
    queries = []
    while len(queries) < args.queries:
        wMq = look_down_pose(
            rng.uniform(x0, x1),
            rng.uniform(y0, y1),
            rng.uniform(0.7, 0.9),
            rng.uniform(-np.pi, np.pi),
            tuple(rng.uniform(-0.1, 0.1, 2)),
        )
        if scene.coverage(wMq) >= 0.5:
            queries.append(wMq)
    hits = hits_votes = located = 0
    times = []
    with VisualMemory.open(work / f"mem_{args.descriptor}") as mem:
        for wMq in queries:
            img = scene.render(wMq)
            ov = np.array([pv.overlap(None, wMq, poses[n]) for n in names])
            best = names[int(ov.argmax())]
            t = time.perf_counter()
            loc = mem.locate(img)
            times.append(time.perf_counter() - t)
            located += loc.located
            hits += loc.located and loc.best() == best
            hits_votes += bool(loc.ranked) and loc.ranked[0].name == best
        print(
            f"default scene, {args.descriptor}: {rep.num_images} base images, "
            f"{rep.candidate_pairs} pairs, {rep.num_edges} edges, build {build_s:.1f} s | "
            f"{len(queries)} queries: located {100 * located / len(queries):.0f}%, top-1 "
            f"{100 * hits / len(queries):.0f}% "
            f"(votes alone {100 * hits_votes / len(queries):.0f}%), "
            f"locate {1e3 * np.median(times):.0f} ms (median, with features)"
        )
        # A long path: between the two base views farthest apart, seen from new poses.
        c = np.array([poses[n][:2, 3] for n in names])
        i, j = np.unravel_index(np.argmax(((c[:, None] - c[None]) ** 2).sum(-1)), (len(c),) * 2)
        a = scene.render(look_down_pose(*(c[i] + 0.03), 0.8, 0.4))
        b = scene.render(look_down_pose(*(c[j] - 0.03), 0.8, -2.0))
        path = plan_path(mem, a, b)
        print(summary(path))


if __name__ == "__main__":
    main()
