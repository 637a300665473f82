"""Collineation geometry through the bindings, against OpenCV and a synthetic plane."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import vmserv

CAM = vmserv.CameraIntrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)


def rot(tu):
    return cv2.Rodrigues(np.asarray(tu, dtype=float))[0]


def down_pose(x, y, h, yaw=0.0, tilt=(0.0, 0.0)):
    """wMc of a camera at (x, y, h) looking down at z = 0."""
    M = np.eye(4)
    M[:3, :3] = rot([0, 0, yaw]) @ rot([np.pi, 0, 0]) @ rot([tilt[0], tilt[1], 0])
    M[:3, 3] = [x, y, h]
    return M


def project(wMc, pw):
    cMw = np.linalg.inv(wMc)
    pc = pw @ cMw[:3, :3].T + cMw[:3, 3]
    return np.column_stack([600 * pc[:, 0] / pc[:, 2] + 320, 600 * pc[:, 1] / pc[:, 2] + 240])


def test_version_is_exposed():
    assert vmserv.__version__ == "0.1.0"


def test_robust_homography_matches_truth_and_opencv():
    rng = np.random.default_rng(0)
    wMa, wMb = down_pose(0.0, 0.0, 0.8, 0.3), down_pose(0.08, -0.05, 0.85, -0.2, (0.05, -0.04))
    pw = np.column_stack([rng.uniform(-0.25, 0.25, (200, 2)), np.zeros(200)])
    pa, pb = project(wMa, pw), project(wMb, pw)
    pa_noisy = pa + rng.normal(0, 0.5, pa.shape)
    pb_noisy = pb + rng.normal(0, 0.5, pb.shape)
    pa_noisy[:60] = rng.uniform([0, 0], [640, 480], (60, 2))  # 30% outliers
    fit = vmserv.estimate_homography(pb_noisy, pa_noisy, threshold_px=2.0, seed=1)
    assert fit.max_error_px <= 2.0
    assert fit.num_inliers >= 130
    Gcv, _ = cv2.findHomography(pb_noisy, pa_noisy, cv2.RANSAC, 2.0)
    ours = vmserv.transfer_points(fit.G, pb[60:])
    theirs = cv2.perspectiveTransform(pb[60:].reshape(-1, 1, 2), Gcv).reshape(-1, 2)
    assert np.abs(ours - pa[60:]).max() < 1.5
    assert np.median(np.linalg.norm(ours - theirs, axis=1)) < 0.5
    # Decomposition: rotation and translation direction against the synthetic truth.
    H = vmserv.metric_from_pixel(fit.G, CAM)
    s = vmserv.decompose_collineation(H, prior_normal=[0, 0, 1])
    aMb = np.linalg.inv(wMa) @ wMb
    dR = s.R.T @ aMb[:3, :3]
    assert np.degrees(np.linalg.norm(vmserv.theta_u(dR))) < 0.5
    t_true = aMb[:3, 3]
    cosang = s.t_over_d @ t_true / np.linalg.norm(s.t_over_d) / np.linalg.norm(t_true)
    assert np.degrees(np.arccos(min(1.0, cosang))) < 2.0


def test_decomposition_solutions_are_among_opencvs():
    aMb = np.eye(4)
    aMb[:3, :3] = rot([0.05, -0.1, 0.4])
    aMb[:3, 3] = [0.1, 0.05, -0.03]
    n = np.array([0.05, 0.1, 1.0])
    n /= np.linalg.norm(n)
    H = aMb[:3, :3] + np.outer(aMb[:3, 3] / 0.8, n)
    _, Rs, ts, ns = cv2.decomposeHomographyMat(vmserv.pixel_from_metric(H, CAM), CAM.K)
    sols = vmserv.decompose_collineation_all(H)
    assert 1 <= len(sols) <= 2
    for s in sols:
        assert any(
            np.allclose(s.R, R, atol=1e-6)
            and np.allclose(s.t_over_d, t.ravel(), atol=1e-6)
            and np.allclose(s.n, nn.ravel(), atol=1e-6)
            for R, t, nn in zip(Rs, ts, ns)
        )
    chosen = vmserv.decompose_collineation(H, prior_normal=n)
    np.testing.assert_allclose(chosen.t_over_d, aMb[:3, 3] / 0.8, atol=1e-9)


def test_depth_ratio_is_z_over_d():
    wMa, wMb = down_pose(0.0, 0.0, 0.9, 0.2, (0.1, 0.0)), down_pose(0.05, 0.02, 0.8)
    pw = np.array([[0.1, 0.05, 0], [-0.1, 0.02, 0], [0.0, -0.12, 0]])
    aMb = np.linalg.inv(wMa) @ wMb
    nb = np.linalg.inv(wMb)[:3, :3] @ np.array([0, 0, -1.0])
    motion = vmserv.PlanarMotion(aMb[:3, :3], aMb[:3, 3] / 0.8, nb)
    ma = CAM.to_metric(project(wMa, pw))
    z = (pw @ np.linalg.inv(wMa)[:3, :3].T + np.linalg.inv(wMa)[:3, 3])[:, 2]
    np.testing.assert_allclose(vmserv.depth_ratios(motion, ma), z / 0.8, rtol=1e-9)


def test_compose_chain_is_the_ordered_product():
    Hs = [np.eye(3) + 0.05 * np.random.default_rng(i).normal(size=(3, 3)) for i in range(5)]
    ref = Hs[0] @ Hs[1] @ Hs[2] @ Hs[3] @ Hs[4]
    got = vmserv.compose_chain(Hs)
    np.testing.assert_allclose(got / got[2, 2], ref / ref[2, 2], rtol=1e-9, atol=1e-12)


SQUARE = np.array([[0, 0], [100, 0], [0, 100], [100, 100]], dtype=float)


@pytest.mark.parametrize(
    ("pb", "pa", "message"),
    [
        (SQUARE[:3], SQUARE[:3], "need at least 4, got 3"),
        (np.column_stack([np.arange(6.0), np.arange(6.0)]),) * 2 + ("collinear",),
        (np.array([[1, 1], [1, 1], [1, 1], [2, 5], [2, 5.0]]),) * 2
        + ("fewer than 4 distinct points",),
        (
            np.where(np.eye(4, 2) > 0, np.nan, SQUARE),
            SQUARE,
            "points_b: non-finite value (NaN or Inf) at row 0",
        ),
        (SQUARE, np.full((4, 2), np.inf), "points_a: non-finite value (NaN or Inf) at row 0"),
        (SQUARE, SQUARE[:, :1], "points_a: expected shape (N, 2), got (4, 1)"),
        (SQUARE.ravel(), SQUARE, "points_b: expected shape (N, 2), got (8,)"),
        (SQUARE.astype(complex), SQUARE, "points_b: expected a real numeric dtype"),
        (np.array([["a", "b"]] * 4), SQUARE, "points_b: expected a real numeric dtype"),
        (None, SQUARE, "points_b: expected an array, got None"),
    ],
)
def test_bad_correspondences_raise_value_error(pb, pa, message):
    with pytest.raises(ValueError, match=None) as info:
        vmserv.estimate_homography(pb, pa)
    assert message in str(info.value)


def test_no_consensus_is_a_value_error():
    rng = np.random.default_rng(3)
    with pytest.raises(ValueError, match="no consensus"):
        vmserv.estimate_homography(
            rng.uniform(0, 500, (40, 2)),
            rng.uniform(0, 500, (40, 2)),
            threshold_px=1.0,
            min_inliers=12,
        )


def test_bad_matrices_raise_value_error():
    with pytest.raises(ValueError, match=r"H: expected shape \(3, 3\), got \(2, 2\)"):
        vmserv.normalize_collineation(np.eye(2))
    with pytest.raises(ValueError, match="singular"):
        vmserv.normalize_collineation(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        vmserv.transfer_points(np.full((3, 3), np.nan), SQUARE)
    with pytest.raises(ValueError, match="focal lengths"):
        vmserv.CameraIntrinsics(-1.0, 600.0, 320.0, 240.0, 640, 480)
