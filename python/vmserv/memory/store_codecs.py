"""How the memory store keeps arrays: little-endian blobs, and the codecs of its descriptors.

``float32``: points float64, descriptors float32. ``uint8``: points float32, each descriptor row
quantized to 256 levels between its own minimum and maximum, with the (n, 2) float32
(offset, step) of the rows beside it (the ``descriptor_params`` blob).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "CODECS",
    "decode_descriptors",
    "encode_descriptors",
    "from_blob",
    "points_dtype",
    "to_blob",
]

#: Descriptor codecs of the images table.
CODECS = ("float32", "uint8")


def to_blob(a: np.ndarray, dtype: str) -> bytes:
    """``a`` as little-endian ``dtype`` bytes."""
    return np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()


def from_blob(b: bytes, dtype: str, cols: int) -> np.ndarray:
    """The array of :func:`to_blob`'s bytes, (n, cols) (flat when ``cols`` is 0)."""
    a = np.frombuffer(b, dtype=np.dtype(dtype).newbyteorder("<")).astype(dtype)
    return a.reshape(-1, cols) if cols else a


def encode_descriptors(descriptors: np.ndarray, codec: str) -> tuple[bytes, bytes | None]:
    """The ``descriptors`` and ``descriptor_params`` blobs of (n, d) descriptors in ``codec``.

    ``uint8``: each row r is stored as q = round((r - min r) / step), step = (max r - min r) /
    255 (1 for a constant row), with (min r, step) as float32; :func:`decode_descriptors` gives
    back min r + q step, within step / 2 of every component (any descriptor kind, signed or not).
    """
    d = np.asarray(descriptors, np.float32)
    if d.ndim != 2:
        raise ValueError(f"descriptors: expected an (n, d) array, got shape {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ValueError("descriptors: not all finite")
    if codec == "float32":
        return to_blob(d, "float32"), None
    if codec != "uint8":
        raise ValueError(f"descriptor codec: expected one of {CODECS}, got {codec!r}")
    lo = d.min(axis=1, initial=0.0) if d.shape[1] == 0 else d.min(axis=1)
    hi = d.max(axis=1, initial=0.0) if d.shape[1] == 0 else d.max(axis=1)
    step = (hi - lo) / np.float32(255.0)
    step = np.where(step > 0, step, np.float32(1.0)).astype(np.float32)
    q = np.rint((d - lo[:, None]) / step[:, None])
    q = np.clip(q, 0, 255).astype(np.uint8)
    return q.tobytes(), to_blob(np.column_stack([lo, step]), "float32")


def decode_descriptors(blob: bytes, params: bytes | None, codec: str, dim: int) -> np.ndarray:
    """(n, dim) float32 descriptors from their blobs (see :func:`encode_descriptors`)."""
    if codec == "float32":
        return from_blob(blob, "float32", dim)
    if codec != "uint8":
        raise ValueError(f"descriptor codec {codec!r} is not one of {CODECS}")
    q = np.frombuffer(blob, np.uint8).reshape(-1, dim)
    p = from_blob(params, "float32", 2)
    if len(p) != len(q):
        raise ValueError("descriptor parameters do not match the descriptors")
    return (p[:, :1] + q.astype(np.float32) * p[:, 1:]).astype(np.float32)


def points_dtype(codec: str) -> str:
    """The dtype points are stored in beside descriptors of ``codec``."""
    return "float32" if codec == "uint8" else "float64"
