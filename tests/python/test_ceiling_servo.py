"""The ceiling scene and the mobile base closed on it: photographs 2.4 m up seen from below by an
upward-looking camera 0.3 m above the floor; the memory built from the scene's own base, the
image path planned through it, the base driven by the controller, every figure checked against
the simulator's truth (pybullet's base pose, base velocity and wheel joints)."""

from __future__ import annotations

import numpy as np
import pytest

from vmserv.geometry.poses import pose_from_vector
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
