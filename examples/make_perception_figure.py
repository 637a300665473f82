"""The figure of docs/perception.md: ``vmserv match`` on OpenCV's graf1 -> graf3 pair, drawn by
``vmserv.memory.match_drawing.draw_matches`` and scaled to 0.4 for the page.

Run: ``python examples/make_perception_figure.py`` (needs Debian's opencv-doc).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2

from vmserv.image_files import write_image
from vmserv.memory.image_pair import match_images
from vmserv.memory.match_drawing import draw_matches
from vmserv.sim.scene import load_grey_image

DATA = Path("/usr/share/doc/opencv-doc/examples/data")
OUT = Path(__file__).resolve().parents[1] / "docs" / "perception" / "match_graf.png"


def main() -> None:
    a = load_grey_image(DATA / "graf1.png", "graf1")
    b = load_grey_image(DATA / "graf3.png", "graf3")
    result = match_images(a, b)
    r = result.to_json_dict()
    with tempfile.TemporaryDirectory() as tmp:
        full = cv2.imread(str(draw_matches(a, b, result, Path(tmp) / "m.png")))
    half = cv2.resize(full, None, fx=0.4, fy=0.4, interpolation=cv2.INTER_AREA)
    write_image(OUT, half, "figure")
    print(f"{r['num_matches']} verified of {r['num_putative']} putative matches, "
          f"rms {r['rms_error_px']:.2f} px; wrote {OUT}")  # fmt: skip


if __name__ == "__main__":
    main()
