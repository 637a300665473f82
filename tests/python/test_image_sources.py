"""Image sources: a video of the default scene rendered along a known motion, key frames chosen
by overlap checked against the simulator's true overlap, memories built from videos (with and
without lens distortion), and the errors on bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from recordings import distort_frames, true_overlap, write_video

from vmserv import cli
from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera import Camera
from vmserv.geometry.poses import look_down_pose
from vmserv.memory.build import build_memory
from vmserv.memory.image_sources import ImageSource, select_keyframes
from vmserv.memory.visual_memory import VisualMemory

N_FRAMES = 48


def motion() -> list[np.ndarray]:
    """Along the bottom row of the default scene at 0.8 m, turning slowly."""
    xs = np.linspace(0.30, 1.55, N_FRAMES)
    return [
        look_down_pose(x, 0.26 + 0.03 * np.sin(3 * x), 0.8, yaw=0.15 * np.sin(2 * x)) for x in xs
    ]


@pytest.fixture(scope="module")
def recording(scene, tmp_path_factory):
    """(video file, camera.json folder, poses, frames) of the default scene."""
    d = tmp_path_factory.mktemp("recording")
    poses = motion()
    frames = [scene.render(p) for p in poses]
    write_video(d / "walk.avi", frames)
    cam = Camera.from_intrinsics(scene.camera)
    cam.save(d / "camera.json")
    return d / "walk.avi", d / "camera.json", poses, frames


def test_the_video_codec_round_trips(recording):
    video, cam_file, _, frames = recording
    src = ImageSource(video)
    cal = Calibration.pinhole_camera(Camera.load(cam_file))
    got = [img for _, img in src.frames(cal.undistorter())]
    assert len(got) == N_FRAMES
    diff = np.abs(got[10].astype(int) - frames[10].astype(int))
    assert np.median(diff) <= 2 and diff.mean() < 4  # MJPG: lossy but close


def test_keyframes_follow_the_true_overlap(recording, scene):
    video, _, poses, _ = recording
    cam = Camera.from_intrinsics(scene.camera)
    undistort = Calibration.pinhole_camera(cam).undistorter()
    counts = {}
    for threshold in (0.5, 0.75):
        chosen = list(select_keyframes(ImageSource(video).frames(undistort), threshold))
        keys = [im.index for im, _ in chosen]
        counts[threshold] = len(keys)
        assert keys[0] == 0 and keys[-1] == N_FRAMES - 1 and len(keys) >= 4
        tol = 0.02
        for a, b, (_, measured) in zip(keys[:-1], keys[1:], chosen[1:]):
            truth = true_overlap(cam, poses[b], poses[a])
            assert measured == pytest.approx(truth, abs=tol), (a, b)
            # consecutive key frames overlap by at least the threshold...
            assert truth >= threshold - tol, (a, b)
            # ...and the frame after the next key frame had dropped below it
            if b != keys[-1]:
                assert true_overlap(cam, poses[b + 1], poses[a]) < threshold + tol, (a, b)
    assert counts[0.5] < counts[0.75]


def test_a_memory_from_every_kth_frame(recording, tmp_path):
    video, cam_file, _, _ = recording
    rep = build_memory(video, tmp_path / "m", camera=cam_file, every=8)
    assert rep.num_images == N_FRAMES // 8 and not rep.failures
    with VisualMemory.open(tmp_path / "m") as mem:
        assert mem.names == [f"walk_{i:06d}.png" for i in range(0, N_FRAMES, 8)]
        assert mem.store.get_meta("calibration") is None  # pinhole: the intrinsics alone
        assert mem.graph.number_of_edges() >= len(mem.names) - 1


@pytest.mark.slow
def test_a_memory_from_a_distorted_video_works_in_the_pinhole_camera(
    recording, scene, tmp_path, capsys
):
    _, _, poses, frames = recording
    cam = Camera.from_intrinsics(scene.camera)
    cal = Calibration(camera=cam, distortion=(-0.3, 0.09, 0, 0, 0), model="opencv")
    video = tmp_path / "lens.avi"
    write_video(video, distort_frames(frames, cal))
    calib_file = tmp_path / "calib.yaml"
    fs = cv2.FileStorage(str(calib_file), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", cam.width)
    fs.write("image_height", cam.height)
    fs.write("camera_matrix", cal.K)
    fs.write("distortion_coefficients", cal.dist_coeffs.reshape(1, -1))
    fs.release()
    rep = build_memory(video, tmp_path / "m", camera=calib_file, keyframe_overlap=0.6)
    assert rep.num_images >= 3 and not rep.failures
    with VisualMemory.open(tmp_path / "m") as mem:
        assert Camera.from_dict(mem.camera) == cal.pinhole() == cam
        assert Calibration.from_dict(mem.store.get_meta("calibration")) == cal
        mem_names = mem.names
        idx = int(mem.names[1].split("_")[1].split(".")[0])
        copy = mem.image(mem.names[1]).astype(int)
    truth = frames[idx].astype(int)
    inner = (slice(40, -40), slice(40, -40))
    assert np.median(np.abs(copy - truth)[inner]) <= 4  # undistorted back to the render
    raw = distort_frames([frames[idx]], cal)[0].astype(int)
    assert np.median(np.abs(raw - truth)[inner]) > 3 * np.median(np.abs(copy - truth)[inner])
    # a query from the same lens is undistorted by locate as the base was
    query = tmp_path / "query.png"
    cv2.imwrite(str(query), distort_frames([frames[idx + 1]], cal)[0])
    assert cli.main(["memory", "locate", str(tmp_path / "m"), str(query), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["best"] == mem_names[1]
    with pytest.raises(ValueError, match="another calibration"):
        build_memory(video, tmp_path / "m", camera=Calibration.pinhole_camera(cam), every=4)


def test_a_folder_with_every_and_keyframes(small_base, tmp_path):
    cal = Calibration.pinhole_camera(Camera.load(small_base / "camera.json"))
    src = ImageSource(small_base)
    names = [im.name for im in src.images(cal.undistorter(), every=3)]
    assert names == ["0000.png", "0003.png", "0006.png"]
    keys = [im.name for im in src.images(cal.undistorter(), keyframe_overlap=0.99)]
    assert keys[0] == "0000.png" and keys[-1] == "0007.png"


def test_bad_videos_name_the_file(recording, tmp_path):
    video, cam_file, _, _ = recording
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"\x00not a video" * 200)
    with pytest.raises(ValueError, match=f"video {bad}: cannot be opened or decoded"):
        build_memory(bad, tmp_path / "m1", camera=cam_file)
    with pytest.raises(FileNotFoundError, match="video file not found"):
        build_memory(tmp_path / "none.mp4", tmp_path / "m2", camera=cam_file)
    with pytest.raises(ValueError, match="needs its camera"):
        build_memory(video, tmp_path / "m3")
    small = Camera(px=300, py=300, u0=160, v0=120, width=320, height=240)
    with pytest.raises(ValueError, match=rf"video {video}: the image is 640x480, .* 320x240"):
        build_memory(video, tmp_path / "m4", camera=small, every=5)


def test_folder_images_of_another_size_are_skipped_naming_them(small_base, tmp_path):
    import shutil

    src = tmp_path / "base"
    shutil.copytree(small_base, src)
    bad = src / "images" / "0001.png"
    img = cv2.imread(str(bad), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(bad), img[:240, :320])
    cal = Calibration(camera=Camera.load(src / "camera.json"), distortion=(-0.1, 0, 0, 0))
    rep = build_memory(src, tmp_path / "m", camera=cal)
    assert rep.num_images == 7
    assert rep.failures == [(str(bad), "size 320x240 differs from the camera's 640x480")]
    with pytest.raises(ValueError, match=f"{bad}: size 320x240 differs"):
        list(ImageSource(src).frames(cal.undistorter()))
