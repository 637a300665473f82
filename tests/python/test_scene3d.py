"""3D scenes: the depth-tested renderer against a ray caster written here (per-pixel ray/plane
intersection from each texture's pose, bilinear texel lookup, nearest hit), with occlusions and
textures behind or partly behind the camera; and floor scenes against today's SceneRenderer."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import vmserv
from vmserv import _core
from vmserv.geometry.poses import (
    look_down_pose,
    pose_from_vector,
    rotation_from_theta_u,
    theta_u_from_rotation,
)
from vmserv.sim.scene import default_scene_path, load_grey_image

CAM = vmserv.CameraIntrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)
BACKGROUND = 128
PHOTOS = default_scene_path().parent / "photos"


def facing(z_axis, x_axis):
    """theta-u of the rotation whose columns are x_axis, z_axis x x_axis, z_axis."""
    z, x = np.asarray(z_axis, float), np.asarray(x_axis, float)
    return theta_u_from_rotation(np.column_stack([x, np.cross(z, x), z]))


def pose(t, z_axis=(0, 0, 1), x_axis=(1, 0, 0)):
    return np.concatenate([t, facing(z_axis, x_axis)])


def photo(name, size=None):
    img = load_grey_image(PHOTOS / f"{name}.png")
    return cv2.resize(img, size, interpolation=cv2.INTER_AREA) if size else img


def room():
    """(image, pose vector wMt, width) of a room corner with a box and a wall behind the views."""
    return [
        (photo("gravel"), pose([0.0, 0.0, 0.0]), 2.0),  # floor
        (photo("brick"), pose([0.0, 1.0, 0.6], (0, -1, 0)), 2.0),  # back wall, facing -y
        (photo("hubble_a"), pose([-1.0, 0.0, 0.6], (1, 0, 0), (0, 1, 0)), 2.0),  # left wall
        (photo("coins", (200, 200)), pose([-0.2, 0.2, 0.4]), 0.4),  # box top
        (photo("astronaut", (200, 200)), pose([-0.2, 0.0, 0.2], (0, -1, 0)), 0.4),  # box front
        (photo("grass", (200, 200)), pose([0.0, 0.2, 0.2], (1, 0, 0), (0, 1, 0)), 0.4),  # box side
        (photo("hubble_b"), pose([0.0, -2.0, 0.6], (0, 1, 0), (-1, 0, 0)), 2.0),  # wall behind
    ]


def look_at(eye, target, up=(0, 0, 1)):
    """wMc of a camera at eye looking at target, image rows downward along -up."""
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    M = np.eye(4)
    M[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    M[:3, 3] = eye
    return M


def ray_cast(textures, wMc, cam=CAM):
    """Reference image and labels: the nearest front-facing hit of each pixel's ray."""
    v, u = np.mgrid[0 : cam.height, 0 : cam.width].astype(float)
    rays = np.stack([(u - cam.u0) / cam.px, (v - cam.v0) / cam.py, np.ones_like(u)], -1)
    rays_w = rays @ wMc[:3, :3].T
    depth = np.full(u.shape, np.inf)
    image = np.full(u.shape, float(BACKGROUND))
    labels = np.full(u.shape, -1)
    for k, (img, vec, width) in enumerate(textures):
        height = width * img.shape[0] / img.shape[1]
        R, t = rotation_from_theta_u(vec[3:]), np.asarray(vec[:3], float)
        origin = R.T @ (wMc[:3, 3] - t)  # camera centre in the texture's frame
        if origin[2] <= 0:
            continue  # its back faces the camera
        d = rays_w @ R  # rays in the texture's frame (R^T d, row-wise)
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = -origin[2] / d[..., 2]  # camera-z depth, as the rays have camera z = 1
        x = origin[0] + lam * d[..., 0]
        y = origin[1] + lam * d[..., 1]
        col = (x + width / 2) / width * img.shape[1] - 0.5
        row = (height / 2 - y) / height * img.shape[0] - 0.5
        inside = (np.abs(x) <= width / 2) & (np.abs(y) <= height / 2)
        hit = (lam > 0) & inside & (lam < depth)
        c = np.clip(col[hit], 0, img.shape[1] - 1)
        r = np.clip(row[hit], 0, img.shape[0] - 1)
        c0 = np.minimum(np.floor(c).astype(int), img.shape[1] - 2)
        r0 = np.minimum(np.floor(r).astype(int), img.shape[0] - 2)
        a, b = c - c0, r - r0
        f = img.astype(float)
        image[hit] = (
            f[r0, c0] * (1 - a) * (1 - b)
            + f[r0, c0 + 1] * a * (1 - b)
            + f[r0 + 1, c0] * (1 - a) * b
            + f[r0 + 1, c0 + 1] * a * b
        )
        depth[hit], labels[hit] = lam[hit], k
    return image, labels


def renderer(textures):
    r = _core.Scene3dRenderer()
    r.set_background(BACKGROUND)
    for img, vec, width in textures:
        height = width * img.shape[0] / img.shape[1]
        r.add_texture(img, _core.texture_corners_from_pose(pose_from_vector(vec), width, height))
    return r


def interior(labels):
    """Textured pixels at least 2 px from any change of label (edges are antialiased)."""
    edges = np.zeros(labels.shape, np.uint8)
    edges[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    edges[1:, :] |= labels[1:, :] != labels[:-1, :]
    near_edge = cv2.dilate(edges, np.ones((5, 5), np.uint8)) > 0
    return (labels >= 0) & ~near_edge


VIEWS = {
    "into the corner, box in front": look_at(np.array([0.7, -0.9, 0.9]), [-0.4, 0.4, 0.2]),
    "low, box hides the wall": look_at(np.array([0.5, -0.8, 0.25]), [-0.3, 0.5, 0.25]),
    "grazing the left wall": look_at(np.array([-0.8, -0.9, 0.7]), [-0.9, 0.8, 0.5]),
    "above, tilted": look_at(np.array([0.2, -0.3, 1.6]), [-0.3, 0.3, 0.0], up=(0, 1, 0)),
}


@pytest.fixture(scope="module")
def room_renderer():
    return renderer(room())


@pytest.mark.parametrize("name", list(VIEWS))
def test_render_matches_a_ray_caster(room_renderer, name):
    wMc = VIEWS[name]
    textures = room()
    image, labels = room_renderer.render_labels(wMc, CAM)
    ref, ref_labels = ray_cast(textures, wMc)
    # In every one of these views a texture is partly behind the camera (the floor, a wall);
    # the wall behind the room is not seen.
    straddling = []
    for img, vec, width in textures:
        height = width * img.shape[0] / img.shape[1]
        corners = _core.texture_corners_from_pose(pose_from_vector(vec), width, height)
        depth = (corners - wMc[:3, 3]) @ wMc[:3, 2]
        straddling.append(depth.min() < 0 < depth.max())
    assert any(straddling), "test set-up: a texture partly behind the camera"
    assert not (ref_labels == 6).any()
    assert len(np.unique(ref_labels[ref_labels >= 0])) >= 3, "test set-up: several surfaces"
    mask = interior(ref_labels)
    assert mask.mean() > 0.3
    corr = np.corrcoef(image[mask].astype(float), ref[mask])[0, 1]
    assert corr >= 0.99, f"{name}: correlation {corr:.4f}"
    # Which surface is seen (the occlusions) agrees away from edges, and so does the background.
    agree = (labels == ref_labels)[interior(ref_labels) | (ref_labels < 0)]
    assert agree.mean() > 0.999
    assert np.all(image[(ref_labels < 0) & (labels < 0)] == BACKGROUND)
    # The textured fraction: what the labels say is what the image shows.
    assert abs((labels >= 0).mean() - (ref_labels >= 0).mean()) < 0.01


def test_the_box_hides_the_wall_and_order_does_not_matter():
    textures = room()
    wMc = VIEWS["low, box hides the wall"]
    _, ref_labels = ray_cast(textures, wMc)
    assert (ref_labels == 4).mean() > 0.05, "test set-up: the box front is seen"
    reversed_image, reversed_labels = renderer(textures[::-1]).render_labels(wMc, CAM)
    image, labels = renderer(textures).render_labels(wMc, CAM)
    n = len(textures)
    same = reversed_labels == np.where(labels >= 0, n - 1 - labels, -1)
    assert same[interior(ref_labels)].all()
    np.testing.assert_array_equal(image[interior(ref_labels)], reversed_image[interior(ref_labels)])


def test_wall_entirely_behind_the_camera_is_skipped():
    # Only the wall behind, seen from in front of it but facing away: nothing at all.
    textures = room()[6:]
    r = renderer(textures)
    image, labels = r.render_labels(VIEWS["into the corner, box in front"], CAM)
    assert (labels < 0).all() and (image == BACKGROUND).all()
    # Turned round, the camera sees it.
    back = look_at(np.array([0.0, 0.0, 0.6]), [0.0, -2.0, 0.6])
    image, labels = r.render_labels(back, CAM)
    ref, ref_labels = ray_cast(textures, back)
    mask = interior(ref_labels)
    assert mask.mean() > 0.9
    assert np.corrcoef(image[mask].astype(float), ref[mask])[0, 1] >= 0.99


def test_floor_scenes_render_as_scene_renderer_does():
    """Textures on z = 0 facing +z, given by pose: bit-identical to SceneRenderer on the corners
    of today's center/yaw_deg placement."""
    from vmserv.sim.scene import Texture

    rng = np.random.default_rng(3)
    planar, r3 = vmserv.SceneRenderer(), _core.Scene3dRenderer()
    for k, name in enumerate(["gravel", "brick", "coins", "grass"]):
        img = photo(name, (260, 200))
        x, y, yaw_deg = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-180, 180)
        if k == 0:
            yaw_deg = 90.0
        w = 0.3
        h = w * img.shape[0] / img.shape[1]
        planar.add_texture(img, Texture.corners_of((x, y), w, h, yaw_deg))
        wMt = pose_from_vector([x, y, 0.0, 0.0, 0.0, np.radians(yaw_deg)])
        r3.add_texture(img, _core.texture_corners_from_pose(wMt, w, h))
    assert r3.is_planar
    for wMc in [
        look_down_pose(0.0, 0.0, 0.8),
        look_down_pose(0.1, -0.1, 0.5, yaw=1.0, tilt=(0.3, -0.2)),
        look_down_pose(-0.2, 0.2, 0.3, yaw=-2.5, tilt=(0.6, 0.4)),
    ]:
        a, b = planar.render(wMc, CAM), r3.render(wMc, CAM)
        assert (a != planar.background).mean() > 0.1
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "eye, target",
    [
        ([0.0, -0.2, 0.5], [0.0, 1.0, 0.5]),
        ([0.25, 0.1, 0.7], [-0.05, 1.0, 0.45]),
        ([-0.35, 0.3, 0.3], [0.05, 1.0, 0.55]),
    ],
)
def test_edges_of_a_wall_land_on_its_projected_corners(eye, target):
    """Antialiased edges: the detected sub-pixel corners of a uniform wall, seen obliquely, lie
    within 0.25 px of the projections of its pose's corners (as for the floor renderer)."""
    from test_scene import detected_corners, project

    img = np.full((150, 200), 220, np.uint8)
    vec = pose([0.0, 1.0, 0.5], (0, -1, 0))
    r = _core.Scene3dRenderer()
    r.set_background(30)
    r.add_texture(img, _core.texture_corners_from_pose(pose_from_vector(vec), 0.4, 0.3))
    wMc = look_at(np.array(eye), target)
    view = r.render(wMc, CAM)
    R = rotation_from_theta_u(vec[3:])
    local = np.array([[-0.2, 0.15, 0], [0.2, 0.15, 0], [0.2, -0.15, 0], [-0.2, -0.15, 0]])
    expected = project(wMc, local @ R.T + vec[:3])
    assert np.all((expected > 10) & (expected < [630, 470])), "test set-up: quad inside the view"
    # Level just off the mid grey 125, which an edge through a pixel centre takes exactly.
    err = np.linalg.norm(detected_corners(view, expected, 125.3) - expected, axis=1)
    assert err.max() < 0.25, f"corner errors {err} px"


def test_texture_corners_from_a_pose():
    from vmserv.sim.texture_placement import floor_pose_vector, is_floor_pose, texture_corners

    rng = np.random.default_rng(11)
    for _ in range(20):
        vec = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)])
        w, h = rng.uniform(0.1, 1.0, 2)
        R = rotation_from_theta_u(vec[3:])
        # top-left, top-right, bottom-right, bottom-left: -x+y, +x+y, +x-y, -x-y in the frame
        local = np.array([[-w, h, 0], [w, h, 0], [w, -h, 0], [-w, -h, 0]]) / 2
        np.testing.assert_allclose(texture_corners(vec, w, h), local @ R.T + vec[:3], atol=1e-12)
    assert is_floor_pose(floor_pose_vector((0.3, 0.2), 40.0))
    assert not is_floor_pose([0.3, 0.2, 1e-3, 0, 0, 0.5])
    with pytest.raises(ValueError, match="pose: expected 6 values"):
        texture_corners([0, 0, 0, 0, 0], 1.0, 1.0)
    with pytest.raises(ValueError, match="size"):
        texture_corners([0, 0, 0, 0, 0, 0], 0.0, 1.0)
    with pytest.raises(ValueError, match="size"):
        texture_corners([0, 0, 1, 0.1, 0, 0], 1.0, -1.0)


def test_errors_name_the_input():
    r = _core.Scene3dRenderer()
    with pytest.raises(ValueError, match="wMt.*rigid"):
        _core.texture_corners_from_pose(np.diag([2.0, 1, 1, 1]), 1.0, 1.0)
    with pytest.raises(ValueError, match="size"):
        _core.texture_corners_from_pose(np.eye(4), -1.0, 1.0)
    good = _core.texture_corners_from_pose(pose_from_vector([0, 0, 1, 0.2, 0.3, 0]), 0.4, 0.3)
    skewed = good.copy()
    skewed[2] += [0.05, 0, 0]
    with pytest.raises(ValueError, match="corners_world.*parallelogram"):
        r.add_texture(np.zeros((10, 10), np.uint8), skewed)
    with pytest.raises(ValueError, match=r"corners_world.*\(4, 3\)"):
        r.add_texture(np.zeros((10, 10), np.uint8), good[:, :2])
    with pytest.raises(ValueError, match="image.*uint8"):
        r.add_texture(np.zeros((10, 10)), good)
    with pytest.raises(ValueError, match="level"):
        r.set_background(-1)
    with pytest.raises(ValueError, match="index"):
        r.texture_corners(3)
    with pytest.raises(ValueError, match="wMc"):
        r.render(np.eye(3), CAM)
