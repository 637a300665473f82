"""The planar scene: photographs stuck on the world plane z = 0, its YAML file, its rendering.

A scene file (YAML) reads::

    camera: {width: 640, height: 480, px: 600.0, py: 600.0, u0: 320.0, v0: 240.0}
    background: 128               # optional: grey level where no photograph lies
    textures:                     # photographs lying face up on z = 0
      - image: photos/a.png       # relative to the scene file; colour or grey
        center: [0.30, 0.20]      # metres
        width: 0.40               # metres; the height follows the image's aspect ratio
        yaw_deg: 0                # optional: counter-clockwise about +z, seen from above
    acquisition: {height: 0.8}    # optional: settings of the image-base acquisition
    demo:                         # optional: start and goal poses wMc of the demonstration
      start: [0.26, 1.30, 0.8, 3.14159265, 0, 0]
      goal: [1.865, 1.30, 0.8, 3.14159265, 0, 0]

At yaw 0 a photograph's width runs along world +x and its first pixel row lies toward +y, so
that, seen from above, it reads as in its file. Poses are ``wMc`` (camera in world); the camera
looks along its +z axis. See docs/scene.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BeforeValidator, Field

from vmserv import _core
from vmserv.geometry.camera import Camera
from vmserv.geometry.poses import look_down_pose, pose_from_vector
from vmserv.schema import FiniteFloat, GreyLevel, Model, PositiveFloat, float_list, validate

__all__ = [
    "DEFAULT_SCENE",
    "DEMO_POSES",
    "Scene",
    "Texture",
    "default_scene_path",
    "load_grey_image",
    "resolve_scene_path",
]

#: The scene shipped with the package (``vmserv scene ... default``).
DEFAULT_SCENE = "default"

#: The names of the demonstration's poses in a scene file's ``demo`` block.
DEMO_POSES = ("start", "goal")


def default_scene_path() -> Path:
    """Path of the default scene's YAML file inside the installed package."""
    return Path(__file__).resolve().parents[1] / "data" / "scenes" / "default" / "scene.yaml"


def resolve_scene_path(scene: str | Path) -> Path:
    """``"default"`` -> the shipped default scene; anything else is a path to a scene file."""
    return default_scene_path() if str(scene) == DEFAULT_SCENE else Path(scene)


def load_grey_image(path: Path, what: str = "image") -> np.ndarray:
    """Read an image file as (H, W) uint8 grey (colour is converted to luminance).

    Raises
    ------
    FileNotFoundError
        When the file does not exist (the message names ``what`` and the path).
    ValueError
        When it exists but cannot be decoded as an image.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what}: file not found: {path}")
    data = np.fromfile(str(path), dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    if image is None:
        raise ValueError(f"{what}: cannot read {path} as an image")
    return np.ascontiguousarray(image)


# --------------------------------------------------------------------------- the file's schema


def _image_path(value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError(f"expected a file path, got {value!r}")
    return value


def _non_empty_list(value: Any) -> Any:
    if not isinstance(value, list) or not value:
        raise ValueError("expected a non-empty list of textures")
    return value


def _settings_mapping(value: Any) -> Any:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ValueError("expected a mapping of settings")
    return dict(value)


def _optional_block(value: Any) -> Any:
    if value is None or (isinstance(value, Mapping) and not value):
        return None
    if not isinstance(value, Mapping):
        raise ValueError("expected a mapping with 'start' and 'goal'")
    return value


class _TextureSpec(Model):
    image: Annotated[str, BeforeValidator(_image_path)]
    center: float_list(2)
    width: PositiveFloat
    yaw_deg: FiniteFloat = 0.0


class _DemoSpec(Model):
    start: float_list(6)
    goal: float_list(6)


class _SceneSpec(Model):
    """A scene file: pydantic checks the fields, :func:`vmserv.schema.validate` words the error."""

    camera: Camera
    textures: Annotated[list[_TextureSpec], BeforeValidator(_non_empty_list)]
    background: GreyLevel = 128
    acquisition: Annotated[dict[str, Any], BeforeValidator(_settings_mapping)] = {}
    demo: Annotated[_DemoSpec | None, BeforeValidator(_optional_block)] = None
    description: Annotated[str, Field(strict=True)] = ""


# --------------------------------------------------------------------------- the scene


@dataclass(frozen=True, eq=False)
class Texture:
    """A photograph lying face up on the plane z = 0.

    Attributes
    ----------
    image : (H, W) uint8
        The grey texture, row 0 being the file's first row.
    corners : (4, 3) float64
        Outer world corners (metres) of the image's top-left, top-right, bottom-right and
        bottom-left, on z = 0.
    """

    name: str
    image_path: Path
    center: tuple[float, float]
    width: float
    height: float
    yaw_deg: float
    image: np.ndarray
    corners: np.ndarray

    @property
    def texel_size(self) -> float:
        """Side of one texel on the plane (metres)."""
        return self.width / self.image.shape[1]

    @staticmethod
    def corners_of(
        center: tuple[float, float], width: float, height: float, yaw_deg: float
    ) -> np.ndarray:
        """(4, 3) outer world corners (top-left, top-right, bottom-right, bottom-left)."""
        local = np.array(
            [
                [-width / 2, height / 2],
                [width / 2, height / 2],
                [width / 2, -height / 2],
                [-width / 2, -height / 2],
            ]
        )
        a = math.radians(yaw_deg)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        xy = local @ rot.T + np.asarray(center, dtype=float)
        return np.column_stack([xy, np.zeros(4)])

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Boolean mask of the (N, 2) world points (x, y) that lie on this texture."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        a = math.radians(self.yaw_deg)
        d = xy - np.asarray(self.center)
        lx = d[:, 0] * math.cos(a) + d[:, 1] * math.sin(a)
        ly = -d[:, 0] * math.sin(a) + d[:, 1] * math.cos(a)
        return (np.abs(lx) <= self.width / 2) & (np.abs(ly) <= self.height / 2)


class Scene:
    """Photographs on the plane z = 0, a camera, and optional acquisition and demo settings.

    Use :meth:`Scene.load` for a scene file, or build one from textures (for tests).
    """

    def __init__(
        self,
        camera: _core.CameraIntrinsics,
        textures: list[Texture],
        background: int = 128,
        acquisition: dict[str, Any] | None = None,
        demo: dict[str, np.ndarray] | None = None,
        path: Path | None = None,
        description: str = "",
    ) -> None:
        if not 0 <= int(background) <= 255:
            raise ValueError(f"background: expected a grey level in [0, 255], got {background!r}")
        self.camera = camera
        self.textures = list(textures)
        self.background = int(background)
        self.acquisition = dict(acquisition or {})
        self.demo = dict(demo or {})
        self.path = path
        self.description = description
        self._renderer = _core.SceneRenderer()
        self._renderer.set_background(self.background)
        for t in self.textures:
            self._renderer.add_texture(t.image, t.corners)

    # ----------------------------------------------------------------- loading

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        """Read a scene file (``"default"`` for the shipped scene).

        Raises
        ------
        FileNotFoundError
            The scene file or a texture image does not exist (the path is named).
        ValueError
            A field is missing, unknown or ill-typed, or an image cannot be decoded.
        """
        import yaml

        path = resolve_scene_path(path)
        if not path.is_file():
            raise FileNotFoundError(f"scene file not found: {path}")
        try:
            spec = yaml.safe_load(path.read_text(encoding="utf-8"))
        except yaml.YAMLError as exc:
            raise ValueError(f"{path}: not valid YAML: {exc}") from None
        try:
            return cls.from_dict(spec, base_dir=path.parent, path=path)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    @classmethod
    def default(cls) -> Scene:
        """The scene shipped with the package."""
        return cls.load(default_scene_path())

    @classmethod
    def from_dict(cls, spec: Any, base_dir: str | Path = ".", path: Path | None = None) -> Scene:
        """Build a scene from the parsed YAML mapping; image paths are relative to ``base_dir``."""
        if not isinstance(spec, Mapping):
            raise ValueError("expected a mapping with 'camera' and 'textures' at the top level")
        v = validate(_SceneSpec, spec, "scene", prefixed=False)
        base_dir = Path(base_dir)
        textures = [cls._texture_from(e, i, base_dir) for i, e in enumerate(v.textures)]
        if v.acquisition:
            from vmserv.sim.acquisition import AcquisitionSettings

            AcquisitionSettings.from_dict(v.acquisition)  # validates the field names and values
        demo = {}
        if v.demo is not None:
            demo = {k: pose_from_vector(getattr(v.demo, k)) for k in DEMO_POSES}
        camera = v.camera.to_intrinsics()
        return cls(camera, textures, v.background, dict(v.acquisition), demo, path, v.description)

    @staticmethod
    def _texture_from(entry: _TextureSpec, index: int, base_dir: Path) -> Texture:
        where = f"textures[{index}]"
        image_path = (base_dir / entry.image).resolve()
        image = load_grey_image(image_path, f"{where}.image")
        if image.shape[0] < 2 or image.shape[1] < 2:
            raise ValueError(f"{where}.image: {image_path} is too small ({image.shape})")
        height = entry.width * image.shape[0] / image.shape[1]
        center = (entry.center[0], entry.center[1])
        return Texture(
            name=Path(entry.image).stem,
            image_path=image_path,
            center=center,
            width=entry.width,
            height=height,
            yaw_deg=entry.yaw_deg,
            image=image,
            corners=Texture.corners_of(center, entry.width, height, entry.yaw_deg),
        )

    # ----------------------------------------------------------------- geometry and rendering

    def render(self, wMc: np.ndarray, camera: _core.CameraIntrinsics | None = None) -> np.ndarray:
        """The grey view from a camera at pose ``wMc``.

        Parameters
        ----------
        wMc : (4, 4) array_like
            Camera pose in the world frame (rigid).
        camera : CameraIntrinsics, optional
            Defaults to the scene's camera.

        Returns
        -------
        (H, W) uint8, C-contiguous.
        """
        return self._renderer.render(np.asarray(wMc, dtype=float), camera or self.camera)

    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of all textures on the plane (metres)."""
        pts = np.vstack([t.corners[:, :2] for t in self.textures])
        xmin, ymin = pts.min(axis=0)
        xmax, ymax = pts.max(axis=0)
        return float(xmin), float(ymin), float(xmax), float(ymax)

    def footprint(
        self,
        wMc: np.ndarray,
        camera: _core.CameraIntrinsics | None = None,
        grid: tuple[int, int] = (32, 24),
    ) -> np.ndarray:
        """World points (x, y) where rays through a grid of pixels meet z = 0.

        Returns
        -------
        (N, 2) float64; rays that do not meet the plane in front of the camera are left out.
        """
        cam = camera or self.camera
        M = np.asarray(wMc, dtype=float)
        u = (np.arange(grid[0]) + 0.5) * cam.width / grid[0] - 0.5
        v = (np.arange(grid[1]) + 0.5) * cam.height / grid[1] - 0.5
        uu, vv = np.meshgrid(u, v)
        rays_c = np.column_stack(
            [(uu.ravel() - cam.u0) / cam.px, (vv.ravel() - cam.v0) / cam.py, np.ones(uu.size)]
        )
        rays_w = rays_c @ M[:3, :3].T
        origin = M[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = -origin[2] / rays_w[:, 2]
        ok = np.isfinite(lam) & (lam > 0)
        return origin[:2] + lam[ok, None] * rays_w[ok, :2]

    def coverage(
        self,
        wMc: np.ndarray,
        camera: _core.CameraIntrinsics | None = None,
        grid: tuple[int, int] = (32, 24),
    ) -> float:
        """Fraction of the view (sampled on a pixel grid) that sees a texture, in [0, 1]."""
        pts = self.footprint(wMc, camera, grid)
        if pts.size == 0:
            return 0.0
        on = np.zeros(len(pts), dtype=bool)
        for t in self.textures:
            on |= t.contains(pts)
        return float(on.sum()) / (grid[0] * grid[1])

    def visible_textures(self, wMc: np.ndarray, min_fraction: float = 0.01) -> list[int]:
        """Indices of the textures covering at least ``min_fraction`` of the view."""
        pts = self.footprint(wMc)
        n = 32 * 24
        return [i for i, t in enumerate(self.textures) if t.contains(pts).sum() >= min_fraction * n]

    def top_view_camera(
        self, metres_per_pixel: float = 0.004, margin: float = 0.1
    ) -> tuple[np.ndarray, _core.CameraIntrinsics]:
        """A camera high above the scene that sees the whole plane without perspective.

        A camera looking straight down at a plane parallel to its image sees it as a scaled copy,
        so the view of this camera is an orthographic top view (+x right, +y up).

        Returns
        -------
        wMc : (4, 4) float64
        camera : CameraIntrinsics
            Sized so that the textures' bounds plus ``margin`` (metres) fit, at
            ``metres_per_pixel`` on the plane.
        """
        if not metres_per_pixel > 0:
            raise ValueError(
                f"metres_per_pixel: expected a positive number, got {metres_per_pixel}"
            )
        xmin, ymin, xmax, ymax = self.bounds()
        xmin, ymin, xmax, ymax = xmin - margin, ymin - margin, xmax + margin, ymax + margin
        w = int(math.ceil((xmax - xmin) / metres_per_pixel))
        h = int(math.ceil((ymax - ymin) / metres_per_pixel))
        height = 10.0
        f = height / metres_per_pixel
        cam = _core.CameraIntrinsics(f, f, (w - 1) / 2.0, (h - 1) / 2.0, w, h)
        cx = xmin + (w - 1) / 2.0 * metres_per_pixel
        cy = ymax - (h - 1) / 2.0 * metres_per_pixel
        return look_down_pose(cx, cy, height), cam

    def top_view(self, metres_per_pixel: float = 0.004, margin: float = 0.1) -> np.ndarray:
        """Orthographic grey picture of the whole plane seen from above (+y up), (H, W) uint8.

        See :meth:`top_view_camera` for its geometry.
        """
        wMc, cam = self.top_view_camera(metres_per_pixel, margin)
        return self.render(wMc, cam)

    def __repr__(self) -> str:
        bounds = tuple(round(b, 3) for b in self.bounds())
        where = str(self.path) if self.path else None
        return f"Scene({len(self.textures)} textures, bounds={bounds}, path={where!r})"
