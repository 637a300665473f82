"""Replay: the controller open-loop on a recorded (distorted) video of the default scene along a
known motion, its answers checked against the simulator's poses; the run's files; bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from recordings import distort_frames, write_video

from vmserv import cli
from vmserv.control.replay import replay_recording
from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera import Camera
from vmserv.geometry.poses import look_down_pose, rotation_angle
from vmserv.memory.build import build_memory

#: slow: a video recorded and built into a memory, then replayed
pytestmark = pytest.mark.slow

N = 40


@pytest.fixture(scope="module")
def recorded(scene, tmp_path_factory):
    """A distorted video along the bottom row, its memory (every 6th frame), the poses."""
    d = tmp_path_factory.mktemp("replay")
    cam = Camera.from_intrinsics(scene.camera)
    cal = Calibration(camera=cam, distortion=(-0.3, 0.09, 0, 0, 0), model="opencv")
    xs = np.linspace(0.3, 1.45, N)
    poses = [look_down_pose(x, 0.26, 0.8, yaw=0.1 * (x - 0.3)) for x in xs]
    frames = distort_frames([scene.render(p) for p in poses], cal)
    write_video(d / "walk.avi", frames)
    cv2.imwrite(str(d / "desired.png"), frames[-1])
    build_memory(d / "walk.avi", d / "mem", camera=cal, every=6)
    return {"dir": d, "cal": cal, "poses": poses, "frames": frames}


def _pose_of(name: str, poses) -> np.ndarray:
    if name == "initial":
        return poses[0]
    if name == "desired":
        return poses[-1]
    return poses[int(name.split("_")[1].split(".")[0])]


def _plane_homography(cam: Camera, wMa, wMb) -> np.ndarray:
    """aGb of the plane z = 0 (ground truth): p_a ~ aGb p_b."""
    K = np.array([[cam.px, 0, cam.u0], [0, cam.py, cam.v0], [0, 0, 1.0]])

    def h(wMc):
        cMw = np.linalg.inv(wMc)
        return K @ np.column_stack([cMw[:3, 0], cMw[:3, 1], cMw[:3, 3]])

    return h(wMa) @ np.linalg.inv(h(wMb))


def test_replay_answers_every_frame_as_the_truth_says(recorded):
    d, cal, poses = recorded["dir"], recorded["cal"], recorded["poses"]
    path, run = replay_recording(d / "mem", d / "walk.avi", recorded["frames"][-1])
    assert len(run.steps) == N and [s["frame_index"] for s in run.steps] == list(range(N))
    assert path.names[0] == "initial" and path.names[-1] == "desired"
    cam = cal.pinhole()
    errors, cosines = [], []
    for k, s in enumerate(run.steps):
        assert np.all(np.isfinite(s["twist"])) and s["status"].name in (
            "RUNNING",
            "FINAL_APPROACH",
            "CONVERGED",
        )
        # the tracked points lie where the true plane homography puts their path-image pixel
        for i in np.unique(s["tracked_from"]):
            sel = s["tracked_from"] == i
            ids, pts = s["tracked_ids"][sel], s["tracked_points"][sel]
            row = {int(p): j for j, p in enumerate(path.point_ids[i])}
            src = path.points[i][[row[int(p)] for p in ids]]
            G = _plane_homography(cam, poses[k], _pose_of(path.names[i], poses))
            q = np.column_stack([src, np.ones(len(src))]) @ G.T
            errors.append(np.linalg.norm(q[:, :2] / q[:, 2:] - pts, axis=1))
        # the commanded translation heads for the goal (in the camera frame)
        to_goal = np.linalg.inv(poses[k])[:3, :3] @ (poses[-1][:3, 3] - poses[k][:3, 3])
        v = s["twist"][:3]
        if k < N - 3 and np.linalg.norm(v) > 1e-6:
            cosines.append(v @ to_goal / (np.linalg.norm(v) * np.linalg.norm(to_goal)))
        # the final stage's error ||[t/d, theta u]|| is the true one (d = 0.8 m)
        if s["status"].name == "FINAL_APPROACH":
            cMg = np.linalg.inv(poses[k]) @ poses[-1]
            truth = np.hypot(np.linalg.norm(cMg[:3, 3]) / 0.8, rotation_angle(cMg[:3, :3]))
            assert s["error_norm"] == pytest.approx(truth, rel=0.05, abs=0.01), k
    errors = np.concatenate(errors)
    assert np.median(errors) < 1.0 and np.percentile(errors, 95) < 3.0
    assert min(cosines) > 0.95
    assert sum(s["status"].name == "FINAL_APPROACH" for s in run.steps) >= 5
    # with distortion, the points are also given on the recorded frames
    raw = run.steps[5]["tracked_points_raw"]
    np.testing.assert_allclose(
        cal.undistort_points(raw, cam), run.steps[5]["tracked_points"], atol=1e-6
    )


def test_replay_command_writes_a_run(recorded, tmp_path, capsys):
    d = recorded["dir"]
    out = tmp_path / "run"
    argv = ["servo", "--replay", str(d / "walk.avi"), "--memory", str(d / "mem")]
    argv += ["--desired-image", str(d / "desired.png"), "--out", str(out), "--json"]
    argv += ["--max-steps", "12"]
    assert cli.main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["iterations"] == 12 and summary["open_loop"] is True
    assert sum(summary["status_counts"].values()) == 12
    log = json.loads((out / "log.json").read_text())
    assert len(log) == 12 and {"twist", "status", "tracked_points", "frame"} <= set(log[0])
    assert isinstance(log[0]["status"], str) and len(log[0]["tracked_points"][0]) == 2
    assert (out / "image_path.npz").is_file() and (out / "poses.npy").is_file()
    assert json.loads((out / "summary.json").read_text())["path_images"][0] == "initial"


def test_replay_bad_input_names_the_file(recorded, tmp_path, capsys):
    d, frames = recorded["dir"], recorded["frames"]
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in (0, 1, 2):
        cv2.imwrite(str(folder / f"{k:03d}.png"), frames[k])
    _, run = replay_recording(d / "mem", folder, frames[-1])
    assert [s["frame"] for s in run.steps] == ["000.png", "001.png", "002.png"]
    cv2.imwrite(str(folder / "003.png"), frames[3][:240, :320])
    with pytest.raises(ValueError, match=r"003\.png: size 320x240 differs"):
        replay_recording(d / "mem", folder, frames[-1])
    with pytest.raises(ValueError, match=r"--desired-image: the image is 320x240"):
        replay_recording(d / "mem", folder, frames[-1][:240, :320])
    broken = tmp_path / "broken.avi"
    broken.write_bytes(b"\x00garbage" * 300)
    with pytest.raises(ValueError, match=f"video {broken}: cannot be opened"):
        replay_recording(d / "mem", broken, frames[-1])
    base = ["servo", "--memory", str(d / "mem"), "--out", str(tmp_path / "o")]
    for extra, message in [
        (["default", "--replay", str(folder), "--desired-image", "x.png"], "drop SCENE"),
        (["--replay", str(folder), "--goal", "0 0 1 0 0 0"], "drop --goal"),
        (["default", "--desired-image", "x.png"], "required: --start"),
        (["--start", "0 0 1 0 0 0", "--desired-image", "x.png"], "required: scene"),
    ]:
        assert cli.main(base + extra) == 2
        assert message in capsys.readouterr().err
