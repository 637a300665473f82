"""Features: Harris points, the Schmid-Mohr invariants and oriented SIFT are rotation invariant."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from planar_views import default_scene, down_pose

from vmserv.memory.features import (
    FeatureSettings,
    HarrisSettings,
    describe,
    detect_harris,
    dominant_orientations,
    extract_features,
    schmid_mohr_descriptors,
    sift_descriptors,
)


@pytest.fixture(scope="module")
def view() -> np.ndarray:
    return default_scene().render(down_pose(0.1, 0.1), seed=3)


def test_harris_points_respect_cap_distance_and_border(view):
    s = FeatureSettings(max_points=200, detector=HarrisSettings(min_distance_px=10.0, border_px=12))
    pts = detect_harris(view, s)
    assert 150 <= len(pts) <= 200
    assert pts.dtype == np.float64 and pts.shape[1] == 2
    assert pts[:, 0].min() >= 12 and pts[:, 0].max() < 640 - 12
    assert pts[:, 1].min() >= 12 and pts[:, 1].max() < 480 - 12
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts)) * 1e9
    assert d.min() >= 10.0 - 1.5  # sub-pixel refinement may move a point by about a pixel
    f = extract_features(view, s)
    assert f.descriptors.shape == (len(f.points), 128) and f.descriptors.dtype == np.float32


@pytest.mark.parametrize("angle_deg", [90.0, 37.0])
@pytest.mark.parametrize("descriptor", ["invariants", "sift"])
def test_descriptors_are_rotation_invariant(view, angle_deg, descriptor):
    pts = detect_harris(view)
    centre = (320.0, 240.0)
    A = cv2.getRotationMatrix2D(centre, angle_deg, 1.0)
    rotated = cv2.warpAffine(view, A, (640, 480), flags=cv2.INTER_LINEAR)
    pts = pts[np.linalg.norm(pts - centre, axis=1) < 190]  # stays inside after the rotation
    moved = pts @ A[:, :2].T + A[:, 2]
    s = FeatureSettings(descriptor=descriptor)
    d0, d1 = describe(view, pts, s), describe(rotated, moved, s)
    dist = np.linalg.norm(d0[:, None] - d1[None], axis=2)
    same, other = np.median(np.diag(dist)), np.median(dist)
    assert len(pts) >= 30
    assert (dist.argmin(axis=1) == np.arange(len(pts))).mean() >= 0.9
    assert same < 0.1 * other


def test_invariants_ignore_an_affine_change_of_grey_levels(view):
    pts = detect_harris(view)[:50]
    darker = np.clip(0.6 * view.astype(float) + 30, 0, 255).astype(np.uint8)
    d0 = schmid_mohr_descriptors(view, pts)
    d1 = schmid_mohr_descriptors(darker, pts)
    assert np.median(np.linalg.norm(d0 - d1, axis=1)) < 0.05


def test_sift_descriptors_equal_opencv_default_sift_at_the_oriented_points(view):
    """The describer's one-layer SIFT skips blurs, not information: OpenCV's default SIFT at the
    same oriented keypoints gives the same descriptors (unit-normed as the describer does)."""
    pts = detect_harris(view)
    theta = np.degrees(dominant_orientations(view, pts))
    kps = [
        cv2.KeyPoint(float(u), float(v), 12.0, float(t % 360.0), 1.0, 0, i)
        for i, ((u, v), t) in enumerate(zip(pts, theta))
    ]
    _, ref = cv2.SIFT_create().compute(view, kps)
    ref = ref / np.linalg.norm(ref, axis=1, keepdims=True)
    assert len(pts) >= 300
    np.testing.assert_array_equal(sift_descriptors(view, pts), ref.astype(np.float32))


def test_dominant_orientation_follows_a_rotation(view):
    """Rotating the image by 37 degrees turns each point's dominant gradient direction by 37
    degrees (image axes, v down: a counter-clockwise rotation on screen lowers the angle)."""
    pts = detect_harris(view)
    centre = (320.0, 240.0)
    A = cv2.getRotationMatrix2D(centre, 37.0, 1.0)
    rotated = cv2.warpAffine(view, A, (640, 480), flags=cv2.INTER_LINEAR)
    pts = pts[np.linalg.norm(pts - centre, axis=1) < 190]
    moved = pts @ A[:, :2].T + A[:, 2]
    a0 = dominant_orientations(view, pts)
    a1 = dominant_orientations(rotated, moved)
    turn = np.degrees(np.angle(np.exp(1j * (a0 - a1))))
    assert np.median(np.abs(turn - 37.0)) < 3.0
