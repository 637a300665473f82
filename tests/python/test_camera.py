"""The camera record: validation that names the field, files, and the core's intrinsics."""

from __future__ import annotations

import json

import numpy as np
import pytest

import vmserv
from vmserv.geometry.camera import Camera, as_camera

GOOD = {"px": 600.0, "py": 610.0, "u0": 320.5, "v0": 240.0, "width": 640, "height": 480}


def test_round_trips_through_the_core_and_a_file(tmp_path):
    cam = Camera.from_dict(GOOD)
    core = cam.to_intrinsics()
    assert isinstance(core, vmserv.CameraIntrinsics)
    # The core's K (ViSP's vpCameraParameters) is the independent truth of the fields' meaning.
    np.testing.assert_array_equal(core.K, [[600.0, 0, 320.5], [0, 610.0, 240.0], [0, 0, 1]])
    assert (core.width, core.height) == (640, 480)
    assert Camera.from_intrinsics(core) == cam
    path = cam.save(tmp_path / "camera.json")
    assert json.loads(path.read_text()) == GOOD
    assert Camera.load(tmp_path) == cam  # a folder: its camera.json
    assert as_camera(core) == as_camera(GOOD) == as_camera(cam) == cam
    assert Camera.from_dict({**GOOD, "width": 640.0}).width == 640  # an integral float


@pytest.mark.parametrize(
    "change, message",
    [
        ({"px": -1.0}, "camera.px: expected a positive number, got -1.0"),
        ({"py": float("nan")}, "camera.py: expected a finite number, got nan"),
        ({"u0": float("inf")}, "camera.u0: expected a finite number, got inf"),
        ({"v0": "240"}, "camera.v0: expected a number, got '240'"),
        ({"width": 0}, r"camera.width: expected a positive integer \(pixels\), got 0"),
        ({"height": 480.5}, r"camera.height: expected a positive integer \(pixels\), got 480.5"),
        ({"height": True}, r"camera.height: expected a positive integer \(pixels\), got True"),
        ({"fx": 1.0}, r"camera: unknown field\(s\) 'fx'; allowed: height, px, py, u0, v0, width"),
    ],
)
def test_bad_fields_are_named(change, message):
    with pytest.raises(ValueError, match=message):
        Camera.from_dict({**GOOD, **change})


def test_missing_fields_and_files_are_named(tmp_path):
    with pytest.raises(ValueError, match="camera: missing required field 'u0'"):
        Camera.from_dict({k: v for k, v in GOOD.items() if k != "u0"})
    with pytest.raises(ValueError, match="camera: expected a mapping with px, py"):
        Camera.from_dict([600, 600])
    with pytest.raises(FileNotFoundError, match="camera intrinsics file not found"):
        Camera.load(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{px: 1")
    with pytest.raises(ValueError, match="bad.json: not valid JSON"):
        Camera.load(bad)
    bad.write_text(json.dumps({**GOOD, "px": 0}))
    with pytest.raises(ValueError, match=r"bad.json: camera.px: expected a positive number"):
        Camera.load(bad)
