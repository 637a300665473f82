"""A mobile base with a forward-looking camera in a 3D room: the corner_drive scene's memory built,
the image path planned with its structure, the base driven along a quarter circle from facing the
back wall to facing the right wall; checked against pybullet's truth (base pose, base velocity,
wheel joints)."""

from __future__ import annotations

import numpy as np
import pytest
from recordings import base_motion_recorder

from vmserv.geometry.poses import pose_distance
from vmserv.sim.scene import Scene

#: slow: a closed loop of the mobile base in the room
pytestmark = pytest.mark.slow


def test_forward_looking_base_converges_in_the_room(tmp_path):
    pytest.importorskip("pybullet")
    from vmserv import ControllerStatus
    from vmserv.control.controller import make_controller
    from vmserv.control.servo import run_servo
    from vmserv.experiments.demo import prepare_memory, robot_controller_params
    from vmserv.memory.planning import plan_path
    from vmserv.memory.visual_memory import VisualMemory
    from vmserv.robots import make_robot

    scene = Scene.load("corner_drive")
    start, goal = scene.demo["start"], scene.demo["goal"]
    _, memory, _ = prepare_memory(scene, cache_dir=tmp_path, progress=False)
    with VisualMemory.open(memory) as mem:
        path = plan_path(mem, scene.render(start), scene.render(goal))
    assert path.structure is not None and path.structure.ok, path.structure
    ctl = make_controller(path, **robot_controller_params("mobile", scene, start))
    with make_robot("mobile", start) as robot:
        wheels, lateral, record = base_motion_recorder(robot)
        run = run_servo(ctl, robot, scene.render, goal=goal, max_steps=1500, on_step=record)
        final = robot.base_pose() @ robot.eMc
        limit = robot.max_wheel_speed
    s = run.summary()
    assert s["status"] == ControllerStatus.CONVERGED.name, s
    t_err, r_err = pose_distance(final, goal)
    assert t_err < 0.03 and r_err < 2.0, (t_err, r_err)
    assert np.abs(wheels).max() <= limit + 1e-9
    assert np.abs(lateral).max() < 1e-9  # never sideways
    assert all(np.all(np.isfinite(st["twist"])) for st in run.steps)
    # the camera looked ahead all the way: its heading went from the start's to the goal's
    headings = [np.degrees(np.arctan2(P[1, 2], P[0, 2])) for P in run.poses]
    assert max(headings) < 95 and min(headings) > -5
