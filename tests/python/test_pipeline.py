"""The whole method end to end on the default scene: base acquisition, memory, retrieval, image
path, and the controller closed on the simulated camera (ground-truth errors from the simulator)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vmserv import ControllerStatus
from vmserv.cli import main
from vmserv.memory.build import build_memory
from vmserv.memory.planning import plan_path
from vmserv.memory.visual_memory import VisualMemory
from vmserv.sim.acquisition import AcquisitionSettings, acquire

#: slow: the memory of the default scene built, then a closed loop
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def memory_dir(scene, tmp_path_factory):
    root = tmp_path_factory.mktemp("pipeline")
    acquire(scene, root / "base", AcquisitionSettings(spacing=0.25), progress=False)
    build_memory(root / "base", root / "mem")
    return root


def test_planned_path_goes_around_the_empty_area(scene, memory_dir):
    start, goal = scene.demo["start"], scene.demo["goal"]
    with VisualMemory.open(memory_dir / "mem") as mem:
        path = plan_path(mem, scene.render(start), scene.render(goal))
    assert len(np.intersect1d(path.point_ids[0], path.point_ids[-1])) == 0
    for i in range(path.num_images - 1):
        assert len(path.matching_set(i)) >= 6
    poses = json.loads((memory_dir / "base" / "poses.json").read_text())
    from vmserv.geometry.poses import pose_from_vector

    # the intermediate images' ground-truth positions go down the left arm and up the right one:
    # at least one is over the bottom row (y < 0.6), and none over the gap between the arms (the
    # empty area: 0.52 < x < 1.605 in scenes/default/scene.yaml; 0.1 m inside it, so that a view
    # over an arm's edge is not counted) is over its upper half (y > 1.055, the arms' tops at
    # 1.59), where the straight route from start to goal runs (y = 1.30)
    xys = [pose_from_vector(poses[n])[:2, 3] for n in path.names[1:-1]]
    assert min(y for _, y in xys) < 0.6
    over_the_gap = [(x, y) for x, y in xys if 0.62 < x < 1.505]
    assert over_the_gap and all(y < 1.055 for _, y in over_the_gap), xys


def test_servo_cli_converges_on_the_demo_pair(scene, memory_dir, capsys):
    out = memory_dir / "run"
    code = main(
        [
            "servo", "default", "--memory", str(memory_dir / "mem"),
            "--start", "0.26 1.30 0.8 3.14159265 0 0", "--goal", "1.865 1.30 0.8 3.14159265 0 0",
            "--out", str(out), "--json",
        ]
    )  # fmt: skip
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0, summary
    assert summary["status"] == "CONVERGED"
    assert summary["final_translation_error_m"] < 0.005
    assert summary["final_rotation_error_deg"] < 0.5
    assert summary["min_visible_points"] >= 6
    for key in ("path_length_m", "total_rotation_deg", "iterations"):
        assert key in summary
    assert (out / "log.json").exists() and (out / "image_path.npz").exists()
    log = json.loads((out / "log.json").read_text())  # statuses by name
    assert log[-1]["status"] == "CONVERGED"
    assert {s["status"] for s in log} <= {s.name for s in ControllerStatus}


def test_servo_cli_refuses_a_bad_pose(memory_dir, capsys):
    code = main(
        ["servo", "default", "--memory", str(memory_dir / "mem"), "--start", "0 0 nan 0 0 0",
         "--goal", "1 1 0.8 3.14159265 0 0", "--out", str(memory_dir / "bad")]
    )  # fmt: skip
    assert code == 2
    assert "--start" in capsys.readouterr().err
