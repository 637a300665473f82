"""The DoG/SIFT detector kind: matches survive a 2x change of altitude either way (checked
against the simulator's true homography), plugs into the registry, and leaves today's default
settings, hence the stores built with them, as they were."""

from __future__ import annotations

import numpy as np
import pytest
from planar_views import default_scene, down_pose, image_from_plane

from vmserv.memory.features import (
    DogSettings,
    FeatureSettings,
    descriptor_kinds,
    detector_kinds,
    extract_features,
    register_detector,
)
from vmserv.memory.matching import MatchSettings, match_features

DOG = FeatureSettings(detector="dog")


@pytest.fixture(scope="module")
def scene():
    return default_scene()


def _corner_error(aGb: np.ndarray, wMa: np.ndarray, wMb: np.ndarray) -> float:
    """Mean distance in a between b's four corners mapped by aGb and by the true homography."""
    true = image_from_plane(wMa) @ np.linalg.inv(image_from_plane(wMb))
    c = np.array([[0, 0, 1], [640, 0, 1], [640, 480, 1], [0, 480, 1]], np.float64).T
    p, q = aGb @ c, true @ c
    return float(np.mean(np.linalg.norm(p[:2] / p[2] - q[:2] / q[2], axis=0)))


@pytest.mark.parametrize("height", [0.4, 1.6])
def test_dog_matches_views_at_half_and_twice_the_altitude(scene, height):
    wMa = down_pose(0.1, 0.05, 0.8, 0.3)
    wMb = down_pose(0.12, 0.0, height, -0.4)
    a, b = scene.render(wMa, seed=1), scene.render(wMb, seed=2)
    new = match_features(extract_features(a, DOG), extract_features(b, DOG), MatchSettings(), 3)
    assert new.G is not None and new.num_matches >= 25  # twice the edge minimum
    assert _corner_error(new.G, wMa, wMb) < 3.0
    # Harris points described at one size (today's default) do not survive the change.
    old = match_features(extract_features(a), extract_features(b), MatchSettings(), 3)
    assert old.num_matches < new.num_matches / 3


def test_dog_features_have_the_store_layout_and_honour_the_cap(scene):
    img = scene.render(down_pose(0.0, 0.0), seed=4)
    f = extract_features(img, FeatureSettings(detector="dog", max_points=150))
    assert 100 <= len(f) <= 150
    assert f.points.dtype == np.float64 and f.points.shape == (len(f), 2)
    assert f.descriptors.dtype == np.float32 and f.descriptors.shape == (len(f), 128)
    assert np.allclose(np.linalg.norm(f.descriptors, axis=1), 1.0, atol=1e-5)
    again = extract_features(img, FeatureSettings(detector="dog", max_points=150))
    assert np.array_equal(f.points, again.points)  # repeatable


def test_registry_and_settings_checks():
    assert detector_kinds()[:2] == ["harris", "dog"]
    assert "sift" in descriptor_kinds()
    with pytest.raises(ValueError, match=r"feature settings.detector: expected one of \('harris'"):
        FeatureSettings(detector="fast")
    with pytest.raises(ValueError, match="'dog' detector describes its points with 'sift'"):
        FeatureSettings(detector="dog", descriptor="invariants")
    with pytest.raises(ValueError, match=r"feature settings.detector.contrast_threshold: expected"):
        FeatureSettings(detector={"kind": "dog", "contrast_threshold": -1.0})
    with pytest.raises(
        ValueError, match=r"^dog detector.edge_threshold: expected a finite number > 1"
    ):
        DogSettings(edge_threshold=1.0)
    with pytest.raises(ValueError, match="detector kind"):
        register_detector("", lambda g, s: None)


def test_default_settings_are_stored_as_before_and_read_back():
    # A store written before the detector existed holds exactly these keys: it still resumes.
    d = FeatureSettings().to_dict()
    assert sorted(d) == sorted(
        ["descriptor", "max_points", "min_distance_px", "quality", "harris_k", "block_size",
         "border_px", "sift_size_px", "invariant_scales"]
    )  # fmt: skip
    assert FeatureSettings.from_dict(d) == FeatureSettings()
    dog = FeatureSettings(detector="dog", max_points=800)
    assert FeatureSettings.from_dict(dog.to_dict()) == dog
    assert sorted(MatchSettings().to_dict()) == sorted(
        ["ratio", "mutual", "threshold_px", "max_iterations", "min_matches", "seed"]
    )
    refined = MatchSettings(refine=True, estimator="magsac")
    assert MatchSettings.from_dict(refined.to_dict()) == refined


@pytest.mark.parametrize("octave", [0, 1])
def test_a_pyramid_from_octave_0_or_1_finds_the_full_pyramid_s_points_where_it_puts_them(
    scene, octave
):
    """A query described at scale (``first_octave=0``: the pyramid from the image itself,
    not doubled; 1: from the image halved): its points are the full pyramid's own points
    (OpenCV's, from the doubled image) at the same pixels, and they match another view's
    full-pyramid points by the simulator's true homography."""
    wMa, wMb = down_pose(0.1, 0.05, 0.8, 0.3), down_pose(0.2, 0.0, 0.8, -0.2)
    a, b = scene.render(wMa, seed=1), scene.render(wMb, seed=2)
    full = extract_features(a, FeatureSettings(detector="dog", max_points=1000))
    quick_settings = FeatureSettings(detector=DogSettings(first_octave=octave), max_points=200)
    quick = extract_features(a, quick_settings)
    # from the image halved, the coarser octaves alone hold fewer points than the cap here
    assert len(quick) == 200 if octave == 0 else 100 <= len(quick) < 200, len(quick)
    assert quick.descriptors.shape == (len(quick), 128)
    # the same points: mutual nearest descriptors a few pixels apart, at the same position
    pairs = match_features(quick, full, MatchSettings(), 0, fundamental=False).pairs
    d = quick.points[pairs[:, 0]] - full.points[pairs[:, 1]]
    same = np.linalg.norm(d, axis=1) < 1.0
    # (the coarser octaves hold fewer points, localised less finely: a median offset of 0.26 px
    # from octave 1, 0.09 px from octave 0; no bias beyond the median's own spread)
    assert same.sum() >= (80, 45)[octave], same.sum()
    bias = np.median(d[same], axis=0)
    assert np.all(np.abs(bias) < (0.05, 0.1)[octave]), bias
    # and they match another view's memory points (the full pyramid) by the true homography
    pm = match_features(quick, extract_features(b, DOG), MatchSettings(), 3, fundamental=False)
    assert pm.num_matches >= (40, 25)[octave] and _corner_error(pm.G, wMa, wMb) < 2.0
    # the setting: -1, 0 or 1, stored only when not the default
    assert "dog_first_octave" not in DOG.to_dict()
    assert FeatureSettings.from_dict(quick_settings.to_dict()) == quick_settings
    assert quick_settings.to_dict()["dog_first_octave"] == octave
    with pytest.raises(ValueError, match=r"detector.first_octave: expected one of \(-1, 0, 1\)"):
        FeatureSettings(detector={"kind": "dog", "first_octave": 2})


def test_a_dog_memory_builds_stores_and_locates_a_view_from_half_the_altitude(small_base, tmp_path):
    from planar_views import overlap

    from vmserv.geometry.poses import pose_from_vector
    from vmserv.memory.build import build_memory
    from vmserv.memory.visual_memory import VisualMemory

    fs = FeatureSettings(detector="dog", max_points=300)
    rep = build_memory(small_base, tmp_path / "mem", feature_settings=fs)
    assert rep.num_images == 8 and rep.num_edges >= 7
    wMq = down_pose(0.05, -0.1, 0.4, 1.0)
    poses = {n: pose_from_vector(v) for n, v in _poses(small_base).items()}
    with VisualMemory.open(tmp_path / "mem") as mem:
        assert mem.feature_settings == fs  # read back from the store
        pts, desc = mem.store.features(mem.names[0])
        assert pts.dtype == np.float64 and desc.dtype == np.float32 and desc.shape[1] == 128
        loc = mem.locate(default_scene().render(wMq, seed=9))
    assert loc.located
    # The best view really overlaps the query (simulator truth: it sees most of its footprint).
    assert overlap(None, wMq, poses[loc.best()]) >= 0.5


def _poses(base) -> dict:
    import json

    return json.loads((base / "poses.json").read_text())
