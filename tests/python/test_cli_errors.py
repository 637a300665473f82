"""The command line's error matrix: every command of ``vmserv --help`` with missing, malformed,
out-of-range and contradictory arguments exits 2 with one line on stderr that names the
argument (or the file it names), nothing on stdout, and no traceback (``--debug`` lets the
error through)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hostile_files import HOSTILE_CALIBRATIONS, write_hostile_calibrations, write_hostile_scenes

from vmserv import cli

#: the fragments of the errors of the scenes of hostile_files.write_hostile_scenes, in order
HOSTILE_SCENE_ERRORS = [
    "acquisition.poses: more than 10000 entries (entry 10001 at line 10006)",
    "acquisition.poses: an empty list",
    "textures[0].width: expected a finite number >= 1e-06",
    "acquisition.spacing: 1e-06 m asks for",
    "textures[0].pose[0]: expected a number within +-100000, got 1e+300",
    "a YAML alias (*a)",
]

#: (argv, a fragment the one error line must hold). Placeholders: {mem} a memory, {img} one of
#: its images, {base} its image folder, {file} a plain file, {none} a path that does not exist,
#: {tmp} a scratch folder.
CASES: list[tuple[str, ...]] = [
    # vmserv itself
    ("frobnicate", "argument COMMAND: invalid choice: 'frobnicate'"),
    ("--verbose --quiet scene", "argument -q/--quiet: not allowed with argument -v/--verbose"),
    # scene render
    ("scene render default", "the following arguments are required: --out"),
    ("scene render default --out {tmp}/r.png", "give the camera pose with --pose"),
    ("scene render default --pose '1 2 x' --out {tmp}/r.png", "--pose: "),
    (
        "scene render default --pose '0 0 1 3.14 0 0' --demo start --out {tmp}/r.png",
        "give either --pose or --demo, not both",
    ),
    ("scene render default --demo middle --out {tmp}/r.png", "argument --demo: invalid choice"),
    ("scene render default --demo start --out {tmp}/r.xyz", "--out: {tmp}/r.xyz: .xyz is not"),
    ("scene render default --demo start --out {file}/r.png", "{file}"),
    ("scene render {none}.yaml --demo start --out {tmp}/r.png", "{none}.yaml"),
    # scene files the reader must refuse (hostile_files.py), by the command that reads them
    *[
        (f"scene acquire {{scenes}}/scene{i}.yaml --out {{tmp}}/b", fragment)
        for i, fragment in enumerate(HOSTILE_SCENE_ERRORS)
    ],
    (
        "scene render default --demo start --out {tmp}/r.png --conditions {none}.yaml",
        "conditions: file not found: {none}.yaml",
    ),
    ("scene render default --demo start --out {tmp}/r.png --conditions {file}", "{file}: "),
    (
        "scene render default --demo start --out {tmp}/r.png --conditions dark --step -1",
        "argument --step: expected an integer >= 0, got -1",
    ),
    # scene top
    ("scene top default", "the following arguments are required: --out"),
    ("scene top default --out {tmp}/t.xyz", "--out: {tmp}/t.xyz: .xyz is not an image format"),
    (
        "scene top default --out {tmp}/t.png --mm-per-pixel 0",
        "argument --mm-per-pixel: expected a finite number > 0.0, got 0.0",
    ),
    ("scene top default --out {tmp}/t.png --mm-per-pixel nan", "argument --mm-per-pixel: "),
    ("scene top default --out {tmp}/t.png --mm-per-pixel 1e-6", "top view: an image of "),
    (
        "scene top default --out {tmp}/t.png --margin -1",
        "argument --margin: expected a finite number >= 0.0, got -1.0",
    ),
    # scene acquire
    ("scene acquire default", "the following arguments are required: --out"),
    (
        "scene acquire default --out {tmp}/b --spacing 1e-6",
        "acquisition.spacing: 1e-06 m asks for ",
    ),
    ("scene acquire default --out {tmp}/b --spacing -1", "argument --spacing: "),
    ("scene acquire default --out {tmp}/b --height 0", "argument --height: "),
    (
        "scene acquire default --out {tmp}/b --seed abc",
        "argument --seed: expected an integer, got 'abc'",
    ),
    # memory build
    ("memory build {base}", "the following arguments are required: --out"),
    ("memory build {none} --out {tmp}/m", "image folder not found: {none}"),
    ("memory build {base} --out {tmp}/m --max-points 0", "argument --max-points: "),
    (
        "memory build {base} --out {tmp}/m --min-matches 3",
        "argument --min-matches: expected an integer >= 4, got 3",
    ),
    (
        "memory build {base} --out {tmp}/m --shortlist-k -1",
        "argument --shortlist-k: expected an integer >= 1, got -1",
    ),
    ("memory build {base} --out {tmp}/m --shortlist-k 0", "argument --shortlist-k: "),
    ("memory build {base} --out {tmp}/m --pairs some", "argument --pairs: invalid choice"),
    ("memory build {base} --out {file}/m", "cannot create the memory store {file}/m"),
    ("memory build {base} --out {tmp}/m --every 0", "argument --every: expected an integer >= 1"),
    ("memory build {base} --out {tmp}/m --keyframe-overlap 1.5", "argument --keyframe-overlap: "),
    (
        "memory build {base} --out {tmp}/m --every 2 --keyframe-overlap 0.5",
        "argument --keyframe-overlap: not allowed with argument --every",
    ),
    ("memory build {base} --out {tmp}/m --camera {file}", "calibration {file}: unknown format"),
    # calibration files made to hang, exhaust or fool the reader (hostile_files.py)
    *[
        (f"memory build {{base}} --out {{tmp}}/m --camera {{bad}}/{file}", fragment)
        for file, _, fragment in HOSTILE_CALIBRATIONS.values()
    ],
    ("memory build {none}.mp4 --out {tmp}/m", "video file not found: {none}.mp4"),
    (
        "memory build {base} --out {tmp}/m --workers 0",
        "argument --workers: expected an integer >= 1 and <= 256, got 0",
    ),
    (
        "memory build {base} --out {tmp}/m --scheduler tcp://127.0.0.1:9",
        "--scheduler: no Dask scheduler answers at tcp://127.0.0.1:9",
    ),
    (
        "memory build {base} --out {tmp}/m --workers 2 --scheduler tcp://127.0.0.1:9",
        "argument --scheduler: not allowed with argument --workers",
    ),
    ("memory build {base} --out {tmp}/m --index faiss", "argument --index: invalid choice"),
    (
        "memory build {base} --out {tmp}/m --descriptor-codec float16",
        "argument --descriptor-codec: invalid choice",
    ),
    # memory locate
    ("memory locate {mem}", "the following arguments are required: image"),
    (
        "memory locate {mem} {img} --candidates -2",
        "argument --candidates: expected an integer >= 1, got -2",
    ),
    (
        "memory locate {mem} {img} --k 100000",
        "argument --k: expected an integer >= 1 and <= 64, got 100000",
    ),
    ("memory locate {mem} {img} --k two", "argument --k: expected an integer, got 'two'"),
    ("memory locate {mem} {img} --top -1", "argument --top: "),
    ("memory locate {mem} {none}.png", "image: file not found: {none}.png"),
    ("memory locate {mem} {file}", "image: cannot read {file} as an image"),
    ("memory locate {none} {img}", "memory store not found: {none}"),
    ("memory locate {tmp} {img}", "not a memory store (no memory.sqlite): {tmp}"),
    # stores whose arrays were damaged (the fixture `damaged`)
    (
        "memory locate {damaged_descriptors} {img}",
        "memory store {damaged_descriptors} is damaged: image '0002.png': its descriptors: "
        "non-finite values",
    ),
    # match
    ("match {img}", "the following arguments are required: b"),
    ("match {img} {none}.png", "image B: file not found: {none}.png"),
    ("match {file} {img}", "image A: cannot read {file} as an image"),
    ("match {img} {img} --threshold 0", "argument --threshold: "),
    (
        "match {img} {img} --threshold 1e300",
        "argument --threshold: expected a finite number > 0.0 and <= 10000.0, got 1e+300",
    ),
    ("match {img} {img} --max-points 0", "argument --max-points: "),
    ("match {img} {img} --detector fast", "argument --detector: invalid choice: 'fast'"),
    ("match {img} {img} --draw {tmp}/m.xyz", "--draw: {tmp}/m.xyz: .xyz is not"),
    ("match {img} {img} --camera {none}.json", "camera intrinsics file not found: {none}.json"),
    # memory show
    ("memory show {mem}", "the following arguments are required: --out"),
    ("memory show {mem} --out {tmp}/g.png --path {none}.npz", "{none}.npz"),
    ("memory show {none} --out {tmp}/g.png", "memory store not found: {none}"),
    # plan
    (
        "plan {damaged_pairs} --initial {base}/images/0000.png --desired {base}/images/0007.png "
        "--out {tmp}/p",
        "memory store {damaged_pairs} is damaged: the pair '0001.png' - '0005.png': its matches "
        "name point 99999 of '0001.png'",
    ),
    ("plan {mem} --initial {img} --out {tmp}/p", "the following arguments are required: --desired"),
    (
        "plan {mem} --initial {img} --desired {img} --out {tmp}/p --k -3",
        "argument --k: expected an integer >= 1 and <= 64, got -3",
    ),
    ("plan {mem} --initial {img} --desired {img} --out {tmp}/p --k 100000", "argument --k: "),
    (
        "plan {mem} --initial {img} --desired {img} --out {tmp}/p --candidates 0",
        "argument --candidates: ",
    ),
    (
        "plan {mem} --initial {none}.png --desired {img} --out {tmp}/p",
        "--initial: file not found: {none}.png",
    ),
    ("plan {mem} --initial {img} --desired {file} --out {tmp}/p", "--desired: cannot read"),
    # servo
    (
        "servo default --memory {mem} --goal '0 0 1 0 0 0' --out {tmp}/s",
        "the following arguments are required: --start",
    ),
    (
        "servo default --memory {mem} --start '0 0 1 3.14 0 0' --out {tmp}/s",
        "one of the arguments --goal --desired-image is required",
    ),
    (
        "servo default --memory {mem} --start '0 0 1 3.14 0 0' --goal '0 0 1 3.14 0 0' "
        "--desired-image {img} --out {tmp}/s",
        "argument --desired-image: not allowed with argument --goal",
    ),
    (
        "servo default --memory {mem} --start '0 0 1 3.14 0 0' --goal '0 0 1 3.14 0 0' "
        "--out {tmp}/s --max-steps -5",
        "argument --max-steps: expected an integer >= 1, got -5",
    ),
    (
        "servo default --memory {mem} --start '0 0 1 3.14 0 0' --goal '0 0 1 3.14 0 0' "
        "--out {tmp}/s --dt 0",
        "argument --dt: ",
    ),
    (
        "servo default --memory {mem} --start '0 0 1' --goal '0 0 1 3.14 0 0' --out {tmp}/s",
        "--start: expected 6 numbers",
    ),
    (
        "servo default --memory {mem} --start '0 0 1 3.14 0 0' --goal '0 0 1 3.14 0 0' "
        "--out {tmp}/s --robot tank",
        "argument --robot: invalid choice: 'tank'",
    ),
    (
        "servo default --memory {mem} --start '0 0 1 3.14 0 0' --goal '0 0 1 3.14 0 0' "
        "--out {tmp}/s --method bogus",
        "argument --method: invalid choice: 'bogus'",
    ),
    (
        "servo --memory {mem} --replay {base} --goal '0 0 1 0 0 0' --out {tmp}/s",
        "--replay runs no scene: drop --goal",
    ),
    (
        "servo --memory {mem} --replay {none}.avi --desired-image {img} --out {tmp}/s",
        "video file not found: {none}.avi",
    ),
    (
        "servo default --memory {mem} --start '0 0 1 3.14 0 0' --goal '0 0 1 3.14 0 0' "
        "--out {tmp}/s --conditions {none}.yaml",
        "conditions: file not found: {none}.yaml",
    ),
    (
        "servo --memory {mem} --replay {base} --desired-image {img} --out {tmp}/s "
        "--conditions dark",
        "--replay runs no scene: drop --conditions",
    ),
    (
        "servo default --memory {mem} --start '0 0 1 3.14 0 0' --goal '0 0 1 3.14 0 0' "
        "--out {tmp}/s --max-replans -1",
        "argument --max-replans: expected an integer >= 0, got -1",
    ),
    (
        "servo default --memory {mem} --start '0 0 1 3.14 0 0' --goal '0 0 1 3.14 0 0' "
        "--out {tmp}/s --max-replans two",
        "argument --max-replans: expected an integer, got 'two'",
    ),
    (
        "servo --memory {mem} --replay {base} --desired-image {img} --out {tmp}/s --max-replans 1",
        "--max-replans is for a closed loop: drop it with --replay",
    ),
    # teach, repeat
    ("teach --out {tmp}/t", "give SCENE and --route ROUTE.yaml (or --recording DIR)"),
    ("teach building --route {none}.yaml --out {tmp}/t", "route: file not found: {none}.yaml"),
    ("teach building --route {none}.yaml --out {tmp}/t --max-spacing 0", "--max-spacing"),
    ("teach --bag {none} --topic /c --odom-topic /o --out {tmp}/t", "--bag needs --mount"),
    ("teach --recording {none} --out {tmp}/t", "{none}"),
    ("repeat {none} --out {tmp}/r", "teach.json not found"),
    ("repeat {none} --robot arm --out {tmp}/r", "the mobile base repeats a taught route"),
    ("repeat {none} --start 1 2 --out {tmp}/r", "argument --start: expected 3 arguments"),
    ("repeat {none} --speed 5 --out {tmp}/r", "--speed"),
    # demo
    ("demo --robot tank", "argument --robot: invalid choice: 'tank'"),
    ("demo --out {tmp}/d --conditions {none}.yaml", "conditions: file not found: {none}.yaml"),
    ("demo --out {file}/demo", "{file}"),
    ("demo --out {tmp}/d --max-replans -3", "argument --max-replans: expected an integer >= 0"),
    # reproduce
    (
        "reproduce --max-steps -5 --out {tmp}/r",
        "argument --max-steps: expected an integer >= 1, got -5",
    ),
    ("reproduce --processes 0 --out {tmp}/r", "argument --processes: "),
    ("reproduce --methods bogus --out {tmp}/r", "argument --methods: invalid choice: 'bogus'"),
    ("reproduce --seeds one --out {tmp}/r", "argument --seeds: expected an integer"),
    ("reproduce --rewrite --out {tmp}", "no results.json in {tmp}"),
    # ros (every error before a ROS context is opened)
    ("ros servo --memory {mem}", "the following arguments are required: --desired-image"),
    ("ros servo --memory {mem} --desired-image {none}.png", "{none}.png"),
    ("ros servo --memory {none} --desired-image {img}", "memory store not found"),
    ("ros servo --memory {mem} --desired-image {img} --robot tank", "argument --robot: invalid"),
    ("ros repeat {none}", "teach.json not found"),
    ("ros repeat {none} --to 0", "argument --to: expected an integer >= 1, got 0"),
    ("ros repeat {none} --speed 0", "argument --speed: "),
    ("ros sim default --start '1 2'", "--start: expected 6 numbers"),
    ("ros sim default --start '0 0 1 3.14 0 0' --rate 0", "argument --rate: "),
    ("ros sim {none}.yaml --start '0 0 1 3.14 0 0'", "{none}.yaml"),
    ("ros demo --max-steps 0", "argument --max-steps: expected an integer >= 1, got 0"),
    ("scene top default --out {tmp}/t.png --ros-args -p x:=1", "--ros-args is for the vmserv ros"),
    ("memory build {base} --topic /cam/image_raw --out {tmp}/m", "a topic is for a ROS bag"),
    (
        "servo --memory {mem} --replay {base} --topic /cam/image_raw --desired-image {img} "
        "--out {tmp}/s",
        "a topic is for a ROS bag",
    ),
]


@pytest.fixture(scope="module")
def hostile(tmp_path_factory) -> dict[str, str]:
    """Folders of hostile calibration files ({bad}) and scene files ({scenes})."""
    from vmserv.sim.scene import default_scene_path

    root = tmp_path_factory.mktemp("hostile")
    write_hostile_calibrations(root / "calibrations")
    photo = default_scene_path().parent / "photos" / "gravel.png"
    scenes = write_hostile_scenes(root / "scenes", photo)
    assert [fragment for _, fragment in scenes.values()] == HOSTILE_SCENE_ERRORS
    return {"bad": str(root / "calibrations"), "scenes": str(root / "scenes")}


@pytest.fixture(scope="module")
def damaged(small_memory, tmp_path_factory) -> dict[str, str]:
    """Copies of the small memory damaged with SQLite: {descriptors}, an infinite descriptor
    value of 0002.png; {pairs}, in every pair with matches a first match naming point 99 999 of
    its first image."""
    import shutil
    import sqlite3

    import numpy as np

    root = tmp_path_factory.mktemp("damaged")
    out = {}
    for what in ("descriptors", "pairs"):
        mem = shutil.copytree(small_memory, root / what)
        with sqlite3.connect(mem / "memory.sqlite") as c:
            if what == "descriptors":
                (d,) = c.execute(
                    "SELECT descriptors FROM images WHERE name = '0002.png'"
                ).fetchone()
                d = np.frombuffer(d, "<f4").copy()
                d[5] = np.inf
                c.execute(
                    "UPDATE images SET descriptors = ? WHERE name = '0002.png'", (d.tobytes(),)
                )
            for rowid, matches in c.execute(
                "SELECT rowid, matches FROM pairs WHERE num_matches > 0"
            ).fetchall():
                if what == "pairs":
                    m = np.frombuffer(matches, "<i4").copy()
                    m[0] = 99_999
                    c.execute("UPDATE pairs SET matches = ? WHERE rowid = ?", (m.tobytes(), rowid))
        c.close()
        out[what] = str(mem)
    return out


@pytest.fixture
def places(small_memory, small_base, hostile, damaged, tmp_path) -> dict[str, str]:
    (tmp_path / "plain.txt").write_text("a plain file")
    return {
        **hostile,
        "damaged_descriptors": damaged["descriptors"],
        "damaged_pairs": damaged["pairs"],
        "mem": str(small_memory),
        "img": str(small_base / "images" / "0002.png"),
        "base": str(small_base),
        "file": str(tmp_path / "plain.txt"),
        "none": str(tmp_path / "missing"),
        "tmp": str(tmp_path / "scratch"),
    }


def _argv(template: str, places: dict[str, str]) -> list[str]:
    import shlex

    return [w.format(**places) for w in shlex.split(template)]


#: cases that take seconds: 100 001 poses validated, a connection that must time out
SLOW_CASES = {
    "scene acquire {scenes}/scene0.yaml --out {tmp}/b",
    "memory build {base} --out {tmp}/m --scheduler tcp://127.0.0.1:9",
}


def _case(template: str, expected: str):
    marks = pytest.mark.slow if template in SLOW_CASES else ()
    return pytest.param(template, expected, id=template[:60], marks=marks)


@pytest.mark.parametrize(("template", "expected"), [_case(*c) for c in CASES])
def test_bad_arguments_give_one_line_and_status_2(places, capsys, template, expected):
    Path(places["tmp"]).mkdir(exist_ok=True)
    code = cli.main(_argv(template, places))
    out, err = capsys.readouterr()
    assert code == 2, err
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and " error: " in lines[0]
    assert expected.format(**places) in lines[0]


def test_every_command_is_in_the_matrix():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    commands = set(sub.choices)
    covered = {c[0].split()[0] for c in CASES}
    assert commands <= covered, commands - covered
    assert SLOW_CASES <= {c[0] for c in CASES}  # each slow case names a case of the matrix
    for group in ("scene", "memory", "ros"):
        inner = next(a for a in sub.choices[group]._actions if a.dest.endswith("_command"))
        covered_sub = {c[0].split()[1] for c in CASES if c[0].startswith(group + " ")}
        assert set(inner.choices) <= covered_sub, set(inner.choices) - covered_sub


def test_debug_lets_the_error_through_with_its_traceback(places):
    with pytest.raises(FileNotFoundError, match="memory store not found"):
        cli.main(["--debug", "memory", "locate", places["none"], places["img"]])


def test_an_unexpected_error_is_one_line_with_status_3(monkeypatch, capsys, places):
    import vmserv.cli.memory as memory_cli

    def broken(*args, **kwargs):
        raise TypeError("a bug")

    monkeypatch.setattr(memory_cli, "load_grey_image", broken)
    assert cli.main(["memory", "locate", places["mem"], places["img"]]) == 3
    err = capsys.readouterr().err
    assert err == (
        "vmserv memory locate: error: unexpected TypeError: a bug (vmserv --debug shows the "
        "traceback)\n"
    )


def test_help_is_not_an_error(capsys):
    assert cli.main(["plan", "--help"]) == 0
    assert "usage: vmserv plan" in capsys.readouterr().out
