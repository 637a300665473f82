"""Teach and repeat as a demonstration: `vmserv demo --robot mobile --scene building` teaches the
scene's route and repeats it; the plan figure of taught and repeated paths (docs/teach_repeat.md).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.control.repeat import repeat_route
from vmserv.control.teach import teach
from vmserv.memory.taught_route import TaughtRoute
from vmserv.sim.conditions import Conditions
from vmserv.sim.route import Route
from vmserv.sim.scene import Scene

__all__ = ["plan_figure", "route_file_of", "run_teach_repeat_demo"]

log = logging.getLogger(__name__)


def route_file_of(scene: Scene) -> Path:
    """The scene's teaching route (``route.yaml`` beside its scene file)."""
    path = Path(scene.path).parent / "route.yaml" if scene.path else None
    if path is None or not path.is_file():
        raise ValueError(
            f"scene {scene.path}: no route.yaml beside it to teach (teach and repeat needs one)"
        )
    return path


def plan_figure(
    scene: Scene,
    taught: np.ndarray,
    keyframes: np.ndarray,
    runs: dict[str, np.ndarray],
    out: str | Path,
) -> Path:
    """The scene's plan seen from above: its walls and photographs (their bottom edges), the
    taught path (the base's true path while teaching), the key frames, and each run's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 8))
    for t in scene.textures:
        c = np.asarray(t.corners)
        if t.on_floor:
            continue
        low = c[np.argsort(c[:, 2])[:2]]
        wall = float(np.std(t.image)) < 1.0  # a uniform texture: a wall
        ax.plot(
            low[:, 0],
            low[:, 1],
            color="0.55" if wall else "tab:purple",
            lw=1.5 if wall else 3.0,
            alpha=1.0 if wall else 0.8,
        )
    ax.plot(taught[:, 0], taught[:, 1], color="tab:blue", lw=2.0, label="taught (true path)")
    ax.plot(keyframes[:, 0], keyframes[:, 1], ".", color="tab:blue", ms=4, label="key frames")
    colours = ["tab:red", "tab:orange", "tab:green", "tab:brown", "tab:pink", "tab:olive"]
    for (label, xy), col in zip(runs.items(), colours * 4, strict=False):
        ax.plot(xy[:, 0], xy[:, 1], color=col, lw=1.2, label=f"repeat: {label}")
        ax.plot(*xy[0], "o", color=col, ms=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Teach and repeat: the plan (walls grey, photographs purple)")
    ax.legend(loc="center", fontsize=8)
    ax.grid(alpha=0.3)
    out = Path(out)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def run_teach_repeat_demo(
    out: str | Path,
    scene: Scene,
    *,
    conditions: Conditions | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Teach the scene's route (cached in ``out/teach``), repeat it, write the plan figure and
    ``summary.json`` in ``out``."""
    out = Path(out)
    teach_dir = out / "teach"
    t0 = time.perf_counter()
    if not (teach_dir / "teach.json").is_file():
        teach(scene, Route.load(route_file_of(scene)), teach_dir, progress=progress)
    taught_s = time.perf_counter() - t0
    route = TaughtRoute.load(teach_dir)
    summary = repeat_route(
        teach_dir, scene, conditions=conditions, out=out / "repeat", progress=progress
    )
    taught = route.true_base_path()
    kf = np.array([k.odometry[:2] for k in route.keyframes])
    base = np.load(out / "repeat" / "base.npy")[:, :2]
    plan_figure(scene, taught, kf, {"from the taught start": base}, out / "plan.png")
    summary["teach_seconds"] = taught_s
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary
