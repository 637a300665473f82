"""Synthetic planar scenes for the memory tests and benchmarks.

Photographs bundled with scikit-image are laid on the plane z = 0 (world frame) and
"photographed" by a pinhole camera K = [600 0 320; 0 600 240; 0 0 1], 640x480, looking down:
each view is the exact plane-induced homography of its pose applied to the texture canvas
(cv2.warpPerspective), plus sensor noise. Where no photograph lies, the plane is uniform grey
(featureless).

The canvas reads, seen from above, as its files do: column c runs along world +x, row r toward
-y (row 0 is the +y edge), as DESIGN.md asks of textures at yaw 0.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import skimage.data

K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
WIDTH, HEIGHT = 640, 480
CAMERA = {"px": 600.0, "py": 600.0, "u0": 320.0, "v0": 240.0, "width": WIDTH, "height": HEIGHT}

# Photographs in the scikit-image wheel (no download).
_DATA_DIR = Path(skimage.data.__file__).parent
_TEXTURES = [
    "astronaut.png",
    "camera.png",
    "coffee.png",
    "chelsea.png",
    "brick.png",
    "grass.png",
    "gravel.png",
    "moon.png",
    "rocket.jpg",
    "coins.png",
    "hubble_deep_field.jpg",
    "ihc.png",
    "retina.jpg",
    "motorcycle_left.png",
    "cell.png",
    "page.png",
]


def texture(i: int) -> np.ndarray:
    """The i-th bundled photograph as an (H, W) uint8 grey image (flipped variants after 16)."""
    img = cv2.imread(str(_DATA_DIR / _TEXTURES[i % len(_TEXTURES)]), cv2.IMREAD_GRAYSCALE)
    variant = (i // len(_TEXTURES)) % 4
    if variant == 1:
        img = img[:, ::-1]
    elif variant == 2:
        img = img[::-1]
    elif variant == 3:
        img = img[::-1, ::-1]
    return np.ascontiguousarray(img)


def rot(tu) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(tu, dtype=float))[0]


def down_pose(x: float, y: float, h: float = 0.8, yaw: float = 0.0, tilt=(0.0, 0.0)) -> np.ndarray:
    """wMc (4x4) of a camera at (x, y, h) in metres looking down at z = 0, yaw in radians."""
    M = np.eye(4)
    M[:3, :3] = rot([0, 0, yaw]) @ rot([np.pi, 0, 0]) @ rot([tilt[0], tilt[1], 0])
    M[:3, 3] = [x, y, h]
    return M


def pose_vector(wMc: np.ndarray) -> list[float]:
    """[tx, ty, tz, tux, tuy, tuz] of a 4x4 pose."""
    tu = cv2.Rodrigues(np.ascontiguousarray(wMc[:3, :3]))[0].ravel()
    return [float(v) for v in (*wMc[:3, 3], *tu)]


def image_from_plane(wMc: np.ndarray) -> np.ndarray:
    """3x3 homography: world plane (X, Y, 1) in metres -> pixel (u, v, 1)."""
    cMw = np.linalg.inv(wMc)
    return K @ np.column_stack([cMw[:3, 0], cMw[:3, 1], cMw[:3, 3]])


@dataclass
class PlanarScene:
    """A texture canvas on the plane z = 0.

    Attributes
    ----------
    canvas : ndarray
        (R, C) uint8 grey texture; 128 (uniform) where nothing lies.
    textured : ndarray
        (R, C) bool, True where a photograph lies.
    x_min, y_max, res : float
        World x of column 0, world y of row 0, and metres per canvas pixel.
    """

    canvas: np.ndarray
    textured: np.ndarray
    x_min: float
    y_max: float
    res: float

    def plane_from_canvas(self) -> np.ndarray:
        """3x3: canvas pixel (c, r, 1) -> world (X, Y, 1)."""
        return np.array([[self.res, 0, self.x_min], [0, -self.res, self.y_max], [0, 0, 1.0]])

    def render(self, wMc: np.ndarray, noise: float = 2.0, seed: int = 0) -> np.ndarray:
        """The (480, 640) uint8 view of the plane from camera pose wMc, with Gaussian noise."""
        G = image_from_plane(wMc) @ self.plane_from_canvas()
        img = cv2.warpPerspective(
            self.canvas,
            G,
            (WIDTH, HEIGHT),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=128,
        )
        if noise > 0:
            rng = np.random.default_rng(seed)
            img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
        return img

    def textured_fraction(self, wMc: np.ndarray) -> float:
        """Fraction of the view's pixels that see a photograph."""
        G = image_from_plane(wMc) @ self.plane_from_canvas()
        m = cv2.warpPerspective(self.textured.astype(np.uint8), G, (WIDTH, HEIGHT), flags=0)
        return float(m.mean())


def make_scene(rects: list[tuple[float, float, float, float]], res: float = 0.0015) -> PlanarScene:
    """A scene whose photographs fill the given world rectangles (x0, y0, x1, y1), metres.

    Each rectangle is tiled with square tiles of about 0.4 m, each a different photograph.
    """
    margin = 0.8
    xs = [r[0] for r in rects] + [r[2] for r in rects]
    ys = [r[1] for r in rects] + [r[3] for r in rects]
    x_min, x_max = min(xs) - margin, max(xs) + margin
    y_min, y_max = min(ys) - margin, max(ys) + margin
    cols = int(np.ceil((x_max - x_min) / res))
    rows = int(np.ceil((y_max - y_min) / res))
    canvas = np.full((rows, cols), 128, np.uint8)
    textured = np.zeros((rows, cols), bool)
    t = 0
    for x0, y0, x1, y1 in rects:
        nx = max(1, int(round((x1 - x0) / 0.4)))
        ny = max(1, int(round((y1 - y0) / 0.4)))
        for iy in range(ny):
            for ix in range(nx):
                tx0 = x0 + (x1 - x0) * ix / nx
                tx1 = x0 + (x1 - x0) * (ix + 1) / nx
                ty1 = y1 - (y1 - y0) * iy / ny
                ty0 = y1 - (y1 - y0) * (iy + 1) / ny
                c0, c1 = int(round((tx0 - x_min) / res)), int(round((tx1 - x_min) / res))
                r0, r1 = int(round((y_max - ty1) / res)), int(round((y_max - ty0) / res))
                tex = cv2.resize(texture(t), (c1 - c0, r1 - r0), interpolation=cv2.INTER_AREA)
                canvas[r0:r1, c0:c1] = tex
                textured[r0:r1, c0:c1] = True
                t += 1
    return PlanarScene(canvas, textured, x_min, y_max, res)


def default_scene() -> PlanarScene:
    """A 2.0 m x 1.6 m textured rectangle centred on the origin."""
    return make_scene([(-1.0, -0.8, 1.0, 0.8)])


def u_scene() -> PlanarScene:
    """A U: two arms 0.6 m wide, 1.0 m apart, joined by a 0.6 m band at the bottom (y < 0)."""
    return make_scene([(-1.1, -1.0, -0.5, 1.0), (0.5, -1.0, 1.1, 1.0), (-0.5, -1.0, 0.5, -0.4)])


def overlap(scene_or_none, wMc_query: np.ndarray, wMc_base: np.ndarray, step: int = 16) -> float:
    """Fraction of the query's pixels (a grid) whose plane point the base view also sees."""
    u, v = np.meshgrid(np.arange(step // 2, WIDTH, step), np.arange(step // 2, HEIGHT, step))
    pq = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    plane = np.linalg.inv(image_from_plane(wMc_query)) @ pq
    pb = image_from_plane(wMc_base) @ plane
    front = pb[2] > 0
    ub, vb = pb[0] / pb[2], pb[1] / pb[2]
    inside = front & (ub >= 0) & (ub < WIDTH) & (vb >= 0) & (vb < HEIGHT)
    return float(inside.mean())


def point_in_view(wMc: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """World plane points (n, 2) metres (X, Y) seen at pixels uv (n, 2) of the view wMc."""
    ph = np.linalg.inv(image_from_plane(wMc)) @ np.vstack([uv.T, np.ones(len(uv))])
    return (ph[:2] / ph[2]).T


def project_plane(wMc: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Pixels (n, 2) (u, v) of world plane points xy (n, 2) metres in view wMc."""
    p = image_from_plane(wMc) @ np.vstack([xy.T, np.ones(len(xy))])
    return (p[:2] / p[2]).T


def write_dataset(
    scene: PlanarScene, poses: list[np.ndarray], out: str | Path, noise: float = 2.0
) -> Path:
    """Write views as ``vmserv scene acquire`` does: images/NNNN.png, camera.json, poses.json."""
    out = Path(out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    gt = {}
    for i, wMc in enumerate(poses):
        name = f"{i:04d}.png"
        cv2.imwrite(str(out / "images" / name), scene.render(wMc, noise=noise, seed=i))
        gt[name] = pose_vector(wMc)
    (out / "camera.json").write_text(json.dumps(CAMERA))
    (out / "poses.json").write_text(json.dumps(gt, indent=1))
    return out


def grid_poses(
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    step: float,
    h: float = 0.8,
    yaw_jitter: float = 0.0,
    seed: int = 0,
    keep=None,
) -> list[np.ndarray]:
    """Down-looking poses on a grid (row by row), optional random yaw, optional filter."""
    rng = np.random.default_rng(seed)
    poses = []
    for y in np.arange(y_range[1], y_range[0] - 1e-9, -step):
        for x in np.arange(x_range[0], x_range[1] + 1e-9, step):
            if keep is not None and not keep(x, y):
                continue
            poses.append(down_pose(x, y, h, rng.uniform(-yaw_jitter, yaw_jitter)))
    return poses
