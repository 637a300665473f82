"""The images a memory build reads: those its source keeps, with the source's calibration, each
decoded and undistorted as the memory sees it (:func:`open_build_source`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.geometry.calibration import Calibration, load_calibration
from vmserv.geometry.camera import Camera, as_camera
from vmserv.memory.bag_source import bag_camera_info, default_camera_info_topic
from vmserv.memory.build_settings import BuildSettings
from vmserv.memory.image_sources import IMAGE_SUFFIXES, ImageSource, SourceImage

__all__ = ["BuildSource", "open_build_source"]


class _Decoder:
    """An image of the source as the memory sees it: decoded, of the calibration's size, and
    undistorted to the pinhole camera (ValueError with the reason)."""

    def __init__(self, undistort: Any, raw_camera: dict) -> None:
        self.undistort, self.raw_camera = undistort, raw_camera

    def __call__(self, item: SourceImage, data: bytes) -> np.ndarray:
        return self.undistort.image(item.decode(data, self.raw_camera), item.path)


@dataclass
class BuildSource:
    """What a build reads from its source.

    Attributes
    ----------
    path, folder : Path
        The source, and the folder of its images.
    files : list of SourceImage
        The images kept, in order.
    rejected : list of (str, str)
        (path, reason) of the entries not kept (not files, or frames that could not be read).
    calibration : Calibration
        The source's calibration.
    camera : dict
        The memory's camera: the calibration's pinhole camera (``Camera.to_dict``).
    decode : callable
        ``decode(item, data) -> (H, W) uint8``: an image decoded and undistorted.
    """

    path: Path
    folder: Path
    files: list[SourceImage]
    calibration: Calibration
    camera: dict
    decode: _Decoder
    rejected: list[tuple[str, str]] = field(default_factory=list)


def open_build_source(source: str | Path, settings: BuildSettings) -> BuildSource:
    """The images of ``source`` a build with ``settings`` keeps (ValueError when none is, naming
    the source)."""
    path = Path(source)
    src = ImageSource(path, settings.topic)
    calibration = _calibration(settings.camera, src, settings.camera_info_topic)
    what = _calibration_name(settings.camera, src, settings.camera_info_topic)
    undistort = calibration.undistorter(what=what)
    failures: list[tuple[str, str]] = []
    files = src.images(
        undistort, every=settings.every, keyframe_overlap=settings.keyframe_overlap,
        failures=failures,
    )  # fmt: skip
    rejected = list(src.rejected) + failures
    if not files and src.kind == "video":
        raise ValueError(
            f"memory build: no frame of {path} kept (none has enough corners to track)"
        )
    if not files:
        others = f"; {len(rejected)} entries are not files" if rejected else ""
        raise ValueError(
            f"memory build: no image file in {src.folder} (looked for {', '.join(IMAGE_SUFFIXES)}"
            f"{others})"
        )
    decode = _Decoder(undistort, calibration.camera.to_dict())
    camera = calibration.pinhole().to_dict()
    return BuildSource(path, src.folder, files, calibration, camera, decode, rejected)


def _camera_info_topic(src: ImageSource, camera_info_topic: str | None) -> str:
    return camera_info_topic or default_camera_info_topic(src.topic or "")


def _calibration(camera: Any, src: ImageSource, camera_info_topic: str | None) -> Calibration:
    """The calibration of a build: given (a record or a file), a bag's camera_info, or
    SOURCE/camera.json."""
    if camera_info_topic is not None and src.kind != "bag":
        raise ValueError("memory build: a camera_info topic is for a ROS bag")
    if isinstance(camera, Calibration):
        return camera
    if isinstance(camera, (str, Path)):
        return load_calibration(camera)
    if camera is not None:
        return Calibration.pinhole_camera(as_camera(camera))
    if src.kind == "bag":
        return bag_camera_info(src.path, _camera_info_topic(src, camera_info_topic))
    if src.kind == "video":
        raise ValueError(
            f"memory build: a video ({src.path}) needs its camera: give a calibration file "
            "(camera.json, a ViSP camera XML or an OpenCV YAML/XML)"
        )
    cam_file = src.path / "camera.json"
    if not cam_file.exists():
        cam_file = src.folder / "camera.json"
    return Calibration.pinhole_camera(Camera.load(cam_file))


def _calibration_name(camera: Any, src: ImageSource, camera_info_topic: str | None) -> str:
    if isinstance(camera, (str, Path)):
        return str(camera)
    if camera is None and src.kind == "bag":
        return f"bag {src.path} {_camera_info_topic(src, camera_info_topic)}"
    return "the memory's calibration" if camera is not None else f"{src.path}/camera.json"
