"""Draw the walker of the run-condition presets: vmserv/data/conditions/people/walker.png.

A figure (head, torso, arms, legs) in textured clothes on a plain backdrop, 120 x 320 grey
texels, drawn from a seeded random texture: a quad with corners of its own, which the KLT will
track when it crosses the view (docs/conditions.md).

python examples/make_walker_image.py [--out python/vmserv/data/conditions/people/walker.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

OUT = Path(__file__).resolve().parents[1] / "python/vmserv/data/conditions/people/walker.png"


def walker(seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    w, h = 120, 320
    backdrop = cv2.GaussianBlur(rng.normal(0, 12, (h, w)).astype(np.float32), (0, 0), 6) + 175
    mask = np.zeros((h, w), np.uint8)
    cv2.circle(mask, (60, 34), 22, 255, -1)  # head
    cv2.rectangle(mask, (32, 60), (88, 180), 255, -1)  # torso
    cv2.line(mask, (34, 66), (14, 170), 255, 14)  # arms
    cv2.line(mask, (86, 66), (106, 170), 255, 14)
    cv2.line(mask, (46, 176), (38, 310), 255, 20)  # legs
    cv2.line(mask, (74, 176), (84, 310), 255, 20)
    clothes = cv2.GaussianBlur(rng.normal(0, 40, (h, w)).astype(np.float32), (0, 0), 1.5) + 70
    stripes = 25 * np.sign(np.sin(np.arange(h) / 5.0))[:, None]
    clothes[60:180] += stripes[60:180]
    image = np.where(mask > 0, clothes, backdrop)
    return np.clip(image, 0, 255).astype(np.uint8)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), walker())
    print(args.out)


if __name__ == "__main__":
    main()
