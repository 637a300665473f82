"""The ROS 2 nodes as separate processes, in a private network namespace (ros_harness): a closed
loop over ROS is the in-process loop to the bit (lockstep), one twist an image with the image's
stamp, the watchdog, every kind of bad message answered with ERROR and a zero twist while the
next good image is served, and SIGINT: a zero twist and exit status 0."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from memory_fixtures import FAST
from ros_harness import require_ros, run_scenario

from vmserv.control.controller import make_controller
from vmserv.control.servo import run_servo
from vmserv.geometry.poses import format_pose, look_down_pose, pose_distance, vector_from_pose
from vmserv.memory.build import build_memory
from vmserv.memory.planning import plan_path
from vmserv.memory.visual_memory import VisualMemory
from vmserv.robots.registry import make_robot
from vmserv.sim.acquisition import AcquisitionSettings, acquire

#: slow: ROS 2 nodes as processes in private network namespaces
pytestmark = pytest.mark.slow

START = look_down_pose(0.26, 1.30, 0.8)
GOAL = look_down_pose(0.30, 0.95, 0.8, yaw=0.15)


@pytest.fixture(scope="module")
def task(scene, tmp_path_factory):
    """A memory of five views over the default scene's left arm, the desired image at GOAL."""
    require_ros()
    d = tmp_path_factory.mktemp("ros_task")
    views = [look_down_pose(0.26, y, 0.8, yaw=0.1 * k) for k, y in enumerate((1.3, 1.1, 0.95))]
    views += [look_down_pose(0.5, 1.2, 0.8), look_down_pose(0.45, 0.9, 0.8)]
    settings = AcquisitionSettings(poses=tuple(tuple(vector_from_pose(v)) for v in views))
    acquire(scene, d / "base", settings, progress=False)
    build_memory(d / "base", d / "mem", feature_settings=FAST)
    cv2.imwrite(str(d / "desired.png"), scene.render(GOAL))
    return {"scene": str(scene.path), "memory": str(d / "mem"), "desired": str(d / "desired.png")}


def test_a_closed_loop_over_ros_is_the_in_process_loop(task, scene, tmp_path):
    res = run_scenario(
        "closed_loop",
        **task,
        start=format_pose(START, digits=17),
        max_steps=1500,
        out=str(tmp_path / "sim"),
        wait_s=180.0,
    )
    assert res["returncodes"] == {"sim": 0, "servo": 0}
    final = [s for s in res["statuses"] if s["stopped"]]
    assert final and final[0]["status"] == "CONVERGED"
    # one twist an image, stamped as the image, in the camera's optical frame
    images = res["images"]
    stamps = [c["stamp"] for c in res["cmds"] if c["stamp"] in set(images)]
    assert len(images) > 50 and sorted(stamps) == sorted(images)
    assert {c["frame_id"] for c in res["cmds"] if c["stamp"] in set(images)} == {
        "camera_optical_frame"
    }
    # the same run in one process: the same images, so the same twists and poses
    with VisualMemory.open(task["memory"]) as mem:
        path = plan_path(mem, scene.render(START), scene.render(GOAL))
    run = run_servo(make_controller(path), make_robot("camera", START), scene.render, goal=GOAL)
    assert run.status == "CONVERGED"
    over_ros = np.load(tmp_path / "sim" / "poses.npy")
    n = len(run.poses)
    assert len(over_ros) >= n
    assert np.array_equal(over_ros[:n], np.array(run.poses))
    t_err, r_err = pose_distance(over_ros[n - 1], GOAL)  # the simulator's truth
    assert t_err < 1e-3 and r_err < 0.1


BAD = ["bad_encoding", "wrong_size", "nan_k", "empty", "k_mismatch"]
REASONS = {
    "bad_encoding": "encoding 'yuv422' is not read",
    "wrong_size": "the image is 320x240",
    "nan_k": "K must hold finite numbers",
    "empty": "0 bytes of data",
    "k_mismatch": "does not match the memory's camera: px = 500",
}


def test_the_servo_node_answers_every_image_and_stops_safely(task):
    frames = ["good"]
    for kind in BAD:
        frames += [kind, "good"]
    frames += ["rgb8"]
    timeout = 0.5
    res = run_scenario(
        "servo_alone",
        **task,
        start=format_pose(START, digits=17),
        frames=frames,
        image_timeout_s=timeout,
        pause_s=1.6,
    )
    by_stamp = {}
    for s in res["statuses"]:
        by_stamp.setdefault(s["stamp_ns"], []).append(s)
    for ans in res["answers"]:
        cmds = [c for c in res["cmds"] if c["stamp"] == ans["stamp"]]
        assert len(cmds) == 1, f"{ans['kind']}: {len(cmds)} twists"  # exactly one an image
        twist = np.array(cmds[0]["twist"])
        assert np.isfinite(twist).all()
        (status,) = by_stamp[ans["stamp"]]
        if ans["kind"] in BAD:
            assert status["status"] == "ERROR" and REASONS[ans["kind"]] in status["reason"]
            assert not twist.any()
        else:  # served: the path planned on the first good image, the controller stepping
            assert status["status"] in ("RUNNING", "FINAL_APPROACH"), status
            assert "latency_ms" in status
    # the watchdog: no image for image_timeout_s -> a zero twist, IMAGE_TIMEOUT
    answered = {a["stamp"] for a in res["answers"]}
    pause = [c for c in res["cmds"] if c["stamp"] not in answered and c["t"] > res["t_last_answer"]]
    pause = [c for c in pause if c not in res["after_signal"]]
    assert pause and not any(np.array(c["twist"]).any() for c in pause)
    first = pause[0]["t"] - res["t_last_answer"]
    assert timeout - 0.05 <= first <= timeout + 0.3, first
    timeouts = [s for s in res["statuses"] if s["status"] == "IMAGE_TIMEOUT"]
    assert timeouts and "no image for" in timeouts[0]["reason"]
    # SIGINT: a last zero twist, the status SHUTDOWN, exit status 0
    assert res["returncode"] == 0
    assert res["after_signal"] and not np.array(res["after_signal"][-1]["twist"]).any()
    assert res["statuses"][-1]["status"] == "SHUTDOWN" and res["statuses"][-1]["stopped"]


def test_bad_ros_parameters_stop_the_node_at_start_naming_them(task):
    cases = {
        ("eps:=-1.0",): "eps",
        ("eps:=fast",): "ROS parameter eps: expected a number, got 'fast'",
        ("bogus:=1",): "ROS parameter 'bogus': not a parameter of vmserv_servo",
        ("image_timeout_s:=0.0",): "ROS parameter image_timeout_s: must be > 0",
    }
    res = run_scenario("bad_parameters", **task, cases=[list(c) for c in cases])
    for case, expected in zip(res["cases"], cases.values()):
        assert case["code"] == 2, case
        assert "vmserv ros servo: error: " in case["last"] and expected in case["last"], case
