"""Writing image files: the format checked before encoding, the file replaced atomically.

``cv2.imwrite`` raises OpenCV's own error on an unknown extension and returns ``False`` on a
full disk without saying why; :func:`write_image` says which file and what went wrong, and
never leaves a half-written file in place of a good one.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

__all__ = ["check_image_format", "write_image"]


def check_image_format(path: str | Path, what: str = "image") -> None:
    """``ValueError`` naming ``what`` when ``path``'s extension is no format OpenCV writes."""
    import cv2

    path = Path(path)
    if not path.suffix or not cv2.haveImageWriter(str(path)):
        raise ValueError(
            f"{what}: {path}: {path.suffix or 'no extension'} is not an image format vmserv "
            "writes (use .png, .jpg, .bmp, .tif, .pgm)"
        )


def write_image(path: str | Path, image: np.ndarray, what: str = "image") -> Path:
    """Write ``image`` ((H, W) or (H, W, 3) uint8) to ``path``, in the format of its extension.

    The image is encoded in memory, written beside ``path`` and renamed over it, so that a
    failure (a full disk, a folder that cannot be written) leaves any earlier file intact.

    Parameters
    ----------
    path : str or Path
        The file to write; its extension chooses the format (``.png``, ``.jpg``, ...).
    image : ndarray
        The picture.
    what : str
        How messages name the file (an option such as ``--out``).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        When the extension names no image format OpenCV writes.
    OSError
        When the file cannot be written (the message names it and the reason).
    """
    import cv2

    path = Path(path)
    check_image_format(path, what)
    try:
        ok, data = cv2.imencode(path.suffix, image)
    except cv2.error as exc:
        raise ValueError(f"{what}: cannot encode the image as {path.suffix}: {exc}") from None
    if not ok:
        raise ValueError(f"{what}: cannot encode the image as {path.suffix}")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data.tobytes())
        tmp.replace(path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OSError(exc.errno, f"{what}: cannot write {path}: {exc.strerror}") from None
    return path
