"""A real camera's calibration, read from the usual files; the calibration itself (its model,
the undistortion) is :mod:`vmserv.geometry.calibration_model`'s, re-exported here.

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
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.geometry.calibration_model import DISTORTION_LENGTHS, Calibration, Undistorter
from vmserv.geometry.camera import Camera
from vmserv.schema import validate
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
