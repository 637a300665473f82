"""Camera intrinsics as a validated record: the mapping of ``camera.json``, scene files, memories.

A camera is ``{"px", "py", "u0", "v0", "width", "height"}``: focal lengths in pixels (finite,
positive), the principal point in pixels (finite), the image size in pixels (positive integers).
:class:`Camera` reads it from a mapping or a JSON file with checks that name the field, writes it
back, and converts to and from the core's ``vmserv.CameraIntrinsics`` (ViSP's
``vpCameraParameters`` without distortion). It is a pydantic model (see :mod:`vmserv.schema`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import model_validator

from vmserv import _core
from vmserv.schema import FiniteFloat, Model, PositiveFloat, PositiveInt, validate

__all__ = ["CAMERA_FIELDS", "MAX_IMAGE_PIXELS", "Camera", "as_camera", "check_image_size"]

#: The fields of a camera mapping, in the order of ``camera.json``.
CAMERA_FIELDS = ("px", "py", "u0", "v0", "width", "height")

#: The largest image (width x height) a camera or a rendering may have: 100 megapixels, 100 MB
#: of grey levels. Larger sizes are refused before anything is allocated.
MAX_IMAGE_PIXELS = 100_000_000


def check_image_size(width: int, height: int, what: str) -> None:
    """``ValueError`` naming ``what`` when a width x height image exceeds MAX_IMAGE_PIXELS."""
    if width * height > MAX_IMAGE_PIXELS:
        raise ValueError(
            f"{what}: an image of {width}x{height} pixels ({width * height:.3g}) is larger "
            f"than the {MAX_IMAGE_PIXELS:.0e} pixels vmserv allocates"
        )


class Camera(Model):
    """Pinhole intrinsics, in pixels: ``K = [[px, 0, u0], [0, py, v0], [0, 0, 1]]``."""

    px: PositiveFloat
    py: PositiveFloat
    u0: FiniteFloat
    v0: FiniteFloat
    width: PositiveInt
    height: PositiveInt

    @model_validator(mode="after")
    def _not_too_large(self) -> Camera:
        check_image_size(self.width, self.height, "width x height")
        return self

    @classmethod
    def from_dict(cls, values: Any, where: str = "camera") -> Camera:
        """A camera from a mapping; ``ValueError`` naming the field (``camera.px: ...``)."""
        return validate(cls, values, where, mapping_hint=f"with {', '.join(CAMERA_FIELDS)}")

    def to_dict(self) -> dict[str, float | int]:
        """``{"px", "py", "u0", "v0", "width", "height"}`` (floats and ints)."""
        return {k: getattr(self, k) for k in CAMERA_FIELDS}

    @classmethod
    def load(cls, path: str | Path) -> Camera:
        """Read a ``camera.json`` file (or the ``camera.json`` in a folder).

        Raises
        ------
        FileNotFoundError
            Naming the path, when there is no such file.
        ValueError
            Naming the path and the field, when the file is not valid JSON or a field is
            missing, unknown or out of range.
        """
        path = Path(path)
        if path.is_dir():
            path = path / "camera.json"
        if not path.is_file():
            raise FileNotFoundError(f"camera intrinsics file not found: {path}")
        try:
            values = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"camera intrinsics {path}: not valid JSON ({exc})") from None
        except RecursionError:
            raise ValueError(
                f"camera intrinsics {path}: not valid JSON (nested too deeply)"
            ) from None
        try:
            return cls.from_dict(values)
        except ValueError as exc:
            raise ValueError(f"camera intrinsics {path}: {exc}") from None

    def save(self, path: str | Path) -> Path:
        """Write the camera as JSON to ``path`` (a ``.json`` file, or a folder's camera.json)."""
        path = Path(path)
        if path.is_dir():
            path = path / "camera.json"
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")
        return path

    @classmethod
    def from_intrinsics(cls, camera: _core.CameraIntrinsics) -> Camera:
        """The record of the core's intrinsics."""
        return cls.from_dict({k: getattr(camera, k) for k in CAMERA_FIELDS})

    def to_intrinsics(self) -> _core.CameraIntrinsics:
        """The core's ``vmserv.CameraIntrinsics`` of this camera."""
        return _core.CameraIntrinsics(
            px=self.px, py=self.py, u0=self.u0, v0=self.v0, width=self.width, height=self.height
        )


def as_camera(camera: Camera | _core.CameraIntrinsics | Mapping[str, Any]) -> Camera:
    """A :class:`Camera` from a camera, the core's intrinsics or a mapping (validated)."""
    if isinstance(camera, Camera):
        return camera
    if isinstance(camera, _core.CameraIntrinsics):
        return Camera.from_intrinsics(camera)
    return Camera.from_dict(camera)
