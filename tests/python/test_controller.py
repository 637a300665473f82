"""The controller closed on the simulated camera over the default scene: rendered images, real
KLT tracking, ground-truth image paths (the memory is tested on its own), ground-truth errors."""

from __future__ import annotations

import numpy as np
import pytest

import vmserv
from vmserv import ControllerStatus
from vmserv.control.controller import controller_params, make_controller
from vmserv.control.servo import run_servo
from vmserv.robots.free_camera import FreeFlyingCamera as FreeCamera

# Routes (x, y) of the path views, metres, camera 0.8 m above the plane; first = start, last = goal.
U_ROUTE = (
    (0.26, 1.30), (0.26, 0.95), (0.26, 0.6), (0.55, 0.3), (0.95, 0.3),
    (1.35, 0.3), (1.7, 0.5), (1.865, 0.95), (1.865, 1.30),
)  # fmt: skip
BOTTOM_ROUTE = ((0.3, 0.3), (0.7, 0.28), (1.1, 0.3), (1.5, 0.27), (1.85, 0.3))
PAIRS = [
    (U_ROUTE, 0.0),
    (tuple(reversed(U_ROUTE)), 0.0),
    (((0.26, 1.30), (0.26, 0.95), (0.26, 0.6), (0.55, 0.3), (0.95, 0.3), (1.35, 0.3)), 0.4),
    (((1.865, 1.2), (1.865, 0.8), (1.7, 0.4), (1.3, 0.3), (0.9, 0.3), (0.5, 0.3)), -0.3),
    (((0.26, 0.3), (0.26, 0.7), (0.26, 1.1), (0.26, 1.35)), 0.25),
]


def first_last_share_no_point(path) -> bool:
    return len(np.intersect1d(path.point_ids[0], path.point_ids[-1])) == 0


def servo(path, views, scene, frame_filter=None, **params):
    ctl = make_controller(path, **params)
    return run_servo(
        ctl, FreeCamera(views[0]), scene.render, goal=views[-1], max_steps=3000,
        frame_filter=frame_filter,
    )  # fmt: skip


def check_converged(run, n_m=6):
    s = run.summary()
    assert s["status"] == ControllerStatus.CONVERGED.name, s
    assert s["final_translation_error_m"] < 0.005, s
    assert s["final_rotation_error_deg"] < 0.5, s
    twists = np.array([st["twist"] for st in run.steps])
    assert np.all(np.isfinite(twists))
    assert np.all(np.linalg.norm(twists[:, :3], axis=1) <= 0.1 + 1e-9)
    assert np.all(np.linalg.norm(twists[:, 3:], axis=1) <= 0.4 + 1e-9)
    assert s["min_visible_points"] >= n_m
    assert np.array_equal(run.steps[-1]["twist"], np.zeros(6))
    return s


@pytest.mark.parametrize("k", range(len(PAIRS)))
@pytest.mark.slow
def test_converges_between_views_that_share_no_point(scene, gt_path_cache, k):
    route, yaw = PAIRS[k]
    path, views = gt_path_cache(route, yaw)
    assert first_last_share_no_point(path)
    check_converged(servo(path, views, scene))


@pytest.mark.slow
def test_rotated_intermediate_images_leave_the_trajectory_unchanged(scene, gt_path_cache):
    path, views = gt_path_cache(U_ROUTE)
    rotated = [v.copy() for v in views]
    for i in (1, len(views) - 3):
        rotated[i] = views[i] @ np.diag([-1.0, -1.0, 1.0, 1.0])  # 180 deg about the optical axis
    from vmserv.testing import ground_truth_path

    rpath = ground_truth_path(scene.render, rotated, scene.camera)
    a = check_converged(servo(path, views, scene))
    b = check_converged(servo(rpath, rotated, scene))
    assert abs(a["path_length_m"] - b["path_length_m"]) < 0.02 * a["path_length_m"]
    assert abs(a["total_rotation_deg"] - b["total_rotation_deg"]) < 2.0


@pytest.mark.slow
def test_paper_mode_stalls_at_the_start(scene, gt_path_cache):
    """The literal law: M_0 is already inside C_free, the potential is flat, the camera stays."""
    path, views = gt_path_cache(U_ROUTE)
    run = servo(path, views, scene, mode="paper", stall_time=2.4)
    s = run.summary()
    assert s["status"] == ControllerStatus.STALLED.name
    assert s["final_translation_error_m"] > 1.0
    assert np.array_equal(run.steps[-1]["twist"], np.zeros(6))
    assert "no progress" in run.steps[-1]["message"]


@pytest.mark.parametrize("method", ["interpolation", "switching"])
@pytest.mark.slow
def test_comparison_methods_converge(scene, gt_path_cache, method):
    path, views = gt_path_cache(BOTTOM_ROUTE)
    check_converged(servo(path, views, scene, method=method))


@pytest.mark.slow
def test_occlusion_band_over_a_third_of_the_image(scene, gt_path_cache):
    path, views = gt_path_cache(BOTTOM_ROUTE)

    def band(k, img):
        if 30 <= k < 200:
            img = img.copy()
            img[:, 200:413] = 0  # a black vertical band, a third of the width
        return img

    check_converged(servo(path, views, scene, frame_filter=band))


@pytest.mark.slow
def test_tracking_noise_of_two_pixels(scene, gt_path_cache):
    path, views = gt_path_cache(BOTTOM_ROUTE)
    check_converged(servo(path, views, scene, tracking_noise_px=2.0))


@pytest.mark.slow
def test_blank_frames_stop_the_camera_then_it_recovers(scene, gt_path_cache):
    path, views = gt_path_cache(BOTTOM_ROUTE)

    def blank(k, img):
        return np.full_like(img, 128) if 40 <= k < 60 else img

    run = servo(path, views, scene, frame_filter=blank)
    held = run.steps[41:60]
    assert all(st["status"] is ControllerStatus.FEATURES_LOST for st in held), [
        st["status"] for st in held
    ]
    assert all(np.array_equal(st["twist"], np.zeros(6)) for st in held)
    # the camera did not move while the frames were blank
    assert np.allclose(run.poses[41], run.poses[59])
    check_converged(run)


@pytest.mark.parametrize("factor", [0.5, 2.0])
@pytest.mark.slow
def test_wrong_assumed_plane_distance_still_converges(scene, gt_path_cache, factor):
    path, views = gt_path_cache(BOTTOM_ROUTE)
    check_converged(servo(path, views, scene, plane_distance=0.8 * factor))


@pytest.mark.slow
def test_runs_are_repeatable(scene, gt_path_cache):
    path, views = gt_path_cache(BOTTOM_ROUTE)
    twists = []
    for _ in range(2):
        ctl = make_controller(path)
        cam = FreeCamera(views[0])
        seq = []
        for _ in range(40):
            r = ctl.step(scene.render(cam.pose()))
            seq.append(r["twist"])
            cam.apply_twist(r["twist"], 0.04)
        twists.append(np.array(seq))
    assert np.array_equal(twists[0], twists[1])


def test_bad_frames_give_invalid_input_and_a_zero_twist(scene, gt_path_cache):
    path, views = gt_path_cache(BOTTOM_ROUTE)
    ctl = make_controller(path)
    r = ctl.step(np.zeros((240, 320), np.uint8))
    assert r["status"] is ControllerStatus.INVALID_INPUT
    assert "differs from the camera's 640x480" in r["message"]
    assert np.array_equal(r["twist"], np.zeros(6))
    with pytest.raises(ValueError, match="image: expected dtype uint8"):
        ctl.step(np.zeros((480, 640), np.float32))
    with pytest.raises(
        ValueError,
        match=r"image: expected a grey image of shape \(H, W\), got shape \(480, 640, 3\)",
    ):
        ctl.step(np.zeros((480, 640, 3), np.uint8))
    # it still works afterwards
    assert ctl.step(scene.render(views[0]))["status"] is ControllerStatus.RUNNING


def test_bad_paths_and_parameters_are_refused(gt_path_cache):
    path, _ = gt_path_cache(BOTTOM_ROUTE)
    bad = [p.copy() for p in path.points]
    bad[1][3, 0] = np.nan
    cam = vmserv.CameraIntrinsics()
    with pytest.raises(ValueError, match=r"image path: points\[1\]: non-finite value"):
        vmserv._core.Controller(bad, path.point_ids, path.collineations, cam, controller_params())
    with pytest.raises(ValueError, match="needs at least 2 images"):
        vmserv._core.Controller(bad[:1], path.point_ids[:1], [], cam, controller_params())
    with pytest.raises(ValueError, match="controller parameter eps must be positive"):
        controller_params(eps=-1.0)
    with pytest.raises(ValueError, match="unknown name 'gain'"):
        controller_params(gain=1.0)
    with pytest.raises(ValueError, match="controller mode"):
        controller_params("literal")
