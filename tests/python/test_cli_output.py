"""The command line's output: results on stdout, messages on stderr, progress bars only on a
terminal; the choices of ``--robot`` and ``--descriptor`` come from the registries."""

from __future__ import annotations

import io
import logging
import subprocess
import sys

import numpy as np
import pytest

from vmserv.cli import build_parser, main
from vmserv.memory.features import (
    FeatureSettings,
    descriptor_kinds,
    detector_kinds,
    register_descriptor,
    register_detector,
)
from vmserv.progress import Progress, track
from vmserv.robots.free_camera import FreeFlyingCamera
from vmserv.robots.registry import (
    _KINDS,
    MOBILE_TOLERANCES,
    make_robot,
    register_robot_kind,
    robot_kind_tolerances,
    robot_kinds,
)


def run_cli(*args):
    """The command in a child process whose stderr is a pipe (not a terminal)."""
    return subprocess.run(
        [sys.executable, "-m", "vmserv.cli", *args], capture_output=True, text=True, check=False
    )


@pytest.mark.slow
def test_without_a_terminal_progress_is_a_few_log_lines(tmp_path):
    base, mem = tmp_path / "base", tmp_path / "mem"
    r = run_cli("scene", "acquire", "default", "--out", str(base), "--spacing", "0.6")
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout and "images" in r.stdout  # the result stays on stdout
    assert "\r" not in r.stderr
    lines = r.stderr.splitlines()
    assert 1 <= len(lines) <= 5, lines  # 25/50/75 % and a summary
    assert lines[-1].startswith("acquire: ") and " views in " in lines[-1]
    n = len(list((base / "images").glob("*.png")))
    assert f"acquire: {n} views" in lines[-1]

    r = run_cli("memory", "build", str(base), "--out", str(mem))
    assert r.returncode == 0, r.stderr
    assert f"memory {mem}: {n} images" in r.stdout
    assert "\r" not in r.stderr and len(r.stderr.splitlines()) <= 10, r.stderr
    assert any(line.startswith("features: ") for line in r.stderr.splitlines())

    r = run_cli("--quiet", "memory", "build", str(base), "--out", str(mem))  # resumed: quiet
    assert r.returncode == 0 and r.stderr == "", r.stderr


class _ListHandler(logging.Handler):
    def __init__(self, records: list[str]) -> None:
        super().__init__()
        self.records = records

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record.getMessage())


def test_on_a_terminal_progress_is_a_bar(monkeypatch):
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    for stream_is_a_terminal in (True, False):
        stream = Terminal() if stream_is_a_terminal else io.StringIO()
        monkeypatch.setattr(sys, "stderr", stream)
        log = logging.getLogger("vmserv.test_progress")
        log.setLevel(logging.INFO)
        # the records only, not the "vmserv" stderr handler an earlier command may have added
        monkeypatch.setattr(log, "propagate", False)
        records: list[str] = []
        handler = _ListHandler(records)
        log.addHandler(handler)
        try:
            assert sum(track(range(40), desc="items", unit="items", logger=log)) == 780
        finally:
            log.removeHandler(handler)
        if stream_is_a_terminal:
            assert "\r" in stream.getvalue() and "items" in stream.getvalue() and not records
        else:
            assert stream.getvalue() == ""
            assert records[:3] == ["items: 10/40 items", "items: 20/40 items", "items: 30/40 items"]
            assert records[3].startswith("items: 40 items in ")


def test_disabled_or_quiet_progress_reports_nothing(caplog):
    log = logging.getLogger("vmserv.test_quiet")
    with caplog.at_level(logging.INFO, logger="vmserv.test_quiet"):
        with Progress(4, "off", enabled=False, logger=log) as bar:
            bar.update(4)
    with caplog.at_level(logging.WARNING, logger="vmserv.test_quiet"):
        with Progress(4, "quiet", logger=log) as bar:
            bar.update(4)
    assert caplog.records == []


def test_verbose_and_quiet_are_global_options(capsys):
    args = build_parser().parse_args(["--quiet", "memory", "build", "d", "--out", "m", "--quiet"])
    assert args.log_quiet and args.quiet  # the command's own --quiet is kept apart
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--quiet", "--verbose", "demo"])
    assert main(["--verbose", "scene", "render", "default", "--pose", "1 2", "--out", "x"]) == 2
    assert "vmserv scene render: error: --pose: expected 6 numbers" in capsys.readouterr().err


def test_robot_choices_come_from_the_registry(monkeypatch):
    monkeypatch.setitem(_KINDS, "floating", _KINDS["camera"])
    servo = ["servo", "default", "--memory", "m", "--start", "s", "--goal", "g", "--out", "o"]
    for argv in (servo, ["demo"]):
        args = build_parser().parse_args([*argv, "--robot", "floating"])
        assert args.robot == "floating"
    assert "floating" in robot_kinds()
    start = np.eye(4)
    start[2, 3] = 1.0
    robot = make_robot("floating", start)
    assert isinstance(robot, FreeFlyingCamera) and np.allclose(robot.pose(), start)
    with pytest.raises(ValueError, match="unknown robot kind 'tank'; known kinds: arm, camera"):
        make_robot("tank", start)
    with pytest.raises(ValueError, match="robot kind"):
        register_robot_kind("", lambda wMc: None)


def test_a_kind_is_placed_for_a_scene_and_shows_it():
    made = []

    class Placed(FreeFlyingCamera):
        def __init__(self, start, **options):
            super().__init__(start)
            self.options, self.shown, self.closed = options, None, False
            made.append(self)

        def show_scene(self, scene):
            if scene == "dark":
                raise ValueError("scene 'dark': no photographs")
            self.shown = scene

        def close(self):
            self.closed = True

    register_robot_kind(
        "placed", Placed, "test", scene_options=lambda s: {"near": s, "height": 1},
        tolerances={"converged_translation": 0.01},
    )  # fmt: skip
    try:
        robot = make_robot("placed", np.eye(4), scene="hall", height=2)
        assert robot.options == {"near": "hall", "height": 2} and robot.shown == "hall"
        robot = make_robot("placed", np.eye(4))
        assert robot.options == {} and robot.shown is None
        with pytest.raises(ValueError, match="no photographs"):
            make_robot("placed", np.eye(4), scene="dark")
        assert made[-1].closed  # a robot that cannot show its scene is released
        assert robot_kind_tolerances("placed") == {"converged_translation": 0.01}
        with pytest.raises(ValueError, match="scene_options must be callable"):
            register_robot_kind("placed", Placed, scene_options=3)
    finally:
        _KINDS.pop("placed")
    assert robot_kind_tolerances("mobile") == MOBILE_TOLERANCES
    assert robot_kind_tolerances("camera") == {} == robot_kind_tolerances("arm")
    with pytest.raises(ValueError, match="unknown robot kind 'tank'"):
        robot_kind_tolerances("tank")


def test_the_free_camera_has_nothing_to_show():
    camera = make_robot("camera", np.eye(4), scene="any scene")
    camera.apply_twist(np.full(6, 0.1), 0.5)
    assert camera.last_status() is None and camera.simulator_truth() == {}
    assert np.array_equal(camera.true_pose(), camera.pose())
    view = camera.external_view(64, 48, plan=lambda r: 1 / 0)
    assert view.shape == (48, 64, 3) and view.dtype == np.uint8 and (view == 60).all()


REGISTRIES = {
    "robot kind": (register_robot_kind, robot_kinds),
    "descriptor kind": (register_descriptor, descriptor_kinds),
    "detector kind": (register_detector, detector_kinds),
}


@pytest.mark.parametrize("what", sorted(REGISTRIES))
@pytest.mark.parametrize("kind", ["", " lead", "trail ", "two words", "tab\there", 3, None])
def test_every_registry_refuses_a_name_that_is_not_a_choice(what, kind):
    register, kinds = REGISTRIES[what]
    before = kinds()
    with pytest.raises(ValueError, match=f"^{what}: expected a non-empty name without spaces"):
        register(kind, lambda *a: None)
    assert kinds() == before


@pytest.mark.parametrize("what", sorted(REGISTRIES))
def test_every_registry_refuses_what_cannot_be_called(what):
    register, kinds = REGISTRIES[what]
    with pytest.raises(ValueError, match=f"^{what} 'fine': the .* must be callable, got 42"):
        register("fine", 42)
    assert "fine" not in kinds()


@pytest.mark.slow
def test_the_registry_does_not_load_pybullet():
    code = (
        "import sys, numpy as np; from vmserv.robots import make_robot, robot_kinds; "
        "from vmserv.cli import build_parser; build_parser(); "
        "make_robot('camera', np.eye(4)); print('pybullet' in sys.modules, robot_kinds())"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "False ['arm', 'camera', 'mobile']"


def test_descriptor_choices_come_from_the_registry(monkeypatch):
    from vmserv.memory import feature_settings, features

    assert descriptor_kinds()[:2] == ["sift", "invariants"]
    monkeypatch.setattr(feature_settings, "_DESCRIBERS", dict(feature_settings._DESCRIBERS))
    register_descriptor("raw", lambda img, pts, s: np.ones((len(pts), 2), np.float32))
    args = build_parser().parse_args(["memory", "build", "d", "--out", "m", "--descriptor", "raw"])
    assert args.descriptor == "raw"
    image = np.zeros((120, 160), np.uint8)
    image[40:80, 50:110] = 255
    feats = features.extract_features(image, FeatureSettings(descriptor="raw"))
    assert len(feats) > 0 and feats.descriptors.shape == (len(feats), 2)
    with pytest.raises(ValueError, match=r"descriptor: expected one of \('sift', 'invariants'"):
        FeatureSettings(descriptor="surf")


def test_results_stay_on_stdout_as_json(tmp_path, capsys):
    # `vmserv scene render` prints its result line on stdout, nothing on stderr.
    out = tmp_path / "v.png"
    assert main(["scene", "render", "default", "--demo", "start", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith(f"wrote {out} (640x480") and captured.err == ""
