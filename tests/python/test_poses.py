"""Pose 6-vectors, theta-u and parsing, against OpenCV's Rodrigues and the C++ core."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

import vmserv
from vmserv.geometry.poses import (
    format_pose,
    invert_pose,
    look_down_pose,
    parse_pose,
    pose_distance,
    pose_from_vector,
    rotation_from_theta_u,
    theta_u_from_rotation,
    vector_from_pose,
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
