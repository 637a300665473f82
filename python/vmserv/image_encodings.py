"""Raw camera frames as grey images: the pixel layouts of ``sensor_msgs/Image``.

A frame is described by its ``encoding``, ``height``, ``width``, ``step`` (bytes a row) and its
bytes, as a ROS camera driver publishes it and as a bag stores it. :func:`grey_image` checks each
field against the others and returns the (H, W) uint8 image the controller takes: a view of the
bytes for a packed ``mono8`` frame, one conversion (OpenCV's colour to grey) for the others.
Any other encoding is refused, by name.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

__all__ = ["ENCODINGS", "grey_image"]

#: the encodings read: name -> (channels, OpenCV conversion to grey or None)
ENCODINGS: dict[str, tuple[int, int | None]] = {
    "mono8": (1, None),
    "rgb8": (3, cv2.COLOR_RGB2GRAY),
    "bgr8": (3, cv2.COLOR_BGR2GRAY),
    "rgba8": (4, cv2.COLOR_RGBA2GRAY),
    "bgra8": (4, cv2.COLOR_BGRA2GRAY),
}
#: the largest frame read (pixels): the bound of vmserv.geometry.camera
MAX_PIXELS = 100_000_000


def _count(value: Any, name: str, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{what}: {name} must be a non-negative integer, got {value!r}")
    return int(value)


def grey_image(
    encoding: str, height: Any, width: Any, step: Any, data: Any, what: str = "image"
) -> np.ndarray:
    """The (height, width) uint8 grey image of a raw frame.

    Parameters
    ----------
    encoding : str
        One of :data:`ENCODINGS`.
    height, width, step : int
        Rows, columns and bytes a row (``step >= width * channels``).
    data : bytes-like
        ``step * height`` bytes (``bytes``, ``array.array('B')``, a uint8 array, a list of ints).
    what : str
        Named in the errors (the topic, the bag message).

    Raises
    ------
    ValueError
        Naming ``what`` and the field: an unknown encoding, an empty frame, a step too short for
        the width, or data that is not ``step * height`` bytes.
    """
    if encoding not in ENCODINGS:
        raise ValueError(
            f"{what}: encoding {encoding!r} is not read (expected one of {', '.join(ENCODINGS)})"
        )
    channels, conversion = ENCODINGS[encoding]
    h, w, s = (
        _count(height, "height", what),
        _count(width, "width", what),
        _count(step, "step", what),
    )
    if h == 0 or w == 0:
        raise ValueError(f"{what}: an empty frame ({w}x{h} pixels)")
    if h * w > MAX_PIXELS:
        raise ValueError(f"{what}: a frame of {w}x{h} pixels is larger than {MAX_PIXELS:.0e}")
    if s < w * channels:
        raise ValueError(
            f"{what}: step {s} is shorter than a row of {w} {encoding} pixels "
            f"({w * channels} bytes)"
        )
    if isinstance(data, list):
        try:
            data = np.asarray(data, dtype=np.uint8)
        except (OverflowError, TypeError, ValueError):
            raise ValueError(f"{what}: data must be bytes (integers 0-255)") from None
    buf = np.frombuffer(data, dtype=np.uint8)
    if buf.size != s * h:
        raise ValueError(
            f"{what}: {buf.size} bytes of data for {h} rows of {s} bytes ({s * h} expected)"
        )
    rows = buf.reshape(h, s)[:, : w * channels]
    if conversion is None:
        return rows if s == w else np.ascontiguousarray(rows)
    return cv2.cvtColor(rows.reshape(h, w, channels), conversion)
