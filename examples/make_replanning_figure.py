"""Draw docs/images/replanning.png: the ring scene's run with its top route's middle photograph
gone (``ring/coins_gone.yaml``), with replanning (the default) and with ``--max-replans 0``,
over the run's world seen from above. Builds the scene's memory into RUN_DIR first (its 24 listed
views, shortlist pairs, as tests/python/test_replanning.py does), then runs ``vmserv servo``
twice into RUN_DIR/replan and RUN_DIR/no-replan, and prints each summary's figures.

python examples/make_replanning_figure.py [--run-dir out/replanning]
    [--out docs/images/replanning.png]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from vmserv.cli import main as vmserv
from vmserv.experiments.figures import plot_trajectories_2d
from vmserv.memory.build import build_memory
from vmserv.sim.acquisition import AcquisitionSettings, acquire, load_poses
from vmserv.sim.conditions import Conditions
from vmserv.sim.scene import Scene

OUT = Path(__file__).resolve().parents[1] / "docs" / "images" / "replanning.png"


#: the scene's demo poses as its file writes them (``vmserv demo`` runs from these very numbers)
START = "0.32 1.02 0.8 3.141592653589793 0 0"
GOAL = "1.68 0.98 0.8 3.141592653589793 0 0"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, default=Path("out/replanning"))
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    scene = Scene.load("ring")
    conditions = scene.path.parent / "coins_gone.yaml"
    root = args.run_dir
    if not (root / "mem").is_dir():
        settings = AcquisitionSettings.from_dict(scene.acquisition)
        acquire(scene, root / "base", settings, progress=False, overwrite=True)
        build_memory(root / "base", root / "mem", pairs="shortlist")
    summaries, poses = {}, {}
    for name, extra in (("replan", []), ("no-replan", ["--max-replans", "0"])):
        vmserv(
            ["--quiet", "servo", "ring", "--memory", str(root / "mem"),
             "--start", START, "--goal", GOAL,
             "--conditions", str(conditions), "--out", str(root / name), "--json", *extra]
        )  # fmt: skip
        summaries[name] = json.loads((root / name / "summary.json").read_text())
        poses[name] = np.load(root / name / "poses.npy")
        s = summaries[name]
        print(
            f"{name}: {s['status']} in {s['iterations']} steps, "
            f"{1e3 * s['final_translation_error_m']:.2f} mm, "
            f"{s['final_rotation_error_deg']:.3f} deg, path {s['path_length_m']:.3f} m, "
            f"replans {s['replans']}"
        )
        for e in s["replanning"]:
            print(
                f"  step {e['step']} {e['reason']}: missing {e['missing_images']}, "
                f"{len(e['dropped_edges'])} edges dropped, new path {e['path_images']}"
            )
    removed = set(Conditions.load(conditions).removed)
    world = Scene(
        scene.camera,
        [t for i, t in enumerate(scene.textures) if i not in removed],
        scene.background,
    )
    base = load_poses(root / "base" / "poses.json")
    (event,) = summaries["replan"]["replanning"][:1]
    k = event["step"]
    new_path = [base[n] for n in event["path_images"][1:-1]]
    plot_trajectories_2d(
        {
            f"first path, to the replan (step {k})": poses["replan"][: k + 1],
            "the new path, to CONVERGED": poses["replan"][k:],
            f"--max-replans 0: {summaries['no-replan']['status']}": poses["no-replan"],
        },
        args.out,
        scene=world,
        views=[poses["replan"][k], *new_path, scene.demo["goal"]],
        title="ring, coins gone: replanned over the bottom row (new path images a, b, ...)",
        styles={
            f"first path, to the replan (step {k})": {"color": "tab:red", "lw": 2},
            "the new path, to CONVERGED": {"color": "tab:green", "lw": 2},
            f"--max-replans 0: {summaries['no-replan']['status']}": {
                "color": "tab:orange",
                "ls": "--",
                "lw": 1.5,
            },
        },
        base_views=list(base.values()),
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
