"""What the ROS side reads, without a ROS context: raw frames of every encoding as grey images,
camera_info as a calibration (undistortion checked against OpenCV), bags as image sources (a bag
gives the memory the same images give from a folder), and the live servo's answers."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from bags import IMAGE_TOPIC, INFO_TOPIC, write_bag
from memory_fixtures import FAST, assert_same_memory, snapshot

from vmserv import cli
from vmserv.control.live_servo import LiveServo
from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera import Camera
from vmserv.geometry.camera_info import calibration_from_camera_info, same_intrinsics
from vmserv.geometry.poses import look_down_pose
from vmserv.image_encodings import grey_image
from vmserv.memory.bag_source import bag_camera_info, bag_frames, default_camera_info_topic
from vmserv.memory.build import build_memory
from vmserv.memory.visual_memory import VisualMemory

# ---------------------------------------------------------------------- encodings


def test_every_encoding_gives_the_luminance():
    # pure red, green, blue and white: ITU-R BT.601 luma 0.299 R + 0.587 G + 0.114 B
    rgb = np.array([[[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]]], np.uint8)
    truth = np.array([[76, 150, 29, 255]])
    views = {
        "rgb8": rgb,
        "bgr8": rgb[..., ::-1],
        "rgba8": np.dstack([rgb, np.full((1, 4), 7, np.uint8)]),
        "bgra8": np.dstack([rgb[..., ::-1], np.full((1, 4), 7, np.uint8)]),
    }
    for enc, px in views.items():
        data = np.ascontiguousarray(px).tobytes()
        got = grey_image(enc, 1, 4, px.shape[2] * 4, data)
        assert np.abs(got.astype(int) - truth).max() <= 1, enc
    mono = np.arange(12, dtype=np.uint8).reshape(3, 4)
    assert np.array_equal(grey_image("mono8", 3, 4, 4, mono.tobytes()), mono)


def test_padded_rows_are_cut_and_a_packed_mono8_frame_is_not_copied():
    rows = np.arange(3 * 6, dtype=np.uint8).reshape(3, 6)  # 4 pixels + 2 bytes of padding
    got = grey_image("mono8", 3, 4, 6, rows.tobytes())
    assert np.array_equal(got, rows[:, :4]) and got.flags.c_contiguous
    packed = bytearray(range(12))
    view = grey_image("mono8", 3, 4, 4, packed)
    packed[0] = 99
    assert view[0, 0] == 99  # a view of the message's bytes


@pytest.mark.parametrize(
    ("enc", "h", "w", "step", "n", "match"),
    [
        ("yuv422", 2, 2, 4, 8, "encoding 'yuv422' is not read"),
        ("16UC1", 2, 2, 4, 8, "encoding '16UC1'"),
        ("mono8", 0, 4, 4, 0, "empty frame"),
        ("mono8", 2, 2, 2, 0, "0 bytes of data for 2 rows of 2 bytes"),
        ("mono8", 2, 2, 2, 5, "5 bytes of data"),
        ("rgb8", 2, 2, 4, 8, "step 4 is shorter than a row of 2 rgb8 pixels"),
        ("mono8", -1, 2, 2, 0, "height must be a non-negative integer"),
        ("mono8", 100_000, 100_000, 100_000, 0, "larger than"),
    ],
)
def test_bad_frames_name_the_field(enc, h, w, step, n, match):
    with pytest.raises(ValueError, match=match):
        grey_image(enc, h, w, step, bytes(n), "camera/image_raw")


# ---------------------------------------------------------------------- camera_info

CAMERA = {"px": 600.0, "py": 610.0, "u0": 320.0, "v0": 240.0, "width": 640, "height": 480}


def info(**changes):
    c = CAMERA
    fields = dict(
        width=c["width"],
        height=c["height"],
        k=[c["px"], 0.0, c["u0"], 0.0, c["py"], c["v0"], 0.0, 0.0, 1.0],
        d=[],
        distortion_model="plumb_bob",
        binning_x=0,
        binning_y=0,
        roi=SimpleNamespace(x_offset=0, y_offset=0, width=0, height=0),
    )
    fields.update(changes)
    return SimpleNamespace(**fields)


def test_a_pinhole_camera_info_is_the_camera():
    cal = calibration_from_camera_info(info(d=[0.0] * 5))
    assert cal.camera == Camera.from_dict(CAMERA) and not cal.has_distortion


@pytest.mark.parametrize("model", ["plumb_bob", "rational_polynomial"])
def test_distortion_is_undone_as_opencv_does(model):
    d = [-0.28, 0.07, 0.001, -0.0005, 0.0]
    if model == "rational_polynomial":
        d += [0.01, 0.002, 0.0005]
    cal = calibration_from_camera_info(info(d=d, distortion_model=model))
    uv = np.array([[20.0, 30.0], [600.0, 400.0], [320.0, 240.0], [100.0, 450.0]])
    K = np.array([[600.0, 0, 320.0], [0, 610.0, 240.0], [0, 0, 1]])
    got = cal.undistort_points(uv, Camera.from_dict(CAMERA))
    # OpenCV's forward lens model takes the undistorted pixels back to the recorded ones
    rays = np.column_stack([(got - K[:2, 2]) / [600.0, 610.0], np.ones(len(got))])
    back, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, np.array(d))
    assert np.abs(back.reshape(-1, 2) - uv).max() < 1e-3
    assert np.abs(got - uv).max() > 5.0  # the lens did move them


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"k": [float("nan")] + [0.0] * 8}, "finite"),
        ({"k": [600.0, 0, 320, 0, 610, 240, 0, 0]}, "9 numbers"),
        ({"k": [0.0, 0, 320, 0, 610, 240, 0, 0, 1]}, "focal lengths must be positive"),
        ({"k": [600.0, 2.0, 320, 0, 610, 240, 0, 0, 1]}, "fx 0 cx"),
        ({"k": [True] * 9}, "must hold numbers"),
        ({"d": [0.1, 0, 0, 0, 0], "distortion_model": "equidistant"}, "'equidistant' is not"),
        ({"d": [0.1, 0, 0, 0]}, "plumb_bob takes 5 coefficients"),
        ({"binning_x": 2}, "binning_x 2"),
        ({"roi": SimpleNamespace(x_offset=10, y_offset=0, width=100, height=100)}, "region"),
        ({"width": 0}, "width"),
    ],
)
def test_bad_camera_infos_name_the_field(changes, match):
    with pytest.raises(ValueError, match=match):
        calibration_from_camera_info(info(**changes))


def test_intrinsics_agree_within_the_tolerance_only():
    a = calibration_from_camera_info(info())
    assert same_intrinsics(a, a) is None
    b = calibration_from_camera_info(info(k=[603.0, 0, 320, 0, 610, 240, 0, 0, 1]))
    assert same_intrinsics(b, a) is None  # 3 px of 610: within 1 %
    c = calibration_from_camera_info(info(k=[500.0, 0, 320, 0, 610, 240, 0, 0, 1]))
    assert "px = 500, expected 600" in same_intrinsics(c, a)
    d = calibration_from_camera_info(info(width=320))
    assert "image size 320x480" in same_intrinsics(d, a)
    e = calibration_from_camera_info(info(d=[-0.2, 0, 0, 0, 0]))
    assert "distortion coefficient 0" in same_intrinsics(e, a)


# ---------------------------------------------------------------------- bags


def frames_along(scene, n=12):
    xs = np.linspace(0.30, 1.30, n)
    return [scene.render(look_down_pose(x, 0.26, 0.8, yaw=0.1 * np.sin(3 * x))) for x in xs]


@pytest.fixture(scope="module")
def walk(scene, tmp_path_factory):
    """The frames, and a folder of them as PNG files with camera.json."""
    d = tmp_path_factory.mktemp("walk")
    frames = frames_along(scene)
    (d / "images").mkdir()
    for k, f in enumerate(frames):
        cv2.imwrite(str(d / "images" / f"{k:04d}.png"), f)
    Camera.from_intrinsics(scene.camera).save(d / "camera.json")
    return frames, d


@pytest.mark.parametrize("kind", ["sqlite3", "mcap", "ros1"])
def test_a_bag_gives_its_frames_and_calibration(walk, scene, tmp_path, kind):
    frames, _ = walk
    cam = Camera.from_intrinsics(scene.camera).to_dict()
    bag = write_bag(tmp_path / ("b.bag" if kind == "ros1" else "b"), frames, cam, kind=kind)
    got = list(bag_frames(bag, IMAGE_TOPIC))
    assert [k for k, _, _ in got] == list(range(len(frames)))
    assert [s for _, s, _ in got] == [1_000_000_000 + 40_000_000 * k for k in range(len(frames))]
    assert all(np.array_equal(g, f) for (_, _, g), f in zip(got, frames))
    assert bag_camera_info(bag, INFO_TOPIC) == Calibration.pinhole_camera(Camera.from_dict(cam))


def test_a_bag_gives_the_memory_its_images_give_from_a_folder(walk, scene, tmp_path, capsys):
    frames, folder = walk
    cam = Camera.from_intrinsics(scene.camera).to_dict()
    bag = write_bag(tmp_path / "walk", frames, cam, encoding="bgr8")
    build_memory(folder, tmp_path / "from_folder", every=3, feature_settings=FAST)
    args = ["memory", "build", str(bag), "--topic", IMAGE_TOPIC, "--every", "3"]
    args += ["--detector", FAST.detector.kind, "--descriptor", FAST.descriptor.kind]
    args += ["--max-points", str(FAST.max_points), "--out", str(tmp_path / "from_bag")]
    assert cli.main(args) == 0  # the calibration from the bag's camera_info
    a, b = snapshot(tmp_path / "from_folder"), snapshot(tmp_path / "from_bag")
    assert b["names"] == [f"walk_{k:06d}.png" for k in range(0, len(frames), 3)]
    rename = dict(zip(b["names"], a["names"]))
    b["names"] = [rename[n] for n in b["names"]]
    b["features"] = {rename[n]: f for n, f in b["features"].items()}
    b["pairs"] = {(rename[x], rename[y]): p for (x, y), p in b["pairs"].items()}
    b["hashes"] = a["hashes"]  # a frame's bytes, not a file's: the content is what must agree
    assert_same_memory(a, b)
    with VisualMemory.open(tmp_path / "from_bag") as mem:
        assert mem.camera == cam


def test_a_bag_with_lens_distortion_records_its_calibration(walk, scene, tmp_path):
    frames, _ = walk
    cam = Camera.from_intrinsics(scene.camera).to_dict()
    d = (-0.2, 0.05, 0.0, 0.0, 0.0)
    bag = write_bag(tmp_path / "lens", frames, cam, distortion=d, kind="mcap")
    build_memory(bag, tmp_path / "m", topic=IMAGE_TOPIC, every=4, feature_settings=FAST)
    with VisualMemory.open(tmp_path / "m") as mem:
        assert Calibration.from_dict(mem.store.get_meta("calibration")).distortion == d


def test_bad_bag_inputs_name_what_is_wrong(walk, scene, tmp_path):
    frames, folder = walk
    cam = Camera.from_intrinsics(scene.camera).to_dict()
    bag = write_bag(tmp_path / "b", frames[:2], cam)
    with pytest.raises(ValueError, match=r"give its image topic .*/camera/image_raw"):
        build_memory(bag, tmp_path / "m1")
    with pytest.raises(ValueError, match=r"no topic '/left/image' .*/camera/image_raw"):
        build_memory(bag, tmp_path / "m2", topic="/left/image")
    with pytest.raises(ValueError, match="holds sensor_msgs/msg/CameraInfo, not"):
        build_memory(bag, tmp_path / "m3", topic=INFO_TOPIC)
    with pytest.raises(ValueError, match="a topic is for a ROS bag"):
        build_memory(folder, tmp_path / "m4", topic=IMAGE_TOPIC)
    (tmp_path / "b" / "b.db3").write_bytes(b"not a database")
    with pytest.raises(ValueError, match="cannot be read"):
        build_memory(bag, tmp_path / "m5", topic=IMAGE_TOPIC)
    assert default_camera_info_topic("/cam/left/image_raw") == "/cam/left/camera_info"


# ---------------------------------------------------------------------- the live servo


@pytest.fixture(scope="module")
def live(small_memory, scene):
    """A live servo on the small memory, toward a view 5 cm beside the start."""
    start, goal = look_down_pose(-0.1, 0.0, 0.8), look_down_pose(-0.05, 0.0, 0.8)
    return small_memory, start, goal


def test_live_servo_answers_each_frame_and_latches_its_stop(live):
    from planar_views import CAMERA, default_scene

    mem, start, goal = live
    plane = default_scene()
    cal = Calibration.pinhole_camera(Camera.from_dict(CAMERA))
    servo = LiveServo(mem, plane.render(goal, noise=0.0), converged_steps=2)
    try:
        wrong = Calibration.pinhole_camera(Camera.from_dict({**CAMERA, "px": CAMERA["px"] * 0.8}))
        a = servo.frame(plane.render(start, noise=0.0), wrong)
        assert a.status == "ERROR" and "does not match the memory's camera: px" in a.reason
        assert not a.command.any() and servo.path is None  # no motion, nothing planned
        small = np.zeros((CAMERA["height"] // 2, CAMERA["width"]), np.uint8)
        assert "the image is" in servo.frame(small, cal).reason
        a = servo.frame(plane.render(start, noise=0.0), cal)
        assert a.status == "FINAL_APPROACH" and len(servo.path.names) == 2 and a.step == 0
        assert a.command.shape == (6,) and np.isfinite(a.command).all()
        assert servo.timeout(0.7).status == "IMAGE_TIMEOUT"
        final = servo.shutdown("test")
        assert final.stopped and final.status == "SHUTDOWN" and not final.command.any()
        later = servo.frame(plane.render(start, noise=0.0), cal)
        assert later is final and servo.timeout(1.0) is final
    finally:
        servo.close()


def test_live_servo_checks_its_options(live):
    from planar_views import default_scene

    mem, _, goal = live
    img = default_scene().render(goal, noise=0.0)
    with pytest.raises(ValueError, match="camera mount eMc is required"):
        LiveServo(mem, img, robot="mobile")
    with pytest.raises(ValueError, match="robot: expected one of"):
        LiveServo(mem, img, robot="drone")
    with pytest.raises(ValueError, match="eps"):
        LiveServo(mem, img, eps=-1.0)
    with pytest.raises(ValueError, match="desired image"):
        LiveServo(mem, img[:100])


@pytest.mark.slow
def test_live_servo_converges_as_the_loop_does_then_holds_still(live):
    from planar_views import CAMERA, default_scene

    from vmserv.geometry.poses import pose_distance
    from vmserv.robots.free_camera import FreeFlyingCamera

    mem, start, goal = live
    plane = default_scene()
    cal = Calibration.pinhole_camera(Camera.from_dict(CAMERA))
    servo = LiveServo(mem, plane.render(goal, noise=0.0))
    robot = FreeFlyingCamera(start)
    try:
        for _ in range(1500):
            a = servo.frame(plane.render(robot.pose(), noise=0.0), cal)
            if a.stopped:
                break
            robot.apply_twist(a.command, 0.04)
        assert a.status == "CONVERGED" and a.stopped and not a.command.any()
        t_err, r_err = pose_distance(robot.pose(), goal)  # the simulator's truth
        assert t_err < 1e-3 and r_err < 0.1
        again = servo.frame(plane.render(robot.pose(), noise=0.0), cal)
        assert again is a  # every later frame: the final status and a zero twist
    finally:
        servo.close()


def test_live_servo_commands_a_mobile_base_with_its_two_velocities(live):
    from planar_views import CAMERA, default_scene

    from vmserv.robots.mobile_base import mount_from_start

    mem, start, goal = live
    plane = default_scene()
    cal = Calibration.pinhole_camera(Camera.from_dict(CAMERA))
    _, eMc = mount_from_start(start)
    servo = LiveServo(mem, plane.render(goal, noise=0.0), robot="mobile", mount=eMc)
    try:
        assert servo.zero().shape == (2,)
        a = servo.frame(plane.render(start, noise=0.0), cal)
        assert a.status in ("RUNNING", "FINAL_APPROACH") and a.command.shape == (2,)
        assert np.isfinite(a.command).all()
        assert abs(a.command[0]) <= 0.5 and abs(a.command[1]) <= 1.0  # qdot_max's defaults
    finally:
        servo.close()
