"""Interest points and their descriptors (Section II.A-B).

Points come from a detector kind (``FeatureSettings.detector``):

- ``"harris"`` (default): Harris corners (the paper's detector: high curvatures of the
  grey-level surface) at one scale, refined to sub-pixel;
- ``"dog"``: OpenCV's SIFT detector (extrema of the difference of Gaussians over a scale
  pyramid), each point with its own scale and orientation, described by SIFT at that scale:
  matches survive a change of the camera's altitude by 2x either way, where one-scale Harris
  points do not (:mod:`vmserv.memory.scale_invariant_features`, docs/perception.md).

All points are in pixel coordinates (u, v) of the image (u along columns, v along rows).
Each Harris point gets a descriptor, one of:

- ``"invariants"``: the local grey-value invariants of Schmid and Mohr (1997), the paper's
  descriptor: rotation-invariant combinations of Gaussian derivatives up to order 3 (the local
  jet), at several scales, made invariant to an affine change of grey levels.
- ``"sift"``: OpenCV's SIFT descriptor computed at the Harris points, with a dominant gradient
  orientation estimated here, so that it is rotation invariant too.

``docs/memory.md`` gives the measured comparison; SIFT is the default. The descriptor kinds are
a registry (:func:`register_descriptor`, :func:`descriptor_kinds`): a new kind plugs in there,
with the model of its settings, and becomes a choice of ``vmserv memory build --descriptor``; so
are the detector kinds (:func:`register_detector`, :func:`detector_kinds`, ``vmserv memory build
--detector``); the registries and the settings are :mod:`vmserv.memory.feature_settings`. This
module registers the built-in kinds. Whatever the kinds, an image's features are (n, 2) float64
pixels and (n, d) float32 descriptors.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vmserv.memory.feature_settings import (
    DescriptorSettings,
    DetectorSettings,
    DogSettings,
    FeatureSettings,
    HarrisSettings,
    InvariantsSettings,
    SiftSettings,
    describer_of,
    descriptor_kinds,
    detector_kinds,
    extractor_of,
    register_descriptor,
    register_detector,
)
from vmserv.memory.scale_invariant_features import dog_sift_features

__all__ = [
    "DescriptorSettings",
    "DetectorSettings",
    "DogSettings",
    "FeatureSettings",
    "Features",
    "HarrisSettings",
    "InvariantsSettings",
    "SiftSettings",
    "as_grey",
    "describe",
    "descriptor_kinds",
    "detect_harris",
    "detector_kinds",
    "dominant_orientations",
    "extract_features",
    "local_jet",
    "register_descriptor",
    "register_detector",
    "schmid_mohr_descriptors",
    "schmid_mohr_invariants_at_scale",
    "sift_descriptors",
]


@dataclass
class Features:
    """The interest points of one image and their descriptors.

    Attributes
    ----------
    points : ndarray
        (n, 2) float64 pixel coordinates (u, v).
    descriptors : ndarray
        (n, d) float32, one row a point (d = 128 for SIFT, 8 per scale for the invariants).
    """

    points: np.ndarray
    descriptors: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def as_grey(image: np.ndarray) -> np.ndarray:
    """An (H, W) uint8 grey image from a grey or BGR/BGRA uint8 image."""
    image = np.asarray(image)
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    if image.ndim != 2:
        raise ValueError(f"image: expected (H, W) or (H, W, 3), got shape {image.shape}")
    if image.dtype != np.uint8:
        raise ValueError(f"image: expected uint8, got {image.dtype}")
    return np.ascontiguousarray(image)


def detect_harris(image: np.ndarray, settings: FeatureSettings | None = None) -> np.ndarray:
    """Harris corners of a grey image, strongest first, refined to sub-pixel.

    Parameters
    ----------
    image : ndarray
        (H, W) uint8 grey image.
    settings : FeatureSettings, optional
        ``max_points`` and a ``harris`` detector's settings (:class:`HarrisSettings`: minimum
        distance, quality, Harris k, border).

    Returns
    -------
    ndarray
        (n, 2) float64 pixel coordinates (u, v), n <= ``settings.max_points``.
    """
    settings = settings or FeatureSettings()
    s = settings.detector
    if not isinstance(s, HarrisSettings):
        raise ValueError(f"detect_harris: expected a harris detector's settings, got {s.kind!r}")
    image = as_grey(image)
    h, w = image.shape
    b = s.border_px
    mask = np.zeros_like(image)
    mask[b : h - b, b : w - b] = 255
    corners = cv2.goodFeaturesToTrack(
        image,
        maxCorners=settings.max_points,
        qualityLevel=s.quality,
        minDistance=s.min_distance_px,
        mask=mask,
        blockSize=s.block_size,
        useHarrisDetector=True,
        k=s.k,
    )
    if corners is None:
        return np.zeros((0, 2))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 20, 0.03)
    start = corners.reshape(-1, 2).astype(np.float64)
    refined = cv2.cornerSubPix(image, corners.astype(np.float32), (3, 3), (-1, -1), criteria)
    pts = refined.reshape(-1, 2).astype(np.float64)
    # A refinement that wanders off (weak corner) keeps the detected pixel.
    wandered = np.linalg.norm(pts - start, axis=1) > 1.0
    pts[wandered] = start[wandered]
    keep = (pts[:, 0] >= b) & (pts[:, 0] < w - b) & (pts[:, 1] >= b) & (pts[:, 1] < h - b)
    return pts[keep]


# --- the local jet and the Schmid-Mohr invariants -------------------------------------------


def _gaussian_derivative_kernel(sigma: float, order: int) -> np.ndarray:
    """1-D kernel of the order-th derivative of a unit-area Gaussian, for cv2 correlation."""
    r = int(np.ceil(4.0 * sigma))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    s2 = sigma * sigma
    if order == 0:
        k = g
    elif order == 1:
        k = -x / s2 * g
    elif order == 2:
        k = (x * x / s2 - 1.0) / s2 * g
    elif order == 3:
        k = (-(x**3) / s2 + 3.0 * x) / (s2 * s2) * g
    else:
        raise ValueError("derivative order must be 0..3")
    # cv2 filters correlate; a derivative is a convolution: flip the (odd) kernel.
    return k[::-1].copy()


def _bilinear(field: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Sample an (H, W) float image at (n, 2) pixel points (u, v), bilinearly."""
    h, w = field.shape
    u = np.clip(pts[:, 0], 0, w - 1.001)
    v = np.clip(pts[:, 1], 0, h - 1.001)
    u0 = np.floor(u).astype(int)
    v0 = np.floor(v).astype(int)
    du, dv = u - u0, v - v0
    f = field
    return (
        f[v0, u0] * (1 - du) * (1 - dv)
        + f[v0, u0 + 1] * du * (1 - dv)
        + f[v0 + 1, u0] * (1 - du) * dv
        + f[v0 + 1, u0 + 1] * du * dv
    )


_JET_ORDERS = [(1, 0), (0, 1), (2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3)]
# Degree in the grey level of each invariant v1..v8 (the grey level v0 itself is left out: it
# is not invariant to a change of brightness).
_INVARIANT_DEGREE = np.array([2.0, 3.0, 1.0, 2.0, 4.0, 4.0, 4.0, 4.0])


def local_jet(
    image: np.ndarray, points: np.ndarray, sigma: float
) -> dict[tuple[int, int], np.ndarray]:
    """Scale-normalized Gaussian derivatives sigma^(i+j) L_{x^i y^j} at points.

    Parameters
    ----------
    image : ndarray
        (H, W) uint8 grey image.
    points : ndarray
        (n, 2) pixel coordinates (u, v); x runs along u (columns), y along v (rows).
    sigma : float
        Gaussian scale in pixels.

    Returns
    -------
    dict
        ``{(i, j): (n,) float64}`` for orders 1 <= i + j <= 3.
    """
    img = as_grey(image).astype(np.float32) / 255.0
    kernels = {o: _gaussian_derivative_kernel(sigma, o) for o in range(4)}
    jet = {}
    for i, j in _JET_ORDERS:
        d = cv2.sepFilter2D(img, cv2.CV_32F, kernels[i], kernels[j], borderType=cv2.BORDER_REFLECT)
        jet[(i, j)] = _bilinear(d.astype(np.float64), points) * sigma ** (i + j)
    return jet


def schmid_mohr_invariants_at_scale(jet: dict[tuple[int, int], np.ndarray]) -> np.ndarray:
    """The differential invariants v1..v8 of Schmid and Mohr (1997) from a local jet.

    With L_i the gradient, L_ij the Hessian, L_ijk the third derivatives (Einstein summation)
    and eps the 2-D antisymmetric tensor (eps_12 = 1):

    - v1 = L_i L_i, v2 = L_i L_ij L_j, v3 = L_ii, v4 = L_ij L_ji,
    - v5 = eps_ij (L_jkl L_i L_k L_l - L_jkk L_i L_l L_l),
    - v6 = L_iij L_j L_k L_k - L_ijk L_i L_j L_k,
    - v7 = -eps_ij L_jkl L_i L_k L_l,
    - v8 = L_ijk L_i L_j L_k.

    All are invariant to an image rotation about the point.

    Returns
    -------
    ndarray
        (n, 8) float64.
    """
    n = len(jet[(1, 0)])
    g = np.stack([jet[(1, 0)], jet[(0, 1)]], axis=1)  # (n, 2)
    H = np.empty((n, 2, 2))
    H[:, 0, 0], H[:, 1, 1] = jet[(2, 0)], jet[(0, 2)]
    H[:, 0, 1] = H[:, 1, 0] = jet[(1, 1)]
    T = np.empty((n, 2, 2, 2))
    for i in range(2):
        for j in range(2):
            for k in range(2):
                nx = (i == 0) + (j == 0) + (k == 0)
                T[:, i, j, k] = jet[(nx, 3 - nx)]
    eps = np.array([[0.0, 1.0], [-1.0, 0.0]])
    gg = np.einsum("ni,ni->n", g, g)
    v1 = gg
    v2 = np.einsum("ni,nij,nj->n", g, H, g)
    v3 = H[:, 0, 0] + H[:, 1, 1]
    v4 = np.einsum("nij,nji->n", H, H)
    Tggg_j = np.einsum("njkl,nk,nl->nj", T, g, g)  # L_jkl L_k L_l
    Tkk_j = np.einsum("njkk->nj", T)  # L_jkk
    v5 = np.einsum("ij,ni,nj->n", eps, g, Tggg_j) - np.einsum("ij,ni,nj->n", eps, g, Tkk_j) * gg
    v6 = np.einsum("niij,nj->n", T, g) * gg - np.einsum("ni,ni->n", g, Tggg_j)
    v7 = -np.einsum("ij,ni,nj->n", eps, g, Tggg_j)
    v8 = np.einsum("ni,ni->n", g, Tggg_j)
    return np.stack([v1, v2, v3, v4, v5, v6, v7, v8], axis=1)


def schmid_mohr_descriptors(
    image: np.ndarray, points: np.ndarray, scales: tuple[float, ...] = (1.5, 2.25, 3.4, 5.1, 7.6)
) -> np.ndarray:
    """Multi-scale local grey-value invariants at points, photometrically normalized.

    Each invariant of grey-level degree p is mapped to sign(v) |v|^(1/p), so that all have
    degree 1; the vector of all scales is then scaled to unit Euclidean norm. The result is
    invariant to a rotation of the image about the point and to an affine change of grey levels
    I -> a I + b (a > 0).

    Parameters
    ----------
    image : ndarray
        (H, W) uint8 grey image.
    points : ndarray
        (n, 2) pixel coordinates (u, v).
    scales : tuple of float
        Gaussian scales in pixels.

    Returns
    -------
    ndarray
        (n, 8 * len(scales)) float32.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(points) == 0:
        return np.zeros((0, 8 * len(scales)), np.float32)
    blocks = []
    for sigma in scales:
        v = schmid_mohr_invariants_at_scale(local_jet(image, points, sigma))
        blocks.append(np.sign(v) * np.abs(v) ** (1.0 / _INVARIANT_DEGREE))
    d = np.concatenate(blocks, axis=1)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    return d.astype(np.float32)


# --- SIFT at Harris points ---------------------------------------------------------------------


def dominant_orientations(
    image: np.ndarray, points: np.ndarray, sigma: float = 1.6, radius_px: int = 9
) -> np.ndarray:
    """Dominant gradient orientation at each point (Lowe's 36-bin weighted histogram).

    Parameters
    ----------
    image : ndarray
        (H, W) uint8 grey image.
    points : ndarray
        (n, 2) pixel coordinates (u, v).
    sigma : float
        Pre-smoothing of the gradient, pixels.
    radius_px : int
        Half-size of the square window, pixels.

    Returns
    -------
    ndarray
        (n,) float64 angles in radians of the gradient direction atan2(dv, du), in image axes
        (v down), in [0, 2 pi).
    """
    img = cv2.GaussianBlur(as_grey(image).astype(np.float32), (0, 0), sigma)
    gu = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=1)
    gv = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=1)
    h, w = img.shape
    r = radius_px
    off = np.arange(-r, r + 1)
    du, dv = np.meshgrid(off, off)
    wgt = np.exp(-(du**2 + dv**2) / (2.0 * (1.5 * sigma * 2.0) ** 2)).ravel()
    uu = np.clip(np.rint(points[:, 0]).astype(int)[:, None] + du.ravel()[None], 0, w - 1)
    vv = np.clip(np.rint(points[:, 1]).astype(int)[:, None] + dv.ravel()[None], 0, h - 1)
    # Magnitude and angle at the windows' pixels only (not the whole image), in place.
    pu, pv = gu[vv, uu], gv[vv, uu]
    m = np.hypot(pu, pv) * wgt[None]
    bins = 36
    a = np.arctan2(pv, pu)  # float32, binned as floor((a mod 2 pi) / 2 pi * bins) mod bins
    np.remainder(a, 2 * np.pi, out=a)
    a /= 2 * np.pi
    a *= bins
    np.floor(a, out=a)
    n = len(points)
    flat = a.astype(np.intp)
    flat %= bins
    flat += np.arange(n)[:, None] * bins
    # bincount adds each window's weights in order, in float64, as a loop would.
    hist = np.bincount(flat.ravel(), m.ravel(), n * bins).reshape(n, bins)
    # Smooth circularly, then refine the peak with a parabola.
    for _ in range(2):
        hist = 0.25 * np.roll(hist, 1, 1) + 0.5 * hist + 0.25 * np.roll(hist, -1, 1)
    k = hist.argmax(axis=1)
    rows = np.arange(len(points))
    left, mid, right = hist[rows, (k - 1) % bins], hist[rows, k], hist[rows, (k + 1) % bins]
    den = left - 2 * mid + right
    shift = np.where(np.abs(den) > 1e-12, 0.5 * (left - right) / np.where(den == 0, 1, den), 0)
    return ((k + 0.5 + shift) * (2 * np.pi / bins)) % (2 * np.pi)


_SIFT = None


def sift_descriptors(image: np.ndarray, points: np.ndarray, size_px: float = 12.0) -> np.ndarray:
    """OpenCV SIFT descriptors at given points, oriented by their dominant gradient.

    Parameters
    ----------
    image : ndarray
        (H, W) uint8 grey image.
    points : ndarray
        (n, 2) pixel coordinates (u, v).
    size_px : float
        Keypoint diameter (OpenCV's ``KeyPoint.size``).

    Returns
    -------
    ndarray
        (n, 128) float32, each row of unit norm (rows are in the order of ``points``).
    """
    global _SIFT
    image = as_grey(image)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(points) == 0:
        return np.zeros((0, 128), np.float32)
    if _SIFT is None:
        # One layer an octave: descriptors at octave 0, layer 0 read only the first Gaussian
        # image, which does not depend on the layer count; fewer layers skip blurs never read
        # (the descriptors equal those of the default SIFT: tested).
        _SIFT = cv2.SIFT_create(nOctaveLayers=1)
    theta = np.degrees(dominant_orientations(image, points))
    # The keypoint angle is atan2(dv, du) in degrees (OpenCV rotates the patch by it).
    kps = [
        cv2.KeyPoint(float(u), float(v), float(size_px), float(t % 360.0), 1.0, 0, i)
        for i, ((u, v), t) in enumerate(zip(points, theta))
    ]
    kps_out, desc = _SIFT.compute(image, kps)
    if desc is None or len(kps_out) != len(points):
        out = np.zeros((len(points), 128), np.float32)
        if desc is not None:
            for kp, d in zip(kps_out, desc):
                out[kp.class_id] = d
        desc = out
    desc = desc.astype(np.float32)
    desc /= np.maximum(np.linalg.norm(desc, axis=1, keepdims=True), 1e-12)
    return desc


def describe(image: np.ndarray, points: np.ndarray, settings: FeatureSettings) -> np.ndarray:
    """Descriptors of ``settings.descriptor`` at (n, 2) pixel points (u, v): (n, d) float32."""
    return describer_of(settings.descriptor.kind)(image, points, settings.descriptor)


def extract_features(image: np.ndarray, settings: FeatureSettings | None = None) -> Features:
    """Interest points of an image (``settings.detector``) and their descriptors.

    Parameters
    ----------
    image : ndarray
        (H, W) uint8 grey image (a BGR image is converted).
    settings : FeatureSettings, optional

    Returns
    -------
    Features
        points (n, 2) float64 pixels (u, v), descriptors (n, d) float32.
    """
    s = settings or FeatureSettings()
    grey = as_grey(image)
    feats = extractor_of(s.detector.kind)(grey, s)
    points = np.ascontiguousarray(feats.points, np.float64).reshape(-1, 2)
    desc = np.ascontiguousarray(feats.descriptors, np.float32)
    if desc.ndim != 2 or len(desc) != len(points):
        raise ValueError(
            f"detector {s.detector.kind!r}: expected one descriptor row a point, got "
            f"{desc.shape} descriptors for {len(points)} points"
        )
    return Features(points=points, descriptors=desc)


def _harris_features(grey: np.ndarray, s: FeatureSettings) -> Features:
    pts = detect_harris(grey, s)
    return Features(points=pts, descriptors=describe(grey, pts, s))


def _dog_features(grey: np.ndarray, s: FeatureSettings) -> Features:
    d = s.detector
    pts, desc = dog_sift_features(
        grey, s.max_points, d.octave_layers, d.contrast_threshold, d.edge_threshold,
        d.first_octave,
    )  # fmt: skip
    return Features(points=pts, descriptors=desc)


register_detector("harris", _harris_features, settings=HarrisSettings)
register_descriptor(
    "sift", lambda img, pts, s: sift_descriptors(img, pts, s.size_px), settings=SiftSettings
)
register_descriptor(
    "invariants",
    lambda img, pts, s: schmid_mohr_descriptors(img, pts, s.scales),
    settings=InvariantsSettings,
)
register_detector("dog", _dog_features, descriptors=("sift",), settings=DogSettings)
