"""Ground-truth tools for testing and benchmarking the controller in isolation.

:func:`ground_truth_path` builds an :class:`~vmserv.memory.image_path.ImagePath` from rendered
views of a planar scene whose poses are known: Harris points are detected in each view, lifted to
the plane z = 0 with the true pose, and given one id per world point. The consecutive homographies
are then estimated robustly from those correspondences, as the memory would. This isolates the
controller from retrieval and matching; the method itself never uses ground truth.
:func:`ground_truth_path_3d` does the same in a 3D scene, with the path's local 3D structure
(poses and depths) from truth.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from vmserv import _core
from vmserv.geometry.camera import as_camera
from vmserv.memory.features import FeatureSettings, HarrisSettings, detect_harris
from vmserv.memory.image_path import ImagePath
from vmserv.memory.path_structure import PathStructure


def lift_to_plane(pixels: np.ndarray, wMc: np.ndarray, K: np.ndarray) -> np.ndarray:
    """World (x, y) on z = 0 of pixel rays of a camera wMc; (N, 2)."""
    rays = np.linalg.solve(K, np.column_stack([pixels, np.ones(len(pixels))]).T)  # camera frame
    d = wMc[:3, :3] @ rays
    o = wMc[:3, 3]
    s = -o[2] / d[2]
    return (o[:, None] + d * s).T[:, :2]


def project_plane(world_xy: np.ndarray, wMc: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels of world points (x, y, 0) in camera wMc; (N, 2)."""
    cMw = np.linalg.inv(wMc)
    pw = np.column_stack([world_xy, np.zeros(len(world_xy))])
    pc = pw @ cMw[:3, :3].T + cMw[:3, 3]
    q = pc @ K.T
    return q[:, :2] / q[:, 2:3]


def ground_truth_path(
    render: Callable[[np.ndarray], np.ndarray],
    poses: Sequence[np.ndarray],
    camera: dict | _core.CameraIntrinsics,
    *,
    max_points: int = 400,
    merge_radius_m: float = 0.003,
    seed: int = 0,
) -> ImagePath:
    """An image path through ``poses`` (wMc), ids from ground truth, homographies estimated."""
    camera = as_camera(camera).to_dict()
    K = np.array([[camera["px"], 0, camera["u0"]], [0, camera["py"], camera["v0"]], [0, 0, 1.0]])
    # Harris corners over the whole image (no border), as dense as the tests want them.
    harris = FeatureSettings(
        max_points=max_points,
        detector=HarrisSettings(min_distance_px=8.0, quality=0.01, block_size=5, border_px=0),
    )
    images = [render(P) for P in poses]
    world: list[np.ndarray] = []  # world xy of each id
    points, ids = [], []
    for img, P in zip(images, poses):
        px = detect_harris(img, harris)
        xy = lift_to_plane(px, P, K)
        these = _assign_ids(world, xy, merge_radius_m)
        points.append(px)
        ids.append(np.array(these, dtype=np.int64))
    Gs = _consecutive_homographies(points, ids, 2.0, seed)
    return ImagePath(
        names=[f"view{i}" for i in range(len(poses))],
        points=points,
        point_ids=ids,
        collineations=Gs,
        camera=dict(camera),
        images=images,
        meta={"ground_truth_poses": [np.asarray(P).tolist() for P in poses]},
    )


def _intrinsics_matrix(camera) -> np.ndarray:
    return np.array([[camera.px, 0, camera.u0], [0, camera.py, camera.v0], [0, 0, 1.0]])


def lift_to_scene(scene, wMc: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """World points (N, 3) seen at ``pixels`` from ``wMc`` (NaN rows where no texture is seen)."""
    _, labels = scene.labels(wMc)
    K = _intrinsics_matrix(scene.camera)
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


def ground_truth_path_3d(
    scene,
    poses: Sequence[np.ndarray],
    *,
    max_points: int = 400,
    merge_radius_m: float = 0.004,
    seed: int = 0,
) -> ImagePath:
    """An image path through ``poses`` (wMc) of a 3D scene, with its structure from truth.

    Harris points are detected in each rendered view and lifted to 3D by the renderer's texture
    labels (the ray meets the plane of the texture the pixel shows); a world point gets one id
    (merged within ``merge_radius_m``), each image its points' depths in its own frame, the path
    the poses iM0, all scaled so that the first baseline is 1 (the path's global scale of a
    reconstructed structure, ``meta["scale"]`` path units a metre). The consecutive homographies
    are fitted to the matches as a local warp only, as for a fundamental edge.
    """
    harris = FeatureSettings(
        max_points=max_points,
        detector=HarrisSettings(min_distance_px=8.0, quality=0.01, block_size=5, border_px=8),
    )
    images = [scene.render(P) for P in poses]
    world: list[np.ndarray] = []
    points, ids, depths = [], [], []
    for img, P in zip(images, poses):
        px = detect_harris(img, harris)
        Xw = lift_to_scene(scene, P, px)
        keep = np.all(np.isfinite(Xw), axis=1)
        px, Xw = px[keep], Xw[keep]
        these = _assign_ids(world, Xw, merge_radius_m)
        cMw = np.linalg.inv(P)
        depths.append((Xw @ cMw[:3, :3].T + cMw[:3, 3])[:, 2])
        points.append(px)
        ids.append(np.array(these, dtype=np.int64))
    Gs = _consecutive_homographies(points, ids, 3.0, seed)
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


def _assign_ids(world: list[np.ndarray], coords: np.ndarray, merge_radius_m: float) -> list[int]:
    """The id of each of an image's points at world coordinates ``coords`` (n, d): the nearest
    point of ``world`` (as it was before this image) within ``merge_radius_m`` that no other point
    of the image took, or a new point appended to ``world``."""
    W = np.array(world) if world else np.zeros((0, coords.shape[1]))
    these: list[int] = []
    used: set[int] = set()
    for p in coords:
        j = -1
        if len(W):
            dist = np.linalg.norm(W - p, axis=1)
            j = int(np.argmin(dist))
            if dist[j] > merge_radius_m or j in used:
                j = -1
        if j < 0:
            world.append(p)
            j = len(world) - 1
        used.add(j)
        these.append(j)
    return these


def _consecutive_homographies(
    points: list[np.ndarray], ids: list[np.ndarray], threshold_px: float, seed: int
) -> list[np.ndarray]:
    """iG_{i+1} (p_i ~ iG_{i+1} p_{i+1}) of consecutive views from the points they share
    (seeded RANSAC); ValueError when two views share fewer than 8 points."""
    Gs = []
    for i in range(len(points) - 1):
        common, ia, ib = np.intersect1d(ids[i], ids[i + 1], return_indices=True)
        if len(common) < 8:
            raise ValueError(
                f"ground-truth path: views {i} and {i + 1} share only {len(common)} points"
            )
        fit = _core.estimate_homography(
            points[i + 1][ib], points[i][ia], threshold_px=threshold_px, seed=seed
        )
        Gs.append(fit.G)
    return Gs
