"""3D scene files: textures placed by pose, base views listed explicitly, the shipped room scene
against the ray caster of test_scene3d, floor scenes written with pose against today's renderer,
and `vmserv scene top` on a 3D scene."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from test_scene3d import PHOTOS, interior, ray_cast

import vmserv
from vmserv.geometry.poses import look_down_pose, pose_from_vector
from vmserv.sim.acquisition import AcquisitionSettings, acquire, load_poses, plan_views
from vmserv.sim.scene import Scene, Texture, default_scene_path
from vmserv.sim.texture_placement import floor_pose_vector


def scene_textures(scene):
    """The ray caster's (image, pose vector wMt, width) of a Scene's textures."""
    out = []
    for t in scene.textures:
        vec = t.pose if t.pose is not None else floor_pose_vector(t.center, t.yaw_deg)
        out.append((t.image, np.asarray(vec, float), t.width))
    return out


@pytest.fixture(scope="module")
def room_scene():
    return Scene.load("room")


def room_views(scene):
    base = plan_views(scene, AcquisitionSettings.from_dict(scene.acquisition))
    return [scene.demo["start"], scene.demo["goal"]] + [v.wMc for v in base[::4]]


def test_the_room_scene_renders_as_the_ray_caster_sees_it(room_scene):
    scene = room_scene
    assert not scene.is_planar and len(scene.textures) == 10
    textures = scene_textures(scene)
    for wMc in room_views(scene):
        image = scene.render(wMc)
        ref, ref_labels = ray_cast(textures, wMc)
        mask = interior(ref_labels)
        assert mask.mean() > 0.3
        assert np.corrcoef(image[mask].astype(float), ref[mask])[0, 1] >= 0.99
        # The textured fraction the scene reports is what the image shows.
        assert scene.coverage(wMc) == pytest.approx((ref_labels >= 0).mean(), abs=0.03)
        seen = {int(k) for k in np.unique(ref_labels) if k >= 0 and (ref_labels == k).mean() > 0.03}
        assert seen <= set(scene.visible_textures(wMc, min_fraction=0.01))


def test_room_textures_are_where_their_poses_put_them(room_scene):
    floor, wall, left, top = (room_scene.textures[i] for i in (0, 2, 4, 6))
    # The gravel floor, given by center, keeps its floor placement.
    assert floor.on_floor and floor.pose is None
    np.testing.assert_array_equal(floor.corners[:, 2], 0.0)
    # The box's top at z = 0.3, 0.3 m wide, its first row toward +y (the back of the room).
    np.testing.assert_allclose(top.corners[:, 2], 0.3, atol=1e-12)
    assert top.corners[0, 1] > top.corners[3, 1] and top.width == 0.3
    # The back wall stands at y = 1, rows toward +z; the left wall at x = 0, width along +y.
    np.testing.assert_allclose(wall.corners[:, 1], 1.0, atol=1e-12)
    assert wall.corners[0, 2] > wall.corners[3, 2] and wall.corners[1, 0] > wall.corners[0, 0]
    np.testing.assert_allclose(left.corners[:, 0], 0.0, atol=1e-12)
    assert left.corners[1, 1] > left.corners[0, 1] and left.corners[0, 2] > left.corners[3, 2]
    assert not wall.on_floor and np.isnan(wall.yaw_deg)
    with pytest.raises(ValueError, match="not on the floor"):
        wall.contains(np.zeros((1, 2)))


def test_floor_scene_written_with_pose_renders_bit_identically(tmp_path):
    """Today's default scene, and the same written with `pose`, render as today's
    SceneRenderer (vpImageSimulator) renders it, bit for bit."""
    spec = yaml.safe_load(default_scene_path().read_text())
    for t in spec["textures"]:
        t["image"] = str(PHOTOS / Path(t["image"]).name)
        x, y = t.pop("center")
        t["pose"] = [x, y, 0, 0, 0, math.radians(t.pop("yaw_deg", 0.0))]
    with_pose = Scene.from_dict(spec, base_dir=tmp_path)
    today = Scene.default()
    assert with_pose.is_planar and today.is_planar
    planar = vmserv.SceneRenderer()
    planar.set_background(today.background)
    for t in today.textures:
        planar.add_texture(t.image, Texture.corners_of(t.center, t.width, t.height, t.yaw_deg))
    for a, b in zip(with_pose.textures, today.textures, strict=True):
        np.testing.assert_array_equal(a.corners, b.corners)
    for wMc in [
        today.demo["start"],
        look_down_pose(1.06, 0.26, 0.8, yaw=0.2),
        look_down_pose(1.6, 0.5, 0.8, yaw=-0.5, tilt=(0.15, -0.1)),
        look_down_pose(0.4, 0.7, 0.5, yaw=1.2, tilt=(0.4, 0.2)),
    ]:
        reference = planar.render(wMc, today.camera)
        assert (reference != today.background).mean() > 0.3
        np.testing.assert_array_equal(today.render(wMc), reference)
        np.testing.assert_array_equal(with_pose.render(wMc), reference)
        assert with_pose.coverage(wMc) == today.coverage(wMc)


SCENE_3D = """
camera: {width: 640, height: 480, px: 600.0, py: 600.0, u0: 320.0, v0: 240.0}
textures:
  - {image: a.png, pose: [0, 1, 0.5, 1.5707963267948966, 0, 0], width: 0.4}
acquisition:
  poses:
    - [0, 0, 0.5, -1.5707963267948966, 0, 0]
    - [0.1, 0.1, 0.5, -1.5707963267948966, 0, 0.1]
"""


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("pose: [0, 1,", "center: [0, 1], pose: [0, 1,", "give either 'center'.*or 'pose'"),
        (
            "pose: [0, 1, 0.5, 1.5707963267948966, 0, 0]",
            "yaw_deg: 0",
            "missing 'center'.*or 'pose'",
        ),
        ("width: 0.4}", "width: 0.4, yaw_deg: 3}", "'yaw_deg' goes with 'center'"),
        ("0.5, 1.5707963267948966, 0, 0], width", "0.5], width", r"textures\[0\].pose: expected"),
        ("- [0.1, 0.1, 0.5,", "- [0.1, 0.5,", r"acquisition.poses\[1\]: expected 6 numbers"),
        ("- [0.1, 0.1, 0.5,", "- [.nan, 0.1, 0.5,", r"acquisition.poses\[1\]: values must be"),
    ],
)
def test_3d_scene_file_errors_name_the_field(tmp_path, old, new, message):
    cv2.imwrite(str(tmp_path / "a.png"), np.full((30, 40), 200, np.uint8))
    text = SCENE_3D.replace(old, new)
    assert text != SCENE_3D
    (tmp_path / "scene.yaml").write_text(text)
    with pytest.raises(ValueError, match=message):
        Scene.load(tmp_path / "scene.yaml")


def test_base_views_listed_explicitly_are_acquired_in_order(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), np.full((30, 40), 200, np.uint8))
    (tmp_path / "scene.yaml").write_text(SCENE_3D)
    scene = Scene.load(tmp_path / "scene.yaml")
    result = acquire(scene, tmp_path / "base", progress=False)
    assert result.images == ["0000.png", "0001.png"] and result.skipped == 0
    listed = [pose_from_vector(p) for p in scene.acquisition["poses"]]
    poses = load_poses(tmp_path / "base")
    for name, wMc in zip(result.images, listed, strict=True):
        np.testing.assert_allclose(poses[name], wMc, atol=1e-12)
        saved = cv2.imread(str(tmp_path / "base" / "images" / name), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(saved, scene.render(wMc))
    # The wall (0.4 m wide at 1 m, facing the first camera) fills the middle of its view.
    assert saved[240, 320] == 200 and scene.coverage(listed[0]) > 0.1


@pytest.mark.slow
def test_cli_top_draws_a_3d_scene_as_a_figure(tmp_path):
    out = tmp_path / "room.png"
    r = subprocess.run(
        [sys.executable, "-m", "vmserv.cli", "scene", "top", "room", "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert "3D figure" in r.stdout and "12 base views" in r.stdout
    figure = cv2.imread(str(out))
    assert figure is not None and figure.shape[0] > 300 and figure.std() > 10
