"""The scene's photographs as textured quads in a pybullet world, for external views.

One function a robot's external view calls for each texture of the scene: the photograph on a
quad with explicit texture coordinates (a box shows only a patch of a texture), facing the side
the scene's renderer draws it from, so that pybullet's TinyRenderer shows it as the camera does:
reading as in its file from its seen side.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pybullet as pb

__all__ = ["add_textured_quad", "seen_side_normal"]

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
    vis = pb.createVisualShape(pb.GEOM_MESH, fileName=str(obj), physicsClientId=client)
    body = pb.createMultiBody(baseMass=0.0, baseVisualShapeIndex=vis, physicsClientId=client)
    tex_id = pb.loadTexture(str(tex), physicsClientId=client)
    pb.changeVisualShape(body, -1, textureUniqueId=tex_id, physicsClientId=client)
    return body
