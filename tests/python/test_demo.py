"""The demo's pieces, fast: the video writer, the overlay, the recorder, the command line (its
figures: ``test_figures.py``). The full demo (memory build, arm run) is not run here."""

from __future__ import annotations

import numpy as np
import pytest

from vmserv import ControllerStatus
from vmserv.cli import build_parser
from vmserv.experiments.video import GREEN, RED, YELLOW, FrameWriter, draw_eye_in_hand, side_by_side


def translation(du: float, dv: float) -> np.ndarray:
    return np.array([[1.0, 0.0, du], [0.0, 1.0, dv], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("gif", [False, True])
def test_video_writer_writes_the_frames(tmp_path, gif):
    import imageio.v2 as iio

    with FrameWriter(tmp_path / "v.mp4", fps=10, force_gif=gif) as w:
        for k in range(7):
            frame = np.zeros((240, 645, 3), np.uint8)  # odd width: padded for H.264
            frame[:, : 40 + 60 * k] = 200
            w.append(frame)
    assert w.frames_written == 7
    assert w.path.suffix == (".gif" if gif else ".mp4")
    if gif:
        frames = list(iio.mimread(w.path))
    else:
        with iio.get_reader(w.path, format="FFMPEG") as reader:
            frames = list(reader.iter_data())
    assert len(frames) == 7
    assert frames[0].shape[:2] == (240, 646)
    # The content survives the encoding: the bright band grows.
    bright = [int((f[120, :, 0] > 100).sum()) for f in frames]
    assert bright == sorted(bright) and bright[-1] > bright[0] + 300


def test_video_writer_refuses_bad_frames(tmp_path):
    w = FrameWriter(tmp_path / "v.gif")
    with pytest.raises(ValueError):
        w.append(np.zeros((10, 10, 3), np.float32))
    w.close()


def test_overlay_draws_the_free_area_and_the_points():
    image = np.full((480, 640), 128, np.uint8)
    frame = draw_eye_in_hand(
        image,
        tracked=np.array([[320.0, 240.0]]),
        reprojected=np.array([[600.0, 440.0], [5000.0, 5000.0], [np.nan, 1.0]]),
        free_area=(64.0, 48.0, 576.0, 432.0),
        text="step 0",
        size=(320, 240),
    )
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8

    def near(colour, v, u, r=1):
        patch = frame[v - r : v + r + 1, u - r : u + r + 1].reshape(-1, 3).astype(int)
        return (np.abs(patch - colour).max(axis=1) < 60).any()

    # The free area's rectangle at half scale: u 32..288, v 24..216.
    assert near(YELLOW, 120, 32) and near(YELLOW, 120, 288)
    assert near(YELLOW, 24, 160) and near(YELLOW, 216, 160)
    assert not near(YELLOW, 120, 160, r=3)
    assert near(GREEN, 120, 160)  # the tracked point, scaled
    assert near(RED, 220, 300)  # the reprojected point, scaled
    # The text band darkens the top rows; the middle stays grey.
    assert frame[3, 200].max() < 80 and abs(int(frame[150, 60, 0]) - 128) < 3


def test_side_by_side_joins_frames():
    a = np.zeros((240, 320, 3), np.uint8)
    out = side_by_side(a, a + 255, gap=4)
    assert out.shape == (240, 644, 3)
    assert out[0, 0, 0] == 0 and out[0, 643, 0] == 255


def test_demo_command_is_registered():
    args = build_parser().parse_args(["demo", "--out", "x", "--robot", "camera", "--rebuild"])
    assert args.out == "x" and args.robot == "camera" and args.rebuild
    assert callable(args.func)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["demo", "--robot", "tank"])


def test_overlay_margin_shows_points_outside_the_image():
    image = np.full((480, 640), 128, np.uint8)
    # margin 0.25: the image is drawn 320 / 1.5 = 213 px wide, offset 53 px; scale 1/3.
    frame = draw_eye_in_hand(
        image, reprojected=np.array([[-90.0, 240.0]]), size=(320, 240), margin=0.25
    )
    assert frame.shape == (240, 320, 3)
    assert frame[10, 10].max() < 60  # the dark border
    assert abs(int(frame[120, 160, 0]) - 128) < 3  # the image in the middle
    u, v = 53 - 30, 40 + 80  # (-90, 240) scaled by 1/3, shifted by the offset
    patch = frame[v - 1 : v + 2, u - 1 : u + 2].reshape(-1, 3).astype(int)
    assert (np.abs(patch - RED).max(axis=1) < 60).any()


class FakeController:
    """What DemoRecorder reads of the bound controller: 3 path images, one point each."""

    num_images = 3
    free_area = (64.0, 48.0, 576.0, 432.0)

    def __init__(self):
        self.k = 0

    def tracked_points(self):
        return np.arange(2), np.array([[320.0, 240.0], [100.0, 100.0]]), np.zeros(2, int)

    def reprojected(self, i):
        return np.array([[320.0 + 300.0 * i, 240.0]])

    def current_homography(self, i):
        self.k += 1
        return None if self.k == 2 else translation(-10.0 * self.k, 0.0)


class FakeRobot:
    """What DemoRecorder asks of the robot: its external view (the plan drawn in its corner)
    and its last status (JOINT_LIMIT at step 4)."""

    def __init__(self):
        self.k = -1

    def external_view(self, w, h, plan=None):
        view = np.full((h, w, 3), 90, np.uint8)
        view[:2, :2] = plan(self)
        return view

    def last_status(self):
        from vmserv.robots.robot import RobotStatus

        self.k += 1
        return RobotStatus.JOINT_LIMIT if self.k == 4 else RobotStatus.OK


def test_recorder_writes_every_third_step_and_records_the_homographies(tmp_path):
    import imageio.v2 as iio

    from vmserv.experiments.demo import DemoRecorder

    writer = FrameWriter(tmp_path / "d.mp4", fps=10)
    robot = FakeRobot()
    plans = []
    rec = DemoRecorder(
        FakeController(), robot, writer, frame_every=3,
        plan=lambda r: plans.append(r) or np.full((2, 2, 3), 250, np.uint8),
    )  # fmt: skip
    rec.keep_frames = {3}
    image = np.full((480, 640), 128, np.uint8)
    for k in range(8):
        status = ControllerStatus.CONVERGED if k == 7 else ControllerStatus.RUNNING
        res = {"status": status, "attracted": 1, "num_tracked": 2, "i_star": 1, "potential": 1.0}
        rec(k, res, np.eye(4), image)
    assert writer.close().suffix == ".mp4"
    assert rec.frames_drawn == [0, 3, 6, 7]  # every third step and the last one
    assert len(rec.homographies) == 8 and rec.homographies[1] is None
    assert rec.robot_statuses == {"OK": 7, "JOINT_LIMIT": 1}
    assert plans == [robot] * 4  # the plan, asked of by the robot's view, once a frame
    assert set(rec.frame_at) == {3} and rec.frame_at[3].shape == (240, 644, 3)
    with iio.get_reader(writer.path, format="FFMPEG") as reader:
        assert sum(1 for _ in reader.iter_data()) == 4
    # The left half is the external view, the right half the eye-in-hand view; the point of
    # image 1 (the attracted one, u = 620: outside the free area) shows in red.
    f = rec.frame_at[3]
    assert abs(int(f[120, 100, 0]) - 90) < 3 and f[0, 0, 0] == 250
    right = f[:, 324:].reshape(-1, 3).astype(int)
    assert (np.abs(right - RED).max(axis=1) < 40).any()


def test_cache_key_follows_the_acquisition_settings():
    from vmserv.experiments.demo import _scene_key
    from vmserv.sim.acquisition import AcquisitionSettings
    from vmserv.sim.scene import Scene

    scene = Scene.load("default")
    s = AcquisitionSettings.from_dict(scene.acquisition)
    assert _scene_key(scene, s) == _scene_key(scene, s)
    assert _scene_key(scene, s) != _scene_key(scene, s.replace(seed=s.seed + 1))
