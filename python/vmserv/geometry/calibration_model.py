"""A real camera's calibration, its model: intrinsics and lens distortion, and the
undistortion to the ideal pinhole camera everything downstream works in (points and images).
The files it is read from are :mod:`vmserv.geometry.calibration`'s.

ViSP's model with distortion maps an undistorted normalized point (x, y) to pixels by
``u = u0 + px x (1 + kud r^2)``, ``v = v0 + py y (1 + kud r^2)``, ``r^2 = x^2 + y^2``: it is
exactly OpenCV's model with ``k1 = kud`` and every other coefficient zero. ViSP's second
coefficient ``kdu`` is a separately fitted approximation of the inverse (pixels to normalized
coordinates, ``x = (u - u0) (1 + kdu r_d^2) / px`` with ``r_d`` the distorted radius); here the
inverse is computed exactly from ``kud`` (OpenCV's iterative ``undistortPoints``), and ``kdu`` is
kept in the record only.

The pinhole camera of a calibration (:meth:`Calibration.pinhole`) is the calibration's own
intrinsics (same size) when every pixel of the undistorted image then comes from the recorded
one (barrel distortion, the usual case), else the same intrinsics with both focal lengths
scaled by the smallest common factor that makes it so (pincushion distortion): no pixel of an
undistorted image is invented, and its aspect ratio is the calibration's.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Literal

import numpy as np
from pydantic import field_validator

from vmserv.geometry.camera import Camera
from vmserv.schema import Model, validate

__all__ = ["DISTORTION_LENGTHS", "Calibration", "Undistorter"]

#: The lengths of an OpenCV distortion vector (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tx ty]]]]).
DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)


class Calibration(Model):
    """Intrinsics and distortion of a real camera (OpenCV's model).

    Attributes
    ----------
    camera : Camera
        The calibrated intrinsics and the recorded image size.
    distortion : tuple of float
        OpenCV's coefficients ``(k1, k2, p1, p2[, k3[, k4, k5, k6[, ...]]])``; empty (or all
        zero) for a pinhole camera.
    model : str
        Where the values came from: ``"pinhole"`` (camera.json), ``"opencv"``, ``"visp"``.
    kdu : float or None
        ViSP's distorted-to-undistorted coefficient, kept as read (not used: see the module).
    name : str or None
        The camera's name in its file (ViSP's ``<name>``).
    """

    camera: Camera
    distortion: tuple[float, ...] = ()
    model: Literal["pinhole", "opencv", "visp"] = "pinhole"
    kdu: float | None = None
    name: str | None = None

    @field_validator("distortion", mode="before")
    @classmethod
    def _check_distortion(cls, value: Any) -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"expected a list of numbers, got {value!r}")
        if len(value) not in DISTORTION_LENGTHS:
            raise ValueError(
                f"expected {', '.join(map(str, DISTORTION_LENGTHS[1:]))} coefficients "
                f"(OpenCV's order k1 k2 p1 p2 k3 ...), got {len(value)}"
            )
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"expected finite numbers, got {v!r}")
            out.append(float(v))
        return tuple(out)

    # ------------------------------------------------------------------ records

    @classmethod
    def from_dict(cls, values: Any, where: str = "calibration") -> Calibration:
        """A calibration from the mapping :meth:`to_dict` writes (``ValueError`` naming the
        field)."""
        return validate(cls, values, where, mapping_hint="with camera, distortion, model")

    def to_dict(self) -> dict[str, Any]:
        """``{"camera": {...}, "distortion": [...], "model": ..., "kdu": ..., "name": ...}``."""
        return {
            "camera": self.camera.to_dict(),
            "distortion": list(self.distortion),
            "model": self.model,
            "kdu": self.kdu,
            "name": self.name,
        }

    @classmethod
    def pinhole_camera(cls, camera: Camera) -> Calibration:
        """The calibration of a camera without distortion."""
        return cls(camera=camera)

    @classmethod
    def of_memory(cls, camera: Any, calibration: Any, where: str = "memory") -> Calibration:
        """The calibration a memory was built with, from its ``camera`` and ``calibration``
        entries (the latter None for a pinhole memory: its camera then)."""
        if calibration is not None:
            return cls.from_dict(calibration, f"{where}: calibration")
        return cls.pinhole_camera(Camera.from_dict(camera, f"{where}: camera"))

    # ------------------------------------------------------------------ geometry

    @property
    def has_distortion(self) -> bool:
        """Whether any distortion coefficient is non-zero."""
        return any(d != 0.0 for d in self.distortion)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) the calibrated camera matrix."""
        return _matrix(self.camera)

    @property
    def dist_coeffs(self) -> np.ndarray:
        """(n,) float64 OpenCV's distortion vector (five zeros when there is none)."""
        return np.array(self.distortion if self.distortion else (0.0,) * 5, dtype=np.float64)

    def pinhole(self) -> Camera:
        """The ideal pinhole camera the undistorted images are in (see the module)."""
        return _pinhole(self)

    def _find_pinhole(self) -> Camera:
        if not self.has_distortion:
            return self.camera
        # over the calibrated camera's own image: the pinhole image is that one (barrel) or a
        # part of it (pincushion, zoomed in)
        self._check_monotonic(self.camera)
        return self._zoomed_pinhole()

    def _zoomed_pinhole(self) -> Camera:
        c = self.camera
        if self._border_inside(1.0):
            return c
        lo, hi = 1.0, 2.0
        while not self._border_inside(hi):
            lo, hi = hi, hi * 2.0
            if hi > 64.0:
                raise ValueError(
                    f"calibration: the distortion {self.distortion} leaves no undistorted "
                    "image inside the recorded one"
                )
        for _ in range(40):  # bisection to 1e-12 relative
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if self._border_inside(mid) else (mid, hi)
        return c.model_copy(update={"px": c.px * hi, "py": c.py * hi})

    def _check_monotonic(self, target: Camera) -> None:
        """``ValueError`` unless the lens model is one-to-one over the whole image of the
        pinhole camera ``target`` (undistorted coordinates): at every point of a grid over it
        (64 x 48 cells and the border) the forward model keeps its orientation (Jacobian
        determinant > 0) and does not send the point to the other side of the principal point.
        A model that folds back inside the image (ViSP's kud = -1: r (1 - r^2) peaks at
        r = 0.577, the corner is at 0.667) or whose rational denominator reaches zero there
        would give the same raw pixel to two places."""
        w, h = target.width, target.height
        us, vs = np.meshgrid(np.linspace(0.0, w - 1.0, 65), np.linspace(0.0, h - 1.0, 49))
        x = ((us.ravel() - target.u0) / target.px).astype(np.float64)
        y = ((vs.ravel() - target.v0) / target.py).astype(np.float64)
        step = 1e-6 * max(1.0, float(np.max(np.hypot(x, y))))

        def forward(dx: float, dy: float) -> np.ndarray:
            return self._distort_normalized(x + dx, y + dy)

        d0 = forward(0.0, 0.0)
        jx = (forward(step, 0.0) - forward(-step, 0.0)) / (2 * step)
        jy = (forward(0.0, step) - forward(0.0, -step)) / (2 * step)
        det = jx[:, 0] * jy[:, 1] - jx[:, 1] * jy[:, 0]
        same_side = d0[:, 0] * x + d0[:, 1] * y
        bad = ~np.isfinite(det) | (det <= 0.0) | ~np.isfinite(same_side) | (same_side < 0.0)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ValueError(
                f"the distortion {list(self.distortion)} is not one-to-one inside the image: the "
                f"lens model folds back near pixel ({us.ravel()[i]:.0f}, {vs.ravel()[i]:.0f}) of "
                f"the undistorted {w}x{h} image (r = {math.hypot(x[i], y[i]):.3f})"
            )

    def _distort_normalized(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(N, 2) distorted normalized coordinates of undistorted ones (OpenCV's model)."""
        import cv2

        obj = np.column_stack([x, y, np.ones_like(x)]).reshape(-1, 1, 3)
        zero = np.zeros(3)
        with np.errstate(all="ignore"):
            out, _ = cv2.projectPoints(obj, zero, zero, np.eye(3), self.dist_coeffs)
        return out.reshape(-1, 2).astype(np.float64)

    def _border_inside(self, scale: float) -> bool:
        """Whether the border of the undistorted image at focal ``scale`` maps inside the
        recorded image (pixel centres, 64 samples a side)."""
        c = self.camera
        w, h = c.width, c.height
        t = np.linspace(0.0, 1.0, 64)
        us = np.concatenate([t * (w - 1), t * (w - 1), np.zeros(64), np.full(64, w - 1.0)])
        vs = np.concatenate([np.zeros(64), np.full(64, h - 1.0), t * (h - 1), t * (h - 1)])
        target = c.model_copy(update={"px": c.px * scale, "py": c.py * scale})
        raw = self.distort_points(np.column_stack([us, vs]), target)
        margin = 0.5
        return bool(
            np.all(raw[:, 0] >= -margin)
            and np.all(raw[:, 0] <= w - 1 + margin)
            and np.all(raw[:, 1] >= -margin)
            and np.all(raw[:, 1] <= h - 1 + margin)
        )

    def undistort_points(self, uv: Any, target: Camera | None = None) -> np.ndarray:
        """Pixels detected on a recorded (distorted) image -> pixels of the pinhole ``target``
        (default :meth:`pinhole`), by OpenCV's iterative inverse of the distortion.

        Parameters
        ----------
        uv : array_like
            (N, 2) raw pixel coordinates (u, v).
        target : Camera, optional
            The pinhole camera to express them in.

        Returns
        -------
        ndarray
            (N, 2) float64 pinhole pixels.
        """
        import cv2

        pts = _points(uv, "undistort_points: uv")
        tgt = self.pinhole() if target is None else target
        if len(pts) == 0:
            return pts
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        out = cv2.undistortPointsIter(
            pts.reshape(-1, 1, 2), self.K, self.dist_coeffs, None, _matrix(tgt), criteria
        )
        return out.reshape(-1, 2).astype(np.float64)

    def distort_points(self, uv: Any, source: Camera | None = None) -> np.ndarray:
        """Pixels of the pinhole ``source`` camera (default :meth:`pinhole`) -> the pixels of
        the recorded image where they appear (the forward distortion model).

        Parameters
        ----------
        uv : array_like
            (N, 2) pinhole pixels (u, v).

        Returns
        -------
        ndarray
            (N, 2) float64 raw pixels.
        """
        import cv2

        pts = _points(uv, "distort_points: uv")
        src = self.pinhole() if source is None else source
        if len(pts) == 0:
            return pts
        x = (pts[:, 0] - src.u0) / src.px
        y = (pts[:, 1] - src.v0) / src.py
        obj = np.column_stack([x, y, np.ones_like(x)]).reshape(-1, 1, 3)
        zero = np.zeros(3)
        out, _ = cv2.projectPoints(obj, zero, zero, self.K, self.dist_coeffs)
        return out.reshape(-1, 2).astype(np.float64)

    def undistorter(self, target: Camera | None = None, what: str = "") -> Undistorter:
        """The image undistortion to ``target`` (default :meth:`pinhole`); ``what`` names the
        calibration in error messages (its file)."""
        return Undistorter(self, self.pinhole() if target is None else target, what)


class Undistorter:
    """Maps recorded images of a calibration to a pinhole camera (``cv2.remap`` on the maps of
    ``cv2.initUndistortRectifyMap``, computed once): the same maps for every image.

    With no distortion and a target equal to the calibrated camera the images are returned as
    they are (:attr:`identity`).
    """

    def __init__(self, calibration: Calibration, target: Camera, what: str = "") -> None:
        import cv2

        self.calibration = calibration
        self.target = target
        self.what = what or "calibration"
        self.identity = not calibration.has_distortion and calibration.camera == target
        self._maps = None
        if not self.identity:
            self._maps = cv2.initUndistortRectifyMap(
                calibration.K,
                calibration.dist_coeffs,
                None,
                _matrix(target),
                (target.width, target.height),
                cv2.CV_32FC1,
            )

    def check_size(self, image: np.ndarray, what: str) -> None:
        """``ValueError`` naming ``what`` (the image's file) when the image is not of the
        calibration's size."""
        cam = self.calibration.camera
        shape = np.shape(image)
        if len(shape) < 2 or shape[:2] != (cam.height, cam.width):
            size = f"{shape[1]}x{shape[0]}" if len(shape) >= 2 else f"of shape {shape}"
            raise ValueError(
                f"{what}: the image is {size}, the camera of {self.what} takes "
                f"{cam.width}x{cam.height} images"
            )

    def image(self, image: np.ndarray, what: str = "image") -> np.ndarray:
        """The (H, W) uint8 image of the target camera (grey or colour kept)."""
        import cv2

        self.check_size(image, what)
        if self.identity:
            return image
        out = cv2.remap(image, self._maps[0], self._maps[1], cv2.INTER_LINEAR, cv2.BORDER_REPLICATE)
        return np.ascontiguousarray(out)

    def points(self, uv: Any) -> np.ndarray:
        """(N, 2) raw pixels -> (N, 2) target pixels."""
        return self.calibration.undistort_points(uv, self.target)


@functools.lru_cache(maxsize=64)
def _pinhole(calibration: Calibration) -> Camera:
    return calibration._find_pinhole()


def _matrix(c: Camera) -> np.ndarray:
    return np.array([[c.px, 0.0, c.u0], [0.0, c.py, c.v0], [0.0, 0.0, 1.0]])


def _points(uv: Any, what: str) -> np.ndarray:
    try:
        pts = np.asarray(uv, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: expected an (N, 2) array of numbers") from None
    if pts.size == 0:
        return np.zeros((0, 2))
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"{what}: expected shape (N, 2), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{what}: non-finite coordinates")
    return pts
