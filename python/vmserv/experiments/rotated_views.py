"""Path images turned by 180 degrees about the optical axis: the rotated case of Section IV.

In the rotated case of ``vmserv reproduce``, images b and f of the planned path (path images 1
and N - 1) are replaced by the same views taken with the camera turned about its optical axis;
the paper's Fig. 8 compares the trajectories of the methods with and without them.
"""

from __future__ import annotations

import numpy as np

from vmserv.memory.image_path import ImagePath

__all__ = ["pixel_rotation", "rotate_path_image", "rotated_indices", "with_rotated_views"]


def pixel_rotation(camera: dict) -> np.ndarray:
    """The (3, 3) pixel map of a 180-degree turn about the optical axis: (u, v) -> (2 u0 - u,
    2 v0 - v). It is its own inverse."""
    u0, v0 = float(camera["u0"]), float(camera["v0"])
    return np.array([[-1.0, 0.0, 2.0 * u0], [0.0, -1.0, 2.0 * v0], [0.0, 0.0, 1.0]])


def rotate_path_image(path: ImagePath, i: int) -> ImagePath:
    """A copy of ``path`` whose image ``i`` is replaced by the same view turned by 180 degrees
    about the optical axis (the camera's pose turned about its z axis).

    The image's pixels are mapped by R: (u, v) -> (2 u0 - u, 2 v0 - v), exact about the principal
    point; its points are mapped the same way (ids kept), and the two collineations touching it
    become G_{i-1} R^-1 and R G_i, so that every other image's relation to the rest of the path is
    unchanged. Pixels of the turned image whose source falls outside the original image repeat
    its border.

    Parameters
    ----------
    path : ImagePath
    i : int
        Index of the image to turn, 0 <= i < path.num_images.

    Returns
    -------
    ImagePath
    """
    import cv2

    n = path.num_images
    if not 0 <= i < n:
        raise ValueError(f"rotate_path_image: image index {i} outside [0, {n - 1}]")
    R = pixel_rotation(path.camera)
    R_inv = R  # a half turn is its own inverse
    points = [p.copy() for p in path.points]
    p = points[i]
    points[i] = np.column_stack([R[0, 2] - p[:, 0], R[1, 2] - p[:, 1]])
    Gs = [G.copy() for G in path.collineations]
    if i > 0:
        Gs[i - 1] = Gs[i - 1] @ R_inv
    if i < n - 1:
        Gs[i] = R @ Gs[i]
    images = [im.copy() for im in path.images]
    if images:
        img = np.ascontiguousarray(images[i])
        h, w = img.shape[:2]
        images[i] = cv2.warpAffine(
            img,
            R[:2],
            (w, h),
            flags=cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_REPLICATE,
        )
    names = list(path.names)
    names[i] = f"{names[i]}@rot180"
    meta = dict(path.meta)
    meta["rotated_images"] = sorted(set(meta.get("rotated_images", [])) | {i})
    return ImagePath(
        names=names,
        points=points,
        point_ids=[ids.copy() for ids in path.point_ids],
        collineations=Gs,
        camera=dict(path.camera),
        images=images,
        meta=meta,
    )


def rotated_indices(num_images: int) -> list[int]:
    """The images turned in the rotated case: b = 1 and f = N - 1 (N + 1 images); none when the
    path has no intermediate image."""
    last = num_images - 2
    if last < 1:
        return []
    return sorted({1, last})


def with_rotated_views(path: ImagePath) -> ImagePath:
    """``path`` with images b and f (:func:`rotated_indices`) turned by 180 degrees."""
    for i in rotated_indices(path.num_images):
        path = rotate_path_image(path, i)
    return path
