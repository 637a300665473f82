"""Base acquisition: deterministic for a seed; consecutive views of the default scene overlap."""

from __future__ import annotations

import json

import cv2
import networkx as nx
import numpy as np
import pytest

from vmserv.geometry.camera import Camera
from vmserv.sim.acquisition import (
    MAX_LISTED_POSES,
    AcquisitionSettings,
    acquire,
    load_poses,
    plan_views,
)
from vmserv.sim.scene import Scene


@pytest.fixture(scope="module")
def scene():
    return Scene.default()


@pytest.fixture(scope="module")
def base(scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("base")
    return acquire(scene, out, progress=False)


def plane_homography(cam, wMc):
    """Pixel homography from the plane z = 0 (world x, y) to the image of a camera at wMc."""
    cMw = np.linalg.inv(wMc)
    return cam.K @ np.column_stack([cMw[:3, 0], cMw[:3, 1], cMw[:3, 3]])


def harris(image):
    pts = cv2.goodFeaturesToTrack(image, 400, 0.01, 7, useHarrisDetector=True, k=0.04)
    return np.zeros((0, 2)) if pts is None else pts.reshape(-1, 2)


def shared_points(cam, img_a, wMa, img_b, wMb, tol=1.5):
    """Harris points of view a whose ground-truth transfer lands within tol px of a Harris point
    of view b."""
    pa, pb = harris(img_a), harris(img_b)
    if len(pa) == 0 or len(pb) == 0:
        return 0
    G = plane_homography(cam, wMb) @ np.linalg.inv(plane_homography(cam, wMa))
    q = np.column_stack([pa, np.ones(len(pa))]) @ G.T
    q = q[:, :2] / q[:, 2:]
    inside = (q[:, 0] >= 0) & (q[:, 0] < cam.width) & (q[:, 1] >= 0) & (q[:, 1] < cam.height)
    q = q[inside]
    d = np.linalg.norm(q[:, None, :] - pb[None, :, :], axis=2).min(axis=1)
    return int((d < tol).sum())


def test_base_files_and_formats(base, scene):
    out = base.out_dir
    names = sorted(p.name for p in (out / "images").glob("*.png"))
    assert names == base.images and names[0] == "0000.png" and len(names) >= 40
    cam = json.loads((out / "camera.json").read_text())
    assert cam == {"px": 600.0, "py": 600.0, "u0": 320.0, "v0": 240.0, "width": 640, "height": 480}
    assert Camera.load(out).to_intrinsics().K.tolist() == scene.camera.K.tolist()
    poses = load_poses(out)
    assert sorted(poses) == names
    for n in names[:5]:
        np.testing.assert_allclose(poses[n], base.poses[n], atol=1e-12)
        img = cv2.imread(str(out / "images" / n), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(img, scene.render(poses[n]))
    meta = json.loads((out / "acquisition.json").read_text())
    assert meta["settings"] == AcquisitionSettings.from_dict(scene.acquisition).to_dict()
    assert [v["image"] for v in meta["views"]] == names
    # Every kept view sees at least min_coverage of texture, every skipped one less.
    s = AcquisitionSettings.from_dict(scene.acquisition)
    assert all(v.coverage >= s.min_coverage for v in base.views if v.kept)
    assert all(v.coverage < s.min_coverage for v in base.views if not v.kept)
    assert base.skipped > 0  # the empty middle of the U


def test_acquisition_is_deterministic_for_a_seed(scene, tmp_path):
    settings = AcquisitionSettings(spacing=0.45, seed=7)
    a = acquire(scene, tmp_path / "a", settings, progress=False)
    b = acquire(scene, tmp_path / "b", settings, progress=False)
    assert a.images == b.images
    for n in a.images:
        assert (tmp_path / "a/images" / n).read_bytes() == (tmp_path / "b/images" / n).read_bytes()
    assert (tmp_path / "a/poses.json").read_text() == (tmp_path / "b/poses.json").read_text()
    c = plan_views(scene, settings.replace(seed=8))
    moved = [np.abs(u.wMc - v.wMc).max() for u, v in zip(plan_views(scene, settings), c)]
    assert min(moved) > 0.0  # another seed moves every pose


def test_existing_base_is_not_overwritten_silently(scene, tmp_path):
    settings = AcquisitionSettings(spacing=0.6)
    acquire(scene, tmp_path, settings, progress=False)
    with pytest.raises(ValueError, match="already holds"):
        acquire(scene, tmp_path, settings, progress=False)
    again = acquire(scene, tmp_path, settings.replace(spacing=0.9), overwrite=True, progress=False)
    assert sorted(p.name for p in (tmp_path / "images").glob("*.png")) == again.images


def test_settings_are_checked():
    with pytest.raises(ValueError, match="acquisition.min_coverage"):
        AcquisitionSettings(min_coverage=1.5)
    with pytest.raises(ValueError, match="acquisition.seed"):
        AcquisitionSettings(seed=-1)
    with pytest.raises(ValueError, match="unknown field"):
        AcquisitionSettings.from_dict({"spacin": 0.2})
    pose = [0.1, 0.2, 0.8, 3.14159, 0.0, 0.0]
    assert len(AcquisitionSettings(poses=[pose] * MAX_LISTED_POSES).poses) == MAX_LISTED_POSES
    with pytest.raises(
        ValueError, match=r"acquisition\.poses: 10001 poses listed \(at most 10000\)"
    ):
        AcquisitionSettings(poses=[pose] * (MAX_LISTED_POSES + 1))


@pytest.mark.slow
def test_consecutive_views_overlap(base, scene):
    """Consecutive views that are grid neighbours share Harris points (transferred by the
    ground-truth homography onto Harris points of the next view); only the jumps across the empty
    middle of the U are not neighbours. Grid neighbours that overlap link the whole base into one
    connected overlap graph."""
    cam = scene.camera
    out = base.out_dir / "images"
    images = {n: cv2.imread(str(out / n), cv2.IMREAD_GRAYSCALE) for n in base.images}
    kept = [v for v in base.views if v.kept]
    cell = {n: (v.row, v.col) for n, v in zip(base.images, kept)}
    neighbours = 0
    for a, b in zip(base.images, base.images[1:]):
        (ra, ca), (rb, cb) = cell[a], cell[b]
        if abs(ra - rb) + abs(ca - cb) == 1:
            neighbours += 1
            n = shared_points(cam, images[a], base.poses[a], images[b], base.poses[b])
            assert n >= 25, f"{a} -> {b}: {n} shared Harris points"
    assert neighbours >= 0.9 * (len(base.images) - 1)

    by_cell = {c: n for n, c in cell.items()}
    graph = nx.Graph()
    graph.add_nodes_from(base.images)
    for (r, c), n in by_cell.items():
        for nb in ((r + 1, c), (r, c + 1)):
            m = by_cell.get(nb)
            if m and shared_points(cam, images[n], base.poses[n], images[m], base.poses[m]) >= 20:
                graph.add_edge(n, m)
    assert nx.is_connected(graph)


def test_overlap_measure_finds_nothing_between_far_views(scene):
    """Control for the overlap test: the demo's start and goal views share no photograph."""
    start, goal = scene.demo["start"], scene.demo["goal"]
    n = shared_points(scene.camera, scene.render(start), start, scene.render(goal), goal)
    assert n <= 3
