"""Pairwise geometry beyond a homography: GRIC model selection, the essential-matrix pose and
its degenerate cases, and the model recorded by the store; against the simulator's truth (the
shipped 3D scene ``room``, the planar ``default`` scene)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import cv2
import numpy as np
import pytest
import room_views as rv

from vmserv.geometry.poses import look_down_pose, pose_from_vector, rotation_angle, se3_exp
from vmserv.memory.features import extract_features
from vmserv.memory.matching import MatchSettings, match_descriptors, verify_matches
from vmserv.memory.point_pairs import camera_matrix, normalized
from vmserv.memory.relative_pose import (
    essential_from_fundamental,
    relative_pose,
    sampson_residuals_essential,
)
from vmserv.memory.store import MemoryStore
from vmserv.memory.two_view_geometry import gric

MS = MatchSettings()


def _verify(fa, fb, seed=7, **kw):
    put = match_descriptors(fa.descriptors, fb.descriptors, MS.ratio, MS.mutual)
    return verify_matches(fa.points, fb.points, put, MS, seed, **kw)


@pytest.mark.slow
def test_planar_pairs_keep_their_homography_verification_exactly(scene):
    """Every pair of ten overlapping views of the planar default scene: the same edges, the
    same matches and the same homography as the homography-only verification."""
    poses = [look_down_pose(x, y, 0.8, yaw=0.3 * k) for k, (x, y) in enumerate(
        [(0.3, 0.3), (0.5, 0.3), (0.7, 0.35), (0.3, 0.5), (0.55, 0.55), (0.75, 0.5),
         (0.4, 0.7), (0.6, 0.75), (1.0, 0.3), (1.2, 0.35)])]  # fmt: skip
    feats = [extract_features(scene.render(M)) for M in poses]
    edges = 0
    for i in range(len(feats)):
        for j in range(i + 1, len(feats)):
            h = _verify(feats[i], feats[j], fundamental=False)
            both = _verify(feats[i], feats[j])
            assert both.model == "homography" and both.fundamental is None, (i, j)
            np.testing.assert_array_equal(both.pairs, h.pairs)
            assert (both.G is None) == (h.G is None)
            if h.G is not None:
                np.testing.assert_array_equal(both.G, h.G)
            edges += h.is_edge(MS.min_matches)
    assert edges >= 15  # the views overlap: the comparison covers real edges


def test_gric_chooses_the_fundamental_matrix_on_the_rooms_non_planar_pairs():
    """Consecutive base views of the room (walls, floor, a box): most pairs are verified by a
    fundamental matrix, whose inliers satisfy the true epipolar geometry; it explains far more
    matches than the homography of the dominant plane."""
    poses = rv.base_poses()
    K = camera_matrix(rv.camera())
    chosen = 0
    for i in range(len(poses) - 1):
        fa, fb = rv.features(poses[i]), rv.features(poses[i + 1])
        pm = _verify(fa, fb)
        if pm.model != "fundamental":
            continue
        chosen += 1
        h = _verify(fa, fb, fundamental=False)
        assert pm.num_matches >= 1.2 * h.num_matches
        # the inliers against the true essential matrix (a = view i, b = view i + 1)
        T = rv.true_relative(poses[i], poses[i + 1])
        xa = normalized(fa.points[pm.pairs[:, 0]], K)
        xb = normalized(fb.points[pm.pairs[:, 1]], K)
        t_unit = T[:3, 3] / np.linalg.norm(T[:3, 3])
        r = 600.0 * sampson_residuals_essential(T[:3, :3], t_unit, xa, xb)
        assert np.percentile(np.abs(r), 95) < 1.5, i
        # aFb (p_a^T aFb p_b = 0) against the truth: its essential matrix K^T aFb K = aEb
        # (bEa = aEb^T) decomposes into the true motion. The uncalibrated 8-point F verifies
        # matches; its motion is rough (relative_pose, calibrated, is the accurate one).
        E = essential_from_fundamental(pm.fundamental, K)
        _, R, t, _ = cv2.recoverPose(E.T, fa.points[pm.pairs[:, 0]], fb.points[pm.pairs[:, 1]], K)
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, t.ravel()
        dr, dt = rv.pose_errors_deg(M, T)
        assert dr < 1.5 and dt < 15.0, (i, dr, dt)
    assert chosen >= 6, chosen


def test_essential_matrix_poses_of_consecutive_base_views_match_the_truth():
    """Relative poses of the room's consecutive base views within 1 degree (rotation) and 2
    degrees (translation direction) of the simulator's truth."""
    poses = rv.base_poses()
    worst_r, worst_t = 0.0, 0.0
    for i in range(len(poses) - 1):
        fa, fb = rv.features(poses[i]), rv.features(poses[i + 1])
        m = rv.epipolar_matches(fa, fb)
        rel = relative_pose(fa.points[m[:, 0]], fb.points[m[:, 1]], rv.camera())
        assert not rel.degenerate and rel.status == "ok", (i, rel.status)
        assert rel.inliers.sum() >= 50
        dr, dt = rv.pose_errors_deg(rel.bMa, rv.true_relative(poses[i], poses[i + 1]))
        worst_r, worst_t = max(worst_r, dr), max(worst_t, dt)
    assert worst_r <= 1.0 and worst_t <= 2.0, (worst_r, worst_t)


@pytest.mark.parametrize(
    "motion, what",
    [
        ([0.0, 0.0, 0.0, 0.0, 0.12, 0.03], "pure rotation"),  # 7 degrees about y, no translation
        ([0.003, 0.002, 0.0, 0.0, 0.0, 0.0], "3 mm baseline"),
    ],
)
def test_degenerate_motions_select_the_homography_and_give_a_clear_status(motion, what):
    wMa = rv.base_poses()[2]
    wMb = wMa @ se3_exp(np.array(motion))
    fa, fb = rv.features(wMa), rv.features(wMb)
    pm = _verify(fa, fb)
    assert pm.model == "homography", what
    assert pm.num_matches >= 100
    m = rv.epipolar_matches(fa, fb)
    rel = relative_pose(fa.points[m[:, 0]], fb.points[m[:, 1]], rv.camera())
    assert rel.degenerate, what
    assert "too little parallax" in rel.status and "deg" in rel.status
    assert rel.median_parallax_deg < 1.0
    # the rotation is still right, and nothing is NaN
    assert np.all(np.isfinite(rel.bMa))
    R_true = rv.true_relative(wMa, wMb)[:3, :3]
    assert np.degrees(rotation_angle(rel.bMa[:3, :3].T @ R_true)) < 0.5


def test_bad_inputs_are_named():
    cam = rv.camera()
    with pytest.raises(ValueError, match="points_a and points_b must both be"):
        relative_pose(np.zeros((10, 2)), np.zeros((9, 2)), cam)
    with pytest.raises(ValueError, match="non-finite"):
        relative_pose(np.full((10, 2), np.nan), np.zeros((10, 2)), cam)
    with pytest.raises(ValueError, match="lack 'px'"):
        relative_pose(np.zeros((10, 2)), np.zeros((10, 2)), {"py": 1})
    with pytest.raises(ValueError, match="model must be"):
        gric(np.zeros(3), 1.0, "affine")
    with pytest.raises(ValueError, match="sigma must be a positive"):
        gric(np.zeros(3), float("nan"), "homography")
    few = relative_pose(np.zeros((4, 2)), np.zeros((4, 2)), cam)
    assert few.degenerate and "too few matches" in few.status


def test_the_store_records_each_pairs_model_and_reads_a_version_1_store(tmp_path):
    """put_pair/pair_model round trip (aFb, flipped to bFa = aFb^T), a schema-1 store read as
    homographies and refused for writing."""
    F = np.arange(9, dtype=np.float64).reshape(3, 3)
    with MemoryStore(tmp_path / "m", create=True) as st, st.transaction():
        ia = st.put_image("a.png", "a.png", (640, 480), "0", np.zeros((3, 2)), np.zeros((3, 4)))
        ib = st.put_image("b.png", "b.png", (640, 480), "1", np.zeros((3, 2)), np.zeros((3, 4)))
        ic = st.put_image("c.png", "c.png", (640, 480), "2", np.zeros((3, 2)), np.zeros((3, 4)))
        st.put_pair((ia, ib), 3, np.array([[0, 1], [1, 2]]), np.eye(3), 0.5, "fundamental", F)
        st.put_pair((ia, ic), 3, np.array([[0, 1]]), np.eye(3), 0.5)
        with pytest.raises(ValueError, match="model must be homography or fundamental"):
            st.put_pair((ib, ic), 3, np.array([[0, 1]]), np.eye(3), 0.5, "affine")
    with MemoryStore(tmp_path / "m") as st:
        model, Fab = st.pair_model("a.png", "b.png")
        assert model == "fundamental"
        np.testing.assert_array_equal(Fab, F)
        np.testing.assert_array_equal(st.pair_model("b.png", "a.png")[1], F.T)
        assert st.pair_model("a.png", "c.png") == ("homography", None)
        assert st.pair_model("b.png", "c.png") is None
    with sqlite3.connect(tmp_path / "m" / "memory.sqlite") as c:  # as version 1 wrote it
        c.execute("ALTER TABLE pairs DROP COLUMN fundamental")
        c.execute("ALTER TABLE pairs DROP COLUMN model")
        c.execute("UPDATE schema_version SET version = 1")
    with MemoryStore(tmp_path / "m") as st:  # (a build migrates it: test_store_migration.py)
        assert st.pair_model("a.png", "b.png") == ("homography", None)
        assert len(st.pair("a.png", "b.png")[1]) == 2


def test_the_truth_poses_are_the_scene_files_own():
    """The base poses used as truth are the scene file's own 6-vectors."""
    first = rv.room().acquisition["poses"][0]
    np.testing.assert_allclose(rv.base_poses()[0], pose_from_vector(first), atol=1e-12)


GRAF = Path("/usr/share/doc/opencv-doc/examples/data")


@pytest.mark.skipif(
    not (GRAF / "graf3.png").is_file(),
    reason="OpenCV's sample data absent (Debian package opencv-doc; scripts/setup.sh installs it)",
)
@pytest.mark.slow
def test_a_real_planar_pair_keeps_its_homography_under_model_selection():
    """graf1 -> graf3 (a painted wall under a strong change of viewpoint): a fundamental matrix
    collects more matches than the homography (a plane's degenerate F through wrong matches),
    but its reconstruction puts part of the wall behind a camera; the selection keeps the
    homography, within 2 px of the published ground truth at the corners, for any focal length
    assumed from 0.6 to 2 times the nominal one."""
    from vmserv.memory.image_pair import PAIR_FEATURE_SETTINGS, PAIR_MATCH_SETTINGS, nominal_camera
    from vmserv.memory.matching import match_features
    from vmserv.memory.two_view_geometry import fit_fundamental

    a = cv2.imread(str(GRAF / "graf1.png"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(str(GRAF / "graf3.png"), cv2.IMREAD_GRAYSCALE)
    fs = cv2.FileStorage(str(GRAF / "H1to3p.xml"), cv2.FILE_STORAGE_READ)
    bHa = fs.getNode("H13").mat()
    fa = extract_features(a, PAIR_FEATURE_SETTINGS)
    fb = extract_features(b, PAIR_FEATURE_SETTINGS)
    ms = PAIR_MATCH_SETTINGS
    put = match_descriptors(fa.descriptors, fb.descriptors, ms.ratio, ms.mutual)
    h_only = match_features(fa, fb, ms, 0, fundamental=False)
    fit = fit_fundamental(fa.points[put[:, 0]], fb.points[put[:, 1]], ms.threshold_px, seed=0)
    assert fit is not None and fit.inliers.sum() > 1.2 * h_only.num_matches  # the trap is there
    h, w = a.shape
    corners = np.array([[0, 0, 1], [w, 0, 1], [w, h, 1], [0, h, 1]], np.float64)
    nominal = nominal_camera(h, w)
    for scale in (0.6, 1.0, 2.0):
        cam = dict(nominal, px=scale * nominal["px"], py=scale * nominal["py"])
        pm = match_features(fa, fb, ms, 0, camera=cam)
        assert pm.model == "homography" and pm.fundamental is None, scale
        np.testing.assert_array_equal(pm.pairs, h_only.pairs)
        est = corners @ np.linalg.inv(pm.G).T
        true = corners @ bHa.T
        err = np.linalg.norm(est[:, :2] / est[:, 2:] - true[:, :2] / true[:, 2:], axis=1)
        assert err.mean() < 2.0, (scale, err)
