"""Run conditions: the world as the robot finds it when it comes back, not as the memory saw it.

A conditions file (YAML) reads::

    conditions:
      lighting: {gain: 0.6, bias: 10, gamma: 1.4}  # each texel I -> 255 gain (I/255)^gamma + bias
      lighting_steps: 0          # optional: reached linearly over this many steps (0: at once)
      gradient: [0.0, 0.3, 0.0]  # optional: each texel at world point p times (1 + g.p), g per m
      noise_std: 2.0             # optional: Gaussian sensor noise (grey levels), new each frame
      removed: [3]               # optional: indices of the scene's textures gone at run time
      occluders:                 # optional: textured quads moving through the world
        - image: people/walker.png   # relative to the conditions file; or `grey: 40`
          width: 0.3                 # metres; the height from the image (or `height:`)
          from: [tx, ty, tz, tux, tuy, tuz]   # wMt at step 0 (the `pose` of 3D textures)
          to: [tx, ty, tz, tux, tuy, tuz]     # wMt at step `steps`, then back again, to and fro
          steps: 300
          frame: world               # optional: `start` or `goal`: in that camera's frame

The lighting clips to [0, 255], the gradient's factor to [0.2, 2]; both act on the textures'
texels (occluders included), never on the background. The conditions apply to what the robot's
camera sees while it runs (:class:`RunView`), never to an image base's acquisition: the scene
itself is not changed. ``frame: start`` and ``frame: goal`` are this module's addition: an
occluder given in the run's start (or goal) camera frame (z forward, x right, y down) crosses the
first (or last) views of any scene, which lets one preset serve every scene. The shipped presets
(:data:`PRESETS`) live in ``vmserv/data/conditions/``; see docs/conditions.md.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BeforeValidator, Field, model_validator

from vmserv import _core
from vmserv.geometry.poses import pose_from_vector
from vmserv.schema import (
    FiniteFloat,
    GreyLevel,
    Model,
    PositiveFloat,
    check_int,
    check_number,
    float_list,
    validate,
)
from vmserv.sim.scene import Scene, load_grey_image
from vmserv.yaml_files import load_yaml

__all__ = ["PRESETS", "Conditions", "Occluder", "RunView", "preset_path", "resolve_conditions"]

#: the shipped presets, files ``vmserv/data/conditions/<name>.yaml``
PRESETS = ("dark", "bright", "gradient", "noisy", "walker", "changed")
#: texels across a `grey` occluder (its rows follow its aspect)
GREY_QUAD_TEXELS = 256
#: the gradient's factor is clipped to this range
FALLOFF_RANGE = (0.2, 2.0)


def preset_path(name: str) -> Path:
    """The file of the shipped preset ``name``."""
    return Path(__file__).resolve().parents[1] / "data" / "conditions" / f"{name}.yaml"


def resolve_conditions(conditions: str | Path) -> Path:
    """A preset's name (``"dark"``) -> its file, unless a file of that name exists; anything
    else is a path to a conditions file."""
    text = str(conditions)
    if text in PRESETS and not Path(text).is_file():
        return preset_path(text)
    return Path(conditions)


# --------------------------------------------------------------------------- the file's schema


def _non_negative(value: Any) -> float:
    return check_number(value, "", 0.0)


def _non_negative_int(value: Any) -> int:
    return check_int(value, "", 0)


def _index_list(value: Any) -> tuple[int, ...]:
    if not isinstance(value, list):
        raise ValueError(f"expected a list of texture indices, got {value!r}")
    return tuple(check_int(v, f"[{i}]", 0) for i, v in enumerate(value))


def _list_of(what: str):
    def check(value: Any) -> Any:
        if not isinstance(value, list):
            raise ValueError(f"expected a list of {what}, got {value!r}")
        return value

    return BeforeValidator(check)


class _LightingSpec(Model):
    gain: Annotated[float, BeforeValidator(_non_negative)] = 1.0
    bias: FiniteFloat = 0.0
    gamma: PositiveFloat = 1.0


class _OccluderSpec(Model):
    image: Annotated[str, Field(strict=True, min_length=1)] | None = None
    grey: GreyLevel | None = None
    width: PositiveFloat
    height: PositiveFloat | None = None
    start: float_list(6) = Field(alias="from")
    end: float_list(6) = Field(alias="to")
    steps: Annotated[int, BeforeValidator(lambda v: check_int(v, "", 1))]
    frame: Literal["world", "start", "goal"] = "world"

    @model_validator(mode="after")
    def _one_look(self) -> _OccluderSpec:
        if (self.image is None) == (self.grey is None):
            raise ValueError("give either 'image' (a file) or 'grey' (a uniform quad)")
        if self.grey is not None and self.height is None:
            raise ValueError("a 'grey' occluder needs its 'height'")
        if self.image is not None and self.height is not None:
            raise ValueError("an 'image' occluder's height follows from its image: drop 'height'")
        return self


class _ConditionsSpec(Model):
    lighting: _LightingSpec = _LightingSpec()
    lighting_steps: Annotated[int, BeforeValidator(_non_negative_int)] = 0
    gradient: float_list(3) = (0.0, 0.0, 0.0)
    noise_std: Annotated[float, BeforeValidator(_non_negative)] = 0.0
    removed: Annotated[tuple[int, ...], BeforeValidator(_index_list)] = ()
    occluders: Annotated[list[_OccluderSpec], _list_of("occluders")] = []


class _FileSpec(Model):
    conditions: Annotated[_ConditionsSpec, BeforeValidator(lambda v: {} if v is None else v)]


# --------------------------------------------------------------------------- the model


@dataclass(frozen=True, eq=False)
class Occluder:
    """A quad moving to and fro between two poses wMt (or poses in the start or goal camera's
    frame)."""

    image: np.ndarray
    width: float
    height: float
    start: np.ndarray
    end: np.ndarray
    steps: int
    frame: str = "world"
    source: str = ""

    def pose_at(self, step: int) -> np.ndarray:
        """Its pose (4, 4) at ``step``: linear in translation and theta-u from ``start`` (step 0)
        to ``end`` (step ``steps``), then back (step ``2 steps``), and so on."""
        phase = step % (2 * self.steps)
        s = phase / self.steps if phase <= self.steps else 2.0 - phase / self.steps
        return pose_from_vector((1.0 - s) * self.start + s * self.end)

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "width": self.width,
            "height": self.height,
            "from": self.start.tolist(),
            "to": self.end.tolist(),
            "steps": self.steps,
            "frame": self.frame,
        }


@dataclass(frozen=True, eq=False)
class Conditions:
    """The run conditions of a conditions file or a preset (:meth:`load`); ``Conditions()`` is
    none (the world as the memory saw it)."""

    gain: float = 1.0
    bias: float = 0.0
    gamma: float = 1.0
    lighting_steps: int = 0
    gradient: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise_std: float = 0.0
    removed: tuple[int, ...] = ()
    occluders: tuple[Occluder, ...] = field(default_factory=tuple)
    name: str = "none"

    @classmethod
    def load(cls, conditions: str | Path) -> Conditions:
        """A preset by name (:data:`PRESETS`) or a conditions file.

        Raises
        ------
        FileNotFoundError
            The file or an occluder's image does not exist (the path is named).
        ValueError
            A field is missing, unknown, ill-typed or out of range (the message names it).
        """
        path = resolve_conditions(conditions)
        if not path.is_file():
            raise FileNotFoundError(
                f"conditions: file not found: {path} (or a preset: {', '.join(PRESETS)})"
            )
        spec = load_yaml(path)
        name = str(conditions) if str(conditions) in PRESETS else str(path)
        try:
            return cls.from_dict(spec, base_dir=path.parent, name=name)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    @classmethod
    def from_dict(cls, spec: Any, base_dir: str | Path = ".", name: str = "") -> Conditions:
        """From the parsed YAML mapping (``{"conditions": {...}}``); image paths are relative to
        ``base_dir``."""
        if not isinstance(spec, Mapping):
            raise ValueError("expected a mapping with 'conditions' at the top level")
        v = validate(_FileSpec, spec, "conditions", prefixed=False).conditions
        occluders = tuple(
            cls._occluder_from(o, i, Path(base_dir)) for i, o in enumerate(v.occluders)
        )
        return cls(
            gain=v.lighting.gain,
            bias=v.lighting.bias,
            gamma=v.lighting.gamma,
            lighting_steps=v.lighting_steps,
            gradient=tuple(v.gradient),
            noise_std=v.noise_std,
            removed=tuple(v.removed),
            occluders=occluders,
            name=name,
        )

    @staticmethod
    def _occluder_from(o: _OccluderSpec, index: int, base_dir: Path) -> Occluder:
        where = f"conditions.occluders[{index}]"
        if o.image is not None:
            path = (base_dir / o.image).resolve()
            image = load_grey_image(path, f"{where}.image")
            if image.shape[0] < 2 or image.shape[1] < 2:
                raise ValueError(f"{where}.image: {path} is too small ({image.shape})")
            height = o.width * image.shape[0] / image.shape[1]
            source = o.image
        else:
            height = float(o.height)
            # fine texels: the renderer antialiases a quad's edge over one texel
            cols = GREY_QUAD_TEXELS
            rows = max(2, min(4 * cols, round(cols * height / o.width)))
            image = np.full((rows, cols), o.grey, dtype=np.uint8)
            source = f"grey {o.grey}"
        return Occluder(
            image=image,
            width=o.width,
            height=height,
            start=np.array(o.start, dtype=float),
            end=np.array(o.end, dtype=float),
            steps=o.steps,
            frame=o.frame,
            source=source,
        )

    @property
    def is_none(self) -> bool:
        """True when nothing differs from the memory's world."""
        return (
            (self.gain, self.bias, self.gamma) == (1.0, 0.0, 1.0)
            and not any(self.gradient)
            and self.noise_std == 0.0
            and not self.removed
            and not self.occluders
        )

    def lighting_at(self, step: int) -> tuple[float, float, float]:
        """(gain, bias, gamma) at ``step``: from none toward the file's values, linearly over
        ``lighting_steps`` steps (reached at once when 0)."""
        s = 1.0 if self.lighting_steps == 0 else min(1.0, max(step, 0) / self.lighting_steps)
        return (1.0 + s * (self.gain - 1.0), s * self.bias, 1.0 + s * (self.gamma - 1.0))

    def to_dict(self) -> dict[str, Any]:
        """The conditions as a run's summary records them."""
        return {
            "name": self.name,
            "lighting": {"gain": self.gain, "bias": self.bias, "gamma": self.gamma},
            "lighting_steps": self.lighting_steps,
            "gradient": list(self.gradient),
            "noise_std": self.noise_std,
            "removed": list(self.removed),
            "occluders": [o.to_dict() for o in self.occluders],
        }

    def view(
        self,
        scene: Scene,
        *,
        start: np.ndarray | None = None,
        goal: np.ndarray | None = None,
        seed: int = 0,
    ) -> RunView:
        """What the robot's camera sees in ``scene`` under these conditions (:class:`RunView`);
        ``start`` and ``goal`` are the run's poses wMc (needed by occluders in their frames)."""
        return RunView(scene, self, start=start, goal=goal, seed=seed)


@functools.cache
def _normal_quantiles() -> np.ndarray:
    """The standard normal's quantiles at the centres of 65536 equal steps of probability: a
    uniform 16-bit index into them draws a normal deviate (truncated at 4.3 sigma), five times
    faster than numpy's normal sampler on a whole frame."""
    from scipy.special import ndtri

    return ndtri((np.arange(65536) + 0.5) / 65536).astype(np.float32)


class RunView:
    """The camera's view of a scene under run conditions, frame after frame.

    Its own renderer holds the scene's textures (the removed ones hidden) and the occluders; the
    scene is not changed. Calling it with a pose renders the next frame (step 0, 1, ...);
    :meth:`frame` renders the frame of a given step.
    """

    def __init__(
        self,
        scene: Scene,
        conditions: Conditions,
        *,
        start: np.ndarray | None = None,
        goal: np.ndarray | None = None,
        seed: int = 0,
    ) -> None:
        self.scene = scene
        self.conditions = conditions
        self.camera = scene.camera
        self.step = 0
        n = len(scene.textures)
        for i, k in enumerate(conditions.removed):
            if k >= n:
                raise ValueError(
                    f"conditions.removed[{i}]: the scene has no texture {k} ({n} textures)"
                )
        self._frames = {"world": np.eye(4)}
        for name, pose in (("start", start), ("goal", goal)):
            if pose is not None:
                self._frames[name] = np.asarray(pose, dtype=float)
        for i, o in enumerate(conditions.occluders):
            if o.frame not in self._frames:
                raise ValueError(
                    f"conditions.occluders[{i}].frame: '{o.frame}' needs the run's {o.frame} pose"
                )
        self._rng = np.random.default_rng(seed)
        r = _core.Scene3dRenderer()
        r.set_background(scene.background)
        for t in scene.textures:
            r.add_texture(t.image, t.corners)
        for k in conditions.removed:
            r.set_texture_hidden(k, True)
        self._first_occluder = n
        for o in conditions.occluders:
            r.add_texture(o.image, self._occluder_corners(o, 0))
        r.set_gradient(np.asarray(conditions.gradient, dtype=float))
        self._renderer = r

    def _occluder_corners(self, o: Occluder, step: int) -> np.ndarray:
        M = self._frames[o.frame] @ o.pose_at(step)
        return _core.texture_corners_from_pose(M, o.width, o.height)

    def frame(self, wMc: np.ndarray, step: int) -> np.ndarray:
        """The (H, W) uint8 view from ``wMc`` at ``step``."""
        r = self._renderer
        r.set_lighting(*self.conditions.lighting_at(step))
        for i, o in enumerate(self.conditions.occluders):
            r.set_texture_corners(self._first_occluder + i, self._occluder_corners(o, step))
        image = r.render(np.asarray(wMc, dtype=float), self.camera)
        if self.conditions.noise_std > 0.0:  # rounded and saturated to [0, 255] by OpenCV
            import cv2

            noise = _normal_quantiles()[
                np.frombuffer(self._rng.bytes(2 * image.size), np.uint16).reshape(image.shape)
            ]
            image = cv2.addWeighted(
                image, 1.0, noise, self.conditions.noise_std, 0.0, dtype=cv2.CV_8U
            )
        return image

    def labels(self, wMc: np.ndarray, step: int = 0) -> np.ndarray:
        """Per pixel, the index of the texture seen at ``step`` (occluders after the scene's
        textures: ``len(scene.textures) + i``), -1 where none is."""
        self.frame(wMc, step)  # places the occluders
        return self._renderer.render_labels(np.asarray(wMc, dtype=float), self.camera)[1]

    def __call__(self, wMc: np.ndarray) -> np.ndarray:
        image = self.frame(wMc, self.step)
        self.step += 1
        return image
