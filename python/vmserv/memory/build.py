"""Offline construction of a visual memory: features of every image, robust pairwise matches.

``build_memory(source, out)`` extracts the features of every image, matches pairs of images
robustly and stores the verified matches and the homography of each pair (see
``vmserv.memory.store`` for the folder). It is resumable: each image is committed with its
features, pairs in small batches, and a re-run skips what is done.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vmserv.geometry.camera import Camera, as_camera
from vmserv.image_files import write_image
from vmserv.memory.features import Features, FeatureSettings, extract_features
from vmserv.memory.matching import MatchSettings, PairMatch, match_features, pair_seed
from vmserv.memory.retrieval import RetrievalIndex
from vmserv.memory.store import MemoryStore, copy_path
from vmserv.progress import track
from vmserv.schema import check_int

__all__ = [
    "AUTO_SHORTLIST_ABOVE",
    "IMAGE_SUFFIXES",
    "BuildReport",
    "build_memory",
    "list_images",
    "read_grey",
]

_log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")
# Above this many images, "auto" pairs switches from all pairs to the retrieval shortlist.
AUTO_SHORTLIST_ABOVE = 150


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
    """

    num_images: int = 0
    new_images: int = 0
    skipped_images: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)
    candidate_pairs: int = 0
    new_pairs: int = 0
    num_edges: int = 0


def list_images(source: str | Path) -> tuple[Path, list[Path], list[tuple[str, str]]]:
    """The images of a source: ``DIR/images/`` if present, else DIR.

    Returns
    -------
    folder : Path
        The folder the images were listed from.
    files : list of Path
        The regular files (or links to them) with an image suffix, sorted.
    rejected : list of (str, str)
        (path, reason) of the entries with an image suffix that are not readable files: a
        folder named ``x.png``, a broken symbolic link (they are skipped, not read).
    """
    source = Path(source)
    if not source.is_dir():
        raise FileNotFoundError(f"image folder not found: {source}")
    folder = source / "images" if (source / "images").is_dir() else source
    files, rejected = [], []
    for p in sorted(folder.iterdir()):
        if p.suffix.lower() not in IMAGE_SUFFIXES:
            continue
        if p.is_file():
            files.append(p)
        elif p.is_symlink() and not p.exists():
            rejected.append((str(p), "a broken symbolic link"))
        elif p.is_dir():
            rejected.append((str(p), "a folder, not an image file"))
        else:
            rejected.append((str(p), "not a regular file"))
    return folder, files, rejected


def read_grey(data: bytes, path: Path, camera: dict) -> np.ndarray:
    """Decode image bytes to (H, W) uint8 grey; ValueError with the reason on failure."""
    if len(data) == 0:
        raise ValueError("empty file")
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise ValueError("not a decodable image")
    if img.shape != (camera["height"], camera["width"]):
        raise ValueError(
            f"size {img.shape[1]}x{img.shape[0]} differs from the camera's "
            f"{camera['width']}x{camera['height']}"
        )
    return img


def build_memory(
    source: str | Path,
    out: str | Path,
    *,
    camera: Camera | Any | None = None,
    feature_settings: FeatureSettings | None = None,
    match_settings: MatchSettings | None = None,
    pairs: str = "auto",
    shortlist_k: int = 10,
    batch_size: int = 32,
    progress: bool = False,
    report: Callable[[str], None] | None = None,
    _match: Callable[..., PairMatch] = match_features,
) -> BuildReport:
    """Build (or resume building) a memory from a folder of images.

    Parameters
    ----------
    source : str or Path
        A folder as ``vmserv scene acquire`` writes it (``images/`` and ``camera.json``), or any
        folder of images with a ``camera.json`` beside them.
    out : str or Path
        The memory folder (created if missing; resumed if it holds a store).
    camera : Camera, CameraIntrinsics or dict, optional
        Intrinsics (validated); default: ``SOURCE/camera.json``.
    feature_settings, match_settings : optional
        Defaults of ``FeatureSettings`` and ``MatchSettings``. A resumed store must have been
        built with the same settings.
    pairs : str
        ``"all"`` (every pair), ``"shortlist"`` (each image with its ``shortlist_k`` most voted
        images) or ``"auto"`` (all up to ``AUTO_SHORTLIST_ABOVE`` images, else the shortlist).
    shortlist_k : int
        Candidates an image for the shortlist.
    batch_size : int
        Pairs a transaction.
    progress : bool
        Report progress (a bar on a terminal, a few log lines otherwise; see vmserv.progress).
    report : callable, optional
        Called with a line for each image that cannot be read (default: a logged warning).

    Returns
    -------
    BuildReport
    """
    fs = feature_settings or FeatureSettings()
    ms = match_settings or MatchSettings()
    if pairs not in ("auto", "all", "shortlist"):
        raise ValueError(f"memory build: pairs must be auto, all or shortlist, got {pairs!r}")
    check_int(shortlist_k, "shortlist_k", 1)
    check_int(batch_size, "batch_size", 1)
    source = Path(source)
    folder, files, rejected = list_images(source)
    if camera is None:
        cam_file = source / "camera.json"
        if not cam_file.exists():
            cam_file = folder / "camera.json"
        camera = Camera.load(cam_file).to_dict()
    else:
        camera = as_camera(camera).to_dict()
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
        with store.transaction():
            for key, value in (
                ("camera", camera),
                ("feature_settings", fs.to_dict()),
                ("match_settings", ms.to_dict()),
            ):
                old = store.get_meta(key)
                if old is None:
                    store.set_meta(key, value)
                elif old != value:
                    raise ValueError(
                        f"memory build: the store {out} was built with another {key} "
                        f"({old}); build into a new folder"
                    )
            store.set_build_state(images_done=0, pairs_total=None, pairs_done=0, **state)
        # 1. Features, one transaction an image.
        stored = store.image_rows()
        present = {p.name for p in files}
        with store.transaction():
            for name in sorted(set(stored) - present):
                store.delete_image(name)
                copy_path(store.image_dir, name).unlink(missing_ok=True)
        for path in track(files, desc="features", unit="images", enabled=progress, logger=_log):
            try:
                data = path.read_bytes()
            except OSError as exc:
                data, unreadable = b"", f"cannot read the file ({exc.strerror or exc})"
            else:
                unreadable = None
            sha = hashlib.sha256(data).hexdigest()
            name = path.name
            if unreadable is None and name in stored and stored[name][1] == sha:
                rep.skipped_images += 1
                continue
            try:
                if unreadable is not None:
                    raise ValueError(unreadable)
                grey = read_grey(data, path, camera)
            except ValueError as exc:
                rep.failures.append((str(path), str(exc)))
                say(f"memory build: skipped {path}: {exc}")
                if name in stored:
                    with store.transaction():
                        store.delete_image(name)
                continue
            feats = extract_features(grey, fs)
            write_image(copy_path(store.image_dir, name), grey, "memory image copy")
            with store.transaction():
                if name in stored:
                    store.delete_image(name)
                store.put_image(
                    name, str(path), (grey.shape[1], grey.shape[0]), sha, feats.points,
                    feats.descriptors,
                )  # fmt: skip
                state["images_done"] = rep.skipped_images + rep.new_images + 1 + len(rep.failures)
                store.set_build_state(pairs_total=None, pairs_done=0, **state)
            rep.new_images += 1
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

        # 2. Pairs, in small transactions.
        use_shortlist = pairs == "shortlist" or (
            pairs == "auto" and len(names) > AUTO_SHORTLIST_ABOVE
        )
        if use_shortlist:
            candidates = _shortlist(store, shortlist_k)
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

        batch: list[tuple[tuple[int, int], PairMatch]] = []

        def flush() -> None:
            nonlocal pairs_done
            with store.transaction():
                for ids, pm in batch:
                    store.put_pair(
                        ids, pm.num_putative, pm.pairs, pm.G, pm.rms_error_px,
                        pm.model, pm.fundamental,
                    )  # fmt: skip
                store.set_build_state(pairs_done=pairs_done + len(batch), **state)
            pairs_done += len(batch)
            batch.clear()

        for a, b in track(todo, desc="pairs", unit="pairs", enabled=progress, logger=_log):
            pm = _match(feats_of(a), feats_of(b), ms, seed=pair_seed(a, b, ms.seed))
            batch.append(((rows[a][0], rows[b][0]), pm))
            rep.new_pairs += 1
            if len(batch) >= batch_size:
                flush()
        if batch:
            flush()
        with store.transaction():
            state["complete"] = True
            store.set_build_state(pairs_done=pairs_done, **state)
        rep.num_edges = len(store.edges(ms.min_matches))
    finally:
        store.close()
    return rep


def _shortlist(store: MemoryStore, k: int) -> list[tuple[str, str]]:
    """Pairs (a < b by name) of each image with its k most voted other images (the FLANN
    index is seeded, so that the shortlist, hence the memory, is repeatable)."""
    names, desc, owners = store.all_descriptors()
    index = RetrievalIndex(names, desc, owners, backend="flann")
    out: set[tuple[str, str]] = set()
    for i, n in enumerate(names):
        ranked = [v for v in index.rank(desc[owners == i], k=6) if v.index != i][:k]
        for v in ranked:
            out.add((min(n, v.name), max(n, v.name)))
    return sorted(out)
