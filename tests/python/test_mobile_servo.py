"""The controller closed on the differential-drive base over the default scene (a camera on a
mast looking down at the floor, its +y the base's forward): rendered images, real KLT tracking, a
ground-truth image path; every twist the base's own, checked against pybullet's truth."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from vmserv import ControllerStatus  # noqa: E402
from vmserv.control.controller import make_controller  # noqa: E402
from vmserv.control.servo import run_servo  # noqa: E402
from vmserv.geometry.poses import look_down_pose  # noqa: E402
from vmserv.robots import make_robot  # noqa: E402
from vmserv.testing import ground_truth_path  # noqa: E402

#: slow: a closed loop of the mobile base
pytestmark = pytest.mark.slow

# Along the left arm of the U, heading +y (yaw pi puts the camera's +y along world +y); the goal
# view is turned by 0.25 rad: the base drives there, then turns in place.
ROUTE = ((0.26, 0.3), (0.26, 0.7), (0.26, 1.1), (0.26, 1.35))


def test_mobile_base_converges_with_feasible_wheel_commands(scene):
    views = [look_down_pose(x, y, 0.8, yaw=np.pi) for x, y in ROUTE]
    views[-1] = look_down_pose(*ROUTE[-1], 0.8, yaw=np.pi + 0.25)
    path = ground_truth_path(scene.render, views, scene.camera)
    ctl = make_controller(path, converged_translation=0.005, converged_rotation_deg=0.5)
    bases, wheels = [], []
    with make_robot("mobile", views[0]) as robot:

        def record(k, res, wMc, image):
            bases.append(robot.base_pose())
            wheels.append(robot.simulator_wheel_speeds())

        run = run_servo(ctl, robot, scene.render, goal=views[-1], max_steps=1500, on_step=record)
        limit = robot.max_wheel_speed
        s = run.summary()
    assert s["status"] == ControllerStatus.CONVERGED.name, s
    assert s["final_translation_error_m"] < 0.02, s
    assert s["final_rotation_error_deg"] < 1.0, s
    assert s["path_length_m"] > 0.9, s
    wheels = np.array(wheels)
    assert np.abs(wheels).max() <= limit + 1e-9
    assert np.abs(wheels).max() > 0.1 * limit  # it did drive
    # no sideways motion: every step's displacement of the axle's centre is along its heading
    for a, b in zip(bases[:-1], bases[1:]):
        d = b[:2, 3] - a[:2, 3]
        assert abs(-a[1, 0] * d[0] + a[0, 0] * d[1]) < 1e-9
    q = np.array([st["robot_velocity"] for st in run.steps if len(st["robot_velocity"])])
    assert len(q) == len(run.steps)
    assert np.abs(q[:, 0]).max() <= robot.qdot_max[0] + 1e-12
    assert np.abs(q[:, 1]).max() <= robot.qdot_max[1] + 1e-12


def _floor_scene_at(height: float, folder):
    """The default scene's photographs with a base of seven views listed along its left arm,
    looking straight down from ``height`` (a base whose camera is on a mast of that height)."""
    from vmserv.sim.scene import Scene, default_scene_path

    src = default_scene_path()
    text = src.read_text().replace("image: photos/", f"image: {src.parent}/photos/")
    text = text[: text.index("acquisition:")]
    poses = "".join(
        f"    - [0.26, {y:.2f}, {height}, 0, 3.14159265, 0]\n" for y in np.arange(0.3, 1.26, 0.15)
    )
    path = folder / "scene.yaml"
    path.write_text(text + "acquisition:\n  poses:\n" + poses)
    return Scene.load(path)


def test_servo_mobile_on_a_floor_takes_the_plane_distance_from_the_camera_height(tmp_path):
    """``vmserv servo FLOOR --robot mobile`` with the camera 1.2 m above the floor: the plane
    distance is the camera's height, not the 0.8 m default (with it the 0.5 m forward task
    stopped CONVERGED 5.5 mm from the goal, the controller's |t/d| d short by 1.2 / 0.8), and the
    task ends within the mobile tolerance (5 mm, simulator truth)."""
    import json
    import subprocess
    import sys

    from vmserv.experiments.demo import MOBILE_TOLERANCES, prepare_memory, robot_controller_params
    from vmserv.sim.scene import Scene

    scene = _floor_scene_at(1.2, tmp_path)
    start = "0.26 0.45 1.2 0 3.14159265 0"
    _, memory, _ = prepare_memory(scene, cache_dir=tmp_path / "cache", progress=False)
    res = subprocess.run(
        [sys.executable, "-m", "vmserv.cli", "servo", str(scene.path), "--memory", str(memory),
         "--robot", "mobile", "--start", start, "--goal", "0.26 0.95 1.2 0 3.14159265 0",
         "--out", str(tmp_path / "run"), "--json", "--max-steps", "1500"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    summary = json.loads(res.stdout)
    assert summary["plane_distance"] == pytest.approx(1.2)
    assert summary["status"] == "CONVERGED" and res.returncode == 0, summary
    assert summary["final_translation_error_m"] < MOBILE_TOLERANCES["converged_translation"]
    assert summary["path_length_m"] > 0.45, summary
    # the same rule for the other scenes: the default floor's 0.8 m, none for a 3D room
    default = Scene.default()
    assert robot_controller_params("arm", default, default.demo["start"]) == {
        "plane_distance": pytest.approx(0.8)
    }
    room = Scene.load("room")
    assert "plane_distance" not in robot_controller_params("mobile", room, room.demo["start"])
