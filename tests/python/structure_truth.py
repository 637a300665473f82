"""Image paths through a 3D scene with their local structure from simulator truth.

The views are rendered at known poses; Harris points are detected in each and lifted to 3D by the
renderer's per-pixel texture labels (the ray meets the plane of the texture the pixel shows). A
world point gets one id (merged within ``merge_radius_m``), each image its points' depths in its
own frame, and the path the poses iM0, all scaled so that the first baseline is 1, as the path's
global scale of a reconstructed structure. The consecutive homographies are fitted to the
matches as a local warp only, as the memory does for a fundamental edge. The controller under
test never sees anything but this path and the rendered frames.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vmserv import _core
from vmserv.memory.features import FeatureSettings, detect_harris
from vmserv.memory.image_path import ImagePath
from vmserv.memory.path_structure import PathStructure


def intrinsics_matrix(camera) -> np.ndarray:
    return np.array([[camera.px, 0, camera.u0], [0, camera.py, camera.v0], [0, 0, 1.0]])


def lift(scene, wMc: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """World points (N, 3) seen at ``pixels`` from ``wMc`` (NaN rows where no texture is seen)."""
    _, labels = scene.labels(wMc)
    K = intrinsics_matrix(scene.camera)
    rays_c = np.linalg.solve(K, np.column_stack([pixels, np.ones(len(pixels))]).T)
    rays = (wMc[:3, :3] @ rays_c).T
    o = wMc[:3, 3]
    out = np.full((len(pixels), 3), np.nan)
    h, w = labels.shape
    for k, (u, v) in enumerate(pixels):
        iu, iv = int(round(u)), int(round(v))
        if not (0 <= iu < w and 0 <= iv < h) or labels[iv, iu] < 0:
            continue
        c = scene.textures[int(labels[iv, iu])].corners
        n = np.cross(c[1] - c[0], c[3] - c[0])
        s = n @ (c[0] - o) / (n @ rays[k])
        if s > 0:
            out[k] = o + s * rays[k]
    return out


def truth_path(
    scene,
    poses: Sequence[np.ndarray],
    *,
    max_points: int = 400,
    merge_radius_m: float = 0.004,
    seed: int = 0,
) -> ImagePath:
    """An image path through ``poses`` (wMc) with ``structure`` from truth (see the module)."""
    harris = FeatureSettings(
        max_points=max_points, min_distance_px=8.0, quality=0.01, block_size=5, border_px=8
    )
    images = [scene.render(P) for P in poses]
    world: list[np.ndarray] = []
    points, ids, depths = [], [], []
    for img, P in zip(images, poses):
        px = detect_harris(img, harris)
        Xw = lift(scene, P, px)
        keep = np.all(np.isfinite(Xw), axis=1)
        px, Xw = px[keep], Xw[keep]
        W = np.array(world) if world else np.zeros((0, 3))
        these: list[int] = []
        used: set[int] = set()
        for X in Xw:
            j = -1
            if len(W):
                dist = np.linalg.norm(W - X, axis=1)
                j = int(np.argmin(dist))
                if dist[j] > merge_radius_m or j in used:
                    j = -1
            if j < 0:
                world.append(X)
                j = len(world) - 1
            used.add(j)
            these.append(j)
        cMw = np.linalg.inv(P)
        depths.append((Xw @ cMw[:3, :3].T + cMw[:3, 3])[:, 2])
        points.append(px)
        ids.append(np.array(these, dtype=np.int64))
    Gs = []
    for i in range(len(poses) - 1):
        common, ia, ib = np.intersect1d(ids[i], ids[i + 1], return_indices=True)
        if len(common) < 8:
            raise ValueError(f"truth path: views {i} and {i + 1} share only {len(common)} points")
        fit = _core.estimate_homography(
            points[i + 1][ib], points[i][ia], threshold_px=3.0, seed=seed
        )
        Gs.append(fit.G)
    scale = 1.0 / float(np.linalg.norm(poses[1][:3, 3] - poses[0][:3, 3]))
    iM0 = []
    for P in poses:
        M = np.linalg.inv(P) @ poses[0]
        M[:3, 3] *= scale
        iM0.append(M)
    iM0[0] = np.eye(4)
    camera = {
        "px": scene.camera.px,
        "py": scene.camera.py,
        "u0": scene.camera.u0,
        "v0": scene.camera.v0,
        "width": scene.camera.width,
        "height": scene.camera.height,
    }
    W0 = np.array(world) @ np.linalg.inv(poses[0])[:3, :3].T + np.linalg.inv(poses[0])[:3, 3]
    structure = PathStructure(
        poses=iM0,
        depths=[d * scale for d in depths],
        reprojection_rms_px=[0.0] * (len(poses) - 1),
        point_ids=np.arange(len(world)),
        points_frame0=W0 * scale,
        edge_notes=["simulator truth"] * (len(poses) - 1),
    )
    return ImagePath(
        names=[f"view{i}" for i in range(len(poses))],
        points=points,
        point_ids=ids,
        collineations=Gs,
        camera=camera,
        images=images,
        meta={"ground_truth_poses": [np.asarray(P).tolist() for P in poses], "scale": scale},
        edge_models=["fundamental"] * (len(poses) - 1),
        structure=structure,
    )
