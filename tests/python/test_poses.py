"""Pose 6-vectors, theta-u, twists and parsing, against OpenCV's Rodrigues, scipy's matrix
exponential and logarithm, ViSP (the C++ core) and pybullet."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.linalg import expm, logm

import vmserv
from vmserv.geometry.poses import (
    format_pose,
    invert_pose,
    look_down_pose,
    parse_pose,
    pose_distance,
    pose_from_vector,
    quaternion_from_rotation,
    rotation_angle,
    rotation_from_quaternion,
    rotation_from_theta_u,
    se3_exp,
    se3_log,
    theta_u_from_rotation,
    vector_from_pose,
    velocity_twist_matrix,
)


def random_theta_u(rng, n):
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    # Angles over the whole range, with the delicate ends (0 and pi) well represented.
    angles = np.concatenate(
        [
            rng.uniform(0, math.pi, n - 6),
            [0.0, 1e-10, 1e-5, math.pi - 1e-9, math.pi - 1e-5, math.pi],
        ]
    )
    return axes * angles[:, None]


def test_rotation_matches_opencv_rodrigues():
    rng = np.random.default_rng(1)
    for tu in random_theta_u(rng, 200):
        expected = cv2.Rodrigues(tu.reshape(3, 1))[0]
        np.testing.assert_allclose(rotation_from_theta_u(tu), expected, atol=1e-12)


def test_theta_u_round_trip_and_matches_the_core():
    rng = np.random.default_rng(2)
    for tu in random_theta_u(rng, 200):
        R = cv2.Rodrigues(tu.reshape(3, 1))[0]
        got = theta_u_from_rotation(R)
        # The same rotation, angle in [0, pi].
        np.testing.assert_allclose(rotation_from_theta_u(got), R, atol=1e-9)
        assert np.linalg.norm(got) <= math.pi + 1e-12
        if np.linalg.norm(tu) < math.pi - 1e-3:  # away from pi the vector itself is unique
            np.testing.assert_allclose(got, tu, atol=1e-9)
            np.testing.assert_allclose(got, np.asarray(vmserv.theta_u(R)).ravel(), atol=1e-9)


def test_pose_vector_round_trip():
    rng = np.random.default_rng(3)
    for tu in random_theta_u(rng, 50):
        v = np.concatenate([rng.uniform(-2, 2, 3), tu])
        M = pose_from_vector(v)
        np.testing.assert_allclose(M[:3, :3] @ M[:3, :3].T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(pose_from_vector(vector_from_pose(M)), M, atol=1e-9)
        np.testing.assert_allclose(invert_pose(M) @ M, np.eye(4), atol=1e-12)


def test_look_down_pose_is_the_documented_pose():
    # "x y h 3.14159265 0 0": camera x = world x, camera y = world -y, optical axis world -z.
    M = look_down_pose(0.3, -0.2, 0.8)
    np.testing.assert_allclose(M, parse_pose("0.3 -0.2 0.8 3.141592653589793 0 0"), atol=1e-12)
    np.testing.assert_allclose(M[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    # A yaw turns the camera counter-clockwise about world +z: its x axis along world +y at 90.
    Y = look_down_pose(0, 0, 1, yaw=math.pi / 2)
    np.testing.assert_allclose(Y[:3, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(Y[:3, 2], [0, 0, -1], atol=1e-12)
    # A tilt about the camera's x axis leans the optical axis toward camera -y (world +y here).
    T = look_down_pose(0, 0, 1, tilt=(0.1, 0.0))
    np.testing.assert_allclose(T[:3, 2], [0, math.sin(0.1), -math.cos(0.1)], atol=1e-12)


def test_parse_pose_accepts_commas_and_brackets_and_formats_back():
    M = parse_pose("[0.1, 0.2, 0.8, 3.0, 0.1, -0.2]")
    np.testing.assert_allclose(parse_pose(format_pose(M, 12)), M, atol=1e-10)


@pytest.mark.parametrize(
    "text, message",
    [
        ("0.1 0.2 0.8 3.14 0", "expected 6 numbers"),
        ("0.1 0.2 0.8 3.14 0 0 1", "got 7"),
        ("0.1 0.2 zero 3.14 0 0", "'zero' is not a number"),
        ("0.1 0.2 nan 3.14 0 0", "finite"),
        ("", "got 0"),
    ],
)
def test_parse_pose_errors_name_the_argument(text, message):
    with pytest.raises(ValueError, match="--pose") as err:
        parse_pose(text, "--pose")
    assert message in str(err.value)


def test_pose_distance():
    a = look_down_pose(0, 0, 0.8)
    b = look_down_pose(0.3, 0.4, 0.8, yaw=math.radians(30))
    dt, dr = pose_distance(a, b)
    assert dt == pytest.approx(0.5, abs=1e-12)
    assert dr == pytest.approx(30.0, abs=1e-9)
    assert pose_distance(b, b) == pytest.approx((0.0, 0.0), abs=1e-6)


def twist_hat(v):
    """The 4x4 matrix of se(3) of a twist [v, w] (translation part first)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros((4, 4))
    out[:3, :3] = [[0, -v[5], v[4]], [v[5], 0, -v[3]], [-v[4], v[3], 0]]
    out[:3, 3] = v[:3]
    return out


def random_twists(rng, n):
    """Twists whose rotation part spans (0, pi), with the delicate small angles represented."""
    tu = random_theta_u(rng, n)
    tu[np.linalg.norm(tu, axis=1) > math.pi - 1e-3] *= 0.99  # logm is ambiguous at pi
    return np.column_stack([rng.uniform(-1, 1, (n, 3)), tu])


def test_theta_u_near_zero_and_pi_is_exact():
    # OpenCV's Rodrigues is the independent truth; the ends of the range are where naive
    # arccos / sin formulas lose digits.
    for angle in (1e-12, 1e-8, 1e-5, math.pi - 1e-7, math.pi - 1e-10):
        for axis in (np.array([1.0, 2.0, -2.0]) / 3.0, np.array([0.0, 0.6, 0.8])):
            tu = axis * angle
            R = cv2.Rodrigues(tu.reshape(3, 1))[0]
            np.testing.assert_allclose(theta_u_from_rotation(R), tu, rtol=1e-6, atol=1e-14)
            assert rotation_angle(R) == pytest.approx(angle, rel=1e-6, abs=1e-15)
    R = cv2.Rodrigues(np.array([[0.0], [0.0], [math.pi]]))[0]  # exactly pi: either sign
    np.testing.assert_allclose(np.abs(theta_u_from_rotation(R)), [0, 0, math.pi], atol=1e-12)


@pytest.mark.slow
def test_se3_exp_and_log_match_the_matrix_exponential():
    rng = np.random.default_rng(4)
    for v in random_twists(rng, 100):
        M = se3_exp(v)
        np.testing.assert_allclose(M, expm(twist_hat(v)), atol=1e-11)
        np.testing.assert_allclose(se3_log(M), v, atol=1e-9)
        L = np.real(logm(M))
        np.testing.assert_allclose(se3_log(M), [*L[:3, 3], L[2, 1], L[0, 2], L[1, 0]], atol=1e-7)
    tiny = np.array([1e-3, -2e-3, 5e-4, 1e-9, -3e-10, 2e-9])  # the series branch
    np.testing.assert_allclose(se3_exp(tiny), expm(twist_hat(tiny)), atol=1e-16)
    np.testing.assert_allclose(se3_log(se3_exp(tiny)), tiny, atol=1e-16)


def test_se3_exp_is_the_visp_exponential_map():
    # vmserv.SimulatedCamera moves by vpExponentialMap::direct(v, dt): wMc -> wMc @ exp(v dt).
    rng = np.random.default_rng(5)
    for v in random_twists(rng, 20):
        start = pose_from_vector(rng.uniform(-1.5, 1.5, 6))
        cam = vmserv.SimulatedCamera(start)
        cam.apply_twist(v, 0.5)
        np.testing.assert_allclose(cam.pose, start @ se3_exp(v * 0.5), atol=1e-10)


def test_velocity_twist_matrix_is_the_adjoint():
    # ViSP's aVb (as cVe) maps a twist of frame b, in b, to the same motion in a:
    # aMb exp([xi_b]) bMa == exp([aVb xi_b]).
    rng = np.random.default_rng(6)
    for v in random_twists(rng, 30):
        aMb = pose_from_vector(rng.uniform(-1.5, 1.5, 6))
        lhs = aMb @ expm(twist_hat(v * 0.1)) @ np.linalg.inv(aMb)
        np.testing.assert_allclose(expm(twist_hat(velocity_twist_matrix(aMb) @ v * 0.1)), lhs,
                                   atol=1e-11)  # fmt: skip
        assert velocity_twist_matrix(aMb).shape == (6, 6)


def test_quaternions_match_pybullet():
    pb = pytest.importorskip("pybullet")
    rng = np.random.default_rng(7)
    for tu in random_theta_u(rng, 50):
        R = cv2.Rodrigues(tu.reshape(3, 1))[0]
        q = quaternion_from_rotation(R)
        assert q[3] >= 0 and np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(np.reshape(pb.getMatrixFromQuaternion(q), (3, 3)), R,
                                   atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(rotation_from_quaternion(q), R, atol=1e-12)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: rotation_from_theta_u([0.1, 0.2]), "theta_u: expected 3 values, got 2"),
        (lambda: rotation_from_theta_u([0.1, np.nan, 0]), "theta_u: values must be finite"),
        (lambda: theta_u_from_rotation(np.eye(4)), r"rotation: expected a \(3, 3\) matrix"),
        (lambda: se3_exp([0, 0, 0, 0, 0]), "twist: expected 6 values, got 5"),
        (lambda: se3_log(np.full((4, 4), np.inf)), "pose: values must be finite"),
        (lambda: velocity_twist_matrix(np.eye(3)), r"pose: expected a \(4, 4\) matrix"),
        (lambda: rotation_from_quaternion([0, 0, 1]), "quaternion: expected 4 values"),
        (lambda: pose_distance(np.eye(4), np.eye(3)), r"pose: expected a \(4, 4\)"),
    ],
)
def test_bad_input_is_named(call, message):
    with pytest.raises(ValueError, match=message):
        call()
