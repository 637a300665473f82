"""The differential-drive base: its mount, the twists it refuses, its wheel limits and statuses,
and its motion as pybullet reports it."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from isolated import run_python  # noqa: E402

from vmserv import _core  # noqa: E402
from vmserv.geometry.poses import pose_from_vector  # noqa: E402
from vmserv.robots import RobotStatus, make_robot  # noqa: E402
from vmserv.robots.mobile_base import TRACK_WIDTH, WHEEL_RADIUS, MobileBase  # noqa: E402

# An upward-looking camera 0.3 m above the floor, its +y (the base's forward) along world -x.
UP = pose_from_vector([1.0, 2.0, 0.3, 0.0, 0.0, np.pi / 2])


def test_upward_mount_and_forward_direction():
    with MobileBase(UP) as robot:
        wMe = robot.base_pose()
        np.testing.assert_allclose(wMe[:3, 3], [1.0, 2.0, 0.0], atol=1e-9)
        # forward x_e is the camera's +y axis, horizontal
        np.testing.assert_allclose(wMe[:3, 0], UP[:3, 1], atol=1e-9)
        np.testing.assert_allclose(robot.eMc[:3, 3], [0.0, 0.0, 0.3], atol=1e-9)
        np.testing.assert_allclose(robot.pose(), UP, atol=1e-9)


def test_forward_looking_mount_keeps_pitch():
    # optical axis along world +x, pitched 20 degrees up, camera 0.5 m high
    pitch = np.radians(20.0)
    R0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # z_c = +x, y_c = -z
    c, s = np.cos(pitch), np.sin(pitch)
    Ry = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])  # turns +x toward +z
    wMc = np.eye(4)
    wMc[:3, :3] = Ry @ R0
    wMc[:3, 3] = [0.2, -0.4, 0.5]
    with MobileBase(wMc) as robot:
        np.testing.assert_allclose(robot.base_pose()[:3, 0], [1.0, 0.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(robot.pose(), wMc, atol=1e-9)
        assert robot.pose()[2, 2] == pytest.approx(np.sin(pitch))  # the optical axis' pitch


def test_refuses_sideways_and_accepts_feasible_twists():
    with make_robot("mobile", UP, max_wheel_acceleration=1e6) as robot:
        J = robot.cVe @ robot.eJe
        sideways = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]) * 0.05  # camera x: the base's right
        with pytest.raises(ValueError, match="cannot execute"):
            robot.apply_twist(sideways, 0.04)
        with pytest.raises(ValueError, match="cannot execute"):
            robot.apply_twist(J @ [0.1, 0.2] + [0, 0, 0, 1e-6, 0, 0], 0.04)
        assert robot.apply_twist(J @ [0.1, 0.2], 0.04) is RobotStatus.OK


def test_wheel_speed_limit_keeps_direction():
    with MobileBase(UP, max_wheel_speed=2.0, max_wheel_acceleration=1e6) as robot:
        J = robot.cVe @ robot.eJe
        q = np.array([0.6, 1.5])
        assert robot.apply_twist(J @ q, 0.04) is RobotStatus.WHEEL_LIMIT
        rep = robot.last_step
        assert np.max(np.abs(rep.wheel_speeds)) == pytest.approx(2.0)
        assert rep.executed / np.linalg.norm(rep.executed) == pytest.approx(q / np.linalg.norm(q))
        # the box qdot_max keeps both wheels within the limit
        vmax, wmax = robot.qdot_max
        assert np.max(np.abs(robot.wheel_speeds([vmax, wmax]))) == pytest.approx(2.0)


def test_acceleration_limit_and_blocked():
    with MobileBase(UP, max_wheel_acceleration=5.0, workspace=(0.5, 1.5, 1.5, 2.5)) as robot:
        J = robot.cVe @ robot.eJe
        assert robot.apply_twist(J @ [0.3, 0.0], 0.04) is RobotStatus.WHEEL_LIMIT
        assert np.max(np.abs(robot.last_step.wheel_speeds)) == pytest.approx(5.0 * 0.04)
        start = robot.base_state
        for _ in range(200):
            status = robot.apply_twist(J @ [0.3, 0.0], 0.04)
            if status is RobotStatus.BLOCKED:
                break
        assert status is RobotStatus.BLOCKED
        x, y, _ = robot.base_state
        assert 0.5 <= x <= 1.5 and x < start[0]  # forward is world -x


def test_motion_in_pybullet_has_no_sideways_component():
    rng = np.random.default_rng(3)
    with MobileBase(UP, max_wheel_acceleration=1e6) as robot:
        J = robot.cVe @ robot.eJe
        prev = robot.base_pose()
        for _ in range(100):
            q = rng.uniform([-0.3, -1.0], [0.3, 1.0])
            robot.apply_twist(J @ q, 0.04)
            now = robot.base_pose()
            d = now[:2, 3] - prev[:2, 3]
            heading = np.arctan2(prev[1, 0], prev[0, 0])
            lateral = -np.sin(heading) * d[0] + np.cos(heading) * d[1]
            assert abs(lateral) < 1e-9
            lin, ang = robot.simulator_velocity()
            yaw = np.arctan2(now[1, 0], now[0, 0])
            assert abs(-np.sin(yaw) * lin[0] + np.cos(yaw) * lin[1]) < 1e-9
            assert abs(ang[2] - q[1]) < 1e-9 and abs(lin[2]) < 1e-12
            wheels = robot.simulator_wheel_speeds()
            v_l, v_r = wheels[0] * WHEEL_RADIUS, wheels[2] * WHEEL_RADIUS
            assert (v_r - v_l) / TRACK_WIDTH == pytest.approx(q[1], abs=1e-9)
            np.testing.assert_allclose(now, robot.pose() @ np.linalg.inv(robot.eMc), atol=1e-9)
            prev = now


def test_base_follows_the_unicycle_kinematics():
    with MobileBase(UP, max_wheel_acceleration=1e6) as robot:
        ref = _core.UnicycleBase(*robot.base_state)
        J = robot.cVe @ robot.eJe
        for k in range(50):
            q = [0.2, 0.5 * np.sin(0.1 * k)]
            robot.apply_twist(J @ q, 0.04)
            ref.apply_velocity(q[0], q[1], 0.04)
        np.testing.assert_allclose(robot.base_pose(), np.array(ref.pose), atol=1e-9)


def test_external_view_shows_a_ceiling_photo_from_below_and_the_base(quadrant_photo):
    photo, colour = quadrant_photo
    centre = np.array([1.0, 3.5, 2.4])
    # Seen from below: the width along +x, the first pixel row toward -y (TL, TR, BR, BL), so
    # that the texture's +z (x cross y) points down, as a ceiling texture's does.
    corners = centre + np.array([[-0.4, -0.3, 0], [0.4, -0.3, 0], [0.4, 0.3, 0], [-0.4, 0.3, 0]])
    with MobileBase(UP) as base:
        base.add_textured_quad(photo, corners)
        view = {"eye": [1.0, 2.0, 0.4], "target": [1.0, 3.5, 2.4], "fov_deg": 60.0}
        img = base.render_external(160, 120, trajectory=False, **view)
        assert img.shape == (120, 160, 3) and img.dtype == np.uint8
        # a point at (dx, dy) of the centre lies at texture (dx, -dy): its quadrant's colour
        expected = {(-0.2, -0.15): colour["tl"], (0.2, -0.15): colour["tr"]}
        expected |= {(-0.2, 0.15): colour["bl"], (0.2, 0.15): colour["br"]}
        for (dx, dy), rgb in expected.items():
            p = centre + [dx, dy, 0.0]
            u, v = base.project_external(p[None], 160, 120, **view)[0]
            pixel = img[int(round(v)), int(round(u))].astype(int)
            assert np.abs(pixel - rgb).max() < 60, ((dx, dy), pixel, rgb)
        # the following view shows the Husky where pybullet has it (not the floor's grey)
        follow = base.render_external(160, 120, trajectory=False)
        u, v = base.project_external(base.base_pose()[:3, 3][None] + [0, 0, 0.3], 160, 120)[0]
        pixel = follow[int(round(v)), int(round(u))].astype(int)
        floor = np.round(np.array([0.42, 0.44, 0.47]) * 255)
        assert np.abs(pixel - floor).max() > 30, pixel
        # the axle's path is drawn once the base has moved (1.2 m: beyond the body above it)
        twist = base.cVe @ base.eJe @ np.array([0.2, 0.0])
        for _ in range(60):
            base.apply_twist(twist, 0.1)
        with_path = base.render_external(160, 120)
        without = base.render_external(160, 120, trajectory=False)
        assert (np.abs(with_path.astype(int) - without).sum(axis=2) > 60).sum() >= 10


def test_what_an_experiment_asks_of_the_base(quadrant_photo):
    """The truth beside the model (pose, wheels, lateral speed), the status, the external view
    with the plan inset in its corner."""
    with MobileBase(UP, max_wheel_acceleration=1e6) as base:
        assert base.last_status() is RobotStatus.OK
        base.apply_twist(base.cVe @ base.eJe @ np.array([0.3, 0.2]), 0.04)
        np.testing.assert_array_equal(base.true_pose(), base.base_pose() @ base.eMc)
        assert np.abs(base.true_pose() - base.pose()).max() < 1e-9
        truth = base.simulator_truth()
        assert list(truth) == [
            "max_wheel_speed_rad_s", "wheel_speed_limit_rad_s", "max_lateral_speed_m_s"
        ]  # fmt: skip
        assert truth["max_wheel_speed_rad_s"] == np.abs(base.simulator_wheel_speeds()).max() > 0
        assert truth["wheel_speed_limit_rad_s"] == base.max_wheel_speed == 4.0
        assert truth["max_lateral_speed_m_s"] < 1e-9
        base.apply_twist(base.cVe @ base.eJe @ np.array([10.0, 0.0]), 0.04)
        assert base.last_status() is RobotStatus.WHEEL_LIMIT
        seen = []

        def plan(robot):
            seen.append(robot)
            return np.full((20, 30, 3), 250, np.uint8)

        view = base.external_view(160, 120, plan=plan)
        assert seen == [base] and view.shape == (120, 160, 3)
        assert (view[2:22, 2:32] == 250).all() and not (view[22:, 32:] == 250).all()
        np.testing.assert_array_equal(view[30:], base.render_external(160, 120)[30:])


@pytest.mark.slow
def test_pybullet_writes_nothing_on_stdout():
    """pybullet prints at C level (``pybullet build time``, a ``b3Warning`` for every Husky link
    without inertia), where ``sys.stdout`` does not reach: a child's file descriptor 1 must hold
    only what the program printed, its stderr the log of those lines."""
    res = run_python(
        """
        import logging, sys
        logging.basicConfig(level=logging.INFO, stream=sys.stderr)
        import numpy as np
        from vmserv.geometry.poses import look_down_pose
        from vmserv.robots import make_robot
        for _ in range(2):
            with make_robot("mobile", look_down_pose(0.26, 0.3, 0.8, yaw=np.pi)) as robot:
                robot.apply_twist(np.zeros(6), 0.04)
        print('{"only": "this"}')
        """
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout == '{"only": "this"}\n'
    assert "pybullet build time" in res.stderr
    assert res.stderr.count("No inertial data for link") == len(
        set(line for line in res.stderr.splitlines() if "No inertial data for link" in line)
    )  # each line once, though the URDF was loaded twice
