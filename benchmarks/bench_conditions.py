"""The demonstrations under run conditions: the planar arm demo, the 3D corner (free camera) and
the mobile ceiling run, each with no conditions and under every preset, a few seeds each (the
controller's random estimators and the conditions' noise). Prints the render time of a frame
under each condition, then a markdown table of the runs (status, final errors, path length,
steps, the fewest tracked points) and whether each met its tolerance (arm and camera 1 cm and 1
degree, the mobile base 3 cm and 2 degrees); asserts nothing. The memories are cached as the demo
caches them (``$VMSERV_CACHE``).

python benchmarks/bench_conditions.py [--seeds 1 2 3] [--setups arm corner mobile]
    [--conditions none dark ...] [--out out/bench_conditions] [--json FILE] [--render-only]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from vmserv.control.replanning import DEFAULT_MAX_REPLANS
from vmserv.experiments.demo import run_demo
from vmserv.sim.conditions import PRESETS

#: setup -> (robot, scene, tolerance (m, degrees))
SETUPS = {
    "arm": ("arm", "default", (0.01, 1.0)),
    "corner": ("camera", "corner", (0.01, 1.0)),
    "mobile": ("mobile", "ceiling", (0.03, 2.0)),
}


def run_one(
    setup: str, condition: str, seed: int, out: Path, max_replans: int = DEFAULT_MAX_REPLANS
) -> dict:
    """One run's row; a run that raises is a row with status ``ERROR`` and the exception (the
    table goes on)."""
    robot, scene, (t_tol, r_tol) = SETUPS[setup]
    t0 = time.perf_counter()
    row: dict = {"setup": setup, "conditions": condition, "seed": seed}
    try:
        s = run_demo(
            out / f"{setup}-{condition}-{seed}",
            robot=robot,
            scene=scene,
            progress=False,
            video=False,
            conditions=None if condition == "none" else condition,
            seed=seed,
            max_replans=max_replans,
        )
    except Exception as exc:  # a failure of the run is a result of the table
        nan = float("nan")
        return {
            **row,
            "status": "ERROR",
            "error": f"{type(exc).__name__}: {exc}",
            "final_translation_error_m": nan,
            "final_rotation_error_deg": nan,
            "path_length_m": nan,
            "steps": None,
            "replans": None,
            "min_tracked": None,
            "within_tolerance": False,
            "wall_s": time.perf_counter() - t0,
        }
    t_err, r_err = s["final_translation_error_m"], s["final_rotation_error_deg"]
    return {
        **row,
        "status": s["status"],
        "final_translation_error_m": t_err,
        "final_rotation_error_deg": r_err,
        "path_length_m": s["path_length_m"],
        "steps": s["iterations"],
        "replans": s["replans"],
        "min_tracked": s["min_visible_points"],
        "within_tolerance": s["status"] == "CONVERGED" and t_err <= t_tol and r_err <= r_tol,
        "wall_s": time.perf_counter() - t0,
    }


def render_times(frames: int = 40) -> str:
    """Median render time of a frame [ms] of each setup's scene from its start pose, under each
    condition, as a markdown table."""
    from vmserv.sim.conditions import Conditions
    from vmserv.sim.scene import Scene

    names = ["none", *PRESETS]
    lines = ["| scene | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for scene_name in ("default", "corner", "ceiling"):
        scene = Scene.load(scene_name)
        start, goal = scene.demo["start"], scene.demo["goal"]
        cells = []
        for name in names:
            c = Conditions() if name == "none" else Conditions.load(name)
            view = c.view(scene, start=start, goal=goal)
            times = []
            for k in range(frames):
                t = time.perf_counter()
                view.frame(start, 25 + k)
                times.append(time.perf_counter() - t)
            cells.append(f"{1e3 * statistics.median(times):.1f}")
        lines.append(f"| {scene_name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table(rows: list[dict]) -> str:
    lines = [
        "| setup | conditions | seed | status | error (mm, deg) | path (m) | steps | replans "
        "| fewest tracked | within tolerance |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["status"] == "ERROR":
            lines.append(
                f"| {r['setup']} | {r['conditions']} | {r['seed']} | ERROR ({r['error']}) | - | "
                "- | - | - | - | NO |"
            )
            continue
        replans = "-" if r["replans"] is None else r["replans"]
        lines.append(
            f"| {r['setup']} | {r['conditions']} | {r['seed']} | {r['status']} | "
            f"{1e3 * r['final_translation_error_m']:.2f}, {r['final_rotation_error_deg']:.3f} | "
            f"{r['path_length_m']:.3f} | {r['steps']} | {replans} | {r['min_tracked']} | "
            f"{'yes' if r['within_tolerance'] else 'NO'} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--setups", nargs="+", choices=list(SETUPS), default=list(SETUPS))
    ap.add_argument(
        "--conditions", nargs="+", choices=["none", *PRESETS], default=["none", *PRESETS]
    )
    ap.add_argument("--out", type=Path, default=Path("out/bench_conditions"))
    ap.add_argument("--json", type=Path, help="also write the rows to this JSON file")
    ap.add_argument(
        "--max-replans",
        type=int,
        default=DEFAULT_MAX_REPLANS,
        help=f"replans a run may make (default {DEFAULT_MAX_REPLANS}; 0: none)",
    )
    ap.add_argument("--render-only", action="store_true", help="only the render times")
    args = ap.parse_args()
    print("render time of a 640x480 frame from the start pose, median [ms]")
    print(render_times())
    if args.render_only:
        return
    rows = []
    for setup in args.setups:
        for condition in args.conditions:
            for seed in args.seeds:
                r = run_one(setup, condition, seed, args.out, args.max_replans)
                rows.append(r)
                print(
                    f"# {setup} {condition} seed {seed}: {r['status']} "
                    f"{1e3 * r['final_translation_error_m']:.2f} mm "
                    f"{r['final_rotation_error_deg']:.3f} deg ({r['wall_s']:.0f} s)"
                    + (f" {r['error']}" if "error" in r else ""),
                    flush=True,
                )
    print(table(rows))
    ok = sum(r["within_tolerance"] for r in rows)
    print(f"\n{ok} of {len(rows)} runs converged within their tolerance")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
