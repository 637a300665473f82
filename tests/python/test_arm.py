"""The pybullet gantry arm: twist following, hand-eye transform, limits, singularities, IK, view."""

from __future__ import annotations

import numpy as np
import pytest

from vmserv.geometry.poses import pose_distance

pytest.importorskip("pybullet")

from vmserv.geometry.poses import (  # noqa: E402
    invert_pose,
    pose_from_vector,
    se3_exp,
    se3_log,
    velocity_twist_matrix,
)
from vmserv.robots import Robot, RobotStatus, make_robot  # noqa: E402
from vmserv.robots.arm import PybulletArm  # noqa: E402

# Camera 0.8 m above the plane looking straight down (theta-u [pi, 0, 0]).
START = pose_from_vector([0.3, 0.2, 0.8, np.pi, 0.0, 0.0])


@pytest.fixture(scope="module")
def arm():
    with PybulletArm() as a:
        yield a


@pytest.fixture
def at_start(arm):
    arm.reset(START)
    return arm


def test_arm_is_a_robot(arm):
    assert isinstance(arm, Robot)


TWISTS = {
    "vx": [0.05, 0, 0, 0, 0, 0],
    "vz": [0, 0, 0.05, 0, 0, 0],
    "wz optical axis": [0, 0, 0, 0, 0, 0.2],
    "-wz optical axis": [0, 0, 0, 0, 0, -0.2],
    "wx": [0, 0, 0, 0.2, 0, 0],
    "wy": [0, 0, 0, 0, 0.2, 0],
    "screw": [0.03, -0.04, 0.02, 0.1, -0.1, 0.2],
    "translation + wz": [0.05, 0.05, 0.0, 0.0, 0.0, -0.2],
}


@pytest.mark.parametrize("twist", list(TWISTS.values()), ids=list(TWISTS))
def test_twist_moves_camera_as_the_exponential_map(at_start, twist):
    arm, v = at_start, np.array(twist, dtype=float)
    wMc0 = arm.pose()
    dt, steps = 0.04, 13  # 0.52 s
    statuses = {arm.apply_twist(v, dt) for _ in range(steps)}
    assert statuses == {RobotStatus.OK}
    expected = wMc0 @ se3_exp(v * dt * steps)
    err_m, err_deg = pose_distance(arm.pose(), expected)
    assert err_m < 1e-3 and err_deg < 0.1
    # The motion itself is large compared with the tolerance (a moving arm, not a frozen one).
    moved_m, moved_deg = pose_distance(wMc0, arm.pose())
    assert moved_m > 0.02 or moved_deg > 5.0


def test_one_long_step_follows_the_exponential_map(at_start):
    arm, v = at_start, np.array([0.04, -0.03, 0.02, 0.05, 0.05, 0.2])
    wMc0 = arm.pose()
    assert arm.apply_twist(v, 0.5) is RobotStatus.OK
    assert arm.last_step.substeps >= 50
    err_m, err_deg = pose_distance(arm.pose(), wMc0 @ se3_exp(v * 0.5))
    assert err_m < 1e-3 and err_deg < 0.1


def test_velocity_twist_matrix_is_the_adjoint():
    rng = np.random.default_rng(1)
    aMb = pose_from_vector(rng.normal(size=6))
    xi_b = rng.normal(size=6) * 0.3
    aVb = velocity_twist_matrix(aMb)
    # A motion exp(xi_b) of frame b, seen in frame a: aMb exp(xi_b) bMa = exp(aVb xi_b).
    lhs = aMb @ se3_exp(xi_b) @ invert_pose(aMb)
    assert np.allclose(lhs, se3_exp(aVb @ xi_b), atol=1e-12)
    assert np.allclose(aVb @ velocity_twist_matrix(invert_pose(aMb)), np.eye(6), atol=1e-12)


def test_camera_jacobian_matches_finite_differences_and_camera_link(at_start):
    arm = at_start
    arm.apply_twist([0.02, 0.01, 0.0, 0.1, -0.2, 0.3], 1.0)  # a generic configuration
    q0 = arm.joint_positions
    cJc = arm.camera_jacobian()  # cVe eJe, the hand-eye route
    wMc0 = arm.pose()
    fd = np.zeros_like(cJc)
    h = 1e-3  # pybullet's link poses are accurate to about 1e-7: a larger step
    for j in range(len(q0)):
        q = q0.copy()
        q[j] += h
        arm.set_joint_positions(q)
        plus = se3_log(invert_pose(wMc0) @ arm.pose())
        q[j] -= 2 * h
        arm.set_joint_positions(q)
        minus = se3_log(invert_pose(wMc0) @ arm.pose())
        fd[:, j] = (plus - minus) / (2 * h)
    arm.set_joint_positions(q0)
    assert np.allclose(cJc, fd, atol=5e-4)
    # pybullet's Jacobian of the camera link itself, rotated into the camera frame.
    cRw = wMc0[:3, :3].T
    jw = arm._world_jacobian(arm._cam, q0)
    assert np.allclose(cJc, np.vstack([cRw @ jw[:3], cRw @ jw[3:]]), atol=1e-6)
    # The hand-eye transform is the URDF's camera_joint: 5 cm off axis, 9 cm along it.
    assert np.allclose(arm.eMc, pose_from_vector([0.05, 0, 0.09, 0, 0, 0]), atol=1e-9)


@pytest.mark.slow
def test_joint_limits_hold_under_adversarial_twists(at_start):
    arm = at_start
    rng = np.random.default_rng(7)
    lower, upper = arm.joint_limits
    vmax, margin, dt = arm.velocity_limits, arm.joint_margin, 0.05
    statuses = set()
    for _ in range(250):
        twist = rng.normal(size=6) * np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
        q0 = arm.joint_positions
        statuses.add(arm.apply_twist(twist, dt))
        q = arm.joint_positions
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(arm.pose()))
        assert np.all(q >= lower + margin - 1e-9) and np.all(q <= upper - margin + 1e-9)
        assert np.all(np.abs(q - q0) / dt <= vmax * (1 + 1e-9))
    assert RobotStatus.JOINT_LIMIT in statuses


def test_scaled_motion_keeps_the_commanded_direction(at_start):
    arm = at_start
    v = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 8.0])  # beyond the wrist's 2.36 rad/s
    wMc0 = arm.pose()
    assert arm.apply_twist(v, 0.04) is RobotStatus.JOINT_LIMIT
    s = arm.last_step.scale
    assert 0.0 < s < 1.0
    err_m, err_deg = pose_distance(arm.pose(), wMc0 @ se3_exp(v * s * 0.04))
    assert err_m < 1e-4 and err_deg < 0.01


def test_stretched_arm_halts_with_its_status(arm):
    q = arm.joint_positions
    # The iiwa almost straight down (camera 0.6 m above the plane): nearly singular.
    q[2:] = [0.0, 0.06, 0.0, 0.12, 0.0, 0.06, 0.0]
    arm.set_joint_positions(q)
    wMc0 = arm.pose()
    assert arm._sigma_min(q) < 0.04
    # Down the optical axis, toward the singularity: no motion.
    assert arm.apply_twist([0, 0, 0.05, 0, 0, 0], 0.04) is RobotStatus.SINGULARITY_HALT
    assert np.array_equal(arm.pose(), wMc0) and arm.last_step.scale == 0.0
    # Up, away from it: the arm moves.
    assert arm.apply_twist([0, 0, -0.05, 0, 0, 0], 0.04) is not RobotStatus.SINGULARITY_HALT
    assert arm.pose()[2, 3] > wMc0[2, 3] + 1e-4


def test_approaching_a_singularity_slows_then_halts(arm):
    arm.reset(pose_from_vector([0.3, 0.2, 0.72, np.pi, 0.0, 0.0]))
    seen, heights = [], []
    for _ in range(150):
        seen.append(arm.apply_twist([0, 0, 0.05, 0, 0, 0], 0.04))  # straight down
        heights.append(arm.pose()[2, 3])
        if seen[-1] is RobotStatus.SINGULARITY_HALT:
            break
    assert seen[0] is RobotStatus.OK
    assert RobotStatus.SINGULARITY_SLOWDOWN in seen
    assert seen[-1] is RobotStatus.SINGULARITY_HALT
    first_slow = seen.index(RobotStatus.SINGULARITY_SLOWDOWN)
    steps = -np.diff(heights)
    assert steps[-1] < 0.5 * steps[max(first_slow - 2, 0)]  # slower near the singularity
    assert heights[-1] > 0.6  # stopped before the arm is stretched (0.599 m)


@pytest.mark.parametrize(
    "pose",
    [
        [0.3, 0.2, 0.8, np.pi, 0.0, 0.0],
        [-1.1, 0.8, 0.8, 0.0, np.pi, 0.0],  # turned by pi about the optical axis
        [1.2, -0.9, 0.9, *(2.9 * np.array([0.98, 0.17, 0.1]) / np.linalg.norm([0.98, 0.17, 0.1]))],
        [0.0, 0.0, 0.75, *(np.pi * np.array([np.cos(1.0), np.sin(1.0), 0.0]))],
    ],
)
def test_inverse_kinematics_reaches_a_reachable_pose(arm, pose):
    target = pose_from_vector(pose)
    arm.reset(target)
    err_m, err_deg = pose_distance(arm.pose(), target)
    assert err_m < 0.5e-3 and err_deg < 0.05
    lower, upper = arm.joint_limits
    q = arm.joint_positions
    assert np.all(q >= lower + arm.joint_margin - 1e-12)
    assert np.all(q <= upper - arm.joint_margin + 1e-12)


@pytest.mark.parametrize(
    "pose",
    [[0.3, 0.2, 0.3, np.pi, 0, 0], [5.0, 0.0, 0.8, np.pi, 0, 0], [0.0, 0.0, 0.8, 0, 0, 0]],
    ids=["too low", "beyond the rails", "looking up"],
)
def test_unreachable_start_pose_is_a_clear_error(arm, pose):
    with pytest.raises(ValueError, match=r"out of the arm's reach.*wMc = .*residual .* mm"):
        arm.reset(pose_from_vector(pose))


@pytest.mark.parametrize(
    ("twist", "dt", "name"),
    [
        (np.zeros(5), 0.04, "twist"),
        (np.zeros((6, 1)), 0.04, "twist"),
        ([0, 0, np.nan, 0, 0, 0], 0.04, "twist"),
        ([0, 0, 0, np.inf, 0, 0], 0.04, "twist"),
        (np.zeros(6), 0.0, "dt"),
        (np.zeros(6), float("nan"), "dt"),
    ],
)
def test_invalid_input_raises_naming_the_argument(at_start, twist, dt, name):
    wMc0 = at_start.pose()
    with pytest.raises(ValueError, match=name):
        at_start.apply_twist(twist, dt)
    assert np.array_equal(at_start.pose(), wMc0)


def test_make_robot_arm():
    robot = make_robot("arm", START)
    try:
        assert isinstance(robot, PybulletArm)
        assert pose_distance(robot.pose(), START)[0] < 0.5e-3
    finally:
        robot.close()
    with pytest.raises(ValueError, match="unknown robot kind"):
        make_robot("hexapod", START)
    with pytest.raises(ValueError, match="start_wMc"):
        make_robot("arm", np.eye(3))


def test_make_robot_for_a_scene_centres_the_gantry_and_shows_the_photographs():
    from vmserv.sim.scene import Scene

    scene = Scene.load("default")
    xmin, ymin, xmax, ymax = scene.bounds()
    bx, by = (xmin + xmax) / 2, (ymin + ymax) / 2
    assert PybulletArm.options_for_scene(scene) == {"base_xy": (bx, by)}
    start = scene.demo["start"]
    view = {"eye": [bx + 0.3, by - 2.6, 2.4], "target": [bx, by + 0.2, 0.6], "fov_deg": 58.0}
    with make_robot("arm", start, scene=scene) as robot:
        assert pose_distance(robot.pose(), start)[0] < 0.5e-3
        assert robot.last_status() is RobotStatus.OK
        assert np.array_equal(robot.true_pose(), robot.pose()) and robot.simulator_truth() == {}
        seen = robot.external_view(160, 120, plan=lambda r: 1 / 0)  # a fixed view: no plan
        assert np.array_equal(seen, robot.render_external(160, 120, **view))
        centres = np.array([np.mean(t.corners, axis=0) for t in scene.textures])
        centres = np.column_stack([centres[:, :2], np.zeros(len(centres))])
        uv = np.round(robot.project_external(centres, 160, 120, **view)).astype(int)
    with make_robot("arm", start, base_xy=(bx, by)) as bare:  # the same arm, no photographs
        unseen = bare.render_external(160, 120, **view)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < 160) & (uv[:, 1] >= 0) & (uv[:, 1] < 120)
    changed = [np.abs(seen[v, u].astype(int) - unseen[v, u]).max() > 20 for u, v in uv[inside]]
    assert inside.sum() >= len(uv) // 2 and np.mean(changed) > 0.5, changed


def test_external_view_shows_the_photo_not_mirrored(arm, quadrant_photo):
    photo, colour = quadrant_photo
    centre = np.array([1.0, -0.6])
    # Yaw 0: the width along +x, the first row toward +y (corners TL, TR, BR, BL).
    corners = centre + np.array([[-0.4, 0.3], [0.4, 0.3], [0.4, -0.3], [-0.4, -0.3]])
    arm.add_textured_quad(photo, corners)
    arm.reset(START)
    # Seen from above, image up = world +y, image right = world +x.
    view = {"eye": [1.0, -0.6, 3.0], "target": [1.0, -0.5999, 0.0]}
    img = arm.render_external(160, 120, trajectory=False, **view)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    expected = {(-0.2, 0.15): colour["tl"], (0.2, 0.15): colour["tr"]}
    expected |= {(-0.2, -0.15): colour["bl"], (0.2, -0.15): colour["br"]}
    for (dx, dy), rgb in expected.items():
        u, v = arm.project_external(np.array([[*(centre + [dx, dy]), 0.0]]), 160, 120, **view)[0]
        pixel = img[int(round(v)), int(round(u))].astype(int)
        assert np.abs(pixel - rgb).max() < 60, ((dx, dy), pixel, rgb)
    # The camera's trajectory is drawn on the default view.
    arm.apply_twist([0.1, 0.0, 0.0, 0.0, 0.0, 0.0], 2.0)
    with_path = arm.render_external(160, 120)
    without = arm.render_external(160, 120, trajectory=False)
    assert (np.abs(with_path.astype(int) - without).sum(axis=2) > 60).sum() >= 10
