"""A robot's external view in its pybullet world: the scene's photographs, the camera, the image.

What the arm's and the mobile base's external views share: each texture of the scene as a
photograph on a quad with explicit texture coordinates (a box shows only a patch of a texture),
facing the side the scene's renderer draws it from, so that pybullet's TinyRenderer shows it as
the robot's camera does (reading as in its file from its seen side); the external camera's
matrices, the projection of world points through them, the TinyRenderer image and the path drawn
on it.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vmserv.robots.pybullet_output import pb, pybullet_output_to_log

__all__ = [
    "add_textured_quad",
    "draw_path",
    "project",
    "render",
    "seen_side_normal",
    "view_matrices",
]

#: longest side (texels) of a texture handed to pybullet; larger photographs are reduced
MAX_TEXTURE_SIDE = 1024


def seen_side_normal(corners: np.ndarray) -> np.ndarray:
    """Unit normal (3,) of the side a texture is seen from.

    The corners (4, 3) are the image's top-left, top-right, bottom-right and bottom-left: the
    width runs along TL -> TR (the texture's +x), the first pixel row lies toward +y (BL -> TL),
    and the texture is seen from its +z = x cross y side.
    """
    c = np.asarray(corners, dtype=float)
    n = np.cross(c[1] - c[0], c[0] - c[3])
    norm = float(np.linalg.norm(n))
    if not norm > 0.0:
        raise ValueError("corners: the quad is degenerate (no area)")
    return n / norm


def add_textured_quad(
    client: int,
    workdir: Path,
    index: int,
    image_file: str | os.PathLike[str],
    corners: np.ndarray,
    *,
    offset: float = 1e-3,
) -> int:
    """Show a photograph on a quad of the pybullet world ``client``; returns the body id.

    Parameters
    ----------
    client : pybullet physics client id
    workdir : folder for the quad's mesh, material and texture files
    index : a number unique among this world's quads (names the files)
    image_file : path of the photograph (any format OpenCV reads)
    corners : (4, 3) or (4, 2) float
        World positions (m) of the image's top-left, top-right, bottom-right and bottom-left
        corners; (4, 2) lies on z = 0.
    offset : float
        Shift (m) toward the seen side, so that the quad is drawn over a surface it lies on.

    Raises
    ------
    ValueError
        If the corners are not finite with shape (4, 3) or (4, 2), or span no area.
    FileNotFoundError
        If the photograph cannot be read.
    """
    import cv2

    c = np.asarray(corners, dtype=float)
    if c.shape == (4, 2):
        c = np.hstack([c, np.zeros((4, 1))])
    if c.shape != (4, 3) or not np.all(np.isfinite(c)):
        raise ValueError(f"corners must be finite with shape (4, 3) or (4, 2), got {c.shape}")
    normal = seen_side_normal(c)
    img = cv2.imread(os.fspath(image_file), cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(f"cannot read image {os.fspath(image_file)!r}")
    scale = MAX_TEXTURE_SIDE / max(img.shape[:2])
    if scale < 1.0:
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    tex = workdir / f"photo_{index}.png"
    cv2.imwrite(str(tex), img)
    c = c + offset * normal
    # Texture v runs up the image (v = 1 on the first pixel row). The triangles wind
    # counter-clockwise as seen from the seen side.
    uv = [(0.0, 1.0), (1.0, 1.0), (1.0, 0.0), (0.0, 0.0)]
    wound = np.cross(c[1] - c[0], c[2] - c[0]) @ normal > 0.0
    tris = [(0, 1, 2), (0, 2, 3)] if wound else [(0, 3, 2), (0, 2, 1)]
    obj = workdir / f"photo_{index}.obj"
    mtl = workdir / f"photo_{index}.mtl"
    mtl.write_text(f"newmtl photo_{index}\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\n"
                   f"map_Kd {tex.name}\n")  # fmt: skip
    lines = [f"mtllib {mtl.name}", f"o photo_{index}"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in c]
    lines += [f"vt {u:.1f} {v:.1f}" for u, v in uv]
    lines += ["vn {:.6f} {:.6f} {:.6f}".format(*normal), f"usemtl photo_{index}"]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}/1" for i in t) for t in tris]
    obj.write_text("\n".join(lines) + "\n")
    with pybullet_output_to_log():
        vis = pb.createVisualShape(pb.GEOM_MESH, fileName=str(obj), physicsClientId=client)
        body = pb.createMultiBody(baseMass=0.0, baseVisualShapeIndex=vis, physicsClientId=client)
        tex_id = pb.loadTexture(str(tex), physicsClientId=client)
    pb.changeVisualShape(body, -1, textureUniqueId=tex_id, physicsClientId=client)
    return body


def view_matrices(
    client: int,
    width: int,
    height: int,
    eye: Sequence[float],
    target: Sequence[float],
    fov_deg: float,
    near: float = 0.1,
    far: float = 30.0,
) -> tuple[list[float], list[float]]:
    """pybullet (view, projection) matrices (column-major 16-lists) of a camera at ``eye``
    looking at ``target`` (world, m), +z up, ``fov_deg`` vertical field of view."""
    view = pb.computeViewMatrix(list(eye), list(target), [0, 0, 1], physicsClientId=client)
    proj = pb.computeProjectionMatrixFOV(fov_deg, width / height, near, far, physicsClientId=client)
    return view, proj


def project(
    matrices: tuple[list[float], list[float]], points: np.ndarray, width: int, height: int
) -> np.ndarray:
    """Pixel positions (k, 2) (u right, v down) of world points (k, 3) through pybullet's
    (view, projection) ``matrices``; NaN for points behind the camera."""
    v, p = matrices
    m = np.asarray(p).reshape(4, 4).T @ np.asarray(v).reshape(4, 4).T
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    clip = m @ np.hstack([pts, np.ones((len(pts), 1))]).T
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[:3] / clip[3]
    uv = np.stack([(ndc[0] + 1.0) * 0.5 * width, (1.0 - ndc[1]) * 0.5 * height], axis=1)
    uv[~(clip[3] > 0)] = np.nan
    return uv


def render(
    client: int,
    width: int,
    height: int,
    matrices: tuple[list[float], list[float]],
    **light: float,
) -> np.ndarray:
    """(height, width, 3) uint8 RGB image of the world by pybullet's TinyRenderer (software;
    works in DIRECT mode); ``light`` keywords (``lightAmbientCoeff``, ...) go to
    ``getCameraImage``."""
    vm, pm = matrices
    _, _, rgba, _, _ = pb.getCameraImage(
        width,
        height,
        viewMatrix=vm,
        projectionMatrix=pm,
        renderer=pb.ER_TINY_RENDERER,
        lightDirection=[0.4, -0.6, 1.0],
        shadow=0,
        physicsClientId=client,
        **light,
    )
    return np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3])


def draw_path(rgb: np.ndarray, uv: np.ndarray) -> None:
    """Draw the pixel polyline ``uv`` (k, 2) in red on ``rgb`` (in place); rows with NaN (points
    behind the camera) are left out."""
    import cv2

    uv = uv[np.all(np.isfinite(uv), axis=1)]
    if len(uv) > 1:
        pts = np.round(uv * 4).astype(np.int32).reshape(-1, 1, 2)
        thick = max(1, rgb.shape[1] // 320)
        cv2.polylines(rgb, [pts], False, (255, 40, 40), thick, cv2.LINE_AA, shift=2)
