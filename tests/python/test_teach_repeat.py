"""Teach and repeat in the building: a 6.5 m stretch with a left turn taught once (the base
steered on its true pose), its key frames, memory and landmarks; then repeats from the taught
start and from a start 0.3 m to the side turned 10 degrees, every figure checked against the
simulator's truth (the teach's true path, the end key frame's true pose, the scene's walls)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from ros_harness import run_scenario

from vmserv import cli
from vmserv.control.live_repeat import LiveRepeat
from vmserv.control.repeat import repeat_route
from vmserv.control.replay import memory_calibration
from vmserv.control.teach import teach
from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera import Camera
from vmserv.geometry.poses import format_pose, vector_from_pose
from vmserv.memory.taught_route import TaughtRoute, base_pose
from vmserv.robots.registry import make_robot
from vmserv.sim.conditions import Conditions
from vmserv.sim.route import Route, distance_to_polyline
from vmserv.sim.scene import Scene

# from the start of the first corridor to 2 m up the second, around the corner at (12, 0)
WAYPOINTS = [[7.0, 0.0], [12.0, 0.0], [12.0, 2.0]]


@pytest.fixture(scope="module")
def building() -> Scene:
    return Scene.load("building")


@pytest.fixture(scope="module")
def taught(building, tmp_path_factory) -> TaughtRoute:
    out = tmp_path_factory.mktemp("teach") / "teach"
    return teach(building, Route(np.array(WAYPOINTS), speed=0.5, height=0.3), out)


def _truth(route: TaughtRoute) -> np.ndarray:
    return np.load(route.folder / "recording" / "truth.npy")


def test_building_is_a_loop_of_corridors_with_turns_both_ways(building):
    route = Route.load(building.path.parent / "route.yaml")
    assert route.length >= 40.0
    assert np.allclose(route.waypoints[0], route.waypoints[-1])  # a loop
    d = np.diff(route.waypoints, axis=0)
    turns = np.degrees(np.diff(np.unwrap(np.arctan2(d[:, 1], d[:, 0]))))
    assert np.any(np.isclose(turns, 90.0)) and np.any(np.isclose(turns, -90.0))
    # the start view sees photographs (texture, not only walls and floor)
    image = building.render(route.start_pose())
    assert image.std() > 20.0


@pytest.mark.slow
def test_teach_keeps_key_frames_close_and_landmarks_on_the_walls(taught, building):
    truth = _truth(taught)
    odo = np.array([k.odometry for k in taught.keyframes])
    steps = np.linalg.norm(np.diff(odo[:, :2], axis=0), axis=1)
    assert len(taught) >= 10
    assert steps.max() <= 0.5 + 0.021  # the odometry spacing, and one frame's 2 cm
    # the odometry of each key frame is its true pose (the simulator's base integrates exactly)
    for k in taught.keyframes:
        assert np.allclose(taught.wMc(taught.index(k.name)), truth[k.frame], atol=1e-6)
    # landmarks, moved into the world by the key frames' true poses, lie on the scene's
    # surfaces: the walls 1 m each side of the corridors' centre lines, the corridors' end walls
    on_wall = []
    for i, lm in enumerate(taught.landmarks):
        assert len(lm.points) >= 10, f"key frame {i}: {len(lm.points)} landmarks"  # PnP's least
        M = truth[taught.keyframes[i].frame]
        X = lm.xyz @ M[:3, :3].T + M[:3, 3]
        walls = [X[:, 1] - 1.0, X[:, 1] + 1.0, X[:, 0] - 13.0, X[:, 0] - 11.0, X[:, 1] - 7.0]
        near_wall = np.min(np.abs(walls), axis=0)
        on_wall.append(near_wall < 0.05)
    # the rest: T-junctions of edges at two depths (a wall's edge across another), no 3D point
    assert np.mean(np.concatenate(on_wall)) > 0.9
    assert np.median([len(lm.points) for lm in taught.landmarks]) >= 40


def _deviation(route: TaughtRoute, run_dir) -> np.ndarray:
    truth = _truth(route)
    taught = np.array([(M @ np.linalg.inv(route.eMc))[:2, 3] for M in truth])
    base = np.load(run_dir / "base.npy")[:, :2]
    return distance_to_polyline(base, taught)


@pytest.mark.slow
def test_repeat_from_the_taught_start_arrives_on_the_last_key_frame(taught, building, tmp_path):
    s = repeat_route(taught.folder, building, out=tmp_path / "run")
    assert s["status"] == "ARRIVED"
    assert s["final_error_m"] < 0.05 and s["final_error_deg"] < 2.0
    d = _deviation(taught, tmp_path / "run")  # recomputed from the run's files
    assert d.max() == pytest.approx(s["lateral_deviation_m"]["max"])
    assert d.max() < 0.15 and np.sqrt(np.mean(d**2)) < 0.05
    assert s["keyframes_passed"] == list(range(1, len(taught)))
    poses = np.load(tmp_path / "run" / "poses.npy")
    assert poses.shape == (s["steps"] + 1, 4, 4) and np.all(np.isfinite(poses))


@pytest.mark.slow
def test_repeat_from_an_offset_start_rejoins_the_route(taught, building, tmp_path):
    x, y, th = taught.keyframes[0].odometry
    start = (x - 0.3 * math.sin(th), y + 0.3 * math.cos(th), th - math.radians(10.0))
    s = repeat_route(taught.folder, building, start=start, out=tmp_path / "run")
    assert s["status"] == "ARRIVED"
    assert s["final_error_m"] < 0.05 and s["final_error_deg"] < 2.0
    d = s["lateral_deviation_m"]
    assert d["start"] == pytest.approx(0.3, abs=0.01)
    assert d["max"] <= d["start"] + 1e-9  # never farther than it started
    assert d["max_after_rejoin"] < 0.15


@pytest.mark.slow
def test_cli_repeat_refuses_other_robots_and_bad_routes(taught, tmp_path, capsys):
    cases = [
        (["repeat", str(taught.folder), "--robot", "arm"], "mobile base"),
        (["repeat", str(taught.folder), "--to", "100000"], "to: expected an integer"),
        (["repeat", str(tmp_path / "none")], "teach.json not found"),
        (["repeat", str(taught.folder), "--start", "1", "x", "0"], "--start"),
    ]
    bad = tmp_path / "route.yaml"
    for text, fragment in (
        ("speed: 0.5\nwaypoints:\n  - [0, 0]\n", "waypoints: expected a list of 2 to"),
        ("speed: 5\nwaypoints: [[0, 0], [1, 0]]\n", "speed: expected a finite number"),
        ("waypoints: [[0, 0], [0, 0]]\n", "waypoints[1]: the same point as waypoints[0]"),
    ):
        bad.write_text(text)
        argv = ["teach", "building", "--route", str(bad), "--out", str(tmp_path / "t")]
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert fragment in err and str(bad) in err and err.count("\n") == 1, err
    for argv, fragment in cases:
        assert cli.main([*argv, "--out", str(tmp_path / "r")]) == 2
        out = capsys.readouterr()
        assert fragment in out.err and out.out == "", (argv, out.err)
    assert not (tmp_path / "t").exists() and not (tmp_path / "r").exists()


@pytest.mark.slow
def test_cli_repeat_to_a_key_frame_stops_there_and_prints_one_json_object(taught, tmp_path, capsys):
    to = len(taught) // 3
    argv = ["repeat", str(taught.folder), "--to", str(to), "--json", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["status"] == "ARRIVED" and s["end_keyframe"] == to
    goal = _truth(taught)[taught.keyframes[to].frame]
    final = np.load(tmp_path / "poses.npy")[-1]
    assert np.linalg.norm(final[:2, 3] - goal[:2, 3]) < 0.05
    assert s["keyframes_passed"] == list(range(1, to + 1))


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["dark", "walker"])
def test_repeat_under_run_conditions_arrives(taught, building, tmp_path, preset):
    """Darker light (gain 0.6, gamma 1.4, from the first frame); people crossing the first and
    the last views. (`changed`, with its light falloff per metre reaching a fifth of the light at
    this stretch's far end, is run on the whole loop by benchmarks/bench_teach_repeat.py.)"""
    s = repeat_route(
        taught.folder, building, conditions=Conditions.load(preset), out=tmp_path / "run"
    )
    assert s["status"] == "ARRIVED"
    assert s["conditions"]["name"] == preset
    assert s["final_error_m"] < 0.05 and s["final_error_deg"] < 2.0
    assert s["lateral_deviation_m"]["max"] < 0.15


@pytest.mark.slow
def test_teach_from_a_bag_of_the_drive_gives_the_same_route(taught, tmp_path):
    """The simulator's drive written as a ROS bag (images, camera_info, nav_msgs/Odometry),
    taught with `vmserv teach --bag`: the same key frames at the same odometry."""
    from bags import IMAGE_TOPIC, ODOM_TOPIC, write_drive_bag

    from vmserv.memory.image_sources import read_video

    rec = taught.folder / "recording"
    frames = list(read_video(rec / "frames.mkv"))
    odometry = np.loadtxt(rec / "odometry.csv", delimiter=",", skiprows=1)[:, 2:5]
    camera = json.loads((rec / "camera.json").read_text())
    bag = write_drive_bag(tmp_path / "drive", frames, camera, odometry)
    mount = " ".join(
        f"{v:.12g}"
        for v in vector_from_pose(np.array(json.loads((rec / "recording.json").read_text())["eMc"]))
    )
    argv = ["teach", "--bag", str(bag), "--topic", IMAGE_TOPIC, "--odom-topic", ODOM_TOPIC]
    assert cli.main([*argv, "--mount", mount, "--out", str(tmp_path / "teach"), "--json"]) == 0
    again = TaughtRoute.load(tmp_path / "teach")
    assert [k.frame for k in again.keyframes] == [k.frame for k in taught.keyframes]
    a = np.array([k.odometry for k in again.keyframes])
    b = np.array([k.odometry for k in taught.keyframes])
    assert np.allclose(a, b, atol=1e-9)
    assert np.allclose(again.eMc, taught.eMc, atol=1e-9)
    argv = ["teach", "--bag", str(bag), "--topic", IMAGE_TOPIC, "--odom-topic", "/nothing"]
    assert cli.main([*argv, "--mount", mount, "--out", str(tmp_path / "t2")]) == 2


def _live_repeat_run(route: TaughtRoute, live, building, max_steps: int = 2000) -> list[dict]:
    """The repeat as repeat_route runs it (the mobile base, exact odometry), each frame answered
    by ``live``; the answers' records."""
    robot = make_robot("mobile", base_pose(*route.keyframes[0].odometry) @ route.eMc)
    J = robot.cVe @ robot.eJe
    calibration = memory_calibration(live._memory)
    records = []
    try:
        for _ in range(max_steps):
            a = live.frame(building.render(robot.pose()), calibration)
            records.append({**a.record(), "command": a.command.tolist()})
            if a.stopped:
                break
            robot.apply_twist(J @ a.command, 0.04)
            live.odometry = tuple(float(u) for u in robot.last_step.executed)
    finally:
        robot.close()
    return records


@pytest.mark.slow
def test_live_repeat_answers_as_the_repeat_steps_and_stops_safely(taught, building, tmp_path):
    s = repeat_route(taught.folder, building, out=tmp_path / "run")
    steps = [json.loads(line) for line in (tmp_path / "run" / "steps.jsonl").open()]
    live = LiveRepeat(taught.folder)
    try:
        calibration = memory_calibration(live._memory)
        camera = live._memory.camera
        # a frame of another camera, a blank frame (not on the route): zero commands, said why
        wrong = Calibration.pinhole_camera(Camera.from_dict({**camera, "px": camera["px"] * 0.8}))
        start_view = building.render(base_pose(*taught.keyframes[0].odometry) @ taught.eMc)
        other = live.frame(start_view, wrong)
        assert other.status == "ERROR" and "does not match the route's camera: px" in other.reason
        blank = live.frame(np.full(start_view.shape, 128, np.uint8), calibration)
        assert blank.status == "ERROR" and "cannot start the repeat" in blank.reason
        for a in (other, blank):
            assert not a.stopped and np.array_equal(a.command, [0.0, 0.0])
        assert live.timeout(0.7).status == "IMAGE_TIMEOUT"
        records = _live_repeat_run(taught, live, building)
    finally:
        live.close()
    # answer for answer the in-process repeat's commands, then ARRIVED for good
    assert [r["status"] for r in records][:-1] == [a["status"] for a in steps][:-1]
    assert [r["command"] for r in records] == [[a["v"], a["omega"]] for a in steps]
    assert [r["keyframe"] for r in records] == [a["keyframe"] for a in steps]
    assert records[-1]["status"] == "ARRIVED" and records[-1]["stopped"]
    assert len(records) == s["steps"]
    # the final answer stands: every later frame, a timeout and a shutdown give it again
    assert live.timeout(1.0).status == "ARRIVED" and live.shutdown().status == "ARRIVED"


@pytest.mark.slow
def test_the_repeat_node_drives_the_taught_route_over_ros(taught, tmp_path):
    start = base_pose(*taught.keyframes[0].odometry) @ taught.eMc
    res = run_scenario(
        "repeat_loop",
        teach=str(taught.folder),
        scene="building",
        start=format_pose(start, digits=17),
        max_steps=2000,
        out=str(tmp_path / "sim"),
        wait_s=300.0,
    )
    assert res["returncodes"] == {"sim": 0, "repeat": 0}
    final = [s for s in res["statuses"] if s["stopped"]]
    assert final and final[0]["status"] == "ARRIVED"
    # one command an image, stamped as the image, the base's (v, omega) in base_link
    images = res["images"]
    answered = [c for c in res["cmds"] if c["stamp"] in set(images)]
    assert len(images) > 100 and sorted(c["stamp"] for c in answered) == sorted(images)
    assert {c["frame_id"] for c in answered} == {"base_link"}
    assert all(c["twist"][1:5] == [0.0] * 4 for c in answered)  # linear.y, z, angular.x, y
    # the simulator's truth: on the last key frame's pose, as the in-process repeat
    poses = np.load(tmp_path / "sim" / "poses.npy")
    goal = _truth(taught)[taught.keyframes[-1].frame]
    assert np.linalg.norm(poses[-1][:2, 3] - goal[:2, 3]) < 0.05
    heading = math.atan2(poses[-1][1, 2], poses[-1][0, 2]) - math.atan2(goal[1, 2], goal[0, 2])
    assert abs(math.degrees(math.remainder(heading, 2 * math.pi))) < 2.0


@pytest.mark.slow
def test_bad_ros_parameters_stop_the_repeat_node_at_start_naming_them(taught):
    cases = [["no_such:=1"], ["odom_timeout_s:=0.0"], ["max_base_speed:=-1.0"]]
    cases.append(["image_reliability:=x"])
    res = run_scenario("bad_parameters", teach=str(taught.folder), cases=cases)
    named = ["'no_such'", "odom_timeout_s", "qdot_max", "image_reliability"]
    for case, name in zip(res["cases"], named, strict=True):
        assert case["code"] == 2 and name in case["last"], case
