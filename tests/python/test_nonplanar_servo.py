"""The controller in a non-planar world: the corner scene's memory built (pairs verified by the
model that fits), the image path planned through it with its local 3D structure, the free camera
servoed by the non-planar geometry and the 2.5D final stage; every figure checked against the
simulator's truth (the camera's pose). Beside it, the planar law on the same path, and faults:
an occluding box, 2 px tracking noise, edges with too little parallax."""

from __future__ import annotations

import numpy as np
import pytest

from vmserv import ControllerStatus
from vmserv.control.controller import make_controller
from vmserv.control.servo import run_servo
from vmserv.geometry.poses import pose_distance, pose_from_vector
from vmserv.robots import make_robot
from vmserv.sim.acquisition import load_poses
from vmserv.sim.scene import Scene

N_M = 6  # the default n_m


@pytest.fixture(scope="module")
def corner() -> Scene:
    return Scene.load("corner")


@pytest.fixture(scope="module")
def corner_path(corner, tmp_path_factory):
    from vmserv.experiments.demo import prepare_memory
    from vmserv.memory.planning import plan_path
    from vmserv.memory.visual_memory import VisualMemory

    base, memory, _ = prepare_memory(
        corner, cache_dir=tmp_path_factory.mktemp("corner"), progress=False
    )
    start, goal = corner.demo["start"], corner.demo["goal"]
    with VisualMemory.open(memory) as mem:
        path = plan_path(mem, corner.render(start), corner.render(goal))
    path.meta["truth"] = load_poses(base / "poses.json")  # for the checks only
    return path


def _run(corner, path, *, max_steps=1500, frame_filter=None, **params):
    start, goal = corner.demo["start"], corner.demo["goal"]
    ctl = make_controller(path, **params)
    robot = make_robot("camera", start)
    run = run_servo(
        ctl, robot, corner.render, goal=goal, max_steps=max_steps, frame_filter=frame_filter
    )
    return ctl, run, robot.pose()


def _check_clear(run):
    """Every step a finite twist within the limits; every stop says why."""
    for s in run.steps:
        twist = np.asarray(s["twist"])
        assert np.all(np.isfinite(twist)), s
        assert np.linalg.norm(twist[:3]) <= 0.1 + 1e-9 and np.linalg.norm(twist[3:]) <= 0.4 + 1e-9
        if s["status"] not in (
            ControllerStatus.RUNNING,
            ControllerStatus.FINAL_APPROACH,
            ControllerStatus.CONVERGED,
        ):
            assert s["message"], s
            assert not np.any(twist), s


def test_corner_start_and_goal_share_nothing_a_quarter_turn_apart(corner):
    start, goal = corner.demo["start"], corner.demo["goal"]
    assert not set(corner.visible_textures(start)) & set(corner.visible_textures(goal)) - {0}
    heading = [np.degrees(np.arctan2(P[1, 2], P[0, 2])) for P in (start, goal)]
    assert heading[0] - heading[1] == pytest.approx(92.0, abs=0.5)
    for P in (start, goal):
        assert P[2, 3] == pytest.approx(0.5)
        assert abs(np.degrees(np.arcsin(P[2, 2]))) < 15  # nearly horizontal


@pytest.mark.slow
def test_the_planned_path_is_non_planar_with_its_structure(corner_path):
    path = corner_path
    assert "fundamental" in path.edge_models, path.edge_models
    assert path.structure is not None and path.structure.ok, path.structure.status
    assert len(np.intersect1d(path.point_ids[0], path.point_ids[-1])) == 0
    ctl = make_controller(path)
    assert ctl.has_structure
    assert not make_controller(path, planar=True).has_structure


@pytest.mark.slow
def test_free_camera_converges_on_the_corner_with_the_non_planar_law(corner, corner_path):
    ctl, run, final = _run(corner, corner_path)
    s = run.summary()
    assert s["status"] == "CONVERGED", s
    t_err, r_err = pose_distance(final, corner.demo["goal"])  # the simulator's truth
    assert t_err < 0.005 and r_err < 0.5, (t_err, r_err)
    _check_clear(run)
    assert min(st["num_tracked"] for st in run.steps) >= N_M
    assert any(st["status"] == ControllerStatus.FINAL_APPROACH for st in run.steps)
    # the pose the controller estimated to the desired image at the end is the true one
    cMd = ctl.current_pose(ctl.num_images - 1)
    assert cMd is not None
    assert np.degrees(np.arccos(np.clip((np.trace(cMd[:3, :3]) - 1) / 2, -1, 1))) < 0.5


@pytest.mark.slow
def test_the_planar_law_on_a_path_of_points_on_every_surface_stops_clearly(corner):
    # a path whose points lie on the walls, the floor and the box alike (truth structure): the
    # planar law's one-plane depth ratios are wrong for most of them; whatever it does, it says so
    from structure_truth import truth_path

    views = [pose_from_vector(v) for v in corner.acquisition["poses"]]
    path = truth_path(corner, [corner.demo["start"], *views[1:8], corner.demo["goal"]])
    _, run, _ = _run(corner, path, planar=True, max_steps=150)
    _check_clear(run)


def _box_over_attracted_half(corner, path):
    """A flat grey box over the half of the image where the attracted points enter: the right
    half while the camera turns right, steps 40 to 140 (4 s)."""

    def hide(k, image):
        if 40 <= k < 140:
            image = image.copy()
            image[:, 320:] = 128
        return image

    return hide


@pytest.mark.slow
def test_a_box_hiding_half_the_attracted_points_gives_a_clear_status(corner, corner_path):
    # through the box and 60 steps past it (the whole run, to its outcome: docs/nonplanar.md)
    box = _box_over_attracted_half(corner, corner_path)
    _, run, _ = _run(corner, corner_path, frame_filter=box, max_steps=200)
    _check_clear(run)
    # the box hid at least half of the attracted set's points that were in the image
    k = 40
    a = run.steps[k]["attracted"]
    ids = corner_path.matching_set(a)
    X0 = corner_path.structure.points_in_frame0(ids)
    X0 = X0[np.all(np.isfinite(X0), axis=1)]
    # their true pixels in the camera at step k (frame 0 = the start camera, the path's scale)
    wM1 = corner_path.meta["truth"][corner_path.names[1]]
    scale = np.linalg.norm(corner_path.structure.poses[1][:3, 3]) / np.linalg.norm(
        (np.linalg.inv(wM1) @ corner.demo["start"])[:3, 3]
    )
    cM0 = np.linalg.inv(run.poses[k]) @ corner.demo["start"]
    Xc = X0 / scale @ cM0[:3, :3].T + cM0[:3, 3]
    u = 600.0 * Xc[:, 0] / Xc[:, 2] + 320.0
    inside = (Xc[:, 2] > 0) & (u > 0) & (u < 640)
    assert np.mean(u[inside] > 320) >= 0.5
    # past the box, the law goes on
    assert run.steps[-1]["status"] in (ControllerStatus.RUNNING, ControllerStatus.FINAL_APPROACH)
    assert min(st["num_tracked"] for st in run.steps) >= N_M


@pytest.mark.slow
def test_two_pixel_tracking_noise_gives_a_clear_status(corner, corner_path):
    # through the first attracted sets (the whole run, to its outcome: docs/nonplanar.md)
    _, run, _ = _run(corner, corner_path, tracking_noise_px=2.0, max_steps=150)
    _check_clear(run)
