"""The store is never damaged and never trusted blindly: integrity checks, read-only readers,
the build lock, completeness, a full disk (each test asserts the exact message and status)."""

from __future__ import annotations

import hashlib
import os
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from memory_fixtures import FAST, MatchingWith

from vmserv import cli
from vmserv.memory import store as store_module
from vmserv.memory.build import build_memory
from vmserv.memory.store import MemoryStore, StoreBusyError, StoreError


def fingerprint(folder: Path) -> dict[str, str]:
    """sha256 of every file in a folder (names relative to it)."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def one_error_line(capsys, expected: str) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "error" in ln]
    assert len(lines) == 1, err
    assert expected in lines[0], err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def mem(small_memory, tmp_path) -> Path:
    return Path(shutil.copytree(small_memory, tmp_path / "mem"))


def build_args(base: Path, out: Path) -> list[str]:
    return ["memory", "build", str(base), "--out", str(out), "--quiet", "--max-points", "300"]


def locate_args(mem: Path, base: Path) -> list[str]:
    return ["memory", "locate", str(mem), str(base / "images" / "0002.png")]


def overwrite(path: Path, offset: int, data: bytes) -> None:
    with open(path, "r+b") as f:
        f.seek(offset)
        f.write(data)


# --- defect 4: a corrupted store is refused, by the build and by the readers ----------------


def test_resuming_a_build_on_a_corrupted_store_is_refused(mem, small_base, capsys):
    db = mem / "memory.sqlite"
    overwrite(db, db.stat().st_size // 2, np.random.default_rng(4).bytes(8192))
    before = fingerprint(mem)
    assert cli.main(build_args(small_base, mem)) == 2
    one_error_line(capsys, f"memory store {mem} is damaged (SQLite reports: ")
    assert cli.main(locate_args(mem, small_base)) == 2
    one_error_line(capsys, "build the memory again into a new folder")
    assert fingerprint(mem) == before  # neither attempt wrote


@pytest.mark.parametrize(
    ("damage", "expected"),
    [
        ("truncated", "is damaged"),
        ("header", "is not a readable SQLite database (file is not a database)"),
        ("zero", "is empty (a 0-byte memory.sqlite)"),
        ("version", "the schema version 'abc' is not a number"),
        ("drop", "is damaged: table(s) pairs missing from memory.sqlite"),
    ],
)
def test_damaged_stores_give_one_line_and_stay_as_they_are(
    mem, small_base, capsys, damage, expected
):
    db = mem / "memory.sqlite"
    if damage == "truncated":
        os.truncate(db, db.stat().st_size // 3)
    elif damage == "header":
        overwrite(db, 0, b"not a database!!")
    elif damage == "zero":
        os.truncate(db, 0)
    else:
        with sqlite3.connect(db) as c:
            if damage == "version":
                c.execute("UPDATE schema_version SET version = 'abc'")
            else:
                c.execute("DROP TABLE pairs")
        c.close()
    before = fingerprint(mem)
    out = mem.parent / "drawing.png"
    for argv in (
        locate_args(mem, small_base),
        ["memory", "show", str(mem), "--out", str(out)],
        ["plan", str(mem), "--initial", str(small_base / "images" / "0000.png"),
         "--desired", str(small_base / "images" / "0001.png"), "--out", str(mem.parent / "p")],
    ):  # fmt: skip
        assert cli.main(argv) == 2, argv
        one_error_line(capsys, expected)
    assert fingerprint(mem) == before  # no table recreated, no schema written
    assert not out.exists()
    if damage == "drop":
        with sqlite3.connect(db) as c:
            tables = {r[0] for r in c.execute("SELECT name FROM sqlite_master")}
        c.close()
        assert "pairs" not in tables


def test_the_writer_checks_in_full_and_the_readers_quickly(mem, monkeypatch):
    seen: list[str] = []
    real = MemoryStore._check

    def spy(self, full):
        seen.append("integrity_check" if full else "quick_check")
        return real(self, full)

    monkeypatch.setattr(MemoryStore, "_check", spy)
    MemoryStore(mem).close()
    MemoryStore(mem, create=True).close()
    assert seen == ["quick_check", "integrity_check"]


# --- defect 9: readers never write -------------------------------------------------------


def test_readers_open_the_store_read_only(mem, small_base, capsys):
    before = fingerprint(mem)
    with MemoryStore(mem) as s:
        with pytest.raises(sqlite3.OperationalError, match="readonly"):
            s.conn.execute("CREATE TABLE intruder (x)")
        with pytest.raises(StoreError, match="is open read-only"):
            with s.transaction():
                pass
    assert cli.main(locate_args(mem, small_base)) == 0
    assert cli.main(["memory", "show", str(mem), "--out", str(mem.parent / "g.png")]) == 0
    capsys.readouterr()
    assert fingerprint(mem) == before
    assert sorted(p.name for p in mem.iterdir()) == ["build.lock", "images", "memory.sqlite"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_memory_in_a_read_only_folder_can_be_read(mem, small_base, capsys):
    os.chmod(mem / "memory.sqlite", 0o444)
    os.chmod(mem, 0o555)
    try:
        assert cli.main(locate_args(mem, small_base)) == 0
        assert cli.main(build_args(small_base, mem.parent / "ro" / "new")) == 0
    finally:
        os.chmod(mem, 0o755)


# --- defect 11: concurrent builds, unwritable outputs, a full disk ------------------------


def test_a_second_build_into_the_same_memory_is_refused(mem, small_base, capsys):
    with MemoryStore(mem, create=True):  # a build in progress holds the lock
        with pytest.raises(StoreBusyError, match=f"another build is writing {mem}"):
            MemoryStore(mem, create=True)
        assert cli.main(build_args(small_base, mem)) == 2
        one_error_line(capsys, f"another build is writing {mem}: wait for it to end")
        assert cli.main(locate_args(mem, small_base)) == 0  # readers are not blocked
    assert cli.main(build_args(small_base, mem)) == 0  # the lock went with its holder


def test_an_output_under_a_file_is_refused(small_base, tmp_path, capsys):
    (tmp_path / "plain").write_text("a file")
    assert cli.main(build_args(small_base, tmp_path / "plain" / "mem")) == 2
    one_error_line(capsys, f"cannot create the memory store {tmp_path / 'plain' / 'mem'}: Not a")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_output_folder_is_refused(small_base, tmp_path, capsys):
    (tmp_path / "ro").mkdir(mode=0o555)
    assert cli.main(build_args(small_base, tmp_path / "ro" / "mem")) == 2
    one_error_line(capsys, "Permission denied")


def test_a_full_disk_stops_the_build_with_a_message_and_a_sound_store(
    small_base, tmp_path, monkeypatch, capsys
):
    real = MemoryStore._open_for_writing
    pages = {"limit": 60}  # SQLite itself reports SQLITE_FULL beyond this many pages

    def small_disk(self):
        real(self)
        self.conn.execute(f"PRAGMA max_page_count = {pages['limit']}")

    monkeypatch.setattr(MemoryStore, "_open_for_writing", small_disk)
    mem = tmp_path / "mem"
    assert cli.main(build_args(small_base, mem)) == 2
    one_error_line(capsys, f"memory store {mem}: cannot write, the disk is full")
    with MemoryStore(mem) as s:  # what was stored is whole
        assert 0 < len(s.image_names()) < 8
        assert s.conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert not s.build_state()["complete"]
    pages["limit"] = 1_000_000  # space freed: the build resumes
    assert cli.main(build_args(small_base, mem)) == 0
    assert "8 images" in capsys.readouterr().out


def test_a_full_disk_in_an_image_write_is_one_line():
    text, code = cli.describe_error(OSError(28, os.strerror(28), "/data/x.png"))
    assert (text, code) == ("/data/x.png: no space left on device", 2)


# --- defect 8: completeness is recorded and reported -------------------------------------


class _Killed(Exception):
    pass


def test_an_interrupted_build_is_reported_as_incomplete(small_base, tmp_path, capsys):
    mem = tmp_path / "mem"

    def dying_match(*args, **kwargs):  # the build dies before its first pair is stored
        raise _Killed

    with pytest.raises(_Killed):
        build_memory(
            small_base, mem, feature_settings=FAST, batch_size=4, runner=MatchingWith(dying_match)
        )
    with MemoryStore(mem) as s:
        state = s.build_state()
        assert state["complete"] is False
        assert (state["images_done"], state["pairs_done"], state["pairs_total"]) == (8, 0, 28)
        assert s.incomplete_message() == (
            "this memory's build is incomplete (8 of 8 images, 0 of 28 pairs): resume it with "
            f"vmserv memory build {small_base} --out {mem} (with the same settings)"
        )
    assert cli.main(locate_args(mem, small_base)) == 0  # locating works, with the warning
    assert "this memory's build is incomplete (8 of 8 images" in capsys.readouterr().err
    build_memory(small_base, mem, feature_settings=FAST)
    with MemoryStore(mem) as s:
        assert s.build_state()["complete"] is True and s.incomplete_message() is None
    assert cli.main(locate_args(mem, small_base)) == 0
    assert "incomplete" not in capsys.readouterr().err


def test_plan_on_a_half_built_memory_says_so(small_base, tmp_path, monkeypatch, capsys):
    from vmserv.memory import build as build_module

    mem = tmp_path / "mem"
    real = build_module.extract_features
    calls = [0]

    def dying_extract(*args, **kwargs):  # the build dies in its second image
        calls[0] += 1
        if calls[0] == 2:
            raise _Killed
        return real(*args, **kwargs)

    monkeypatch.setattr(build_module, "extract_features", dying_extract)
    with pytest.raises(_Killed):
        build_memory(small_base, mem, feature_settings=FAST)
    images = small_base / "images"
    argv = ["plan", str(mem), "--initial", str(images / "0000.png"),
            "--desired", str(images / "0007.png"), "--out", str(tmp_path / "p")]  # fmt: skip
    assert cli.main(argv) == 2
    line = one_error_line(capsys, "plan: the desired image '0007.png' is not located")
    assert line.endswith(
        "; this memory's build is incomplete (1 of 8 images, no pair matched yet): resume it "
        f"with vmserv memory build {small_base} --out {mem} (with the same settings)"
    )


def test_a_store_without_a_build_state_is_not_called_incomplete(mem):
    with sqlite3.connect(mem / "memory.sqlite") as c:
        c.execute("DELETE FROM meta WHERE key = 'build_state'")
    c.close()
    with MemoryStore(mem) as s:
        assert s.build_state() is None and s.incomplete_message() is None


def test_damaged_feature_blobs_are_named(mem):
    with sqlite3.connect(mem / "memory.sqlite") as c:
        c.execute("UPDATE images SET descriptors = x'0102' WHERE name = '0003.png'")
    c.close()
    damaged = f"memory store {mem} is damaged: image '0003.png': its descriptors: 2 bytes, "
    with MemoryStore(mem) as s:
        n = s.image_info("0003.png")["num_points"]
        with pytest.raises(StoreError, match=f"^{damaged}{n * 128 * 4} expected for"):
            s.features("0003.png")
        with pytest.raises(StoreError, match=f"^{damaged}"):
            s.all_descriptors()


# --- every array read back is checked: shape, dtype, finiteness, index ranges ----------------


def _edit_rows(db: Path, table: str, columns: str, change, where: str = "1") -> None:
    """``change(row)`` -> {column: value} applied to the rows of ``table`` ``where``."""
    with sqlite3.connect(db) as c:
        rows = c.execute(f"SELECT rowid, {columns} FROM {table} WHERE {where}").fetchall()
        for rowid, *row in rows:
            new = change(*row)
            if new:
                sets = ", ".join(f"{k} = ?" for k in new)
                c.execute(f"UPDATE {table} SET {sets} WHERE rowid = ?", (*new.values(), rowid))
    c.close()


def _f64(a) -> bytes:
    return np.asarray(a, "<f8").tobytes()


def _points(blob: bytes, k: int, value: float) -> bytes:
    p = np.frombuffer(blob, "<f8").copy()
    p[k] = value
    return p.tobytes()


def _first_match(blob: bytes, index: int) -> bytes:
    m = np.frombuffer(blob, "<i4").copy()
    m[0] = index
    return m.tobytes()


#: name -> (table, columns, change(row) -> {column: value} or None, the message after
#: "memory store M is damaged: "); images: the row of 0002.png (the query of ``memory locate``,
#: its own best candidate), pairs: every matched pair's.
#: The truth of each damage is its own construction (a NaN written, an index past the end).
ARRAY_DAMAGES = {
    "a point NaN": (
        "images", "points", lambda p: {"points": _points(p, 1, np.nan)},
        "image '0002.png': its points: non-finite values",
    ),
    "a point outside the image": (
        "images", "points", lambda p: {"points": _points(p, 0, 1e6)},
        "image '0002.png': its point 0 (1e+06, ",
    ),
    "a descriptor inf": (
        "images", "descriptors",
        lambda d: {"descriptors": b"\x00\x00\x80\x7f" + d[4:]},  # float32 +inf first
        "image '0002.png': its descriptors: non-finite values",
    ),
    "num_points one more": (
        "images", "num_points", lambda n: {"num_points": n + 1},
        "image '0002.png': its descriptors: ",
    ),
    "descriptor_dim 64": (
        "images", "descriptor_dim", lambda d: {"descriptor_dim": 64},
        "image '0002.png': its descriptors: ",
    ),
    "num_points as text": (
        "images", "num_points", lambda n: {"num_points": "many"},
        "image '0002.png': num_points is 'many', not an integer",
    ),
    "points as text": (
        "images", "points", lambda p: {"points": "0 0"},
        "image '0002.png': its points: str, not a blob",
    ),
    "an unknown codec": (
        "images", "descriptor_codec", lambda c: {"descriptor_codec": "float16"},
        "image '0002.png': its descriptor codec is 'float16'",
    ),
    "a match past the points": (
        "pairs", "matches, num_matches",
        lambda m, n: {"matches": _first_match(m, 99_999)} if n else None,
        "its matches name point 99999 of ",
    ),
    "a negative match": (
        "pairs", "matches, num_matches",
        lambda m, n: {"matches": _first_match(m, -1)} if n else None,
        "its matches name point -1 of ",
    ),
    "matches cut short": (
        "pairs", "matches, num_matches", lambda m, n: {"matches": m[:-8]} if n else None,
        "its matches: ",
    ),
    "more matches than putative": (
        "pairs", "num_putative, num_matches",
        lambda p, n: {"num_putative": n - 1} if n else None,
        "num_matches is ",
    ),
    "num_matches fractional": (
        "pairs", "num_matches", lambda n: {"num_matches": n + 0.5} if n else None,
        "num_matches is ",
    ),
    "G NaN": (
        "pairs", "G", lambda g: {"G": _f64([np.nan] + [0.0] * 8)} if g else None,
        "its G: non-finite values",
    ),
    "G singular": (
        "pairs", "G", lambda g: {"G": _f64(np.ones(9))} if g else None,
        "its G is singular (rank 1)",
    ),
    "G of 8 values": (
        "pairs", "G", lambda g: {"G": _f64(np.ones(8))} if g else None,
        "its G: 64 bytes, 72 expected for (3, 3) float64 values",
    ),
    "an unknown model": (
        "pairs", "model, G", lambda m, g: {"model": "affine"} if g else None,
        "its model is 'affine', not homography or fundamental",
    ),
    "fundamental without F": (
        "pairs", "model, G", lambda m, g: {"model": "fundamental"} if g else None,
        "its model is fundamental with no fundamental matrix",
    ),
    "a zero F": (
        "pairs", "model, G",
        lambda m, g: {"model": "fundamental", "fundamental": _f64(np.zeros(9))} if g else None,
        "its fundamental matrix is zero",
    ),
}  # fmt: skip


@pytest.mark.parametrize("damage", list(ARRAY_DAMAGES))
def test_a_damaged_array_is_reported_as_damaged(mem, small_base, capsys, damage):
    """Each damage, through the command that reads it (``memory locate`` reads every image's
    descriptors and the candidates' points; ``plan`` the pairs along its route too): status 2,
    one line naming the store, the row and what is wrong; the store left as it was."""
    table, columns, change, message = ARRAY_DAMAGES[damage]
    where = "name = '0002.png'" if table == "images" else "1"
    _edit_rows(mem / "memory.sqlite", table, columns, change, where)
    images = small_base / "images"
    before = fingerprint(mem)
    argv = (
        locate_args(mem, small_base)
        if table == "images"
        else ["plan", str(mem), "--initial", str(images / "0000.png"), "--desired",
              str(images / "0007.png"), "--out", str(mem.parent / "p")]
    )  # fmt: skip
    assert cli.main(argv) == 2
    line = one_error_line(capsys, f"memory store {mem} is damaged: ")
    assert message in line, line
    if table == "pairs":
        assert ": the pair '0" in line, line
    assert fingerprint(mem) == before
    assert not (mem.parent / "p").exists()


@pytest.mark.parametrize(
    ("key", "value"),
    [("feature_settings", '{"detector": "dog", "octaves": 9}'), ("match_settings", '"fast"')],
)
def test_damaged_settings_are_reported_as_damaged(mem, small_base, capsys, key, value):
    """Settings JSON that is not the settings (an unknown field, not a mapping): status 2, not
    an unexpected TypeError."""
    with sqlite3.connect(mem / "memory.sqlite") as c:
        c.execute("UPDATE meta SET value = ? WHERE key = ?", (value, key))
    c.close()
    assert cli.main(locate_args(mem, small_base)) == 2
    one_error_line(capsys, f"memory store {mem} is damaged: its settings cannot be read (")


def test_the_intact_memory_plans_through_the_same_commands(mem, small_base, capsys):
    """The control of the damages above: the same commands on the undamaged copy succeed."""
    images = small_base / "images"
    assert cli.main(locate_args(mem, small_base)) == 0
    argv = ["plan", str(mem), "--initial", str(images / "0000.png"), "--desired",
            str(images / "0007.png"), "--out", str(mem.parent / "p")]  # fmt: skip
    assert cli.main(argv) == 0
    # the route crosses stored pairs (base images between the initial and desired ones)
    assert ": 0001.png (base)" in capsys.readouterr().out


def test_sqlite_errors_name_the_store(tmp_path):
    describe = store_module.describe_sqlite_error
    err = describe(tmp_path, sqlite3.OperationalError("disk I/O error"))
    assert str(err) == f"memory store {tmp_path}: SQLite error: disk I/O error"
    err = describe(tmp_path, sqlite3.DatabaseError("database disk image is malformed"))
    assert str(err).startswith(f"memory store {tmp_path} is damaged (database disk image is")
    err = describe(tmp_path, sqlite3.IntegrityError("UNIQUE constraint failed: images.name"))
    assert "damaged" not in str(err) and "UNIQUE constraint failed" in str(err)
