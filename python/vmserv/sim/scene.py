"""The scene: photographs on the plane z = 0 or anywhere in space, its YAML file, its rendering.

A scene file (YAML) reads::

    camera: {width: 640, height: 480, px: 600.0, py: 600.0, u0: 320.0, v0: 240.0}
    background: 128               # optional: grey level where no photograph lies
    textures:                     # photographs lying face up on z = 0
      - image: photos/a.png       # relative to the scene file; colour or grey
        center: [0.30, 0.20]      # metres
        width: 0.40               # metres; the height follows the image's aspect ratio
        yaw_deg: 0                # optional: counter-clockwise about +z, seen from above
      - image: photos/b.png       # or anywhere: its pose wMt instead of center and yaw_deg
        pose: [0.5, 1.0, 0.5, 1.5707963267948966, 0, 0]   # [tx ty tz tux tuy tuz]
        width: 0.40
    acquisition: {height: 0.8}    # optional: settings of the image-base acquisition
    demo:                         # optional: start and goal poses wMc of the demonstration
      start: [0.26, 1.30, 0.8, 3.14159265, 0, 0]
      goal: [1.865, 1.30, 0.8, 3.14159265, 0, 0]

At yaw 0 a photograph's width runs along world +x and its first pixel row lies toward +y, so
that, seen from above, it reads as in its file. A texture at ``pose`` (wMt) is centred on its
frame's origin, its width along the frame's +x, its first row toward +y, seen from its +z side
(see vmserv.sim.texture_placement). Poses are ``wMc`` (camera in world); the camera looks along
its +z axis. See docs/scene.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BeforeValidator, Field, model_validator

from vmserv import _core
from vmserv.geometry.camera import Camera, check_image_size
from vmserv.geometry.poses import look_down_pose, pose_from_vector
from vmserv.schema import (
    FiniteFloat,
    GreyLevel,
    Model,
    check_number,
    float_list,
    validate,
)
from vmserv.sim.texture_placement import floor_corners, is_floor_pose, texture_corners
from vmserv.yaml_files import load_yaml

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


def shipped_scene_path(name: str) -> Path:
    """Path of the YAML file of the scene ``name`` shipped inside the installed package."""
    return Path(__file__).resolve().parents[1] / "data" / "scenes" / name / "scene.yaml"


def default_scene_path() -> Path:
    """Path of the default scene's YAML file inside the installed package."""
    return shipped_scene_path(DEFAULT_SCENE)


def resolve_scene_path(scene: str | Path) -> Path:
    """The name of a shipped scene (``"default"``, ``"room"``) -> its file, unless a file of
    that name exists; anything else is a path to a scene file."""
    text = str(scene)
    if text and "/" not in text and "." not in text and not Path(text).is_file():
        shipped = shipped_scene_path(text)
        if shipped.is_file():
            return shipped
    return Path(scene)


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


#: the widest texture a scene may hold [m]: far beyond a room, a view sees one magnified texel
MAX_TEXTURE_WIDTH_M = 1000.0
#: the narrowest [m]: below a micrometre no camera of the scene resolves it
MIN_TEXTURE_WIDTH_M = 1e-6
#: the largest coordinate of a position or pose in a scene file [m] (and its theta-u [rad]):
#: beyond it the renderer's corners and a camera's pose lose every digit of a texel
MAX_SCENE_COORDINATE = 1e5


def _texture_width(value: Any) -> float:
    return check_number(value, "", MIN_TEXTURE_WIDTH_M, MAX_TEXTURE_WIDTH_M)


class _TextureSpec(Model):
    """A texture on the floor (``center``, ``yaw_deg``) or anywhere (``pose``, wMt)."""

    image: Annotated[str, BeforeValidator(_image_path)]
    width: Annotated[float, BeforeValidator(_texture_width)]
    center: float_list(2, MAX_SCENE_COORDINATE) = (0.0, 0.0)
    yaw_deg: FiniteFloat = 0.0
    pose: float_list(6, MAX_SCENE_COORDINATE) = ()

    @model_validator(mode="after")
    def _one_placement(self) -> _TextureSpec:
        given = self.model_fields_set
        if "center" not in given and "pose" not in given:
            raise ValueError("missing 'center' (on the floor) or 'pose' (anywhere)")
        if "center" in given and "pose" in given:
            raise ValueError("give either 'center' (on the floor) or 'pose', not both")
        if "pose" in given and "yaw_deg" in given:
            raise ValueError("'yaw_deg' goes with 'center'; a pose holds its rotation")
        return self


class _DemoSpec(Model):
    start: float_list(6, MAX_SCENE_COORDINATE)
    goal: float_list(6, MAX_SCENE_COORDINATE)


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
    """A photograph lying face up on the plane z = 0, or anywhere at a pose wMt.

    Attributes
    ----------
    image : (H, W) uint8
        The grey texture, row 0 being the file's first row.
    corners : (4, 3) float64
        Outer world corners (metres) of the image's top-left, top-right, bottom-right and
        bottom-left.
    pose : (6,) float64 or None
        ``wMt`` as ``[tx, ty, tz, tux, tuy, tuz]`` when the texture was placed by ``pose``;
        None when it was placed on the floor by ``center`` and ``yaw_deg``. For a pose off the
        floor, ``center`` is (tx, ty) and ``yaw_deg`` is NaN.
    """

    name: str
    image_path: Path
    center: tuple[float, float]
    width: float
    height: float
    yaw_deg: float
    image: np.ndarray
    corners: np.ndarray
    pose: np.ndarray | None = None

    @property
    def on_floor(self) -> bool:
        """True when the texture lies on z = 0 facing +z."""
        return bool(np.isfinite(self.yaw_deg))

    @property
    def texel_size(self) -> float:
        """Side of one texel on the plane (metres)."""
        return self.width / self.image.shape[1]

    @staticmethod
    def corners_of(
        center: tuple[float, float], width: float, height: float, yaw_deg: float
    ) -> np.ndarray:
        """(4, 3) outer world corners (top-left, top-right, bottom-right, bottom-left)."""
        return floor_corners(center, width, height, math.radians(yaw_deg))

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Boolean mask of the (N, 2) world points (x, y) on z = 0 that lie on this texture
        (a floor texture only: ValueError otherwise)."""
        if not self.on_floor:
            raise ValueError(f"texture {self.name!r} is not on the floor z = 0")
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        a = math.radians(self.yaw_deg)
        d = xy - np.asarray(self.center)
        lx = d[:, 0] * math.cos(a) + d[:, 1] * math.sin(a)
        ly = -d[:, 0] * math.sin(a) + d[:, 1] * math.cos(a)
        return (np.abs(lx) <= self.width / 2) & (np.abs(ly) <= self.height / 2)


class Scene:
    """Photographs on the plane z = 0 or anywhere, a camera, and optional acquisition and demo
    settings. A scene whose photographs all lie on z = 0 facing +z is *planar*.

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
        # Renders planar scenes through SceneRenderer, bit for bit; others with a depth test.
        self._renderer = _core.Scene3dRenderer()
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
        path = resolve_scene_path(path)
        if not path.is_file():
            raise FileNotFoundError(f"scene file not found: {path}")
        from vmserv.sim.acquisition import MAX_LISTED_POSES

        # the listed poses bounded as they are read: a longer list is refused at once
        spec = load_yaml(path, list_limits={"acquisition.poses": MAX_LISTED_POSES})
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
        pose = np.array(entry.pose) if entry.pose else None
        if pose is None:
            center, yaw_deg = (entry.center[0], entry.center[1]), entry.yaw_deg
            corners = Texture.corners_of(center, entry.width, height, yaw_deg)
        else:
            center = (float(pose[0]), float(pose[1]))
            yaw_deg = math.degrees(pose[5]) if is_floor_pose(pose) else math.nan
            corners = texture_corners(pose, entry.width, height)
        return Texture(
            name=Path(entry.image).stem,
            image_path=image_path,
            center=center,
            width=entry.width,
            height=height,
            yaw_deg=yaw_deg,
            image=image,
            corners=corners,
            pose=pose,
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

    @property
    def is_planar(self) -> bool:
        """True when every photograph lies on z = 0 facing +z (rendered by SceneRenderer)."""
        return bool(self._renderer.is_planar)

    @property
    def ceiling_height(self) -> float | None:
        """The height of the ceiling when every photograph lies on one horizontal plane above the
        floor facing down (-z), seen from below; None otherwise."""
        c = np.stack([t.corners for t in self.textures])  # (n, 4, 3)
        z = float(c[0, 0, 2])
        if z <= 0.0 or not np.allclose(c[:, :, 2], z, rtol=0.0, atol=1e-9):
            return None
        # the seen side is +z of the texture's frame: -(TR - TL) x (BL - TL)
        facing = -np.cross(c[:, 1] - c[:, 0], c[:, 3] - c[:, 0])
        return z if bool(np.all(facing[:, 2] < 0.0)) else None

    def labels(
        self, wMc: np.ndarray, camera: _core.CameraIntrinsics | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The view from ``wMc`` and, per pixel, the index of the texture it shows.

        Returns
        -------
        image : (H, W) uint8
        labels : (H, W) int32, the texture's index in ``textures``, -1 where none is seen.
        """
        return self._renderer.render_labels(np.asarray(wMc, dtype=float), camera or self.camera)

    def _grid_labels(self, wMc: np.ndarray, camera, grid: tuple[int, int]) -> np.ndarray:
        # A camera whose pixel centres are the rays of the grid that footprint() samples.
        cam = camera or self.camera
        gw, gh = grid
        small = _core.CameraIntrinsics(
            cam.px * gw / cam.width,
            cam.py * gh / cam.height,
            (cam.u0 + 0.5) * gw / cam.width - 0.5,
            (cam.v0 + 0.5) * gh / cam.height - 0.5,
            gw,
            gh,
        )
        return self.labels(wMc, small)[1]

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
        (N, 2) float64; rays that do not meet the plane in front of the camera are left out, and
        so are all of them from a camera below the plane (a floor texture's back is not drawn).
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
        ok = np.isfinite(lam) & (lam > 0) & (origin[2] > 0)
        return origin[:2] + lam[ok, None] * rays_w[ok, :2]

    def coverage(
        self,
        wMc: np.ndarray,
        camera: _core.CameraIntrinsics | None = None,
        grid: tuple[int, int] = (32, 24),
    ) -> float:
        """Fraction of the view (sampled on a pixel grid) that sees a texture, in [0, 1].

        For a planar scene, from the rays' points on z = 0; otherwise from the renderer's
        labels (what the image shows, occlusions included).
        """
        if not self.is_planar:
            return float((self._grid_labels(wMc, camera, grid) >= 0).mean())
        pts = self.footprint(wMc, camera, grid)
        if pts.size == 0:
            return 0.0
        on = np.zeros(len(pts), dtype=bool)
        for t in self.textures:
            on |= t.contains(pts)
        return float(on.sum()) / (grid[0] * grid[1])

    def visible_textures(self, wMc: np.ndarray, min_fraction: float = 0.01) -> list[int]:
        """Indices of the textures covering at least ``min_fraction`` of the view."""
        if not self.is_planar:
            labels = self._grid_labels(wMc, None, (32, 24))
            counts = np.bincount(labels[labels >= 0], minlength=len(self.textures))
            return [i for i, n in enumerate(counts) if n >= min_fraction * labels.size]
        pts = self.footprint(wMc)
        n = 32 * 24
        return [i for i, t in enumerate(self.textures) if t.contains(pts).sum() >= min_fraction * n]

    def top_view_camera(
        self, metres_per_pixel: float = 0.004, margin: float = 0.1
    ) -> tuple[np.ndarray, _core.CameraIntrinsics]:
        """A camera high above the scene that sees the whole plane without perspective.

        A camera looking straight down at a plane parallel to its image sees it as a scaled copy,
        so the view of this camera is an orthographic top view (+x right, +y up). For a ceiling
        scene (:attr:`ceiling_height`) the camera is as far below the ceiling, looking straight
        up: the view from below (+x right, +y down), the photographs reading as in their files.

        Returns
        -------
        wMc : (4, 4) float64
        camera : CameraIntrinsics
            Sized so that the textures' bounds plus ``margin`` (metres) fit, at
            ``metres_per_pixel`` on the plane.
        """
        check_number(metres_per_pixel, "metres_per_pixel", 0.0, above=True)
        check_number(margin, "margin", 0.0)
        xmin, ymin, xmax, ymax = self.bounds()
        xmin, ymin, xmax, ymax = xmin - margin, ymin - margin, xmax + margin, ymax + margin
        w = max(1, int(math.ceil((xmax - xmin) / metres_per_pixel)))
        h = max(1, int(math.ceil((ymax - ymin) / metres_per_pixel)))
        check_image_size(w, h, "top view")
        height = 10.0
        f = height / metres_per_pixel
        cam = _core.CameraIntrinsics(f, f, (w - 1) / 2.0, (h - 1) / 2.0, w, h)
        cx = xmin + (w - 1) / 2.0 * metres_per_pixel
        ceiling = self.ceiling_height
        if ceiling is not None:
            wMc = np.eye(4)
            wMc[:3, 3] = cx, ymin + (h - 1) / 2.0 * metres_per_pixel, ceiling - height
            return wMc, cam
        cy = ymax - (h - 1) / 2.0 * metres_per_pixel
        return look_down_pose(cx, cy, height), cam

    def top_view(self, metres_per_pixel: float = 0.004, margin: float = 0.1) -> np.ndarray:
        """Orthographic grey picture of the whole plane seen from above (+y up), or of a ceiling
        seen from below (+y down), (H, W) uint8.

        See :meth:`top_view_camera` for its geometry.
        """
        wMc, cam = self.top_view_camera(metres_per_pixel, margin)
        return self.render(wMc, cam)

    def __repr__(self) -> str:
        bounds = tuple(round(b, 3) for b in self.bounds())
        where = str(self.path) if self.path else None
        return f"Scene({len(self.textures)} textures, bounds={bounds}, path={where!r})"
