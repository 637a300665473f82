"""Run conditions (vmserv.sim.conditions): each condition's rendering against values computed
here from its definition (the lighting formula on a known texel, the gradient at known world
points, the noise's statistics, an occluder's depth order, a removed texture), the scene and
its acquisition unaffected, and the file's errors naming the field."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vmserv.geometry.poses import look_down_pose, pose_from_vector
from vmserv.sim.acquisition import AcquisitionSettings, acquire
from vmserv.sim.conditions import PRESETS, Conditions
from vmserv.sim.scene import Scene

CAMERA = {"width": 160, "height": 120, "px": 150.0, "py": 150.0, "u0": 80.0, "v0": 60.0}


def uniform_scene(tmp_path, textures, background=128) -> Scene:
    """A scene of uniform textures: ``textures`` = [(grey, placement dict)]."""
    entries = []
    for k, (grey, placement) in enumerate(textures):
        cv2.imwrite(str(tmp_path / f"t{k}.png"), np.full((40, 40), grey, np.uint8))
        entries.append({"image": f"t{k}.png", **placement})
    spec = {"camera": CAMERA, "background": background, "textures": entries}
    return Scene.from_dict(spec, base_dir=tmp_path)


def conditions(**fields) -> Conditions:
    return Conditions.from_dict({"conditions": fields})


def pixel_of(wMc, point, cam) -> tuple[int, int]:
    """The pixel (column, row) whose centre sees world point ``point``, rounded."""
    X = np.linalg.inv(wMc) @ np.append(point, 1.0)
    return round(cam.px * X[0] / X[2] + cam.u0), round(cam.py * X[1] / X[2] + cam.v0)


def world_point_of(wMc, u, v, cam) -> np.ndarray:
    """Where the ray of pixel (u, v) meets z = 0."""
    ray = wMc[:3, :3] @ np.array([(u - cam.u0) / cam.px, (v - cam.v0) / cam.py, 1.0])
    return wMc[:3, 3] + (-wMc[2, 3] / ray[2]) * ray


def test_lighting_maps_a_known_texel_by_the_formula(tmp_path):
    scene = uniform_scene(tmp_path, [(100, {"center": [0, 0], "width": 2.0})])
    wMc = look_down_pose(0.0, 0.0, 0.8)
    assert np.all(scene.render(wMc) == 100)
    image = conditions(lighting={"gain": 0.6, "bias": 10, "gamma": 1.4}).view(scene).frame(wMc, 0)
    expected = 255 * 0.6 * (100 / 255) ** 1.4 + 10  # 40.1
    assert np.all(np.abs(image.astype(float) - expected) <= 0.5)
    bright = conditions(lighting={"gain": 3.0}).view(scene).frame(wMc, 0)
    assert np.all(bright == 255)  # 300 clipped


def test_lighting_is_reached_over_lighting_steps(tmp_path):
    scene = uniform_scene(tmp_path, [(200, {"center": [0, 0], "width": 2.0})])
    wMc = look_down_pose(0.0, 0.0, 0.8)
    view = conditions(lighting={"gain": 0.5}, lighting_steps=100).view(scene)
    assert view.frame(wMc, 0)[60, 80] == 200
    assert view.frame(wMc, 50)[60, 80] == 150  # gain 0.75 half-way
    assert view.frame(wMc, 100)[60, 80] == 100
    assert view.frame(wMc, 400)[60, 80] == 100


def test_gradient_scales_two_known_world_points(tmp_path):
    scene = uniform_scene(tmp_path, [(100, {"center": [0.5, 0.5], "width": 3.0})])
    wMc = look_down_pose(0.3, 0.4, 0.8)
    g = np.array([0.4, -0.7, 0.0])
    image = conditions(gradient=g.tolist()).view(scene).frame(wMc, 0)
    for u, v in ((10, 15), (150, 100)):
        p = world_point_of(wMc, u, v, scene.camera)
        assert abs(image[v, u] - 100 * (1 + g @ p)) <= 0.6, (u, v, p)
    # the factor is clipped to [0.2, 2]
    steep = conditions(gradient=[0.0, 10.0, 0.0]).view(scene).frame(look_down_pose(0.3, 0, 0.8), 0)
    assert steep.max() == 200 and steep.min() == 20


def test_noise_has_the_given_deviation_and_changes_every_frame(tmp_path):
    scene = uniform_scene(tmp_path, [(100, {"center": [0, 0], "width": 2.0})])
    wMc = look_down_pose(0.0, 0.0, 0.8)
    view = conditions(noise_std=4.0).view(scene, seed=3)
    a, b = view(wMc).astype(float), view(wMc).astype(float)
    for frame in (a, b):
        assert abs(frame.mean() - 100) < 0.1
        assert abs(frame.std() - 4.0) < 0.15
    assert abs(np.corrcoef((a - 100).ravel(), (b - 100).ravel())[0, 1]) < 0.02
    assert view.step == 2


def test_occluder_is_drawn_by_depth_against_a_wall(tmp_path):
    # a wall at y = 2 facing -y; a camera at y = 0 looking along +y
    wall = {"pose": [0.0, 2.0, 0.5, np.pi / 2, 0.0, 0.0], "width": 3.0}
    scene = uniform_scene(tmp_path, [(200, wall)])
    wMc = np.eye(4)
    wMc[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # z forward = +y, image down = -z
    wMc[:3, 3] = [0.0, 0.0, 0.5]
    assert scene.render(wMc)[60, 80] == 200

    def occluder(y):
        at = [0.0, y, 0.5, np.pi / 2, 0.0, 0.0]
        return {"grey": 40, "width": 0.4, "height": 0.4, "from": at, "to": at, "steps": 10}

    in_front = conditions(occluders=[occluder(1.5)]).view(scene)
    image, labels = in_front.frame(wMc, 0), in_front.labels(wMc)
    assert image[60, 80] == 40 and labels[60, 80] == 1
    # 0.4 m at 1.5 m: 40 pixels wide around the centre, the wall beyond
    assert image[60, 80 + 25] == 200 and image[60, 80 + 15] == 40
    behind = conditions(occluders=[occluder(2.5)]).view(scene)
    assert behind.frame(wMc, 0)[60, 80] == 200


def test_occluder_goes_to_and_fro(tmp_path):
    a, b = [0.0, 0.0, 0.3, 0, 0, 0], [1.0, 0.0, 0.3, 0, 0, 0.5]
    c = conditions(occluders=[{"grey": 0, "width": 0.1, "height": 0.1, "from": a, "to": b,
                               "steps": 20}])  # fmt: skip
    o = c.occluders[0]
    np.testing.assert_allclose(o.pose_at(0), pose_from_vector(a), atol=1e-12)
    np.testing.assert_allclose(o.pose_at(20), pose_from_vector(b), atol=1e-12)
    np.testing.assert_allclose(o.pose_at(10), pose_from_vector(np.add(a, b) / 2), atol=1e-12)
    np.testing.assert_allclose(o.pose_at(30), pose_from_vector(np.add(a, b) / 2), atol=1e-12)
    np.testing.assert_allclose(o.pose_at(40), pose_from_vector(a), atol=1e-12)


def test_occluder_over_a_floor_scene_hides_the_floor(scene):
    start = scene.demo["start"]
    view = Conditions.load("walker").view(scene, start=start, goal=scene.demo["goal"])
    n = len(scene.textures)
    # at step 50 the walker is in the middle of the start view, 0.4 m in front of the camera
    labels = view.labels(start, 50)
    share = float((labels == n).mean())
    assert 0.25 < share < 0.45, share  # about a third of the view
    assert (labels[:, 0] != n).all() and (labels[240] == n).any()
    assert (view.labels(start, 0) == n).mean() < 0.05  # it enters from the side
    goal = scene.demo["goal"]
    assert 0.25 < ((view.labels(goal, 50) == n + 1).mean()) < 0.45  # the other one, at the goal
    with pytest.raises(ValueError, match=r"occluders\[1\].frame: 'goal' needs the run's goal"):
        Conditions.load("walker").view(scene, start=start)


def test_removed_texture_is_absent(scene):
    wMc = look_down_pose(0.26, 0.26, 0.8)  # over gravel, texture 0
    before = scene.labels(wMc)[1]
    assert (before == 0).mean() > 0.3
    view = conditions(removed=[0]).view(scene)
    image, labels = view.frame(wMc, 0), view.labels(wMc)
    assert not (labels == 0).any()
    gone = cv2.erode(((before == 0) & (labels == -1)).astype(np.uint8), np.ones((5, 5))) > 0
    assert gone.mean() > 0.2 and np.all(image[gone] == scene.background)
    # the textures not removed are drawn as in the scene (same texels; edges may differ by a level)
    kept = (before > 0) & (labels == before)
    assert np.abs(image[kept].astype(int) - scene.render(wMc)[kept]).mean() < 1.0


def test_no_conditions_render_as_the_scene_bit_for_bit(scene):
    view = Conditions().view(scene)
    for wMc in (scene.demo["start"], look_down_pose(1.0, 0.4, 0.7, yaw=0.3)):
        assert np.array_equal(view(wMc), scene.render(wMc))
    corner = Scene.load("corner")
    wMc = pose_from_vector(corner.acquisition["poses"][3])
    assert np.array_equal(Conditions().view(corner).frame(wMc, 0), corner.render(wMc))


def test_conditions_leave_the_scene_and_its_acquisition_unchanged(tmp_path):
    scene = Scene.load("default")
    settings = AcquisitionSettings(spacing=0.6, min_coverage=0.3)
    acquire(scene, tmp_path / "before", settings, progress=False)
    view = Conditions.load("changed").view(
        scene, start=scene.demo["start"], goal=scene.demo["goal"]
    )
    for _ in range(3):
        view(scene.demo["start"])
    acquire(scene, tmp_path / "after", settings, progress=False)
    names = sorted(p.name for p in (tmp_path / "before" / "images").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "after" / "images").iterdir())
    for name in names:
        a = cv2.imread(str(tmp_path / "before" / "images" / name), cv2.IMREAD_UNCHANGED)
        b = cv2.imread(str(tmp_path / "after" / "images" / name), cv2.IMREAD_UNCHANGED)
        assert np.array_equal(a, b), name
    assert np.array_equal(scene.render(scene.demo["start"]), Scene.default().render(
        scene.demo["start"]))  # fmt: skip


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_loads_and_changes_the_view(scene, name):
    c = Conditions.load(name)
    assert not c.is_none and c.name == name
    start = scene.demo["start"]
    image = c.view(scene, start=start, goal=start).frame(start, 250)
    assert np.abs(image.astype(int) - scene.render(start)).mean() > 2.0
    assert c.to_dict()["name"] == name


def quad(**fields) -> dict:
    """A grey occluder's fields, some replaced."""
    return {
        "grey": 3,
        "width": 0.1,
        "height": 1,
        "from": [0] * 6,
        "to": [0] * 6,
        "steps": 3,
    } | fields


@pytest.mark.parametrize(
    ("fields", "words"),
    [
        ({"lighting": {"gain": -1}}, "lighting.gain"),
        ({"lighting": {"gamma": 0}}, "lighting.gamma"),
        ({"lighting": {"gian": 1}}, "gian"),
        ({"noise_std": -2}, "noise_std"),
        ({"lighting_steps": 1.5}, "lighting_steps"),
        ({"gradient": [0, 1]}, "gradient"),
        ({"removed": [-1]}, "removed"),
        ({"occluders": [{"width": 0.1, "from": [0] * 6, "to": [0] * 6, "steps": 5}]}, "grey"),
        ({"occluders": [quad(steps=0)]}, "steps"),
        ({"occluders": [quad(**{"from": [0] * 5})]}, "from"),
        ({"occluders": [quad(image="a.png")]}, "either 'image'"),
    ],
)
def test_bad_fields_are_named(fields, words):
    with pytest.raises(ValueError, match=words):
        conditions(**fields)


def test_removed_index_beyond_the_scene_is_named(scene):
    with pytest.raises(ValueError, match=r"removed\[1\].*no texture 8"):
        conditions(removed=[2, 8]).view(scene)


def test_missing_files_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.yaml"):
        Conditions.load(tmp_path / "nowhere.yaml")
    f = tmp_path / "c.yaml"
    f.write_text(
        "conditions:\n  occluders:\n    - {image: gone.png, width: 0.2, from: [0, 0, 1, 0, 0, 0],"
        " to: [0, 0, 1, 0, 0, 0], steps: 4}\n"
    )
    with pytest.raises(FileNotFoundError, match=r"occluders\[0\].image.*gone.png"):
        Conditions.load(f)
