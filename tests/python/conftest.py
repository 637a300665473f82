"""Shared fixtures: the default scene and ground-truth image paths through it."""

from __future__ import annotations

import pytest

from vmserv.geometry.poses import look_down_pose
from vmserv.sim.scene import Scene
from vmserv.testing import ground_truth_path


@pytest.fixture(scope="session")
def scene() -> Scene:
    return Scene.load("default")


@pytest.fixture(scope="session")
def gt_path_cache(scene):
    cache: dict = {}

    def get(route: tuple, yaw_goal: float = 0.0):
        key = (route, yaw_goal)
        if key not in cache:
            views = [look_down_pose(x, y, 0.8) for x, y in route]
            views[-1] = look_down_pose(route[-1][0], route[-1][1], 0.8, yaw=yaw_goal)
            cache[key] = (ground_truth_path(scene.render, views, scene.camera), views)
        return cache[key]

    return get


@pytest.fixture(scope="session")
def small_base(tmp_path_factory):
    """Eight views of the default scene as ``vmserv scene acquire`` writes them (shared)."""
    from memory_fixtures import small_dataset

    return small_dataset(tmp_path_factory.mktemp("small_base") / "scene")[0]


@pytest.fixture(scope="session")
def small_memory(small_base, tmp_path_factory):
    """The memory of ``small_base`` (complete; tests copy it before damaging it)."""
    from memory_fixtures import FAST

    from vmserv.memory.build import build_memory

    mem = tmp_path_factory.mktemp("small_memory") / "mem"
    build_memory(small_base, mem, feature_settings=FAST)
    return mem


@pytest.fixture
def quadrant_photo(tmp_path):
    """A photograph file of four coloured quadrants and the RGB colour of each, by its corner
    ("tl", "tr", "bl", "br": top-left ... bottom-right as the file reads)."""
    import cv2
    import numpy as np

    photo = np.zeros((60, 80, 3), np.uint8)  # BGR
    photo[:30, :40] = (0, 0, 255)  # top-left red
    photo[:30, 40:] = (0, 255, 0)  # top-right green
    photo[30:, :40] = (255, 0, 0)  # bottom-left blue
    photo[30:, 40:] = (255, 255, 255)  # bottom-right white
    path = tmp_path / "photo.png"
    cv2.imwrite(str(path), photo)
    colours = {"tl": (255, 0, 0), "tr": (0, 255, 0), "bl": (0, 0, 255), "br": (255, 255, 255)}
    return path, colours
