"""Offline construction of a visual memory: features of every image, robust pairwise matches.

``build_memory(source, out, settings)`` extracts the features of every image, matches pairs of
images robustly and stores the verified matches of each pair and the two-view model that
verified them (a homography, or a fundamental matrix where GRIC prefers it; see
``vmserv.memory.store`` for the folder). It is resumable: each image is committed with its
features, pairs in small batches, and a re-run skips what is done.

The build runs in named stages, each a function: the settings checked against the store's or
recorded in it (:func:`_record_settings`), the features of each image (a task an image,
:func:`_feature_stage`), the retrieval index of a large memory (``vmserv.memory.image_index``,
saved in the store, :func:`_index_stage`), the shortlist of candidate pairs
(:func:`_candidate_pairs`) and their verification (a task a batch of pairs,
:func:`_verification_stage`). The tasks are pure functions of their inputs
(:func:`describe_image_task`, :func:`match_pairs_task`) run by a runner: here in this process, in
order (:class:`SerialRunner`), or on a Dask cluster (``vmserv.memory.distributed_build``); this
process alone writes the store, committing each result as it arrives.
"""

from __future__ import annotations

import hashlib
import logging
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.image_files import write_image
from vmserv.memory.build_settings import (
    AUTO_COMPACT_ABOVE,
    AUTO_INDEX_ABOVE,
    AUTO_SHORTLIST_ABOVE,
    DEFAULT_FEATURE_SETTINGS,
    INDEX_KINDS,
    PAPER_FEATURE_SETTINGS,
    BuildSettings,
)
from vmserv.memory.build_source import BuildSource, open_build_source
from vmserv.memory.features import Features, FeatureSettings, extract_features
from vmserv.memory.image_index import INDEX_NAME, VocabularyTreeIndex, sample_descriptors
from vmserv.memory.image_sources import IMAGE_SUFFIXES, list_images, read_grey
from vmserv.memory.matching import MatchSettings, PairMatch, match_features, pair_seed
from vmserv.memory.retrieval import RetrievalIndex, Vote
from vmserv.memory.store import MemoryStore, copy_path
from vmserv.progress import track

__all__ = [
    "AUTO_COMPACT_ABOVE",
    "AUTO_INDEX_ABOVE",
    "AUTO_SHORTLIST_ABOVE",
    "DEFAULT_FEATURE_SETTINGS",
    "IMAGE_SUFFIXES",
    "INDEX_KINDS",
    "PAPER_FEATURE_SETTINGS",
    "BuildReport",
    "BuildSettings",
    "SerialRunner",
    "build_memory",
    "describe_image_task",
    "list_images",
    "match_pairs_task",
    "read_grey",
]

_log = logging.getLogger(__name__)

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
        Wall-clock seconds of the stages run now: ``features``, ``index``, ``shortlist``,
        ``pairs`` (the verification).
    """

    num_images: int = 0
    new_images: int = 0
    skipped_images: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)
    candidate_pairs: int = 0
    new_pairs: int = 0
    num_edges: int = 0
    seconds: dict[str, float] = field(default_factory=dict)


class SerialRunner:
    """Runs tasks in this process, one after the other, in order."""

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[tuple]) -> Iterator[Any]:
        """``fn(*item)`` of each item, lazily, in order."""
        for item in items:
            yield fn(*item)


def describe_image_task(grey: np.ndarray, path: str, settings: dict) -> tuple:
    """The features of one image, decoded and undistorted (a task: a pure function of its
    arguments; ``settings`` as a store records them, ``FeatureSettings.to_dict``).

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
    camera: dict | None = None,
    match: Callable[..., PairMatch] = match_features,
) -> list[tuple[str, str, PairMatch]]:
    """Verify a batch of pairs (a task): ``(a, b, PairMatch)`` of each ``(a, b, features of a,
    features of b)``, each seeded by its names alone; ``camera``, the memory's intrinsics, for
    the cheirality test of a fundamental matrix; ``match``, the pair's matching (a runner may
    give another, as a test's double)."""
    ms = MatchSettings.from_dict(settings)
    return [
        (a, b, match(fa, fb, ms, seed=pair_seed(a, b, ms.seed), camera=camera))
        for a, b, fa, fb in items
    ]


@dataclass
class _Build:
    """A build under way: its store, its source, its settings as chosen for the store, what it
    reports, and where its tasks run."""

    store: MemoryStore
    source: BuildSource
    settings: BuildSettings
    report: BuildReport
    say: Callable[[str], None]
    runner: Any
    progress: bool
    features: FeatureSettings = DEFAULT_FEATURE_SETTINGS
    codec: str = "float32"
    state: dict[str, Any] = field(default_factory=dict)

    def record_pairs_done(self, pairs_done: int) -> None:
        """Record how far the build went (``MemoryStore.set_build_state``): its state and the
        pairs done, in a transaction."""
        with self.store.transaction():
            self.store.set_build_state(pairs_done=pairs_done, **self.state)


def build_memory(
    source: str | Path,
    out: str | Path,
    settings: BuildSettings | None = None,
    *,
    progress: bool = False,
    report: Callable[[str], None] | None = None,
    runner: Any | None = None,
    **fields: Any,
) -> BuildReport:
    """Build (or resume building) a memory from a folder of images, a video file or a ROS bag.

    Parameters
    ----------
    source : str or Path
        A folder as ``vmserv scene acquire`` writes it (``images/`` and ``camera.json``), any
        folder of images with a ``camera.json`` beside them, a video file or a ROS bag (see
        ``vmserv.memory.image_sources``).
    out : str or Path
        The memory folder (created if missing; resumed if it holds a store).
    settings : BuildSettings, optional
        How the memory is built (default: ``BuildSettings()``).
    progress : bool
        Report progress (a bar on a terminal, a few log lines otherwise; see vmserv.progress).
    report : callable, optional
        Called with a line for each image that cannot be read (default: a logged warning).
    runner : optional
        Where the tasks run: an object with ``map_unordered(fn, items)`` yielding ``fn(*item)``
        of every item in any order (default :class:`SerialRunner`; see
        ``vmserv.memory.distributed_build``).
    **fields
        Fields of :class:`BuildSettings` that replace those of ``settings``
        (``feature_settings=...``, ``pairs="shortlist"``).

    Returns
    -------
    BuildReport
    """
    settings = BuildSettings.of(settings, **fields)
    src = open_build_source(source, settings)
    rep = BuildReport()
    say = report or _log.warning
    for path, reason in src.rejected:
        rep.failures.append((path, reason))
        say(f"memory build: skipped {path}: {reason}")
    listed = len(src.files) + len(src.rejected)
    state = {"complete": False, "source": str(src.path), "images_listed": listed}
    store = MemoryStore(out, create=True)
    try:
        build = _Build(store, src, settings, rep, say, runner or SerialRunner(), progress)
        build.state = state
        _record_settings(build, out)
        names = _feature_stage(build)
        vocabulary = _index_stage(build, names)
        _verification_stage(build, _candidate_pairs(build, names, vocabulary))
    finally:
        store.close()
    return rep


def _record_settings(build: _Build, out: str | Path) -> None:
    """Settings checked or recorded: a new store records the camera, the calibration, the
    feature and match settings and the descriptor codec; a resumed one must have been built with
    the same (ValueError naming the setting otherwise), and its feature settings and codec are
    kept when none are given."""
    store, settings, src = build.store, build.settings, build.source
    fresh = store.get_meta("camera") is None
    codec = store.get_meta("descriptor_codec")
    if codec is None and store.codecs():  # a store from before the codecs: its images'
        codec = max(store.codecs().items(), key=lambda kv: kv[1])[0]
    build.codec = _choose(
        settings.descriptor_codec, codec,
        "uint8" if len(src.files) > AUTO_COMPACT_ABOVE else "float32",
    )  # fmt: skip
    build.features = _chosen_features(settings, store.get_meta("feature_settings"))
    records = {
        "camera": (src.camera, None),
        "feature_settings": (build.features.to_dict(), FeatureSettings),
        "match_settings": (settings.match_settings.to_dict(), MatchSettings),
        "descriptor_codec": (build.codec, None),
    }
    with store.transaction():
        for key, (value, model) in records.items():
            old = codec if key == "descriptor_codec" else store.get_meta(key)
            if old is None or (key == "descriptor_codec" and old == value):
                store.set_meta(key, value)
            elif not _same_record(old, value, model):
                raise ValueError(
                    f"memory build: the store {out} was built with another {key} "
                    f"({old}); build into a new folder"
                )
        _record_calibration(store, src, fresh, out)
        store.set_build_state(images_done=0, pairs_total=None, pairs_done=0, **build.state)


def _choose(option: str, stored: Any, auto: Any) -> Any:
    """An ``auto`` option: the store's choice, else the one for the build's size."""
    if option == "auto":
        return stored if stored is not None else auto
    return option


def _same_record(old: Any, value: Any, model: Any) -> bool:
    """Whether a store's record and the build's are of the same settings (read as ``model``'s:
    a record without the later fields, or with a parameter of a kind not in use, may differ)."""
    if old == value:
        return True
    if model is None:
        return False
    try:
        return model.from_dict(old) == model.from_dict(value)
    except ValueError:  # the store's record cannot be read
        return False


def _chosen_features(settings: BuildSettings, stored: Any) -> FeatureSettings:
    """The feature settings given, else the store's own (a resumed store) or the default (a
    new one), with the feature options."""
    if settings.feature_settings is not None:
        return settings.feature_settings
    fs = DEFAULT_FEATURE_SETTINGS
    if isinstance(stored, dict):
        fs = FeatureSettings.from_dict(stored)
    return settings.feature_options.apply(fs)


def _record_calibration(store: MemoryStore, src: BuildSource, fresh: bool, out: Any) -> None:
    """The calibration is kept only with distortion: a pinhole camera is the store's
    ``camera`` intrinsics alone."""
    cal = src.calibration.to_dict() if src.calibration.has_distortion else None
    old = store.get_meta("calibration")
    if old != cal and (old is not None or not fresh):
        raise ValueError(
            f"memory build: the store {out} was built with another calibration "
            f"({old or 'none: a pinhole camera'}); build into a new folder"
        )
    if cal is not None and old is None:
        store.set_meta("calibration", cal)


def _feature_stage(build: _Build) -> list[str]:
    """1. Features: a task an image not stored yet (or changed), one transaction a result; the
    images are read, decoded and undistorted here, their features computed by the tasks.
    Returns the names of the memory's images, sorted."""
    clock = time.perf_counter()
    store, rep = build.store, build.report
    _drop_removed(store, build.source)
    stored = store.image_rows()
    pending: dict[str, tuple[Any, str, np.ndarray]] = {}
    tasks = _feature_tasks(build, stored, pending)
    bar = iter(track(build.source.files, desc="features", unit="images",
                     enabled=build.progress, logger=_log))  # fmt: skip
    for spath, points, descriptors in build.runner.map_unordered(describe_image_task, tasks):
        next(bar, None)
        item, sha, grey = pending.pop(spath)
        name = item.name
        write_image(copy_path(store.image_dir, name), grey, "memory image copy")
        with store.transaction():
            if name in stored:
                store.delete_image(name)
            size = (grey.shape[1], grey.shape[0])
            store.put_image(name, spath, size, sha, points, descriptors, build.codec)
            build.state["images_done"] = rep.skipped_images + rep.new_images + 1 + len(rep.failures)
            store.set_build_state(pairs_total=None, pairs_done=0, **build.state)
        rep.new_images += 1
    for _ in bar:
        pass
    rep.seconds["features"] = time.perf_counter() - clock
    return _images_done(build)


def _drop_removed(store: MemoryStore, src: BuildSource) -> None:
    """The stored images no longer in the source are deleted, with their copies."""
    present = {p.name for p in src.files}
    with store.transaction():
        for name in sorted(set(store.image_rows()) - present):
            store.delete_image(name)
            copy_path(store.image_dir, name).unlink(missing_ok=True)


def _feature_tasks(build: _Build, stored: dict, pending: dict) -> Iterator[tuple]:
    """The feature tasks of the images not stored yet or changed (each read and decoded here,
    kept in ``pending`` until its result is stored); an image that cannot be read is skipped."""
    rep, store = build.report, build.store

    def failed(path: str, name: str, reason: str) -> None:
        rep.failures.append((path, reason))
        build.say(f"memory build: skipped {path}: {reason}")
        if name in stored:
            with store.transaction():
                store.delete_image(name)

    record = build.features.to_dict()
    for item in build.source.files:
        try:
            data = item.read_bytes()
        except OSError as exc:
            failed(item.path, item.name, f"cannot read the file ({exc.strerror or exc})")
            continue
        sha = hashlib.sha256(data).hexdigest()
        if item.name in stored and stored[item.name][1] == sha:
            rep.skipped_images += 1
            continue
        try:
            grey = build.source.decode(item, data)
        except ValueError as exc:
            failed(item.path, item.name, str(exc))
            continue
        pending[item.path] = (item, sha, grey)
        yield grey, item.path, record


def _images_done(build: _Build) -> list[str]:
    """The images stored, sorted by name, once the feature stage is done (ValueError when none
    could be read)."""
    rep, state = build.report, build.state
    names = sorted(build.store.image_rows())
    rep.num_images = len(names)
    state["images_done"] = state["images_listed"]
    with build.store.transaction():
        build.store.set_failures(rep.failures)
        build.store.set_build_state(pairs_total=None, pairs_done=0, **state)
    if not names:
        first = f" (first: {rep.failures[0][0]}: {rep.failures[0][1]})" if rep.failures else ""
        raise ValueError(
            f"memory build: none of the {state['images_listed']} image files in "
            f"{build.source.folder} could be read{first}"
        )
    return names


def _index_stage(build: _Build, names: list[str]) -> VocabularyTreeIndex | None:
    """2. The retrieval index of a large memory: the vocabulary tree saved in the store, or
    none (FLANN votes built when the memory is opened)."""
    clock = time.perf_counter()
    auto = "vocabulary" if len(names) > AUTO_INDEX_ABOVE else "flann"
    wanted = _choose(build.settings.index, None, auto) == "vocabulary"
    vocabulary = _vocabulary_index(build.store, wanted, len(names), build.progress)
    build.report.seconds["index"] = time.perf_counter() - clock
    return vocabulary


def _vocabulary_index(
    store: MemoryStore, wanted: bool, num_images: int, progress: bool
) -> VocabularyTreeIndex | None:
    """The vocabulary-tree index (trained on a seeded sample, saved with the fingerprint of the
    images); a stale one is replaced, an unwanted one dropped."""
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


def _candidate_pairs(
    build: _Build, names: list[str], vocabulary: VocabularyTreeIndex | None
) -> list[tuple[str, str]]:
    """3. The shortlist: the pairs to verify, all of them or each image's ``shortlist_k`` best
    retrieved images (by the saved vocabulary tree, else by FLANN votes)."""
    clock = time.perf_counter()
    settings = build.settings
    use_shortlist = settings.pairs == "shortlist" or (
        settings.pairs == "auto" and len(names) > AUTO_SHORTLIST_ABOVE
    )
    if not use_shortlist:
        candidates = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
    elif vocabulary is None:
        candidates = _shortlist(build.store, settings.shortlist_k)
    else:
        candidates = _index_shortlist(vocabulary, settings.shortlist_k)
    build.report.candidate_pairs = len(candidates)
    build.report.seconds["shortlist"] = time.perf_counter() - clock
    return candidates


def _verification_stage(build: _Build, candidates: list[tuple[str, str]]) -> None:
    """4. Verification: the candidate pairs not done yet, a task a batch, one transaction a
    result; then the build is complete."""
    clock = time.perf_counter()
    store, rep = build.store, build.report
    done = store.done_pairs()
    todo = [p for p in candidates if p not in done]
    pairs_done = len(candidates) - len(todo)
    build.state["pairs_total"] = len(candidates)
    build.record_pairs_done(pairs_done)
    rows = store.image_rows()
    bar = track(range(len(todo)), desc="pairs", unit="pairs", enabled=build.progress, logger=_log)
    ticks = iter(bar)
    tasks = _pair_tasks(build, todo)
    for results in build.runner.map_unordered(match_pairs_task, tasks):
        with store.transaction():
            for a, b, pm in results:
                ids = (rows[a][0], rows[b][0])
                store.put_pair(
                    ids, pm.num_putative, pm.pairs, pm.G, pm.rms_error_px, pm.model,
                    pm.fundamental,
                )  # fmt: skip
            pairs_done += len(results)
            store.set_build_state(pairs_done=pairs_done, **build.state)
        rep.new_pairs += len(results)
        for _ in results:
            next(ticks, None)
    for _ in ticks:  # close the progress bar
        pass
    rep.seconds["pairs"] = time.perf_counter() - clock
    build.state["complete"] = True
    build.record_pairs_done(pairs_done)
    rep.num_edges = len(store.edges(build.settings.match_settings.min_matches))


def _pair_tasks(build: _Build, todo: list[tuple[str, str]]) -> Iterator[tuple]:
    """The verification tasks of the pairs ``todo``, ``batch_size`` pairs a task, each with the
    features of its images (read from the store, a few hundred images cached)."""
    cache: dict[str, Features] = {}

    def feats_of(n: str) -> Features:
        if n not in cache:
            if len(cache) > 256:
                cache.clear()
            cache[n] = Features(*build.store.features(n))
        return cache[n]

    record = build.settings.match_settings.to_dict()
    size = build.settings.batch_size
    for s in range(0, len(todo), size):
        part = todo[s : s + size]
        yield [(a, b, feats_of(a), feats_of(b)) for a, b in part], record, build.source.camera


def _index_shortlist(index: VocabularyTreeIndex, k: int) -> list[tuple[str, str]]:
    """Pairs of each image with its k best-scored other images in the saved index: n queries of
    the inverted file, O(n k) pairs."""
    return _shortlist_pairs(index.names, lambda i: index.rank_image(i, top=k + 1), k)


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
