"""Small memories for the tests: a few views of a synthetic planar scene."""

from __future__ import annotations

import functools
import shutil
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from planar_views import default_scene, grid_poses, write_dataset

from vmserv.memory.build import SerialRunner, match_pairs_task
from vmserv.memory.features import FeatureSettings
from vmserv.memory.store import MemoryStore

FAST = FeatureSettings(max_points=300)


class MatchingWith(SerialRunner):
    """A serial runner whose pair tasks match with ``match`` (a test's double of
    ``match_features``: one that fails, or counts)."""

    def __init__(self, match: Callable[..., Any]) -> None:
        self.match = match

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[tuple]) -> Iterator[Any]:
        if fn is match_pairs_task:
            fn = functools.partial(match_pairs_task, match=self.match)
        return super().map_unordered(fn, items)


def small_dataset(out: Path) -> tuple[Path, list[np.ndarray]]:
    """Eight views 0.35 m apart over the default scene, with random yaw."""
    poses = grid_poses((-0.5, 0.55), (-0.2, 0.2), 0.35, yaw_jitter=0.6, seed=2)
    return write_dataset(default_scene(), poses, out), poses


def copy_dataset(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def snapshot(folder: Path) -> dict:
    """Everything a build decides, by image name (ids and timestamps left out)."""
    with MemoryStore(folder) as s:
        names = s.image_names()
        feats = {n: s.features(n) for n in names}
        pairs = {}
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                pairs[(a, b)] = s.pair(a, b)
        hashes = {n: h for n, (_, h) in s.image_rows().items()}
    return {"names": names, "features": feats, "pairs": pairs, "hashes": hashes}


def assert_same_memory(x: dict, y: dict) -> None:
    assert x["names"] == y["names"]
    assert x["hashes"] == y["hashes"]
    for n in x["names"]:
        for a, b in zip(x["features"][n], y["features"][n]):
            np.testing.assert_array_equal(a, b)
    assert x["pairs"].keys() == y["pairs"].keys()
    for key, p in x["pairs"].items():
        q = y["pairs"][key]
        assert (p is None) == (q is None), key
        if p is None:
            continue
        assert p[0] == q[0], key
        np.testing.assert_array_equal(p[1], q[1])
        assert (p[2] is None) == (q[2] is None)
        if p[2] is not None:
            np.testing.assert_array_equal(p[2], q[2])
