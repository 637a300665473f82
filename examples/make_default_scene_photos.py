"""Regenerate the photographs of the default scene from scikit-image's bundled sample images.

The images ship inside the scikit-image wheel (no download). Each is converted to grey and some
are cropped; the results are the PNG files in python/vmserv/data/scenes/default/photos/. Their
sources and licences are listed in third_party_notes.md.

    python examples/make_default_scene_photos.py
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import skimage.data

OUT = Path(__file__).resolve().parents[1] / "python/vmserv/data/scenes/default/photos"


def grey(image: np.ndarray) -> np.ndarray:
    if image.ndim == 2:
        return image
    return cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    hubble = grey(skimage.data.hubble_deep_field())  # 872 x 1000
    photos = {
        "gravel": grey(skimage.data.gravel()),
        "immunohistochemistry": grey(skimage.data.immunohistochemistry()),
        "hubble_a": hubble[:512, :512],
        "grass": grey(skimage.data.grass()),
        "brick": grey(skimage.data.brick()),
        "hubble_b": hubble[360:872, 488:1000],
        "astronaut": grey(skimage.data.astronaut()),
        "coins": grey(skimage.data.coins()),
    }
    for name, image in photos.items():
        path = OUT / f"{name}.png"
        cv2.imwrite(str(path), np.ascontiguousarray(image), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        print(f"{path.name}: {image.shape[1]}x{image.shape[0]}, {path.stat().st_size // 1024} KB")


if __name__ == "__main__":
    main()
