"""The ceiling scene and the mobile base closed on it: photographs 2.4 m up seen from below by an
upward-looking camera 0.3 m above the floor; the memory built from the scene's own base, the
image path planned through it, the base driven by the controller, every figure checked against
the simulator's truth (pybullet's base pose, base velocity and wheel joints)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from recordings import base_motion_recorder

from vmserv.geometry.poses import pose_distance, pose_from_vector
from vmserv.sim.acquisition import AcquisitionSettings
from vmserv.sim.scene import Scene


@pytest.fixture(scope="module")
def ceiling() -> Scene:
    return Scene.load("ceiling")


def test_ceiling_photographs_read_as_in_their_files_from_below(ceiling):
    start = ceiling.demo["start"]
    image = ceiling.render(start).astype(float)
    gravel = ceiling.textures[0]
    assert gravel.name == "gravel"
    cam = ceiling.camera
    d = ceiling.ceiling_height - start[2, 3]
    assert d == pytest.approx(2.1)
    # pixels of the camera's central 200 x 160 block and the gravel texels their rays meet
    u, v = np.meshgrid(np.arange(220, 420, 2), np.arange(160, 320, 2))
    R, t = start[:3, :3], start[:3, 3]
    rays = np.stack([(u - cam.u0) / cam.px, (v - cam.v0) / cam.py, np.ones_like(u, float)], -1)
    w = rays @ R.T
    pts = t + w * ((ceiling.ceiling_height - t[2]) / w[..., 2])[..., None]
    tl = gravel.corners[0]  # the file's first row, first column
    col = (pts[..., 0] - tl[0]) / gravel.texel_size - 0.5
    row = (pts[..., 1] - tl[1]) / gravel.texel_size - 0.5  # first row toward -y: rows go +y
    tex = gravel.image.astype(float)
    seen = image[v, u]
    as_file = tex[np.round(row).astype(int), np.round(col).astype(int)]
    mirrored = tex[np.round(row).astype(int), (tex.shape[1] - 1 - np.round(col)).astype(int)]
    c_file = np.corrcoef(seen.ravel(), as_file.ravel())[0, 1]
    c_mirror = np.corrcoef(seen.ravel(), mirrored.ravel())[0, 1]
    assert c_file > 0.8 > c_mirror + 0.3, (c_file, c_mirror)


def test_ceiling_route_is_an_l_with_far_apart_ends(ceiling):
    poses = [pose_from_vector(p) for p in AcquisitionSettings.from_dict(ceiling.acquisition).poses]
    xy = np.array([p[:2, 3] for p in poses])
    length = np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()
    assert length >= 6.0
    # every view looks straight up, 2.1 m below the ceiling; its +y (the base's forward) turns
    # from +y to +x along the route
    for p in poses:
        assert p[2, 2] == pytest.approx(1.0) and p[2, 3] == pytest.approx(0.3)
    assert poses[0][:2, 1] == pytest.approx([0.0, 1.0], abs=1e-9)
    assert poses[-1][:2, 1] == pytest.approx([1.0, 0.0], abs=1e-9)
    start, goal = ceiling.demo["start"], ceiling.demo["goal"]
    assert not set(ceiling.visible_textures(start)) & set(ceiling.visible_textures(goal))
    assert min(ceiling.coverage(p) for p in poses) > 0.2


@pytest.fixture(scope="module")
def ceiling_memory(ceiling, tmp_path_factory):
    from vmserv.experiments.demo import prepare_memory

    _, memory, _ = prepare_memory(
        ceiling, cache_dir=tmp_path_factory.mktemp("ceiling"), progress=False
    )
    return memory


# The last 3.5 m of the L: from 1 m before the corner heading +y, around it, to the demo's goal
# heading +x; the whole L (6.5 m) is `vmserv demo --robot mobile` (docs/mobile.md).
LEG = ([0.5, 3.0, 0.3, 0, 0, 0], [3.0, 4.0, 0.3, 0, 0, -np.pi / 2])


@pytest.mark.slow
def test_mobile_base_drives_the_end_of_the_l_under_the_ceiling(ceiling, ceiling_memory):
    pytest.importorskip("pybullet")
    from vmserv import ControllerStatus
    from vmserv.control.controller import make_controller
    from vmserv.control.servo import run_servo
    from vmserv.experiments.demo import robot_controller_params
    from vmserv.memory.planning import plan_path
    from vmserv.memory.visual_memory import VisualMemory
    from vmserv.robots import make_robot

    start, goal = (pose_from_vector(p) for p in LEG)
    with VisualMemory.open(ceiling_memory) as memory:
        path = plan_path(memory, ceiling.render(start), ceiling.render(goal))
    assert path.num_images >= 4, path.names  # through base views around the corner
    params = robot_controller_params("mobile", ceiling, start)
    assert params["plane_distance"] == pytest.approx(2.1)
    ctl = make_controller(path, **params)
    with make_robot("mobile", start) as robot:
        wheels, lateral, record = base_motion_recorder(robot)
        run = run_servo(ctl, robot, ceiling.render, goal=goal, max_steps=2500, on_step=record)
        final = robot.base_pose() @ robot.eMc  # pybullet's base pose and the rigid mount
        limit, qdot_max = robot.max_wheel_speed, robot.qdot_max
    s = run.summary()
    assert s["status"] == ControllerStatus.CONVERGED.name, s
    t_err, r_err = pose_distance(final, goal)
    assert t_err < 0.02 and r_err < 1.0, (t_err, r_err)
    assert s["path_length_m"] > np.hypot(2.5, 1.0), s  # at least the straight line
    wheels = np.array(wheels)
    assert np.abs(wheels).max() <= limit + 1e-9
    assert np.abs(wheels).max() > 0.1 * limit  # it did drive
    assert np.abs(lateral).max() < 1e-9  # no sideways motion, from pybullet's base velocity
    q = np.array([st["robot_velocity"] for st in run.steps])
    assert q.shape == (len(run.steps), 2)
    assert np.all(np.abs(q) <= qdot_max + 1e-12)


def test_floor_plan_shows_the_ceiling_from_below_and_the_base_where_it_is(ceiling):
    from types import SimpleNamespace

    from vmserv.experiments.floor_plan import FloorPlanView

    plan = FloorPlanView(ceiling, views=None, goal=None, size=(320, 240))
    astronaut = next(t for t in ceiling.textures if t.name == "astronaut")
    tl, br = plan.to_pixels(astronaut.corners[[0, 2], :2])
    assert tl[0] < br[0] and tl[1] < br[1]  # the file's first row on top, not mirrored
    wMe = np.eye(4)
    wMe[:2, 3] = 1.5, 4.0
    robot = SimpleNamespace(
        pose=lambda: pose_from_vector([1.5, 4.0, 0.3, 0, 0, -np.pi / 2]),
        base_pose=lambda: wMe,
        trajectory=np.array([[0.5, 0.0], [0.5, 4.0], [1.5, 4.0]]),
    )
    img = plan.render(robot)
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    yellow = np.all(np.abs(img.astype(int) - [255, 210, 0]) < 40, axis=2)
    v, u = np.nonzero(yellow)
    centre = plan.to_pixels(np.array([[1.5, 4.0]]))[0]
    scale = np.linalg.norm(np.diff(plan.to_pixels(np.array([[0.0, 0.0], [1.0, 0.0]])), axis=0))
    assert len(u) > 20
    assert u.min() < centre[0] < u.max() and v.min() < centre[1] < v.max()
    assert max(u.max() - u.min(), v.max() - v.min()) < 1.2 * scale  # the base, not the plan


def _vmserv(*argv: str) -> subprocess.CompletedProcess:
    """``vmserv ARGV`` in a child process: what reaches its file descriptors 1 and 2."""
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
    return subprocess.run([sys.executable, "-m", "vmserv.cli", *argv], capture_output=True,
                          text=True, timeout=600, env=env)  # fmt: skip


@pytest.mark.slow
def test_servo_mobile_json_is_json_and_the_ceiling_task_converges(ceiling_memory, tmp_path):
    """``vmserv servo ceiling --robot mobile --json``: stdout is the one JSON object (pybullet's
    C-level lines, ``pybullet build time`` and a ``b3Warning`` a link without inertia, went to
    stdout before); the plane distance is the ceiling's 2.1 m above the camera, not the floor's
    0.8 m default, and the 0.5 m forward task converges (it stopped STALLED 2.4 mm short)."""
    pytest.importorskip("pybullet")
    start, goal = "0.5 3.0 0.3 0 0 0", "0.5 3.5 0.3 0 0 0"
    res = _vmserv("servo", "ceiling", "--memory", str(ceiling_memory), "--robot", "mobile",
                  "--start", start, "--goal", goal, "--out", str(tmp_path / "run"), "--json",
                  "--max-steps", "1500")  # fmt: skip
    summary = json.loads(res.stdout)  # the whole of stdout: one JSON object
    assert res.stdout.count("\n") == 1
    assert "pybullet" in res.stderr  # its lines went to the log, each once
    assert res.stderr.count("No inertial data for link base_link") <= 1
    assert summary["plane_distance"] == pytest.approx(2.1)
    assert summary["status"] == "CONVERGED", summary
    assert summary["final_translation_error_m"] < 0.005, summary
    assert res.returncode == 0


@pytest.mark.slow
def test_the_stall_test_counts_seconds_of_the_controller_s_period(ceiling, ceiling_memory):
    """At dt = 1e-4 s a base driving toward its goal makes little progress a step: it stopped
    STALLED after 153 steps (0.16 mm); the stall time is seconds, 6 s at any period."""
    pytest.importorskip("pybullet")
    from vmserv.control.controller import make_controller
    from vmserv.control.servo import run_servo
    from vmserv.experiments.demo import robot_controller_params
    from vmserv.memory.planning import plan_path
    from vmserv.memory.visual_memory import VisualMemory
    from vmserv.robots import make_robot

    start = pose_from_vector([0.5, 3.0, 0.3, 0, 0, 0])
    goal = pose_from_vector([0.5, 3.5, 0.3, 0, 0, 0])
    with VisualMemory.open(ceiling_memory) as memory:
        path = plan_path(memory, ceiling.render(start), ceiling.render(goal))
    params = robot_controller_params("mobile", ceiling, start)
    ctl = make_controller(path, dt=1e-4, **params)
    with make_robot("mobile", start) as robot:
        with pytest.raises(ValueError, match="dt: the loop's period 0.04 s is not the controller"):
            run_servo(ctl, robot, ceiling.render, max_steps=5)
        run = run_servo(ctl, robot, ceiling.render, dt=1e-4, max_steps=400)
        moved = np.linalg.norm(robot.base_pose()[:2, 3] - start[:2, 3])
    assert run.status == "MAX_STEPS", run.steps[-1]["message"]
    assert moved > 1e-4 and run.steps[-1]["status"].name in ("RUNNING", "FINAL_APPROACH")
    assert ctl.params.stall_time == 6.0
