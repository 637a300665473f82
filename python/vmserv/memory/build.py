"""Offline construction of a visual memory: features of every image, robust pairwise matches.

``build_memory(source, out)`` extracts the features of every image, matches pairs of images
robustly and stores the verified matches of each pair and the two-view model that verified them
(a homography, or a fundamental matrix where GRIC prefers it; see ``vmserv.memory.store`` for the
folder). It is resumable: each image is committed with its
features, pairs in small batches, and a re-run skips what is done.

The pipeline has three stages: the features of each image (a task an image), the retrieval index
of a large memory (``vmserv.memory.image_index``, saved in the store), the verification of the
candidate pairs (a task a batch of pairs). The tasks are pure functions of their inputs
(:func:`describe_image_task`, :func:`match_pairs_task`) run by a runner: here in this process, in
order (:class:`SerialRunner`), or on a Dask cluster (``vmserv.memory.distributed_build``); this
process alone writes the store, committing each result as it arrives.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.geometry.calibration import Calibration, load_calibration
from vmserv.geometry.camera import Camera, as_camera
from vmserv.image_files import write_image
from vmserv.memory.bag_source import bag_camera_info, default_camera_info_topic
from vmserv.memory.features import Features, FeatureSettings, extract_features
from vmserv.memory.image_index import INDEX_NAME, VocabularyTreeIndex, sample_descriptors
from vmserv.memory.image_sources import (
    IMAGE_SUFFIXES,
    ImageSource,
    SourceImage,
    list_images,
    read_grey,
)
from vmserv.memory.matching import MatchSettings, PairMatch, match_features, pair_seed
from vmserv.memory.retrieval import RetrievalIndex, Vote
from vmserv.memory.store import CODECS, MemoryStore, copy_path
from vmserv.progress import track
from vmserv.schema import check_int

__all__ = [
    "AUTO_COMPACT_ABOVE",
    "AUTO_INDEX_ABOVE",
    "AUTO_SHORTLIST_ABOVE",
    "DEFAULT_FEATURE_SETTINGS",
    "IMAGE_SUFFIXES",
    "INDEX_KINDS",
    "PAPER_FEATURE_SETTINGS",
    "BuildReport",
    "SerialRunner",
    "build_memory",
    "describe_image_task",
    "list_images",
    "match_pairs_task",
    "read_grey",
]

_log = logging.getLogger(__name__)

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
#: Descriptors sampled to train the vocabulary tree.
VOCABULARY_SAMPLE = 400_000


@dataclass
class BuildReport:
    """What a build did.

    Attributes
    ----------
    num_images : int
        Images in the memory after the build.
    new_images, skipped_images : int
        Images whose features were computed now / found already done.
    failures : list of (str, str)
        (path, reason) of the images that could not be read (skipped).
    candidate_pairs, new_pairs : int
        Pairs to match, and pairs matched now (the rest were done).
    num_edges : int
        Edges of the graph.
    seconds : dict
        Wall-clock seconds of the stages run now: ``features``, ``index``, ``pairs``.
    """

    num_images: int = 0
    new_images: int = 0
    skipped_images: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)
    candidate_pairs: int = 0
    new_pairs: int = 0
    num_edges: int = 0
    seconds: dict[str, float] = field(default_factory=dict)


#: The features of a new memory: DoG/SIFT points, which locate views from 0.5x to 2x the
#: base's altitude where the paper's one-scale Harris points do not (docs/perception.md).
DEFAULT_FEATURE_SETTINGS = FeatureSettings(detector="dog")
#: The paper's features (Harris points at one scale): ``vmserv reproduce`` keeps them.
PAPER_FEATURE_SETTINGS = FeatureSettings(detector="harris")


class SerialRunner:
    """Runs tasks in this process, one after the other, in order."""

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[tuple]) -> Iterator[Any]:
        """``fn(*item)`` of each item, lazily, in order."""
        for item in items:
            yield fn(*item)


def describe_image_task(grey: np.ndarray, path: str, settings: dict) -> tuple:
    """The features of one image, decoded and undistorted (a task: a pure function of its
    arguments).

    Returns
    -------
    tuple
        ``(path, points (n, 2) float64, descriptors (n, d) float32)``.
    """
    feats = extract_features(grey, FeatureSettings.from_dict(settings))
    return path, feats.points, feats.descriptors


def match_pairs_task(
    items: list[tuple[str, str, Features, Features]],
    settings: dict,
    match: Callable[..., PairMatch] = match_features,
    camera: dict | None = None,
) -> list[tuple[str, str, PairMatch]]:
    """Verify a batch of pairs (a task): ``(a, b, PairMatch)`` of each ``(a, b, features of a,
    features of b)``, each seeded by its names alone; ``camera``, the memory's intrinsics, for
    the cheirality test of a fundamental matrix."""
    ms = MatchSettings.from_dict(settings)
    return [
        (a, b, match(fa, fb, ms, seed=pair_seed(a, b, ms.seed), camera=camera))
        for a, b, fa, fb in items
    ]


def _choose(option: str, what: str, stored: Any, auto: Any, choices: tuple) -> Any:
    if option not in ("auto", *choices):
        raise ValueError(f"memory build: {what} must be auto or one of {choices}, got {option!r}")
    if option == "auto":
        return stored if stored is not None else auto
    return option


def build_memory(
    source: str | Path,
    out: str | Path,
    *,
    camera: Calibration | Any | None = None,
    topic: str | None = None,
    camera_info_topic: str | None = None,
    every: int | None = None,
    keyframe_overlap: float | None = None,
    feature_settings: FeatureSettings | None = None,
    feature_options: dict | None = None,
    match_settings: MatchSettings | None = None,
    pairs: str = "auto",
    shortlist_k: int = 10,
    batch_size: int = 32,
    descriptor_codec: str = "auto",
    index: str = "auto",
    progress: bool = False,
    report: Callable[[str], None] | None = None,
    runner: Any | None = None,
    _match: Callable[..., PairMatch] = match_features,
) -> BuildReport:
    """Build (or resume building) a memory from a folder of images or a video file.

    Parameters
    ----------
    source : str or Path
        A folder as ``vmserv scene acquire`` writes it (``images/`` and ``camera.json``), any
        folder of images with a ``camera.json`` beside them, or a video file (see
        ``vmserv.memory.image_sources``).
    out : str or Path
        The memory folder (created if missing; resumed if it holds a store).
    camera : Calibration, Camera, CameraIntrinsics, dict or path, optional
        The camera: a calibration (with distortion), intrinsics (validated), or a calibration
        file (``vmserv.geometry.calibration.load_calibration``); default:
        ``SOURCE/camera.json`` (required for a video; a bag's camera_info otherwise). With
        distortion, every image is
        undistorted once on reading to the calibration's pinhole camera; the memory's
        ``camera`` is that pinhole camera and its ``calibration`` the one given.
    topic, camera_info_topic : str, optional
        For a ROS bag (``vmserv.memory.bag_source``): its image topic (required), and the
        ``sensor_msgs/CameraInfo`` topic read when no ``camera`` is given (default: the
        ``camera_info`` beside the image topic).
    every, keyframe_overlap : optional
        Which images to keep: every k-th, or key frames by overlap (see
        ``ImageSource.images``); a folder keeps all by default, a video or a bag uses key
        frames.
    feature_settings, match_settings : optional
        Default: for features, :data:`DEFAULT_FEATURE_SETTINGS` in a new store (scale-invariant
        points) and its own settings in a resumed one; ``MatchSettings()``. A resumed store
        given settings must have been built with the same.
    feature_options : dict, optional
        Without ``feature_settings``: fields (``detector``, ``descriptor``, ``max_points``) that
        replace those of that default (the command line's options).
    pairs : str
        ``"all"`` (every pair), ``"shortlist"`` (each image with its ``shortlist_k`` best
        retrieved images) or ``"auto"`` (all up to ``AUTO_SHORTLIST_ABOVE`` images, else the
        shortlist).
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
    progress : bool
        Report progress (a bar on a terminal, a few log lines otherwise; see vmserv.progress).
    report : callable, optional
        Called with a line for each image that cannot be read (default: a logged warning).
    runner : optional
        Where the tasks run: an object with ``map_unordered(fn, items)`` yielding ``fn(*item)``
        of every item in any order (default :class:`SerialRunner`; see
        ``vmserv.memory.distributed_build``).

    Returns
    -------
    BuildReport
    """
    ms = match_settings or MatchSettings()
    if pairs not in ("auto", "all", "shortlist"):
        raise ValueError(f"memory build: pairs must be auto, all or shortlist, got {pairs!r}")
    _choose(descriptor_codec, "descriptor_codec", None, None, CODECS)
    _choose(index, "index", None, None, INDEX_KINDS[1:])
    check_int(shortlist_k, "shortlist_k", 1)
    check_int(batch_size, "batch_size", 1)
    runner = runner or SerialRunner()
    source = Path(source)
    src = ImageSource(source, topic)
    folder, rejected = src.folder, list(src.rejected)
    calibration = _calibration(camera, src, camera_info_topic)
    undistort = calibration.undistorter(what=_calibration_name(camera, src, camera_info_topic))
    raw_camera = calibration.camera.to_dict()
    camera = calibration.pinhole().to_dict()
    selected_failures: list[tuple[str, str]] = []
    files = src.images(
        undistort, every=every, keyframe_overlap=keyframe_overlap, failures=selected_failures
    )
    rejected += selected_failures
    if not files and src.kind == "video":
        raise ValueError(
            f"memory build: no frame of {source} kept (none has enough corners to track)"
        )
    if not files:
        others = f"; {len(rejected)} entries are not files" if rejected else ""
        raise ValueError(
            f"memory build: no image file in {folder} (looked for {', '.join(IMAGE_SUFFIXES)}"
            f"{others})"
        )
    say = report or _log.warning
    rep = BuildReport()
    for path, reason in rejected:
        rep.failures.append((path, reason))
        say(f"memory build: skipped {path}: {reason}")
    state = {"complete": False, "source": str(source), "images_listed": len(files) + len(rejected)}

    store = MemoryStore(out, create=True)
    try:
        fresh = store.get_meta("camera") is None
        existing = store.get_meta("descriptor_codec")
        if existing is None and store.codecs():  # a store from before the codecs: its images'
            existing = max(store.codecs().items(), key=lambda kv: kv[1])[0]
        codec = _choose(
            descriptor_codec,
            "descriptor_codec",
            existing,
            "uint8" if len(files) > AUTO_COMPACT_ABOVE else "float32",
            CODECS,
        )
        stored_fs = store.get_meta("feature_settings")
        fs = feature_settings
        if fs is None:  # a new store: the default; a resumed one: its own
            fs = DEFAULT_FEATURE_SETTINGS
            if isinstance(stored_fs, dict):
                fs = FeatureSettings.from_dict(stored_fs)
            if feature_options:
                options = dict(feature_options)
                if "detector" not in options and fs.detector == "dog":
                    if options.get("descriptor", fs.descriptor) != fs.descriptor:
                        options["detector"] = "harris"  # DoG points are described by SIFT
                fs = dataclasses.replace(fs, **options)
        with store.transaction():
            for key, value, old in (
                ("camera", camera, store.get_meta("camera")),
                ("feature_settings", fs.to_dict(), store.get_meta("feature_settings")),
                ("match_settings", ms.to_dict(), store.get_meta("match_settings")),
                ("descriptor_codec", codec, existing),
            ):
                if old is None:
                    store.set_meta(key, value)
                elif old != value:
                    raise ValueError(
                        f"memory build: the store {out} was built with another {key} "
                        f"({old}); build into a new folder"
                    )
                elif key == "descriptor_codec":
                    store.set_meta(key, value)
            # The calibration is kept only with distortion: a pinhole camera is the store's
            # "camera" intrinsics alone.
            cal = calibration.to_dict() if calibration.has_distortion else None
            old = store.get_meta("calibration")
            if old != cal and (old is not None or not fresh):
                raise ValueError(
                    f"memory build: the store {out} was built with another calibration "
                    f"({old or 'none: a pinhole camera'}); build into a new folder"
                )
            if cal is not None and old is None:
                store.set_meta("calibration", cal)
            store.set_build_state(images_done=0, pairs_total=None, pairs_done=0, **state)
        clock = time.perf_counter()
        decode = _Decoder(undistort, raw_camera)
        _feature_stage(store, files, decode, fs, codec, state, rep, say, runner, progress)
        rep.seconds["features"] = time.perf_counter() - clock
        rows = store.image_rows()
        names = sorted(rows)
        rep.num_images = len(names)
        state["images_done"] = state["images_listed"]
        with store.transaction():
            store.set_failures(rep.failures)
            store.set_build_state(pairs_total=None, pairs_done=0, **state)
        if not names:
            first = f" (first: {rep.failures[0][0]}: {rep.failures[0][1]})" if rep.failures else ""
            raise ValueError(
                f"memory build: none of the {state['images_listed']} image files in {folder} "
                f"could be read{first}"
            )

        # 2. The retrieval index of a large memory.
        use_index = _choose(
            index, "index", None, "vocabulary" if len(names) > AUTO_INDEX_ABOVE else "flann",
            INDEX_KINDS[1:],
        )  # fmt: skip
        clock = time.perf_counter()
        vocabulary = _index_stage(store, use_index == "vocabulary", len(names), progress)
        rep.seconds["index"] = time.perf_counter() - clock
        clock = time.perf_counter()

        # 3. Pairs, in small transactions.
        use_shortlist = pairs == "shortlist" or (
            pairs == "auto" and len(names) > AUTO_SHORTLIST_ABOVE
        )
        if use_shortlist:
            candidates = (
                _shortlist(store, shortlist_k)
                if vocabulary is None
                else _index_shortlist(vocabulary, shortlist_k)
            )
        else:
            candidates = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
        rep.candidate_pairs = len(candidates)
        done = store.done_pairs()
        todo = [p for p in candidates if p not in done]
        state["pairs_total"] = len(candidates)
        pairs_done = len(candidates) - len(todo)
        with store.transaction():
            store.set_build_state(pairs_done=pairs_done, **state)
        cache: dict[str, Features] = {}

        def feats_of(n: str) -> Features:
            if n not in cache:
                if len(cache) > 256:
                    cache.clear()
                cache[n] = Features(*store.features(n))
            return cache[n]

        def batches() -> Iterator[tuple]:
            for s in range(0, len(todo), batch_size):
                part = todo[s : s + batch_size]
                yield (
                    [(a, b, feats_of(a), feats_of(b)) for a, b in part],
                    ms.to_dict(),
                    _match,
                    camera,
                )

        bar = track(range(len(todo)), desc="pairs", unit="pairs", enabled=progress, logger=_log)
        ticks = iter(bar)
        for results in runner.map_unordered(match_pairs_task, batches()):
            with store.transaction():
                for a, b, pm in results:
                    ids = (rows[a][0], rows[b][0])
                    store.put_pair(
                        ids, pm.num_putative, pm.pairs, pm.G, pm.rms_error_px, pm.model,
                        pm.fundamental,
                    )  # fmt: skip
                store.set_build_state(pairs_done=pairs_done + len(results), **state)
            pairs_done += len(results)
            rep.new_pairs += len(results)
            for _ in results:
                next(ticks, None)
        for _ in ticks:  # close the progress bar
            pass
        rep.seconds["pairs"] = time.perf_counter() - clock
        with store.transaction():
            state["complete"] = True
            store.set_build_state(pairs_done=pairs_done, **state)
        rep.num_edges = len(store.edges(ms.min_matches))
    finally:
        store.close()
    return rep


class _Decoder:
    """An image of the source as the memory sees it: decoded, of the calibration's size, and
    undistorted to the pinhole camera (ValueError with the reason)."""

    def __init__(self, undistort: Any, raw_camera: dict) -> None:
        self.undistort, self.raw_camera = undistort, raw_camera

    def __call__(self, item: SourceImage, data: bytes) -> np.ndarray:
        return self.undistort.image(item.decode(data, self.raw_camera), item.path)


def _feature_stage(
    store: MemoryStore,
    files: list[SourceImage],
    decode: _Decoder,
    fs: FeatureSettings,
    codec: str,
    state: dict,
    rep: BuildReport,
    say: Callable[[str], None],
    runner: Any,
    progress: bool,
) -> None:
    """1. Features: a task an image not stored yet (or changed), one transaction a result. The
    images are read, decoded and undistorted here, their features computed by the tasks."""
    stored = store.image_rows()
    present = {p.name for p in files}
    with store.transaction():
        for name in sorted(set(stored) - present):
            store.delete_image(name)
            copy_path(store.image_dir, name).unlink(missing_ok=True)
    pending: dict[str, tuple[SourceImage, str, np.ndarray]] = {}

    def _failed(path: str, name: str, reason: str) -> None:
        rep.failures.append((path, reason))
        say(f"memory build: skipped {path}: {reason}")
        if name in stored:
            with store.transaction():
                store.delete_image(name)

    def tasks() -> Iterator[tuple]:
        for item in files:
            try:
                data = item.read_bytes()
            except OSError as exc:
                _failed(item.path, item.name, f"cannot read the file ({exc.strerror or exc})")
                continue
            sha = hashlib.sha256(data).hexdigest()
            if item.name in stored and stored[item.name][1] == sha:
                rep.skipped_images += 1
                continue
            try:
                grey = decode(item, data)
            except ValueError as exc:
                _failed(item.path, item.name, str(exc))
                continue
            pending[item.path] = (item, sha, grey)
            yield grey, item.path, fs.to_dict()

    bar = iter(track(files, desc="features", unit="images", enabled=progress, logger=_log))
    for spath, points, descriptors in runner.map_unordered(describe_image_task, tasks()):
        next(bar, None)
        item, sha, grey = pending.pop(spath)
        name = item.name
        write_image(copy_path(store.image_dir, name), grey, "memory image copy")
        with store.transaction():
            if name in stored:
                store.delete_image(name)
            store.put_image(
                name, spath, (grey.shape[1], grey.shape[0]), sha, points, descriptors, codec
            )
            state["images_done"] = rep.skipped_images + rep.new_images + 1 + len(rep.failures)
            store.set_build_state(pairs_total=None, pairs_done=0, **state)
        rep.new_images += 1
    for _ in bar:
        pass


def _index_stage(
    store: MemoryStore, wanted: bool, num_images: int, progress: bool
) -> VocabularyTreeIndex | None:
    """2. The vocabulary-tree index (trained on a seeded sample, saved with the fingerprint of
    the images); a stale one is replaced, an unwanted one dropped."""
    if not wanted:
        if store.get_index(INDEX_NAME) is not None:
            with store.transaction():
                store.delete_index(INDEX_NAME)
        return None
    fingerprint = store.images_fingerprint()
    saved = store.get_index(INDEX_NAME)
    if saved is not None and saved[0] == fingerprint:
        index = VocabularyTreeIndex.from_bytes(saved[1])
        if index.has_direct_index:
            return index
        _log.info("memory build: adding the direct index to the vocabulary tree (format 1)")
        index = index.with_direct_index(store.iter_descriptors())
        with store.transaction():
            store.put_index(INDEX_NAME, fingerprint, index.to_bytes())
        return index
    _log.info("memory build: training the vocabulary tree on %d images", num_images)
    sample = sample_descriptors(store.iter_descriptors(), num_images, VOCABULARY_SAMPLE)
    vocabulary = VocabularyTreeIndex.build(store.iter_descriptors(), sample=sample)
    with store.transaction():
        store.put_index(INDEX_NAME, fingerprint, vocabulary.to_bytes())
    return vocabulary


def _index_shortlist(index: VocabularyTreeIndex, k: int) -> list[tuple[str, str]]:
    """Pairs of each image with its k best-scored other images in the saved index: n queries of
    the inverted file, O(n k) pairs."""
    return _shortlist_pairs(index.names, lambda i: index.rank_image(i, top=k + 1), k)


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


def _shortlist(store: MemoryStore, k: int) -> list[tuple[str, str]]:
    """Pairs of each image with its k most voted other images (the FLANN index is seeded, so
    that the shortlist, hence the memory, is repeatable)."""
    names, desc, owners = store.all_descriptors()
    index = RetrievalIndex(names, desc, owners, backend="flann")
    return _shortlist_pairs(names, lambda i: index.rank(desc[owners == i], k=6), k)


def _shortlist_pairs(
    names: list[str], ranked: Callable[[int], list[Vote]], k: int
) -> list[tuple[str, str]]:
    """The pairs (a < b by name, sorted) of each image ``names[i]`` with the first ``k`` other
    images of ``ranked(i)`` (its ranking, in which it may appear itself)."""
    out: set[tuple[str, str]] = set()
    for i, n in enumerate(names):
        for v in [v for v in ranked(i) if v.index != i][:k]:
            out.add((min(n, v.name), max(n, v.name)))
    return sorted(out)
