"""Seeded random scenes of ``vmserv reproduce``: U- or L-shaped layouts of photographs around an
empty area that the straight route from the demo start to the demo goal crosses."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "default_scene_dir",
    "random_scene",
    "random_scene_spec",
    "shared_textures",
    "straight_route_min_coverage",
]

# Random scenes: photographs 0.52 m wide laid on a grid of this pitch (as the default scene).
_PHOTO_WIDTH = 0.52
_PITCH = 0.535
_HEIGHT = 0.8


def default_scene_dir() -> Path:
    """The default scene's folder, where the random scenes' photographs are."""
    from vmserv.sim.scene import default_scene_path

    return default_scene_path().parent


def _photos() -> list[str]:
    return sorted(f"photos/{p.name}" for p in (default_scene_dir() / "photos").glob("*.png"))


def _layout_cells(rng: np.random.Generator) -> tuple[str, list[tuple[int, int]], tuple, tuple]:
    """(kind, grid cells (col, row), start cell, goal cell) of a U or an L."""
    kind = str(rng.choice(["U", "L"]))
    if kind == "U":
        left, right = [(2, 2), (2, 1), (1, 2)][int(rng.integers(3))]
        cells = [(c, 0) for c in range(4)]
        cells += [(0, r) for r in range(1, left + 1)] + [(3, r) for r in range(1, right + 1)]
        start, goal = (0, left), (3, right)
    else:
        up, right = [(2, 3), (3, 2), (3, 3), (3, 4), (4, 3)][int(rng.integers(5))]
        cells = [(0, r) for r in range(up + 1)] + [(c, 0) for c in range(1, right + 1)]
        start, goal = (0, up), (right, 0)
    if rng.random() < 0.5:  # mirror left-right
        cmax = max(c for c, _ in cells)
        cells = [(cmax - c, r) for c, r in cells]
        start, goal = (cmax - start[0], start[1]), (cmax - goal[0], goal[1])
    if rng.random() < 0.5:
        start, goal = goal, start
    return kind, cells, start, goal


def _cell_centre(cell: tuple[int, int]) -> np.ndarray:
    return np.array([_PHOTO_WIDTH / 2 + cell[0] * _PITCH, _PHOTO_WIDTH / 2 + cell[1] * _PITCH])


def random_scene_spec(seed: int) -> dict:
    """The scene-file mapping of :func:`random_scene` (image paths relative to the default
    scene's folder). Layouts are drawn from the seed's generator until one meets the conditions
    of :func:`random_scene`."""
    from vmserv.sim.scene import Scene

    rng = np.random.default_rng([20021, int(seed)])
    for _ in range(100):
        spec = _draw_scene_spec(rng, int(seed))
        scene = Scene.from_dict(spec, base_dir=default_scene_dir())
        if not shared_textures(scene) and straight_route_min_coverage(scene) == 0.0:
            return spec
    raise RuntimeError(f"random scene: no valid layout drawn for seed {seed}")  # pragma: no cover


def _draw_scene_spec(rng: np.random.Generator, seed: int) -> dict:
    from vmserv.geometry.poses import look_down_pose, vector_from_pose

    photos = _photos()
    kind, cells, start_cell, goal_cell = _layout_cells(rng)
    if len(cells) > len(photos):
        raise ValueError(f"random scene: {len(cells)} cells but only {len(photos)} photographs")
    chosen = rng.permutation(len(photos))[: len(cells)]
    textures = []
    for cell, k in zip(cells, chosen):
        centre = _cell_centre(cell) + rng.uniform(-0.02, 0.02, 2)
        yaw = 90.0 * int(rng.integers(4)) + float(rng.uniform(-6.0, 6.0))
        textures.append(
            {
                "image": photos[int(k)],
                "center": [round(float(centre[0]), 4), round(float(centre[1]), 4)],
                "width": _PHOTO_WIDTH,
                "yaw_deg": round(yaw, 2),
            }
        )
    demo = {}
    for role, cell in (("start", start_cell), ("goal", goal_cell)):
        xy = _cell_centre(cell) + rng.uniform(-0.03, 0.03, 2)
        yaw = float(rng.uniform(-0.1, 0.1))
        M = look_down_pose(float(xy[0]), float(xy[1]), _HEIGHT, yaw=yaw)
        demo[role] = [round(float(x), 6) for x in vector_from_pose(M)]
    return {
        "description": f"random {kind}-shaped layout of {len(cells)} photographs, seed {seed}",
        "camera": {"width": 640, "height": 480, "px": 600.0, "py": 600.0, "u0": 320.0, "v0": 240.0},
        "background": 128,
        "textures": textures,
        "acquisition": {
            "height": _HEIGHT,
            "spacing": 0.2,
            "position_jitter": 0.02,
            "height_jitter": 0.03,
            "yaw_jitter_deg": 10.0,
            "tilt_jitter_deg": 5.0,
            "min_coverage": 0.15,
            "seed": int(seed),
        },
        "demo": demo,
    }


def random_scene(seed: int):
    """A seeded random scene: a U- or L-shaped layout of 6-8 photographs of the default scene's
    folder (which photograph, its position and yaw jittered), around an empty area that the
    straight route from the demo start to the demo goal crosses; the start and goal views share no
    photograph. The same seed gives the same scene.

    Returns
    -------
    vmserv.sim.scene.Scene
    """
    from vmserv.sim.scene import Scene

    return Scene.from_dict(random_scene_spec(seed), base_dir=default_scene_dir())


def shared_textures(scene: Any) -> list[int]:
    """Indices of the textures seen (at any sampled pixel) from both demo poses."""
    one = 1.0 / (32 * 24)
    a = set(scene.visible_textures(scene.demo["start"], min_fraction=one))
    b = set(scene.visible_textures(scene.demo["goal"], min_fraction=one))
    return sorted(a & b)


def straight_route_min_coverage(scene: Any, samples: int = 41) -> float:
    """The least fraction of texture seen by a camera looking down at the demo's height along
    the straight route from the demo start to the demo goal (0: the route crosses a zone where
    the camera sees nothing)."""
    from vmserv.geometry.poses import look_down_pose

    a, b = scene.demo["start"][:3, 3], scene.demo["goal"][:3, 3]
    cov = []
    for s in np.linspace(0.0, 1.0, samples):
        p = (1 - s) * a + s * b
        cov.append(scene.coverage(look_down_pose(p[0], p[1], p[2])))
    return float(min(cov))
