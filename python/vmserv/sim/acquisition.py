"""Image-base acquisition: views of a scene on a lawn-mower grid of camera poses, or at poses
listed explicitly.

The base is written to a folder::

    DIR/images/0000.png ...   grey views, numbered in acquisition order
    DIR/camera.json           {"px", "py", "u0", "v0", "width", "height"}: what the memory reads
    DIR/poses.json            {"0000.png": [tx, ty, tz, tux, tuy, tuz], ...}: ground-truth wMc,
                              for evaluation only (the method never reads it)
    DIR/acquisition.json      the settings, the scene, and each view's grid cell and coverage

Poses are drawn on a grid over the textures' bounds, row by row from low y to high y, in a
serpentine order (left to right, then right to left), so that consecutive views along a row
overlap. Each pose is jittered in position, height, yaw and tilt by a seeded generator; poses
whose view sees less than ``min_coverage`` of texture are skipped. A scene may instead list its
base views explicitly (``acquisition: {poses: [[tx, ty, tz, tux, tuy, tuz], ...]}``, wMc): they
are taken in that order, none skipped, and the grid settings do not apply.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import BeforeValidator, model_validator

from vmserv.geometry.camera import Camera
from vmserv.geometry.poses import look_down_pose, pose_from_vector, vector_from_pose
from vmserv.progress import track
from vmserv.schema import Settings, integer_in, number_in, validate

_log = logging.getLogger(__name__)

__all__ = [
    "AcquisitionResult",
    "AcquisitionSettings",
    "PlannedView",
    "acquire",
    "load_poses",
    "plan_views",
]


def _pose_list(poses: Any) -> tuple[tuple[float, ...], ...]:
    """``poses`` as a tuple of 6-tuples of finite floats; ValueError naming the entry
    (``[i]: ...``, which the field's name prefixes)."""
    if not isinstance(poses, (list, tuple)):
        raise ValueError(f"expected a list of 6-vectors, got {poses!r:.80}")
    if len(poses) > MAX_LISTED_POSES:
        raise ValueError(f"{len(poses)} poses listed (at most {MAX_LISTED_POSES}): split the base")
    out = []
    for i, p in enumerate(poses):
        where = f"[{i}]"
        if not isinstance(p, (list, tuple, np.ndarray)) or len(p) != 6:
            raise ValueError(f"{where}: expected 6 numbers [tx, ty, tz, tux, tuy, tuz], got {p!r}")
        if any(isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) for v in p):
            raise ValueError(f"{where}: expected numbers, got {p!r}")
        if not all(math.isfinite(v) for v in p):
            raise ValueError(f"{where}: values must be finite, got {p!r}")
        if any(abs(v) > MAX_COORDINATE for v in p):
            raise ValueError(f"{where}: values must lie within +-{MAX_COORDINATE:g}, got {p!r}")
        out.append(tuple(float(v) for v in p))
    return tuple(out)


#: the largest length or coordinate of the settings [m] (a scene file's bound, as
#: vmserv.sim.scene.MAX_SCENE_COORDINATE)
MAX_COORDINATE = 1e5
_Length = number_in(0.0, MAX_COORDINATE, above=True)
_Spread = number_in(0.0, MAX_COORDINATE)
_Angle = number_in(0.0)


class AcquisitionSettings(Settings):
    """How the image base is taken (lengths in metres, angles in degrees).

    Attributes
    ----------
    height : camera height above the plane.
    spacing : distance between neighbouring grid poses, along x and along y.
    margin : the grid covers the textures' bounds grown by this on every side.
    position_jitter : uniform noise on x and y, in [-position_jitter, position_jitter].
    height_jitter : uniform noise on the height.
    yaw_deg : yaw of every view about world +z (0: image rows along world x).
    yaw_jitter_deg : uniform noise on the yaw.
    tilt_jitter_deg : uniform noise on the tilt about the camera's x and y axes.
    min_coverage : views seeing less than this fraction of texture are skipped.
    seed : seed of the jitter; the same scene, settings and seed give the same base.
    poses : the base views listed explicitly, each ``(tx, ty, tz, tux, tuy, tuz)`` (wMc,
        metres and theta-u radians); when given, they replace the grid.
    """

    where: ClassVar[str] = "acquisition"
    height: _Length = 0.8
    spacing: _Length = 0.2
    margin: number_in(-MAX_COORDINATE, MAX_COORDINATE) = 0.0
    position_jitter: _Spread = 0.02
    height_jitter: _Spread = 0.03
    yaw_deg: number_in() = 0.0
    yaw_jitter_deg: _Angle = 10.0
    tilt_jitter_deg: _Angle = 5.0
    min_coverage: number_in(0.0, 1.0) = 0.15
    seed: integer_in(0) = 0
    poses: Annotated[tuple[tuple[float, ...], ...], BeforeValidator(_pose_list)] = ()

    @model_validator(mode="after")
    def _jitter_below_height(self) -> AcquisitionSettings:
        if self.height_jitter >= self.height:
            raise ValueError(".height_jitter: must be smaller than the height")
        return self

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> AcquisitionSettings:
        """Settings from a mapping (a scene file's ``acquisition`` block); unknown keys fail."""
        if isinstance(values, Mapping) and values.get("poses", None) in ([], ()):
            raise ValueError(
                "acquisition.poses: an empty list (list the poses, or drop the field for the grid)"
            )
        return validate(cls, values, cls.where)

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain values (poses as lists), as JSON writes them."""
        d = dict(self)
        d["poses"] = [list(p) for p in self.poses]
        return d


@dataclass(frozen=True)
class PlannedView:
    """One pose of the grid: its cell (row from low y, column from low x), wMc (4, 4), the
    fraction of its view on texture, and whether it is kept."""

    row: int
    col: int
    wMc: np.ndarray
    coverage: float
    kept: bool


@dataclass
class AcquisitionResult:
    """What :func:`acquire` wrote: image names in order, their ground-truth poses (4, 4)."""

    out_dir: Path
    images: list[str]
    poses: dict[str, np.ndarray]
    views: list[PlannedView]
    skipped: int


#: The most poses an acquisition plans on the grid (1681 views take about 26 s): a finer
#: spacing is refused before anything is allocated or rendered.
MAX_VIEWS = 100_000
#: The most poses a scene file lists (``acquisition.poses``; about 2.5 minutes of rendering).
#: A scene file is read with this bound on the list (``vmserv.yaml_files``'s ``list_limits``),
#: so that a longer list is refused at its first pose too many: read whole, the 100 001 poses
#: of a 4 MB file took 11-21 s of YAML parsing before the count could be checked.
MAX_LISTED_POSES = 10_000


def _grid_count(lo: float, hi: float, spacing: float) -> float:
    """Grid centres covering [lo, hi] at most ``spacing`` apart (a float: it may be huge)."""
    return max(1.0, math.floor((hi - lo) / spacing + 1e-9) + 1.0)


def _grid_axis(lo: float, hi: float, spacing: float) -> np.ndarray:
    """Evenly spaced centres covering [lo, hi], at most ``spacing`` apart, centred on the range."""
    n = int(_grid_count(lo, hi, spacing))
    return (lo + hi) / 2.0 + (np.arange(n) - (n - 1) / 2.0) * spacing


def plan_views(scene: Any, settings: AcquisitionSettings | None = None) -> list[PlannedView]:
    """Every grid pose in acquisition (serpentine) order, kept or not.

    The jitter of each cell is drawn in row-major cell order from one generator seeded with
    ``settings.seed``, so a pose does not depend on which other poses are skipped. Poses listed
    in ``settings.poses`` replace the grid: all kept, in their order (row = index, col = 0).
    """
    s = settings or AcquisitionSettings()
    if s.poses:
        explicit = [pose_from_vector(p) for p in s.poses]
        return [PlannedView(i, 0, M, scene.coverage(M), True) for i, M in enumerate(explicit)]
    xmin, ymin, xmax, ymax = scene.bounds()
    count = _grid_count(xmin - s.margin, xmax + s.margin, s.spacing) * _grid_count(
        ymin - s.margin, ymax + s.margin, s.spacing
    )
    if count > MAX_VIEWS:
        raise ValueError(
            f"acquisition.spacing: {s.spacing} m asks for {count:.3g} grid poses over the "
            f"scene (at most {MAX_VIEWS}): increase the spacing"
        )
    xs = _grid_axis(xmin - s.margin, xmax + s.margin, s.spacing)
    ys = _grid_axis(ymin - s.margin, ymax + s.margin, s.spacing)
    rng = np.random.default_rng(s.seed)
    noise = rng.uniform(-1.0, 1.0, size=(len(ys), len(xs), 6))
    views = []
    for r, y in enumerate(ys):
        cols = range(len(xs)) if r % 2 == 0 else range(len(xs) - 1, -1, -1)
        for c in cols:
            n = noise[r, c]
            wMc = look_down_pose(
                float(xs[c] + s.position_jitter * n[0]),
                float(y + s.position_jitter * n[1]),
                s.height + s.height_jitter * n[2],
                yaw=math.radians(s.yaw_deg + s.yaw_jitter_deg * n[3]),
                tilt=(
                    math.radians(s.tilt_jitter_deg * n[4]),
                    math.radians(s.tilt_jitter_deg * n[5]),
                ),
            )
            cov = scene.coverage(wMc)
            views.append(PlannedView(r, c, wMc, cov, cov >= s.min_coverage))
    return views


def load_poses(path: str | Path) -> dict[str, np.ndarray]:
    """Read a poses.json file (or the one in a base directory): image name -> wMc (4, 4)."""
    path = Path(path)
    if path.is_dir():
        path = path / "poses.json"
    if not path.is_file():
        raise FileNotFoundError(f"poses file not found: {path}")
    d = json.loads(path.read_text(encoding="utf-8"))
    return {name: pose_from_vector(v) for name, v in d.items()}


def acquire(
    scene: Any,
    out_dir: str | Path,
    settings: AcquisitionSettings | None = None,
    overwrite: bool = False,
    progress: bool = True,
) -> AcquisitionResult:
    """Render the image base of ``scene`` into ``out_dir`` (see the module description).

    Parameters
    ----------
    scene : vmserv.sim.scene.Scene
    out_dir : directory to write; created if needed.
    settings : defaults to the scene's ``acquisition`` block, else AcquisitionSettings().
    overwrite : replace the PNG files of an existing base in ``out_dir/images``.
    progress : report the progress while rendering (see vmserv.progress).

    Raises
    ------
    ValueError
        When ``out_dir/images`` already holds PNG files and ``overwrite`` is false, or when no
        pose sees enough texture.
    """
    import cv2

    s = settings or AcquisitionSettings.from_dict(getattr(scene, "acquisition", {}) or {})
    out = Path(out_dir)
    img_dir = out / "images"
    old = sorted(img_dir.glob("*.png")) if img_dir.is_dir() else []
    if old and not overwrite:
        raise ValueError(
            f"{img_dir} already holds {len(old)} images; use --force (overwrite=True) "
            "to replace them"
        )
    views = plan_views(scene, s)
    kept = [v for v in views if v.kept]
    if not kept:
        raise ValueError(
            f"no pose sees at least {s.min_coverage:.0%} of texture: check the "
            "scene's bounds, the height and min_coverage"
        )
    img_dir.mkdir(parents=True, exist_ok=True)
    for f in old:
        f.unlink()

    names: list[str] = []
    poses: dict[str, np.ndarray] = {}
    records = []
    for i, v in enumerate(track(kept, desc="acquire", unit="views", enabled=progress, logger=_log)):
        name = f"{i:04d}.png"
        image = scene.render(v.wMc)
        if not cv2.imwrite(str(img_dir / name), image):
            raise ValueError(f"cannot write {img_dir / name}")
        names.append(name)
        poses[name] = v.wMc
        records.append(
            {"image": name, "row": v.row, "col": v.col, "coverage": round(v.coverage, 4)}
        )

    Camera.from_intrinsics(scene.camera).save(out / "camera.json")
    (out / "poses.json").write_text(
        json.dumps({n: [float(x) for x in vector_from_pose(M)] for n, M in poses.items()}, indent=1)
        + "\n"
    )
    meta = {
        "scene": str(scene.path) if getattr(scene, "path", None) else None,
        "settings": s.to_dict(),
        "skipped": len(views) - len(kept),
        "views": records,
    }
    (out / "acquisition.json").write_text(json.dumps(meta, indent=1) + "\n")
    return AcquisitionResult(out, names, poses, views, len(views) - len(kept))
