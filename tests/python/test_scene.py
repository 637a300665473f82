"""The planar scene: rendering geometry against K and wMc, the simulated camera against an
independent exponential map, the scene file's errors, and the shipped default scene."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import vmserv
from vmserv.geometry.poses import look_down_pose, parse_pose, se3_exp
from vmserv.sim.scene import Scene, Texture, default_scene_path

CAM = vmserv.CameraIntrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)
BACKGROUND, PAPER = 30, 220


def project(wMc, pw, cam=CAM):
    """Pixel (u, v) of world points (N, 3), from K and wMc only."""
    cMw = np.linalg.inv(wMc)
    pc = pw @ cMw[:3, :3].T + cMw[:3, 3]
    return np.column_stack(
        [cam.px * pc[:, 0] / pc[:, 2] + cam.u0, cam.py * pc[:, 1] / pc[:, 2] + cam.v0]
    )


def texture(image, center, width, yaw_deg=0.0, name="t"):
    height = width * image.shape[0] / image.shape[1]
    corners = Texture.corners_of(center, width, height, yaw_deg)
    return Texture(name, Path(name), tuple(center), width, height, yaw_deg, image, corners)


def bilinear(img, u, v):
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    a, b = u - u0, v - v0
    f = img.astype(float)
    return (
        f[v0, u0] * (1 - a) * (1 - b)
        + f[v0, u0 + 1] * a * (1 - b)
        + f[v0 + 1, u0] * (1 - a) * b
        + f[v0 + 1, u0 + 1] * a * b
    )


def detected_corners(img, approx, level):
    """Corners of a bright quad on a dark background: sub-pixel edge points found along the
    normals of the approximate edges (searching +-5 px), a line fitted to each edge, adjacent
    lines intersected."""
    lines = []
    for k in range(4):
        a, b = approx[k], approx[(k + 1) % 4]
        d = (b - a) / np.linalg.norm(b - a)
        n = np.array([-d[1], d[0]])
        pts = []
        for t in np.linspace(0.15, 0.85, 40):
            p = a + t * (b - a)
            s = np.arange(-5.0, 5.01, 0.25)
            q = p[None, :] + s[:, None] * n[None, :]
            prof = bilinear(img, q[:, 0], q[:, 1]) - level
            idx = np.nonzero(np.sign(prof[:-1]) != np.sign(prof[1:]))[0]
            assert len(idx) == 1, f"edge {k}: {len(idx)} crossings near {p}"
            i = idx[0]
            f = prof[i] / (prof[i] - prof[i + 1])
            pts.append(q[i] + f * (q[i + 1] - q[i]))
        pts = np.array(pts)
        c = pts.mean(axis=0)
        direction = np.linalg.svd(pts - c)[2][0]
        lines.append((c, direction))
    corners = []
    for k in range(4):
        (c1, d1), (c2, d2) = lines[k - 1], lines[k]
        st = np.linalg.solve(np.column_stack([d1, -d2]), c2 - c1)
        corners.append(c1 + st[0] * d1)
    return np.array(corners)


# ------------------------------------------------------------------------- rendering


@pytest.mark.parametrize(
    "wMc",
    [
        look_down_pose(0.0, 0.0, 0.8),
        look_down_pose(0.03, -0.02, 0.7, yaw=0.3, tilt=(0.12, -0.08)),
        look_down_pose(0.1, 0.1, 0.9, yaw=-2.0, tilt=(-0.15, 0.1)),
        look_down_pose(0.18, 0.06, 0.6, yaw=2.8, tilt=(0.2, 0.2)),
    ],
)
def test_rendered_corners_land_on_their_projection(wMc):
    img = np.full((180, 240), PAPER, np.uint8)
    scene = Scene(CAM, [texture(img, (0.02, -0.01), 0.24, yaw_deg=23.0)], background=BACKGROUND)
    view = scene.render(wMc)
    expected = project(wMc, scene.textures[0].corners)
    assert np.all((expected > 10) & (expected < [630, 470])), "test set-up: quad inside the view"
    found = detected_corners(view, expected, 0.5 * (BACKGROUND + PAPER))
    err = np.linalg.norm(found - expected, axis=1)
    # The issue asks for 1 px; the renderer does much better (about 0.1 px), so hold it to that.
    assert err.max() < 0.25, f"corner errors {err} px"


def mark_centroid(view, level=90):
    v, u = np.nonzero(np.abs(view.astype(int) - level) <= 10)
    assert len(u) > 500
    return np.array([u.mean(), v.mean()])


def marked_texture():
    """Uniform paper, a dark block in the file's top-left corner (first rows and columns)."""
    img = np.full((300, 400), PAPER, np.uint8)
    img[:60, :60] = 90
    return img


def test_not_mirrored_top_left_of_the_file_is_top_left_from_above():
    scene = Scene(CAM, [texture(marked_texture(), (0.0, 0.0), 0.40)], background=BACKGROUND)
    view = scene.render(look_down_pose(0.0, 0.0, 0.8))
    c = mark_centroid(view)
    # Mark centre on the plane: 30 mm in from the left edge (x = -0.2) and the top edge (y = 0.15).
    expected = project(look_down_pose(0.0, 0.0, 0.8), np.array([[-0.17, 0.12, 0.0]]))[0]
    assert np.linalg.norm(c - expected) < 1.0
    assert c[0] < 320 and c[1] < 240  # upper left of the image, as in the file


def test_yaw_turns_the_texture_counter_clockwise_seen_from_above():
    scene = Scene(CAM, [texture(marked_texture(), (0.0, 0.0), 0.40, 90.0)], background=BACKGROUND)
    view = scene.render(look_down_pose(0.0, 0.0, 0.8))
    c = mark_centroid(view)
    # A quarter turn counter-clockwise takes the top-left corner to the bottom-left.
    expected = project(look_down_pose(0.0, 0.0, 0.8), np.array([[-0.12, -0.17, 0.0]]))[0]
    assert np.linalg.norm(c - expected) < 1.0
    assert c[0] < 320 and c[1] > 240


def test_camera_yaw_turns_the_image_content_clockwise():
    scene = Scene(CAM, [texture(marked_texture(), (0.0, 0.0), 0.40)], background=BACKGROUND)
    view = scene.render(look_down_pose(0.0, 0.0, 0.8, yaw=math.pi / 2))
    c = mark_centroid(view)
    # The camera's x axis now points along world +y: the mark (upper left on the plane) is seen
    # at the upper right of the image.
    assert c[0] > 320 and c[1] < 240


def test_render_output_and_argument_checks():
    r = vmserv.SceneRenderer()
    r.add_texture(np.full((20, 30), 200, np.uint8), Texture.corners_of((0, 0), 0.3, 0.2, 0))
    r.set_background(10)
    out = r.render(look_down_pose(0, 0, 0.8), CAM)
    assert out.shape == (480, 640) and out.dtype == np.uint8 and out.flags["C_CONTIGUOUS"]
    assert out[0, 0] == 10 and out[240, 320] == 200
    good = Texture.corners_of((0, 0), 0.3, 0.2, 0)
    with pytest.raises(ValueError, match="image.*uint8"):
        r.add_texture(np.zeros((20, 30)), good)
    with pytest.raises(ValueError, match=r"image.*\(H, W\)"):
        r.add_texture(np.zeros((20, 30, 3), np.uint8), good)
    with pytest.raises(ValueError, match=r"corners_world.*\(4, 3\)"):
        r.add_texture(np.zeros((20, 30), np.uint8), good[:, :2])
    with pytest.raises(ValueError, match="corners_world.*mirrored"):
        r.add_texture(np.zeros((20, 30), np.uint8), good[::-1])
    bad = good.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="corners_world"):
        r.add_texture(np.zeros((20, 30), np.uint8), bad)
    with pytest.raises(ValueError, match="level"):
        r.set_background(300)
    with pytest.raises(ValueError, match=r"wMc.*\(4, 4\)"):
        r.render(np.eye(3), CAM)
    scaled = look_down_pose(0, 0, 0.8)
    scaled[:3, :3] *= 1.01
    with pytest.raises(ValueError, match="wMc.*rigid"):
        r.render(scaled, CAM)
    shear = look_down_pose(0, 0, 0.8)
    shear[3, 0] = 0.5
    with pytest.raises(ValueError, match="wMc.*last row"):
        r.render(shear, CAM)
    assert len(r) == 1


# ------------------------------------------------------------------------- simulated camera


def test_twist_moves_the_camera_as_the_exponential_map():
    rng = np.random.default_rng(5)
    for _ in range(30):
        wMc = look_down_pose(*rng.uniform(-1, 1, 2), 0.8, yaw=rng.uniform(-3, 3))
        cam = vmserv.SimulatedCamera(wMc)
        expected = wMc.copy()
        for _ in range(5):
            # Beyond vpSimulatorCamera's default limits (0.2 m/s, 0.7 rad/s): must not be scaled.
            twist = np.concatenate([rng.uniform(-1.5, 1.5, 3), rng.uniform(-2.5, 2.5, 3)])
            dt = rng.uniform(0.01, 0.3)
            cam.apply_twist(twist, dt)
            expected = expected @ se3_exp(np.asarray(twist) * dt)
        np.testing.assert_allclose(cam.pose, expected, atol=1e-10)


def test_simulated_camera_pose_and_errors():
    start = look_down_pose(0.1, 0.2, 0.8)
    cam = vmserv.SimulatedCamera(start)
    np.testing.assert_allclose(cam.pose, start, atol=1e-15)
    cam.apply_twist([0, 0, 0.1, 0, 0, 0], 2.0)  # +z of a downward camera: toward the plane
    assert cam.pose[2, 3] == pytest.approx(0.6, abs=1e-12)
    with pytest.raises(ValueError, match="dt"):
        cam.apply_twist(np.zeros(6), -1.0)
    with pytest.raises(ValueError, match=r"twist.*\(6,\)"):
        cam.apply_twist(np.zeros(5), 0.1)
    with pytest.raises(ValueError, match="twist"):
        cam.apply_twist([0, 0, np.inf, 0, 0, 0], 0.1)
    with pytest.raises(ValueError, match="twist.*limit"):
        cam.apply_twist([0, 0, 0, 0, 0, 1e7], 0.1)
    bad = start.copy()
    bad[0, 1] = 0.2
    with pytest.raises(ValueError, match="wMc.*rigid"):
        cam.set_pose(bad)
    with pytest.raises(ValueError, match="wMc"):
        vmserv.SimulatedCamera(bad)
    cam.set_pose(look_down_pose(1, 1, 1))
    np.testing.assert_allclose(cam.pose, look_down_pose(1, 1, 1), atol=1e-15)


# ------------------------------------------------------------------------- scene files


def write_scene(tmp_path, text, image_names=("a.png",)):
    for name in image_names:
        cv2.imwrite(str(tmp_path / name), np.full((30, 40), 200, np.uint8))
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    return path


GOOD = """
camera: {width: 640, height: 480, px: 600.0, py: 600.0, u0: 320.0, v0: 240.0}
textures:
  - image: a.png
    center: [0.30, 0.20]
    width: 0.40
    yaw_deg: 0
"""


def test_scene_file_loads(tmp_path):
    scene = Scene.load(write_scene(tmp_path, GOOD + "background: 50\n"))
    t = scene.textures[0]
    assert t.height == pytest.approx(0.30)  # 0.40 * 30 / 40
    np.testing.assert_allclose(t.corners[0], [0.10, 0.35, 0.0])  # top-left: -x, +y
    np.testing.assert_allclose(t.corners[2], [0.50, 0.05, 0.0])  # bottom-right
    assert scene.bounds() == pytest.approx((0.10, 0.05, 0.50, 0.35))
    assert scene.camera.px == 600.0 and scene.camera.width == 640
    view = scene.render(look_down_pose(0.3, 0.2, 0.8))
    assert view[240, 320] == 200 and view[0, 0] == 50


@pytest.mark.parametrize(
    "text, message",
    [
        (GOOD.replace("    width: 0.40\n", ""), r"textures\[0\]: missing required field 'width'"),
        (
            GOOD.replace("    yaw_deg: 0\n", "    yaw: 0\n"),
            r"textures\[0\]: unknown field\(s\) 'yaw'",
        ),
        (GOOD.replace("camera:", "kamera:"), r"unknown field\(s\) 'kamera'"),
        (GOOD.replace("px: 600.0, ", ""), "camera: missing required field 'px'"),
        (GOOD.replace("width: 640", "width: 0"), "camera.width: expected a positive integer"),
        (GOOD.replace("[0.30, 0.20]", "[0.30]"), r"textures\[0\].center: expected a list of 2"),
        (GOOD.replace("width: 0.40", "width: -1"), r"textures\[0\].width: expected .* >= 1e-06"),
        (GOOD.replace("width: 0.40", "width: 1e-300"), r"textures\[0\].width: .* got 1e-300"),
        (GOOD.replace("width: 0.40", "width: 1e300"), r"textures\[0\].width: .*<= 1000"),
        (GOOD + "background: 300\n", "background"),
        (GOOD + "demo: {start: [0, 0, 1, 3.14, 0, 0]}\n", "demo: missing required field 'goal'"),
        (GOOD + "demo: {start: [0, 0, 1], goal: [0, 0, 1, 3.14, 0, 0]}\n", "demo.start"),
        (GOOD + "acquisition: {hieght: 0.8}\n", r"acquisition: unknown field\(s\) 'hieght'"),
        (GOOD + "acquisition: {spacing: 0}\n", "acquisition.spacing"),
        ("textures: [}", "not valid YAML"),
    ],
)
def test_scene_file_errors_name_the_field(tmp_path, text, message):
    path = write_scene(tmp_path, text)
    with pytest.raises(ValueError, match=message) as err:
        Scene.load(path)
    assert str(path) in str(err.value)


def test_a_camera_below_the_floor_sees_nothing_and_reports_it(scene):
    # looking up at the floor from below: the textures' backs are not drawn
    wMc = np.eye(4)
    wMc[:3, 3] = [0.9, 0.6, -0.8]
    assert float(scene.render(wMc).std()) == 0.0
    assert scene.coverage(wMc) == 0.0 and scene.visible_textures(wMc) == []
    # the same view from above sees texture
    assert scene.coverage(look_down_pose(0.9, 0.6, 0.8)) > 0.3


def test_missing_image_names_the_file(tmp_path):
    path = write_scene(tmp_path, GOOD.replace("a.png", "photos/nothere.png"))
    with pytest.raises(FileNotFoundError, match=r"textures\[0\].image: file not found") as err:
        Scene.load(path)
    assert str(tmp_path / "photos" / "nothere.png") in str(err.value)


def test_undecodable_image_names_the_file(tmp_path):
    path = write_scene(tmp_path, GOOD.replace("a.png", "broken.png"))
    (tmp_path / "broken.png").write_bytes(b"not a png at all")
    with pytest.raises(ValueError, match=r"textures\[0\].image: cannot read .*broken.png"):
        Scene.load(path)


def test_missing_scene_file():
    with pytest.raises(FileNotFoundError, match="nowhere.yaml"):
        Scene.load("/nonexistent/nowhere.yaml")


def test_colour_images_are_read_as_grey(tmp_path):
    path = write_scene(tmp_path, GOOD, image_names=())
    colour = np.zeros((30, 40, 3), np.uint8)
    colour[..., 2] = 255  # pure red in OpenCV's BGR order
    cv2.imwrite(str(tmp_path / "a.png"), colour)
    t = Scene.load(path).textures[0]
    assert t.image.shape == (30, 40) and t.image.dtype == np.uint8
    assert 60 <= int(t.image[0, 0]) <= 90  # luminance of red, about 76


# ------------------------------------------------------------------------- default scene


@pytest.fixture(scope="module")
def default_scene():
    return Scene.default()


def test_default_scene_is_a_u_around_an_empty_area(default_scene):
    s = default_scene
    assert default_scene_path().is_file()
    assert len(s.textures) >= 6
    for t in s.textures:  # sharp at 0.8 m: about 1-1.5 mm per texel (1 px is 1.33 mm)
        assert 0.9e-3 <= t.texel_size <= 1.5e-3, t.name
    start, goal = s.demo["start"], s.demo["goal"]
    # The start and goal views share no photograph.
    a, b = set(s.visible_textures(start)), set(s.visible_textures(goal))
    assert a and b and not a & b
    # The straight route between them crosses an area where a view sees no texture at all.
    mid = 0.5 * (start + goal)
    mid[:3, :3] = start[:3, :3]
    assert s.coverage(mid) == 0.0
    # No single view at the start's height sees both arms (the gap is wider than a footprint).
    for x in np.linspace(start[0, 3], goal[0, 3], 30):
        seen = s.visible_textures(look_down_pose(x, start[1, 3], 0.8))
        assert not (set(seen) & a and set(seen) & b)


def test_default_photographs_are_rich_in_corners_everywhere(default_scene):
    for t in default_scene.textures:
        wMc = look_down_pose(t.center[0], t.center[1], 0.8)
        view = default_scene.render(wMc)
        pts = cv2.goodFeaturesToTrack(view, 1000, 0.01, 7).reshape(-1, 2)
        # Back to the plane (straight-down camera), then into the photo's own 4 x 4 cells.
        xy = np.column_stack(
            [
                (pts[:, 0] - 320) / 600 * 0.8 + t.center[0],
                -(pts[:, 1] - 240) / 600 * 0.8 + t.center[1],
            ]
        )
        xy = xy[t.contains(xy)]
        a = math.radians(t.yaw_deg)
        d = xy - t.center
        lx = d[:, 0] * math.cos(a) + d[:, 1] * math.sin(a)
        ly = -d[:, 0] * math.sin(a) + d[:, 1] * math.cos(a)
        ci = np.clip(((lx / t.width + 0.5) * 4).astype(int), 0, 3)
        cj = np.clip(((ly / t.height + 0.5) * 4).astype(int), 0, 3)
        cells = np.zeros((4, 4), int)
        np.add.at(cells, (cj, ci), 1)
        assert len(xy) >= 200 and cells.min() >= 5, (t.name, len(xy), cells)


# ------------------------------------------------------------------------- command line


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "vmserv.cli", *args], capture_output=True, text=True, check=False
    )


@pytest.mark.slow
def test_cli_render_matches_the_api(tmp_path, default_scene):
    out = tmp_path / "view.png"
    pose = "0.26 1.30 0.8 3.14159265 0 0"
    r = run_cli("scene", "render", "default", "--pose", pose, "--out", str(out))
    assert r.returncode == 0, r.stderr
    saved = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(saved, default_scene.render(parse_pose(pose)))


@pytest.mark.slow
def test_cli_errors_and_help(tmp_path):
    r = run_cli("scene", "render", "default", "--pose", "1 2 3", "--out", str(tmp_path / "x.png"))
    assert r.returncode == 2 and "--pose: expected 6 numbers" in r.stderr
    r = run_cli("scene", "render", str(tmp_path / "none.yaml"), "--pose", "0 0 1 3.14 0 0",
                "--out", str(tmp_path / "x.png"))  # fmt: skip
    assert r.returncode == 2 and "none.yaml" in r.stderr
    for cmd in (["scene"], ["scene", "render"], ["scene", "acquire"], ["scene", "top"]):
        h = run_cli(*cmd, "--help")
        assert h.returncode == 0 and "usage: vmserv scene" in h.stdout, cmd


def expected_paper_mask(wMc, half, margin):
    """Per pixel: does the ray hit the plane z = 0 inside the square |x|, |y| < half? And is that
    answer robust (hit point farther than margin from the square's edge, ray not grazing)?"""
    u, v = np.meshgrid(np.arange(CAM.width), np.arange(CAM.height))
    rays = np.stack([(u - CAM.u0) / CAM.px, (v - CAM.v0) / CAM.py, np.ones_like(u, float)], -1)
    rw = rays @ wMc[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = -wMc[2, 3] / rw[..., 2]
    hits = lam > 0
    xy = wMc[:2, 3] + np.where(hits, lam, 0)[..., None] * rw[..., :2]
    dist = half - np.abs(xy).max(axis=-1)  # > 0 inside the square
    paper = hits & (dist > 0)
    robust = (~hits & (rw[..., 2] > 0.02)) | (hits & (np.abs(dist) > margin) & (lam < 50))
    return paper, robust


@pytest.mark.parametrize("tilt, horizon_in_view", [(0.9, False), (1.3, True), (1.5, True)])
def test_views_toward_the_horizon_clip_the_texture_behind_the_camera(tilt, horizon_in_view):
    # A 20 m square under a camera 0.5 m up that looks almost horizontally: part of the texture
    # is behind the camera (the renderer's near-clipping path).
    img = np.full((200, 200), PAPER, np.uint8)
    scene = Scene(CAM, [texture(img, (0.0, 0.0), 20.0)], background=BACKGROUND)
    wMc = look_down_pose(0.0, 0.0, 0.5, yaw=0.4, tilt=(-tilt, 0.05))
    view = scene.render(wMc)
    paper, robust = expected_paper_mask(wMc, 10.0, margin=0.2)
    assert robust.mean() > 0.9 and paper[robust].any()
    assert (~paper[robust]).any() == horizon_in_view
    got = view == PAPER
    assert np.array_equal(got[robust], paper[robust])


def test_random_poses_render_and_nothing_is_seen_from_below():
    scene = Scene.default()
    rng = np.random.default_rng(11)
    for _ in range(150):
        tu = rng.normal(size=3)
        tu *= rng.uniform(0, math.pi) / np.linalg.norm(tu)
        z = rng.choice([rng.uniform(0.01, 2.0), rng.uniform(-1.0, -0.01)])
        wMc = np.eye(4)
        wMc[:3, :3] = cv2.Rodrigues(tu)[0]
        wMc[:3, 3] = [*rng.uniform(-1, 3, 2), z]
        view = scene.render(wMc)
        assert view.shape == (480, 640)
        if z < 0:  # the photographs face up: from below only their backs, which are not drawn
            assert np.all(view == scene.background)


def test_a_render_does_not_depend_on_earlier_renders_or_threads():
    from concurrent.futures import ThreadPoolExecutor

    scene = Scene.default()
    poses = [scene.demo["start"], look_down_pose(1.0, 0.3, 0.7, yaw=0.4, tilt=(0.1, 0.0)),
             look_down_pose(1.9, 0.9, 1.2, yaw=-2.0), scene.demo["goal"]]  # fmt: skip
    fresh = [Scene.default().render(p) for p in poses]
    for p, expected in zip(poses[::-1], fresh[::-1]):  # other order, same renderer
        np.testing.assert_array_equal(scene.render(p), expected)
    with ThreadPoolExecutor(4) as pool:  # the GIL is released; renders are serialized inside
        got = list(pool.map(scene.render, poses * 3))
    for k, image in enumerate(got):
        np.testing.assert_array_equal(image, fresh[k % len(poses)])
