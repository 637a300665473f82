"""A real camera's calibration: intrinsics and lens distortion, read from the usual files, and
the undistortion to the ideal pinhole camera everything downstream works in.

Files read by :func:`load_calibration`:

- ``camera.json`` (``{"px", "py", "u0", "v0", "width", "height"}``, no distortion), optionally
  with ``"distortion": [k1, k2, p1, p2, k3, ...]`` (OpenCV's order);
- a ViSP camera XML, as ``vpXmlParserCamera`` writes it (``<root><camera><name>``,
  ``<image_width>``, ``<image_height>``, ``<model><type>perspectiveProjWithDistortion`` or
  ``perspectiveProjWithoutDistortion</type><px><py><u0><v0>[<kud><kdu>]``);
- an OpenCV calibration file, YAML or XML (``cv2.FileStorage``), with ``camera_matrix``,
  ``distortion_coefficients``, ``image_width`` and ``image_height``; or the same fields in a
  plain YAML file (no ``%YAML:1.0`` header, matrices as ``{rows, cols, data}``), as ROS's
  ``camera_calibration`` writes it.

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
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import field_validator

from vmserv.geometry.camera import Camera
from vmserv.schema import Model, validate
from vmserv.yaml_files import NotYamlError, load_yaml

__all__ = [
    "CALIBRATION_SUFFIXES",
    "DISTORTION_LENGTHS",
    "Calibration",
    "Undistorter",
    "load_calibration",
]

#: The file suffixes :func:`load_calibration` reads.
CALIBRATION_SUFFIXES = (".json", ".xml", ".yaml", ".yml")
#: The most rows or columns of a calibration matrix read (a camera matrix is 3 x 3, a
#: distortion vector at most 14 long).
_MAX_MATRIX_SIDE = 16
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


# ---------------------------------------------------------------------------------- files


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file (see the module for the formats): a ``.json``, ``.xml`` (ViSP's
    or OpenCV's, told apart by the root element), ``.yaml``/``.yml`` (OpenCV's); a folder means
    its ``camera.json``.

    Raises
    ------
    FileNotFoundError
        Naming the path, when there is no such file.
    ValueError
        Naming the file and what is wrong: not parseable, a missing or bad field, an unsupported
        model.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "camera.json"
    if not path.is_file():
        raise FileNotFoundError(f"camera calibration file not found: {path}")
    suffix = path.suffix.lower()
    if suffix not in CALIBRATION_SUFFIXES:
        raise ValueError(
            f"camera calibration {path}: unknown format {suffix or '(no extension)'}; expected "
            f"{', '.join(CALIBRATION_SUFFIXES)}"
        )
    try:
        calibration = _read(path, suffix)
        calibration.pinhole()  # the lens model checked over the whole image (see _find_pinhole)
        return calibration
    except ValueError as exc:
        raise ValueError(f"camera calibration {path}: {exc}") from None


def _read(path: Path, suffix: str) -> Calibration:
    if suffix == ".json":
        return _read_json(path)
    if suffix == ".xml":
        try:
            root = ET.parse(path).getroot()
        except (ET.ParseError, UnicodeDecodeError) as exc:
            raise ValueError(f"not well-formed XML ({exc})") from None
        if root.tag == "opencv_storage":
            return _read_opencv(path)
        if root.find("camera") is not None:
            return _read_visp(root)
        raise ValueError(
            f"an XML file whose root <{root.tag}> is neither ViSP's (<root><camera>) nor "
            "OpenCV's (<opencv_storage>)"
        )
    return _read_opencv(path)


def _read_json(path: Path) -> Calibration:
    try:
        values = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"not valid JSON ({exc})") from None
    except RecursionError:
        raise ValueError("not valid JSON (nested too deeply)") from None
    if not isinstance(values, dict):
        raise ValueError(f"expected a mapping, got {type(values).__name__}")
    values = dict(values)
    distortion = values.pop("distortion", [])
    camera = Camera.from_dict(values)
    model = "opencv" if distortion else "pinhole"
    return validate(
        Calibration, {"camera": camera, "distortion": distortion, "model": model}, "calibration"
    )


def _text(element: ET.Element, tag: str, where: str) -> str:
    child = element.find(tag)
    if child is None or child.text is None or not child.text.strip():
        raise ValueError(f"{where}: missing <{tag}>")
    return child.text.strip()


def _float(element: ET.Element, tag: str, where: str) -> float:
    text = _text(element, tag, where)
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: <{tag}> is not a number: {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: <{tag}> is not finite: {text!r}")
    return value


def _read_visp(root: ET.Element) -> Calibration:
    cams = root.findall("camera")
    if len(cams) > 1:
        names = [(c.findtext("name") or "?").strip() for c in cams]
        raise ValueError(f"holds {len(cams)} cameras ({', '.join(names)}); keep one in the file")
    cam = cams[0]
    name = (cam.findtext("name") or "").strip() or None
    where = f"camera {name}" if name else "camera"
    for tag in ("subsampling_width", "subsampling_height"):
        text = (cam.findtext(tag) or "1").strip()
        if text not in ("0", "1"):
            raise ValueError(f"{where}: <{tag}> {text} (subsampled calibrations are not read)")
    size = {}
    for tag, key in (("image_width", "width"), ("image_height", "height")):
        text = _text(cam, tag, where)
        try:
            size[key] = int(text)
        except ValueError:
            raise ValueError(f"{where}: <{tag}> is not an integer: {text!r}") from None
    models = {(m.findtext("type") or "").strip(): m for m in cam.findall("model")}
    if "perspectiveProjWithDistortion" in models:
        kind = "perspectiveProjWithDistortion"
    elif "perspectiveProjWithoutDistortion" in models:
        kind = "perspectiveProjWithoutDistortion"
    else:
        found = ", ".join(sorted(t or "(no type)" for t in models)) or "none"
        raise ValueError(
            f"{where}: no perspectiveProjWithDistortion or perspectiveProjWithoutDistortion "
            f"<model> (found: {found})"
        )
    m = models[kind]
    mw = f"{where}, model {kind}"
    values = {k: _float(m, k, mw) for k in ("px", "py", "u0", "v0")}
    camera = Camera.from_dict({**values, **size}, mw)
    if kind == "perspectiveProjWithoutDistortion":
        return Calibration(camera=camera, model="visp", name=name)
    kud = _float(m, "kud", mw)
    kdu = _float(m, "kdu", mw) if m.find("kdu") is not None else None
    distortion = (kud, 0.0, 0.0, 0.0, 0.0) if kud != 0.0 else ()
    return Calibration(camera=camera, distortion=distortion, model="visp", kdu=kdu, name=name)


def _read_opencv(path: Path) -> Calibration:
    import cv2

    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError):
        fs = None
    if fs is None or not fs.isOpened():
        if path.suffix.lower() in (".yaml", ".yml"):
            return _read_plain_yaml(path)
        raise ValueError("not a file OpenCV's FileStorage reads (YAML with %YAML:1.0, or XML)")
    try:
        K = _fs_matrix(fs, "camera_matrix")
        D = _fs_matrix(fs, "distortion_coefficients")
        size = {}
        for key, field in (("image_width", "width"), ("image_height", "height")):
            node = fs.getNode(key)
            if node.isNone() or not (node.isInt() or node.isReal()):
                raise ValueError(f"missing or non-numeric {key}")
            size[field] = node.real()
    finally:
        fs.release()
    return _opencv_calibration(K, D, size)


def _read_plain_yaml(path: Path) -> Calibration:
    """The same fields in a YAML file without OpenCV's header and tags, as ROS's
    ``camera_calibration`` writes it (``camera_matrix: {rows, cols, data}``)."""
    try:
        values = load_yaml(path, "")
    except NotYamlError:
        values = None
    if not isinstance(values, dict) or "camera_matrix" not in values:
        raise ValueError(
            "not a file OpenCV's FileStorage reads (YAML with %YAML:1.0, or XML), nor a YAML "
            "mapping with camera_matrix"
        )

    def matrix(key: str) -> np.ndarray:
        node = values.get(key)
        if not isinstance(node, dict) or "data" not in node:
            raise ValueError(f"missing {key} (a mapping with rows, cols, data)")
        data = node["data"]
        if not isinstance(data, list):
            raise ValueError(f"{key}.data: expected a list of numbers, got {data!r:.60}")
        for i, v in enumerate(data):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{key}.data[{i}]: expected a number, got {v!r:.60}")
            if not math.isfinite(_as_float(v)):
                raise ValueError(f"{key}.data[{i}]: expected a finite number, got {v!r:.60}")
        shape = []
        for dim, default in (("rows", 1), ("cols", len(data))):
            n = node.get(dim, default)
            if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= _MAX_MATRIX_SIDE:
                raise ValueError(
                    f"{key}.{dim}: expected an integer in [1, {_MAX_MATRIX_SIDE}], got {n!r:.60}"
                )
            shape.append(n)
        if shape[0] * shape[1] != len(data):
            raise ValueError(
                f"{key}: {shape[0]} rows x {shape[1]} cols but {len(data)} values in data"
            )
        return np.array([float(v) for v in data], dtype=np.float64).reshape(shape)

    model = values.get("distortion_model", "plumb_bob")
    if model not in ("plumb_bob", "rational_polynomial"):
        raise ValueError(f"distortion_model {model} is not read (plumb_bob, rational_polynomial)")
    K, D = matrix("camera_matrix"), matrix("distortion_coefficients")
    size = {}
    for key, field in (("image_width", "width"), ("image_height", "height")):
        v = values.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"missing or non-numeric {key}")
        if not math.isfinite(_as_float(v)):
            raise ValueError(f"{key}: expected a finite number, got {v!r:.60}")
        size[field] = v
    return _opencv_calibration(K, D, size)


def _as_float(v: int | float) -> float:
    """``v`` as a float; an integer beyond a double's range is infinite (not OverflowError)."""
    try:
        return float(v)
    except OverflowError:
        return math.inf


def _opencv_calibration(K: np.ndarray, D: np.ndarray, size: dict) -> Calibration:
    if K.shape != (3, 3):
        raise ValueError(f"camera_matrix: expected 3x3, got {K.shape[0]}x{K.shape[1]}")
    if not np.all(np.isfinite(K)) or not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
        raise ValueError(f"camera_matrix: not a camera matrix {K.tolist()}")
    if K[0, 1] != 0:
        raise ValueError(f"camera_matrix: a skew of {K[0, 1]} (vmserv's cameras have none)")
    camera = Camera.from_dict(
        {"px": K[0, 0], "py": K[1, 1], "u0": K[0, 2], "v0": K[1, 2], **size}, "camera_matrix"
    )
    dist = D.ravel().tolist()
    if not any(dist):
        dist = []
    return validate(
        Calibration,
        {"camera": camera, "distortion": dist, "model": "opencv"},
        "distortion_coefficients",
    )


def _fs_matrix(fs: Any, key: str) -> np.ndarray:
    import cv2

    node = fs.getNode(key)
    if node.isNone():
        raise ValueError(f"missing {key}")
    if not node.isMap():
        raise ValueError(f"{key} is not an OpenCV matrix (!!opencv-matrix with rows, cols, data)")
    shape = []
    for dim in ("rows", "cols"):  # checked before OpenCV allocates rows x cols
        n = node.getNode(dim)
        value = n.real() if n.isInt() else None
        if value is None or not 1 <= value <= _MAX_MATRIX_SIDE:
            raise ValueError(f"{key}.{dim}: expected an integer in [1, {_MAX_MATRIX_SIDE}]")
        shape.append(int(value))
    data = node.getNode("data")
    count = data.size() if data.isSeq() else 0
    if count != shape[0] * shape[1]:
        raise ValueError(f"{key}: {shape[0]} rows x {shape[1]} cols but {count} values in data")
    try:
        mat = node.mat()
    except cv2.error as exc:
        reason = " ".join(str(exc).split())[-120:]
        raise ValueError(f"{key} is not an OpenCV matrix ({reason})") from None
    if mat is None:
        raise ValueError(f"{key} is not an OpenCV matrix (!!opencv-matrix)")
    return np.atleast_2d(np.asarray(mat, dtype=np.float64))
