"""Scale-invariant interest points: OpenCV's SIFT detector and descriptor (DoG pyramid).

Lowe's detector finds extrema of the difference of Gaussians across a scale pyramid, each
point with a scale (the keypoint's size) and a dominant orientation; the SIFT descriptor is
computed on the patch of that size and orientation. A view from twice as high (or half as high)
then finds the same points at half (or twice) the size with the same descriptors, which Harris
points described at one fixed size do not (docs/perception.md has the measurements that chose
this kind over AKAZE and ORB).

This is OpenCV's implementation (``cv2.SIFT_create``), not code of this package: this module
only sets it up and shapes its output as the memory stores it.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["dog_sift_features"]

_DETECTORS: dict[tuple, cv2.SIFT] = {}


def _sift(max_points: int, layers: int, contrast: float, edge: float) -> cv2.SIFT:
    key = (int(max_points), int(layers), float(contrast), float(edge))
    if key not in _DETECTORS:
        _DETECTORS[key] = cv2.SIFT_create(
            nfeatures=key[0], nOctaveLayers=key[1], contrastThreshold=key[2], edgeThreshold=key[3]
        )
    return _DETECTORS[key]


#: The blur (pixels) SIFT assumes of its input image (OpenCV's ``SIFT_INIT_SIGMA``).
_INPUT_SIGMA = 0.5


def dog_sift_features(
    grey: np.ndarray,
    max_points: int = 500,
    octave_layers: int = 3,
    contrast_threshold: float = 0.04,
    edge_threshold: float = 10.0,
    first_octave: int = -1,
) -> tuple[np.ndarray, np.ndarray]:
    """SIFT keypoints (DoG extrema) of a grey image and their SIFT descriptors.

    Parameters
    ----------
    grey : ndarray
        (H, W) uint8 grey image.
    max_points : int
        The strongest keypoints kept (by DoG response); a point with two dominant orientations
        counts twice, as OpenCV counts it.
    octave_layers, contrast_threshold, edge_threshold :
        OpenCV's ``nOctaveLayers``, ``contrastThreshold``, ``edgeThreshold``.
    first_octave : int
        -1 (OpenCV's, Lowe's): the pyramid starts from the image doubled; 0: from the image
        itself, without the doubled octave, whose finest points it does not find (a third of
        the strongest on the generated floor) for a quarter of the cost; 1: from the image
        halved, for a sixteenth. The pyramid from octave
        0 is OpenCV's own from the image blurred to SIFT's input blur and decimated by 2, its
        coordinates mapped back (x 2, and the quarter pixel by which OpenCV's doubling shifts
        every point of the full pyramid), so that its points are where the full pyramid puts the
        same points (within 0.01 px, median over 1 000 points of the floor).

    Returns
    -------
    points : ndarray
        (n, 2) float64 pixels (u, v), strongest first.
    descriptors : ndarray
        (n, 128) float32, each row of unit norm.
    """
    if isinstance(first_octave, bool) or first_octave not in (-1, 0, 1):
        raise ValueError(f"first_octave: expected -1, 0 or 1, got {first_octave!r}")
    sift = _sift(max_points, octave_layers, contrast_threshold, edge_threshold)
    image, scale, shift = grey, 1.0, 0.0
    if first_octave >= 0:
        # decimated by f = 2^(o + 1), blurred first from SIFT's input blur to f times it (the
        # decimated image's pixels then carry SIFT's input blur): pixel j is pixel f j of the
        # image; OpenCV doubles it, so that its pyramid starts at octave o
        f = 2 ** (first_octave + 1)
        sigma = float(np.sqrt((f * _INPUT_SIGMA) ** 2 - _INPUT_SIGMA**2))
        blurred = cv2.GaussianBlur(grey, (0, 0), sigma, borderType=cv2.BORDER_REFLECT_101)
        # OpenCV's points lie a quarter of its pixel off; the full pyramid's a quarter of the
        # image's pixel: both kept as the full pyramid has them
        image, scale, shift = np.ascontiguousarray(blurred[::f, ::f]), float(f), 0.25 - 0.25 * f
    kps, desc = sift.detectAndCompute(image, None)
    if desc is None or not kps:
        return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
    response = np.array([k.response for k in kps])
    # Strongest first; ties keep OpenCV's order, so that the result is repeatable.
    order = np.argsort(-response, kind="stable")[:max_points]
    points = np.array([kps[i].pt for i in order], np.float64).reshape(-1, 2) * scale + shift
    desc = desc[order].astype(np.float32)
    desc /= np.maximum(np.linalg.norm(desc, axis=1, keepdims=True), 1e-12)
    return points, desc
