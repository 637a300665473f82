"""Teach and repeat on the building's 44 m loop: one teach (key frames every 0.28 m at most, 150
or more), then repeats from the taught start and from a start 0.3 m to the side turned 10 degrees,
with no conditions and under presets. Prints a markdown table of the runs (status, final error
to the last key frame's true pose, lateral deviation from the taught path: max and RMS, after
the first 3 m too, steps, the fewest tracked points, re-acquisitions), the step's median cost at
key frames 10 and 140 and the loop's rate; draws the plan figure of the runs. Asserts nothing.

python benchmarks/bench_teach_repeat.py [--out out/bench_teach_repeat] [--conditions none changed]
    [--starts route offset] [--max-spacing 0.28] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from pathlib import Path

import numpy as np

from vmserv.control.repeat import repeat_route
from vmserv.control.teach import teach
from vmserv.experiments.teach_repeat import plan_figure
from vmserv.memory.taught_route import TaughtRoute
from vmserv.sim.conditions import Conditions
from vmserv.sim.route import Route
from vmserv.sim.scene import Scene, shipped_scene_path

OFFSET_M, OFFSET_DEG = 0.3, 10.0


def offset_start(route: TaughtRoute) -> tuple[float, float, float]:
    """0.3 m to the left of the taught start, turned 10 degrees to the right."""
    x, y, th = route.keyframes[0].odometry
    return (
        x - OFFSET_M * math.sin(th),
        y + OFFSET_M * math.cos(th),
        th - math.radians(OFFSET_DEG),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench_teach_repeat")
    ap.add_argument("--conditions", nargs="+", default=["none", "changed"])
    ap.add_argument("--starts", nargs="+", default=["route", "offset"])
    ap.add_argument("--max-spacing", type=float, default=0.28)
    ap.add_argument("--json")
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    out = Path(a.out)
    scene_path = shipped_scene_path("building")
    scene = Scene.load(scene_path)
    teach_dir = out / "teach"
    if not (teach_dir / "teach.json").is_file():
        t0 = time.perf_counter()
        teach(
            scene,
            Route.load(scene_path.parent / "route.yaml"),
            teach_dir,
            max_spacing=a.max_spacing,
        )
        print(f"teach: {time.perf_counter() - t0:.0f} s")
    route = TaughtRoute.load(teach_dir)
    print(f"taught route: {len(route)} key frames, {route.arc_length[-1]:.1f} m of odometry")
    rows, runs = [], {}
    for cond in a.conditions:
        for start in a.starts:
            label = f"{start}, {cond}"
            s = repeat_route(
                teach_dir,
                scene,
                start=None if start == "route" else offset_start(route),
                conditions=None if cond == "none" else Conditions.load(cond),
                out=out / f"repeat-{start}-{cond}",
            )
            runs[label] = np.load(out / f"repeat-{start}-{cond}" / "base.npy")[:, :2]
            rows.append((label, s))
            print(
                json.dumps(
                    {
                        label: {
                            k: s.get(k)
                            for k in (
                                "status",
                                "final_error_m",
                                "final_error_deg",
                                "lateral_deviation_m",
                                "steps",
                                "step_ms",
                            )
                        }
                    }
                )
            )
    print()
    print(
        "| start, conditions | status | final error | lateral max / RMS | after 3 m max / RMS "
        "| steps | fewest tracked | re-acquisitions |"
    )
    print("|---|---|---|---|---|---|---|---|")

    def cm(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:.1f}"

    for label, s in rows:
        d = s["lateral_deviation_m"]
        print(
            f"| {label} | {s['status']} | {100 * s['final_error_m']:.1f} cm, "
            f"{s['final_error_deg']:.2f} deg | {cm(d['max'])} / {cm(d['rms'])} cm | "
            f"{cm(d['max_after_rejoin'])} / {cm(d['rms_after_rejoin'])} cm | "
            f"{s['steps']} | {s['fewest_tracked']} | {s['reacquisitions']} |"
        )
    s = rows[0][1]
    by_kf = s.get("step_ms_by_keyframe", {})
    print()
    for k in ("10", "140"):
        if k in by_kf:
            print(f"step's median cost at key frame {k}: {by_kf[k]:.1f} ms")
    print(
        f"the loop's rate (1 / mean step): {s['step_ms']['rate_hz']:.0f} Hz, "
        f"median {s['step_ms']['median']:.1f} ms, p95 {s['step_ms']['p95']:.1f} ms"
    )
    taught = route.true_base_path()
    kf = np.array([k.odometry[:2] for k in route.keyframes])
    plan_figure(scene, taught, kf, runs, out / "plan.png")
    print(f"plan figure: {out / 'plan.png'}")
    if a.json:
        Path(a.json).write_text(json.dumps({lbl: s for lbl, s in rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
