"""Closed loops under run conditions: the free camera down the default scene's left arm with a
memory taken in the world as it was, servoed under a darker light, people walking through the
start and goal views, and all the presets' changes at once (`vmserv servo --conditions`); the
errors are the simulator's ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vmserv.cli import main
from vmserv.memory.build import build_memory
from vmserv.sim.acquisition import AcquisitionSettings, acquire

#: slow: closed loops under every condition preset
pytestmark = pytest.mark.slow

START = "0.26 1.30 0.8 3.14159265 0 0"
GOAL = "0.30 0.40 0.8 3.14159265 0 0"


@pytest.fixture(scope="module")
def memory_dir(scene, tmp_path_factory):
    """Views every 0.18 m down the left arm, taken without conditions."""
    root = tmp_path_factory.mktemp("conditions_servo")
    poses = [(0.26, y, 0.8, np.pi, 0.0, 0.0) for y in np.linspace(1.30, 0.40, 6)]
    acquire(scene, root / "base", AcquisitionSettings(poses=poses), progress=False)
    build_memory(root / "base", root / "mem")
    return root


@pytest.mark.parametrize("preset", ["dark", "walker", "changed"])
def test_servo_converges_under_conditions(memory_dir, preset, capsys):
    out = memory_dir / f"run-{preset}"
    code = main(
        ["servo", "default", "--memory", str(memory_dir / "mem"), "--start", START,
         "--goal", GOAL, "--out", str(out), "--json", "--conditions", preset]
    )  # fmt: skip
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0, summary
    assert summary["status"] == "CONVERGED"
    assert summary["final_translation_error_m"] < 0.01
    assert summary["final_rotation_error_deg"] < 1.0
    assert summary["conditions"]["name"] == preset
    assert json.loads((out / "summary.json").read_text())["conditions"]["name"] == preset
