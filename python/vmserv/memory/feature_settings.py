"""The feature kinds and their settings: the detector and descriptor registries, and
:class:`FeatureSettings`, a detector and a descriptor each with the settings of its kind.

A kind registers its function and the model of its settings (:func:`register_detector`,
:func:`register_descriptor`); the built-in kinds (``vmserv.memory.features``) are the detectors
``harris`` (:class:`HarrisSettings`) and ``dog`` (:class:`DogSettings`) and the descriptors
``sift`` (:class:`SiftSettings`) and ``invariants`` (:class:`InvariantsSettings`). A detector or
a descriptor is given as its settings, a kind's name (its default settings) or a mapping with
its ``kind``::

    FeatureSettings(detector="dog", max_points=1000)
    FeatureSettings(detector=HarrisSettings(quality=0.01), descriptor="invariants")
    FeatureSettings(detector={"kind": "dog", "first_octave": 0})

The settings are checked as every ``vmserv.schema.Settings`` (``feature settings.detector.
quality: ...``); a store records them flat (:meth:`FeatureSettings.to_dict`,
``vmserv.memory.settings_record``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Annotated, Any, ClassVar, Literal, NamedTuple

from pydantic import BeforeValidator, ValidationError, model_validator

from vmserv.memory.settings_record import FEATURE_RECORD, without_later_defaults
from vmserv.schema import (
    Settings,
    check_registration,
    integer_in,
    nested_error,
    number_in,
    one_of,
    validate,
)

__all__ = [
    "DescriptorSettings",
    "DetectorSettings",
    "DogSettings",
    "FeatureSettings",
    "HarrisSettings",
    "InvariantsSettings",
    "SiftSettings",
    "describer_of",
    "descriptor_kinds",
    "detector_kinds",
    "extractor_of",
    "register_descriptor",
    "register_detector",
]


class DetectorSettings(Settings):
    """The settings of a detector kind: its name (all of a kind registered without settings of
    its own)."""

    where: ClassVar[str] = "detector settings"
    kind: str


class DescriptorSettings(Settings):
    """The settings of a descriptor kind: its name (all of a kind registered without settings of
    its own)."""

    where: ClassVar[str] = "descriptor settings"
    kind: str


class HarrisSettings(DetectorSettings):
    """Harris corners at one scale (the paper's detector), refined to sub-pixel.

    Attributes
    ----------
    min_distance_px : float
        Minimum distance between two points, pixels.
    quality : float
        Response threshold, relative to the image's strongest response, in (0, 1].
    k : float
        Harris' k in det(M) - k trace(M)^2.
    block_size : int
        Window of the structure tensor, pixels.
    border_px : int
        Points closer than this to the image border are dropped (their descriptors would read
        outside the image).
    """

    where: ClassVar[str] = "harris detector"
    kind: Literal["harris"] = "harris"
    min_distance_px: number_in(0.0) = 7.0
    quality: number_in(0.0, 1.0, above=True) = 0.005
    k: number_in() = 0.04
    block_size: integer_in(1) = 3
    border_px: integer_in(0) = 12


class DogSettings(DetectorSettings):
    """The SIFT detector's difference-of-Gaussians pyramid (points at their own scales,
    described by ``sift`` only; ``vmserv.memory.scale_invariant_features``).

    Attributes
    ----------
    contrast_threshold : float
        OpenCV's ``contrastThreshold`` (divided by the number of layers an octave).
    edge_threshold : float
        Ratio of principal curvatures above which an edge point is dropped.
    octave_layers : int
        Scale layers an octave, 1 to 10.
    first_octave : int
        -1: the pyramid starts from the image doubled (Lowe's, OpenCV's; a memory's images);
        0: from the image itself, a quarter of the cost without the finest points; 1: from the
        image halved, a sixteenth (a query located at scale, ``vmserv.memory.visual_memory``).
    """

    where: ClassVar[str] = "dog detector"
    kind: Literal["dog"] = "dog"
    contrast_threshold: number_in(0.0, above=True) = 0.04
    edge_threshold: number_in(1.0, above=True) = 10.0
    octave_layers: integer_in(1, 10) = 3
    first_octave: one_of(-1, 0, 1) = -1


class SiftSettings(DescriptorSettings):
    """OpenCV's SIFT descriptor at a point, oriented by its dominant gradient.

    Attributes
    ----------
    size_px : float
        Keypoint diameter handed to SIFT, pixels (at Harris points; a DoG point has its own).
    """

    where: ClassVar[str] = "sift descriptor"
    kind: Literal["sift"] = "sift"
    size_px: number_in(0.0, above=True) = 12.0


def _scales(value: Any) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"expected a non-empty list of scales, got {value!r:.80}")
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < float("inf"):
            raise ValueError(f"[{i}]: expected a positive finite number, got {v!r}")
    return tuple(float(v) for v in value)


class InvariantsSettings(DescriptorSettings):
    """The local grey-value invariants of Schmid and Mohr (the paper's descriptor).

    Attributes
    ----------
    scales : tuple of float
        Gaussian scales sigma (pixels) of the local jet.
    """

    where: ClassVar[str] = "invariants descriptor"
    kind: Literal["invariants"] = "invariants"
    scales: Annotated[tuple[float, ...], BeforeValidator(_scales)] = (1.5, 2.25, 3.4, 5.1, 7.6)


_BUILT_IN: dict[str, type[Settings]] = {
    "harris": HarrisSettings,
    "dog": DogSettings,
    "sift": SiftSettings,
    "invariants": InvariantsSettings,
}


class _Kind(NamedTuple):
    function: Callable[..., Any]
    settings: type[Settings]
    descriptors: tuple[str, ...] | None = None


#: ``describer(grey (H, W) uint8, points (n, 2) pixels (u, v), DescriptorSettings) -> (n, d)
#: float32``
Describer = Callable[[Any, Any, DescriptorSettings], Any]
#: ``extractor(grey (H, W) uint8, FeatureSettings) -> Features``
Extractor = Callable[[Any, "FeatureSettings"], Any]
_DESCRIBERS: dict[str, _Kind] = {}
_DETECTORS: dict[str, _Kind] = {}


def _check_model(kind: str, what: str, settings: Any, base: type[Settings]) -> None:
    if not (isinstance(settings, type) and issubclass(settings, base)):
        raise ValueError(
            f"{what} {kind!r}: the settings must be a {base.__name__}, got {settings!r}"
        )


def register_descriptor(
    kind: str, describer: Describer, settings: type[DescriptorSettings] = DescriptorSettings
) -> None:
    """Make ``FeatureSettings(descriptor=kind)`` describe points with ``describer``, which is
    handed the descriptor's ``settings`` (a :class:`DescriptorSettings` model).

    Registering a kind again replaces it; the kinds keep their first registration order.
    """
    check_registration(kind, "descriptor kind", describer, "describer")
    _check_model(kind, "descriptor kind", settings, DescriptorSettings)
    _DESCRIBERS[kind] = _Kind(describer, settings)


def descriptor_kinds() -> list[str]:
    """The registered descriptor kinds, in registration order (the default first)."""
    return list(_DESCRIBERS)


def describer_of(kind: str) -> Describer:
    """The describer registered for a descriptor kind."""
    return _DESCRIBERS[kind].function


def register_detector(
    kind: str,
    extractor: Extractor,
    descriptors: tuple[str, ...] | None = None,
    settings: type[DetectorSettings] = DetectorSettings,
) -> None:
    """Make ``FeatureSettings(detector=kind)`` extract features with ``extractor``.

    Parameters
    ----------
    kind : str
        The detector's name.
    extractor : callable
        ``extractor(grey, feature_settings) -> Features``: points (n, 2) float64 pixels (u, v)
        and descriptors (n, d) float32.
    descriptors : tuple of str, optional
        The descriptor kinds the detector works with (the settings' descriptor must be one of
        them); None: any registered descriptor (the extractor then describes its points with
        ``vmserv.memory.features.describe``).
    settings : type, optional
        The :class:`DetectorSettings` model of the kind's parameters.
    """
    check_registration(kind, "detector kind", extractor, "extractor")
    _check_model(kind, "detector kind", settings, DetectorSettings)
    _DETECTORS[kind] = _Kind(
        extractor, settings, None if descriptors is None else tuple(descriptors)
    )


def detector_kinds() -> list[str]:
    """The registered detector kinds, in registration order (the default first)."""
    return list(_DETECTORS)


def extractor_of(kind: str) -> Extractor:
    """The extractor registered for a detector kind."""
    return _DETECTORS[kind].function


def _kind_settings(value: Any, role: str, kinds: dict[str, _Kind], base: type[Settings]) -> Any:
    """The settings of a detector or descriptor given as settings, a kind or a mapping."""
    if isinstance(value, str):
        value = {"kind": value}
    kind = value.kind if isinstance(value, base) else None
    if isinstance(value, Mapping):
        kind = value.get("kind")
    elif not isinstance(value, base):
        raise ValueError(f"expected a {role} kind, its settings or a mapping, got {value!r:.80}")
    if not isinstance(kind, str) or kind not in kinds:
        raise ValueError(f"expected one of {tuple(kinds)}, got {kind!r}")
    model = kinds[kind].settings
    if not isinstance(value, Mapping):
        if not isinstance(value, model):
            raise ValueError(
                f"the {kind!r} {role}'s settings are a {model.__name__}, not {value!r}"
            )
        return value
    try:
        return model.model_validate(dict(value))
    except ValidationError as exc:
        raise ValueError(nested_error(model, exc)) from None


def _detector(value: Any) -> Any:
    return _kind_settings(value, "detector", _DETECTORS, DetectorSettings)


def _descriptor(value: Any) -> Any:
    return _kind_settings(value, "descriptor", _DESCRIBERS, DescriptorSettings)


class FeatureSettings(Settings):
    """How interest points are detected and described.

    Attributes
    ----------
    detector : DetectorSettings
        The detector's kind and settings (default: ``harris``, one scale).
    descriptor : DescriptorSettings
        The descriptor's kind and settings (default: ``sift``); a detector may take some
        descriptors only (``dog`` takes ``sift``).
    max_points : int
        Cap on the number of points an image (the strongest are kept).
    """

    where: ClassVar[str] = "feature settings"
    detector: Annotated[DetectorSettings, BeforeValidator(_detector)] = HarrisSettings()
    descriptor: Annotated[DescriptorSettings, BeforeValidator(_descriptor)] = SiftSettings()
    max_points: integer_in(1) = 500

    @model_validator(mode="after")
    def _describable(self) -> FeatureSettings:
        allowed = _DETECTORS[self.detector.kind].descriptors
        if allowed is not None and self.descriptor.kind not in allowed:
            raise ValueError(
                f"the {self.detector.kind!r} detector describes its points with "
                f"{' or '.join(repr(a) for a in allowed)}, not {self.descriptor.kind!r}"
            )
        return self

    def to_dict(self) -> dict[str, Any]:
        """The settings as a store records them (``vmserv.memory.settings_record``)."""
        record = {
            name: self._recorded(part, kind, field) for name, part, kind, field in FEATURE_RECORD
        }
        for part in (self.detector, self.descriptor):
            if part.kind not in _BUILT_IN:
                record.update({f"{part.kind}_{k}": v for k, v in part if k != "kind"})
        return without_later_defaults("feature_settings", _plain(record), _record_defaults())

    def _recorded(self, part: str | None, kind: str | None, field: str) -> Any:
        if part is None:
            return getattr(self, field)
        settings = getattr(self, part)
        if kind is None:
            return settings.kind
        if settings.kind == kind:
            return getattr(settings, field)
        return _BUILT_IN[kind].model_fields[field].default

    @classmethod
    def from_dict(cls, record: Any) -> FeatureSettings:
        """The settings of a store's record (:meth:`to_dict`; a record from before the later
        fields reads their defaults); ``ValueError`` naming the field."""
        if not isinstance(record, Mapping):
            raise ValueError(f"{cls.where}: expected a mapping, got {record!r:.80}")
        rest = dict(record)
        parts = {"detector": {"kind": rest.pop("detector", "harris")}}
        parts["descriptor"] = {"kind": rest.pop("descriptor", "sift")}
        values: dict[str, Any] = {}
        for name, part, kind, field in FEATURE_RECORD:
            if name not in rest:
                continue
            value = rest.pop(name)
            if part is None:
                values[field] = value
            elif parts[part]["kind"] == kind:  # a parameter of a kind not in use is left out
                parts[part][field] = value
        for sub in parts.values():
            if isinstance(sub["kind"], str) and sub["kind"] not in _BUILT_IN:
                prefix = f"{sub['kind']}_"
                for name in [n for n in rest if n.startswith(prefix)]:
                    sub[name[len(prefix) :]] = rest.pop(name)
        if rest:
            raise ValueError(f"{cls.where}: unknown field(s) {', '.join(map(repr, rest))}")
        return validate(cls, {**values, **parts}, cls.where)


def _plain(record: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in record.items()}


def _record_defaults() -> dict[str, Any]:
    defaults = FeatureSettings()
    return _plain({n: defaults._recorded(p, k, f) for n, p, k, f in FEATURE_RECORD})
