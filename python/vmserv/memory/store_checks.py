"""The checks of the memory store's rows as they are read back, before any value is used.

An image's sizes and codec, its points ((n, 2), finite, within :data:`POINT_MARGIN_PX` of the
image) and descriptors ((n, d) of the stored dimension, finite; the uint8 codec's offsets finite
and steps positive), n the stored ``num_points``; a pair's counts (integers, 0 <= matches <=
putative), its matches ((m, 2), m the stored ``num_matches``, each index a point of its image),
G and aFb ((3, 3), finite, G of rank 3, aFb not zero), its model one of :data:`MODELS`, with aFb
exactly when it is ``fundamental``.

Each check raises ``ValueError`` saying what is wrong; :class:`vmserv.memory.store.MemoryStore`
turns it into the store's error naming the image or the pair.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vmserv.memory.store_codecs import CODECS, decode_descriptors, points_dtype

#: The largest descriptor dimension a stored image may declare (SIFT: 128).
MAX_DESCRIPTOR_DIM = 4096
#: How far (px) a stored point may lie outside its image (detectors keep them inside).
POINT_MARGIN_PX = 1.0
#: A pair's two-view models.
MODELS = ("homography", "fundamental")
#: The images table's columns :func:`checked_features` reads, in its order.
FEATURE_COLUMNS = (
    "num_points, descriptor_dim, width, height, points, descriptors, descriptor_codec, "
    "descriptor_params"
)

#: The images table's columns :func:`checked_image_info` reads, in its order.
IMAGE_INFO_COLUMNS = "image_id, source_path, width, height, sha256, num_points"


def count(value: Any, what: str, low: int = 0, high: int | None = None) -> int:
    """``value`` as an int in [low, high]; ValueError naming ``what`` (a damaged row)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{what} is {value!r}, not an integer")
    if value < low or (high is not None and value > high):
        bound = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{what} is {value}, expected {bound}")
    return value


def sized(b: Any, dtype: str, shape: tuple[int, ...], what: str) -> np.ndarray:
    """The little-endian blob ``b`` as an array of ``shape``; ValueError naming ``what`` unless
    it holds exactly that many values (or a non-finite one, for floats)."""
    if not isinstance(b, (bytes, bytearray, memoryview)):
        raise ValueError(f"{what}: {type(b).__name__}, not a blob")
    item = np.dtype(dtype).itemsize
    expected = int(np.prod(shape)) * item
    if len(b) != expected:
        raise ValueError(f"{what}: {len(b)} bytes, {expected} expected for {shape} {dtype} values")
    a = np.frombuffer(b, dtype=np.dtype(dtype).newbyteorder("<")).astype(dtype).reshape(shape)
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: non-finite values")
    return a


def homography(b: Any, what: str) -> np.ndarray:
    """A stored (3, 3) G: finite and of rank 3 (it is inverted to turn a pair around)."""
    G = sized(b, "float64", (3, 3), what)
    if np.linalg.matrix_rank(G) < 3:
        raise ValueError(f"{what} is singular (rank {np.linalg.matrix_rank(G)})")
    return G


def fundamental(b: Any, what: str) -> np.ndarray:
    """A stored (3, 3) aFb: finite, not zero."""
    F = sized(b, "float64", (3, 3), what)
    if not np.any(F):
        raise ValueError(f"{what} is zero")
    return F


def checked_image_info(row: tuple) -> dict:
    """``{column: value}`` of an image's row (the :data:`IMAGE_INFO_COLUMNS`), its sizes and
    number of points checked."""
    info = dict(zip(IMAGE_INFO_COLUMNS.split(", "), row))
    count(info["width"], "its width", 1)
    count(info["height"], "its height", 1)
    count(info["num_points"], "num_points")
    return info


def checked_features(row: tuple, with_points: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
    """(points (n, 2) float64 or None, descriptors (n, d) float32) of an image's row (the
    :data:`FEATURE_COLUMNS`), each checked."""
    num_points, dim, width, height, points_blob, desc_blob, codec, params = row
    n = count(num_points, "num_points")
    d = count(dim, "descriptor_dim", 1, MAX_DESCRIPTOR_DIM)
    desc = _checked_descriptors(desc_blob, params, codec, n, d)
    if not with_points:
        return None, desc
    w, h = count(width, "its width", 1), count(height, "its height", 1)
    points = sized(points_blob, points_dtype(codec), (n, 2), "its points").astype(np.float64)
    m = POINT_MARGIN_PX
    out = (points < -m).any(axis=1) | (points[:, 0] > w + m) | (points[:, 1] > h + m)
    if out.any():
        k = int(np.flatnonzero(out)[0])
        raise ValueError(
            f"its point {k} ({points[k, 0]:.6g}, {points[k, 1]:.6g}) lies outside its {w}x{h} image"
        )
    return points, desc


def _checked_descriptors(blob: Any, params: Any, codec: Any, n: int, d: int) -> np.ndarray:
    """The (n, d) float32 descriptors of an image's blobs in ``codec``, checked."""
    if codec not in CODECS:
        raise ValueError(f"its descriptor codec is {codec!r}, not one of {CODECS}")
    if codec == "float32":
        return sized(blob, "float32", (n, d), "its descriptors")
    sized(blob, "uint8", (n, d), "its descriptors")
    steps = sized(params, "float32", (n, 2), "its descriptor parameters")[:, 1]
    if n and not np.all(steps > 0):
        raise ValueError("its descriptor parameters hold a step <= 0")
    desc = decode_descriptors(blob, params, codec, d)
    if not np.all(np.isfinite(desc)):
        raise ValueError("its descriptors decode to non-finite values")
    return desc


def checked_pair(row: tuple, names: tuple[str, str]) -> tuple[int, np.ndarray, np.ndarray | None]:
    """(num_putative, matches (m, 2) int64, aGb or None) of a pair's row (num_putative,
    num_matches, matches, G, then the num_points of its images ``names``, a's first), checked."""
    putative = count(row[0], "num_putative")
    m = count(row[1], "num_matches", 0, putative)
    matches = sized(row[2], "int32", (m, 2), "its matches").astype(np.int64)
    for side, image, n in ((0, names[0], row[4]), (1, names[1], row[5])):
        n = count(n, f"the num_points of {image!r}")
        if m and (matches[:, side].min() < 0 or matches[:, side].max() >= n):
            bad = matches[:, side][(matches[:, side] < 0) | (matches[:, side] >= n)][0]
            raise ValueError(f"its matches name point {bad} of {image!r}, which has {n}")
    G = None if row[3] is None else homography(row[3], "its G")
    return putative, matches, G


def checked_model(model: Any, blob: Any) -> tuple[str, np.ndarray | None]:
    """(model, aFb or None) of a pair's ``model`` and ``fundamental`` columns, checked."""
    if model not in MODELS:
        raise ValueError(f"its model is {model!r}, not homography or fundamental")
    if (blob is None) != (model == "homography"):
        have = "no" if blob is None else "a"
        raise ValueError(f"its model is {model} with {have} fundamental matrix")
    return str(model), (None if blob is None else fundamental(blob, "its fundamental matrix"))
