"""A large generated floor for memories at scale: square tiles of procedural texture.

Each tile is its own seeded texture (octaves of blurred white noise, with random ellipses and
bars of random grey levels on top), so that no two places of the floor look alike: a memory of
10 000 views of it has no repeated content that a wrong base image could verify against. The
floor lies on z = 0, tiles side by side without gaps; ``large_floor_acquisition`` gives the
acquisition settings of a lawn-mower grid over it that keeps every view inside the floor.

The floor with ``side_m = 15.45`` and the default settings gives 10 201 base views (101 x 101
poses 0.15 m apart); ``benchmarks/bench_memory_scale.py`` acquires and builds it once into a
cache.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from vmserv import _core
from vmserv.sim.acquisition import AcquisitionSettings, _grid_count
from vmserv.sim.scene import Scene, Texture

__all__ = ["large_floor_acquisition", "large_floor_scene", "large_floor_views", "tile_texture"]

#: The camera of the shipped scenes: 640 x 480, f = 600 px.
_CAMERA = dict(width=640, height=480, px=600.0, py=600.0, u0=320.0, v0=240.0)
#: Margin kept between a grid pose and the floor's edge: half the footprint's long side at
#: 0.8 m (0.43 m) plus the jitter, so that views see the floor only.
_MARGIN_M = 0.45


def tile_texture(size_px: int, seed: int) -> np.ndarray:
    """A seeded procedural grey texture, (size_px, size_px) uint8.

    Three octaves of white noise drawn at 1/2, 1/6 and 1/16 of the resolution and enlarged
    (bicubic; the coarser weighted more), contrast-stretched, with filled ellipses, triangles
    and bars of random grey levels and sizes (5 to 60 texels) drawn over it: their corners give
    Harris points with distinct surroundings.
    """
    if isinstance(size_px, bool) or not isinstance(size_px, (int, np.integer)) or size_px < 16:
        raise ValueError(f"tile texture: size_px must be an integer >= 16, got {size_px!r}")
    n = int(size_px)
    rng = np.random.default_rng(int(seed))
    acc = np.zeros((n, n), np.float32)
    for factor, weight in ((2, 0.5), (6, 1.0), (16, 1.4)):
        m = max(2, n // factor)
        small = rng.standard_normal((m, m)).astype(np.float32)
        big = cv2.resize(small, (n, n), interpolation=cv2.INTER_CUBIC)
        acc += weight * big / max(float(big.std()), 1e-6)
    acc = (acc - acc.mean()) / max(float(acc.std()), 1e-6)
    img = np.clip(128.0 + 40.0 * acc, 0, 255).astype(np.uint8)
    area = (n / 1000.0) ** 2  # shapes per square metre at 1 mm a texel
    for _ in range(int(500 * area)):
        c = tuple(int(v) for v in rng.integers(0, n, 2))
        axes = tuple(int(v) for v in rng.integers(5, 30, 2))
        cv2.ellipse(img, c, axes, float(rng.uniform(0, 180)), 0, 360, int(rng.integers(0, 256)), -1)
    for _ in range(int(400 * area)):
        p = rng.integers(0, n, 2) + rng.integers(-40, 41, (3, 2))
        cv2.fillPoly(img, [p.astype(np.int32)], int(rng.integers(0, 256)))
    for _ in range(int(300 * area)):
        p0 = rng.integers(0, n, 2)
        p1 = p0 + rng.integers(-60, 61, 2)
        cv2.line(img, tuple(int(v) for v in p0), tuple(int(v) for v in p1),
                 int(rng.integers(0, 256)), int(rng.integers(2, 6)))  # fmt: skip
    return cv2.GaussianBlur(img, (0, 0), 0.7)


def large_floor_scene(
    side_m: float = 15.45, tile_m: float = 1.0, texel_m: float = 0.001, seed: int = 0
) -> Scene:
    """The floor ``[0, side_m]^2`` covered with procedural tiles of ``tile_m`` (the last row and
    column cut to fit), ``texel_m`` metres a texel.

    Returns
    -------
    Scene
        A planar scene with the shipped scenes' camera (640 x 480, f = 600 px).
    """
    for name, v in (("side_m", side_m), ("tile_m", tile_m), ("texel_m", texel_m)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"large floor: {name} must be a positive number, got {v!r}")
    if tile_m / texel_m < 16:
        raise ValueError(f"large floor: a tile of {tile_m} m at {texel_m} m a texel is too small")
    n = int(math.ceil(side_m / tile_m - 1e-9))
    textures = []
    for r in range(n):
        for c in range(n):
            w = min(tile_m, side_m - c * tile_m)
            h = min(tile_m, side_m - r * tile_m)
            full = tile_texture(int(round(tile_m / texel_m)), seed * 1_000_003 + r * n + c)
            img = np.ascontiguousarray(full[: int(round(h / texel_m)), : int(round(w / texel_m))])
            w = img.shape[1] * texel_m
            h = img.shape[0] * texel_m
            center = (c * tile_m + w / 2.0, r * tile_m + h / 2.0)
            textures.append(
                Texture(
                    name=f"tile_{r:02d}_{c:02d}",
                    image_path=Path(f"<generated tile {r},{c} seed {seed}>"),
                    center=center,
                    width=w,
                    height=h,
                    yaw_deg=0.0,
                    image=img,
                    corners=Texture.corners_of(center, w, h, 0.0),
                )
            )
    camera = _core.CameraIntrinsics(**_CAMERA)
    return Scene(camera, textures, background=128, description=f"large generated floor {side_m} m")


def large_floor_acquisition(spacing: float = 0.15, seed: int = 0) -> AcquisitionSettings:
    """Grid settings over the large floor: 0.8 m high, ``spacing`` apart, every view inside."""
    return AcquisitionSettings(
        height=0.8,
        spacing=spacing,
        margin=-_MARGIN_M,
        position_jitter=0.02,
        height_jitter=0.03,
        yaw_jitter_deg=180.0,
        tilt_jitter_deg=3.0,
        min_coverage=0.9,
        seed=seed,
    )


def large_floor_views(side_m: float, spacing: float = 0.15) -> int:
    """How many grid poses ``large_floor_acquisition(spacing)`` plans over a floor of side_m."""
    return int(_grid_count(_MARGIN_M, side_m - _MARGIN_M, spacing) ** 2)
