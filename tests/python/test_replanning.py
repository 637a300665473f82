"""Replanning when the world has changed (`vmserv servo --max-replans`): the ring scene's two
routes around its empty square, with the photograph in the middle of the top route (coins,
texture 5) taken away at run time. The first plan goes over the top; the run loses its path,
replans over the bottom and converges. What is checked comes from the simulator: the robot's
ground-truth pose against the goal, and which photograph each view of the memory sees (the
renderer's texture labels)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vmserv.cli import main
from vmserv.memory.build import build_memory
from vmserv.sim.acquisition import AcquisitionSettings, acquire, load_poses
from vmserv.sim.conditions import Conditions
from vmserv.sim.scene import Scene

#: the ring's texture on the top route that the run's world has lost
COINS = 5


#: the scene's demo poses as its file writes them (the demo runs from these very numbers)
START = "0.32 1.02 0.8 3.141592653589793 0 0"
GOAL = "1.68 0.98 0.8 3.141592653589793 0 0"


@pytest.fixture(scope="module")
def ring(tmp_path_factory):
    """The ring scene, its memory (the scene's 24 views, taken with every photograph), and the
    scene's conditions file that removes the coins."""
    root = tmp_path_factory.mktemp("replanning")
    scene = Scene.load("ring")
    conditions = scene.path.parent / "coins_gone.yaml"
    assert Conditions.load(conditions).removed == (COINS,)
    acquire(scene, root / "base", AcquisitionSettings.from_dict(scene.acquisition), progress=False)
    build_memory(root / "base", root / "mem", pairs="shortlist")
    views = load_poses(root / "base" / "poses.json")
    labels = Conditions().view(scene)  # the world as the memory saw it
    coins_share = {
        name: float(np.mean(labels.labels(pose) == COINS)) for name, pose in views.items()
    }
    return {"root": root, "scene": scene, "conditions": conditions, "coins_share": coins_share}


def _servo(ring, out, capsys, *extra: str) -> tuple[int, dict]:
    code = main(
        ["servo", "ring", "--memory", str(ring["root"] / "mem"),
         "--start", START, "--goal", GOAL,
         "--conditions", str(ring["conditions"]), "--out", str(out), "--json",
         *extra]
    )  # fmt: skip
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary == json.loads((out / "summary.json").read_text())
    return code, summary


def test_replans_around_the_removed_photograph_and_converges(ring, capsys):
    out = ring["root"] / "run"
    code, s = _servo(ring, out, capsys)
    coins = ring["coins_share"]
    # the first plan went over the top route: through views that saw the coins
    first = s["path_images"][1:-1]
    assert any(coins[n] > 0.3 for n in first), {n: coins[n] for n in first}
    # one replan; every image it found missing saw the coins when the memory was taken, and
    # the edge of the first path from the attracted image to the next one is among the dropped
    assert s["replans"] == 1 and s["max_replans"] == 3, s["replanning"]
    (event,) = s["replanning"]
    assert event["ok"] and event["reason"] in {"PATH_LOST", "STALLED", "FEATURES_LOST"}
    assert event["missing_images"], event
    assert all(coins[n] > 0.1 for n in event["missing_images"]), event
    a = event["attracted"]
    failed = sorted(s["path_images"][a : a + 2])
    assert failed in event["dropped_edges"] and failed in s["dropped_edges"], (failed, event)
    # the new path goes over the bottom route: none of its views sees the coins
    new = event["path_images"]
    assert new[0] == "initial" and new[-1] == "desired"
    assert all(coins[n] == 0.0 for n in new[1:-1]), {n: coins[n] for n in new[1:-1]}
    assert (out / "image_path_replan1.npz").is_file()
    # converged, by the simulator's ground truth: the last pose against the goal
    assert code == 0 and s["status"] == "CONVERGED", s
    poses = np.load(out / "poses.npy")
    goal = ring["scene"].demo["goal"]
    assert np.linalg.norm(poses[-1][:3, 3] - goal[:3, 3]) < 0.01
    cos = (np.trace(poses[-1][:3, :3].T @ goal[:3, :3]) - 1) / 2
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 1.0
    # ... having gone round below the empty square: the camera crossed the ring's middle column
    # (x = 1) after the replan only, and only below the square's centre (y < 1), never over
    # the gap the coins left in the top row (y = 1.7)
    xy = poses[:, :2, 3]
    crossing = np.abs(xy[:, 0] - 1.0) < 0.05
    assert crossing.any() and np.flatnonzero(crossing).min() > event["step"]
    assert xy[crossing, 1].max() < 1.0, xy[crossing]


def test_without_replanning_the_same_run_stops_short(ring, capsys):
    out = ring["root"] / "run-no-replan"
    code, s = _servo(ring, out, capsys, "--max-replans", "0")
    assert code == 1
    assert s["status"] not in {"CONVERGED", "RUNNING"}, s
    assert s["replans"] == 0 and s["max_replans"] == 0
    assert s["replanning"] == [] and s["dropped_edges"] == []
    poses = np.load(out / "poses.npy")
    assert np.linalg.norm(poses[-1][:3, 3] - ring["scene"].demo["goal"][:3, 3]) > 0.3
