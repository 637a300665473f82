"""The picture of two images' verified matches (``vmserv match --draw``)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from vmserv.image_files import write_image
from vmserv.memory.features import as_grey
from vmserv.memory.image_pair import ImagePairMatch

__all__ = ["draw_matches"]


def draw_matches(
    image_a: np.ndarray, image_b: np.ndarray, result: ImagePairMatch, out: str | Path
) -> Path:
    """Draw a beside b, the verified matches as green lines, b's outline mapped into a by aGb.

    Parameters
    ----------
    image_a, image_b : ndarray
        The two (H, W) uint8 grey (or BGR) images matched.
    result : ImagePairMatch
        What :func:`vmserv.memory.image_pair.match_images` returned for them.
    out : str or Path
        Picture file (its extension chooses the format).

    Returns
    -------
    Path
        ``out``.
    """
    a = cv2.cvtColor(as_grey(image_a), cv2.COLOR_GRAY2BGR)
    b = cv2.cvtColor(as_grey(image_b), cv2.COLOR_GRAY2BGR)
    G = result.match.G
    if G is not None:  # b's frame as a sees it
        h, w = b.shape[:2]
        corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64).reshape(-1, 1, 2)
        outline = cv2.perspectiveTransform(corners, G)
        if np.all(np.isfinite(outline)) and np.abs(outline).max() < 1e6:
            cv2.polylines(a, [np.rint(outline).astype(np.int32)], True, (0, 200, 255), 2)
    kp_a = [cv2.KeyPoint(float(u), float(v), 4.0) for u, v in result.features_a.points]
    kp_b = [cv2.KeyPoint(float(u), float(v), 4.0) for u, v in result.features_b.points]
    dm = [cv2.DMatch(int(i), int(j), 0.0) for i, j in result.match.pairs]
    canvas = cv2.drawMatches(
        a,
        kp_a,
        b,
        kp_b,
        dm,
        None,
        matchColor=(0, 200, 0),
        singlePointColor=(160, 160, 160),
        flags=cv2.DrawMatchesFlags_NOT_DRAW_SINGLE_POINTS,
    )
    return write_image(out, canvas, "--draw")
