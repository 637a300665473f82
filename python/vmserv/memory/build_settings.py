"""The settings of a memory build, one record: :class:`BuildSettings`.

It nests the feature settings (a detector and a descriptor, each with its own settings:
``vmserv.memory.feature_settings``) and the match settings (``vmserv.memory.matching``), and
holds the build's choices: which images of the source are kept, which pairs are verified, the
retrieval index saved and how descriptors are stored. Like every ``vmserv.schema.Settings``, a
wrong value raises one ``ValueError`` naming the field (``memory build.shortlist_k: expected an
integer >= 1, got 0``). ``vmserv.memory.build.build_memory`` takes it; the command line
(``vmserv memory build``) makes it from its options.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar

from pydantic import BeforeValidator

from vmserv.memory.feature_settings import FeatureSettings
from vmserv.memory.matching import MatchSettings
from vmserv.memory.store import CODECS
from vmserv.schema import Settings, integer_in, number_in, one_of

__all__ = [
    "AUTO_COMPACT_ABOVE",
    "AUTO_INDEX_ABOVE",
    "AUTO_SHORTLIST_ABOVE",
    "DEFAULT_FEATURE_SETTINGS",
    "INDEX_KINDS",
    "PAIR_CHOICES",
    "PAPER_FEATURE_SETTINGS",
    "BuildSettings",
    "FeatureOptions",
]

# Above this many images, "auto" pairs switches from all pairs to the retrieval shortlist.
AUTO_SHORTLIST_ABOVE = 150
# Above this many images, "auto" stores descriptors as uint8 (store.CODECS) and saves a
# vocabulary-tree index; at or below it, float32 descriptors and FLANN votes built on demand
# (docs/memory.md: the measured choice). 500 keeps the demo's and vmserv reproduce's memories
# (77 images and fewer) on float32 and FLANN, so that their matches, paths and results are those
# committed under docs/reproduce/.
AUTO_COMPACT_ABOVE = 500
AUTO_INDEX_ABOVE = 500
#: Retrieval indexes a build can save: ``vocabulary`` (a vocabulary tree saved in the store) or
#: ``flann`` (none saved: FLANN votes over all descriptors, built when a memory is opened).
INDEX_KINDS = ("auto", "vocabulary", "flann")
#: The pairs a build verifies: ``all``, each image's ``shortlist`` of retrieved images, or
#: ``auto`` (all up to ``AUTO_SHORTLIST_ABOVE`` images, else the shortlist).
PAIR_CHOICES = ("auto", "all", "shortlist")

#: The features of a new memory: DoG/SIFT points, which locate views from 0.5x to 2x the
#: base's altitude where the paper's one-scale Harris points do not (docs/perception.md).
DEFAULT_FEATURE_SETTINGS = FeatureSettings(detector="dog")
#: The paper's features (Harris points at one scale): ``vmserv reproduce`` keeps them.
PAPER_FEATURE_SETTINGS = FeatureSettings(detector="harris")


class FeatureOptions(Settings):
    """The command line's feature options: the kinds and the count that replace those of the
    build's default features, or of a resumed store's own.

    Attributes
    ----------
    detector, descriptor : str, optional
        Kinds (a kind that is already the settings' keeps its settings, another takes its
        defaults); a descriptor other than SIFT without a detector moves DoG points to Harris
        points (DoG points are described by SIFT).
    max_points : int, optional
        Points an image.
    """

    where: ClassVar[str] = "feature options"
    detector: str | None = None
    descriptor: str | None = None
    max_points: integer_in(1) | None = None

    def apply(self, features: FeatureSettings) -> FeatureSettings:
        """``features`` with these options (checked as feature settings)."""
        changes: dict[str, Any] = {}
        if self.max_points is not None:
            changes["max_points"] = self.max_points
        if self.descriptor not in (None, features.descriptor.kind):
            changes["descriptor"] = self.descriptor
            if self.detector is None and features.detector.kind == "dog":
                changes["detector"] = "harris"
        if self.detector not in (None, features.detector.kind):
            changes["detector"] = self.detector
        return features.replace(**changes) if changes else features


def _match_settings(value: Any) -> Any:
    return MatchSettings() if value is None else value


class BuildSettings(Settings):
    """How a memory is built (``vmserv.memory.build.build_memory``).

    Attributes
    ----------
    feature_settings : FeatureSettings, optional
        The features; None: :data:`DEFAULT_FEATURE_SETTINGS` in a new store (scale-invariant
        points), its own in a resumed one. A resumed store given settings must have been built
        with the same.
    feature_options : FeatureOptions
        Without ``feature_settings``: the options that replace those of that default.
    match_settings : MatchSettings
        How pairs are matched and verified (None: the defaults).
    pairs : str
        One of :data:`PAIR_CHOICES`.
    shortlist_k : int
        Candidates an image for the shortlist.
    batch_size : int
        Pairs a transaction (and a task).
    descriptor_codec : str
        ``"float32"``, ``"uint8"`` (see ``vmserv.memory.store``) or ``"auto"`` (uint8 above
        ``AUTO_COMPACT_ABOVE`` images; a resumed store keeps its codec).
    index : str
        ``"vocabulary"`` (save a vocabulary-tree index, also used for the shortlist),
        ``"flann"`` (save none) or ``"auto"`` (vocabulary above ``AUTO_INDEX_ABOVE`` images).
    camera : Calibration, Camera, CameraIntrinsics, dict or path, optional
        The camera: a calibration (with distortion), intrinsics, or a calibration file
        (``vmserv.geometry.calibration.load_calibration``); default: ``SOURCE/camera.json``
        (required for a video; a bag's camera_info otherwise). With distortion, every image is
        undistorted once on reading to the calibration's pinhole camera.
    topic, camera_info_topic : str, optional
        For a ROS bag (``vmserv.memory.bag_source``): its image topic (required), and the
        ``sensor_msgs/CameraInfo`` topic read when no ``camera`` is given (default: the
        ``camera_info`` beside the image topic).
    every, keyframe_overlap : optional
        Which images to keep: every k-th, or key frames by overlap (see
        ``ImageSource.images``); a folder keeps all by default, a video or a bag uses key
        frames.
    """

    where: ClassVar[str] = "memory build"
    feature_settings: FeatureSettings | None = None
    feature_options: FeatureOptions = FeatureOptions()
    match_settings: Annotated[MatchSettings, BeforeValidator(_match_settings)] = MatchSettings()
    pairs: one_of(*PAIR_CHOICES) = "auto"
    shortlist_k: integer_in(1) = 10
    batch_size: integer_in(1) = 32
    descriptor_codec: one_of("auto", *CODECS) = "auto"
    index: one_of(*INDEX_KINDS) = "auto"
    camera: Any = None
    topic: str | None = None
    camera_info_topic: str | None = None
    every: integer_in(1) | None = None
    keyframe_overlap: number_in(0.0, 1.0, above=True) | None = None

    @classmethod
    def of(cls, settings: BuildSettings | None = None, **fields: Any) -> BuildSettings:
        """``settings`` (default: the defaults) with ``fields`` replaced, checked."""
        if settings is None:
            return cls(**fields)
        if not isinstance(settings, cls):
            raise ValueError(f"{cls.where}: expected BuildSettings, got {settings!r:.80}")
        return settings.replace(**fields) if fields else settings
