"""The memory store and its build: corrupt images, resume after a kill, schema versions."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from memory_fixtures import (
    FAST,
    MatchingWith,
    assert_same_memory,
    copy_dataset,
    small_dataset,
    snapshot,
)

from vmserv import cli
from vmserv.memory.build import build_memory
from vmserv.memory.matching import match_features
from vmserv.memory.store import SCHEMA_VERSION, MemoryStore, StoreVersionError
from vmserv.memory.visual_memory import VisualMemory


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return small_dataset(tmp_path_factory.mktemp("data") / "scene")[0]


@pytest.fixture(scope="module")
def clean(dataset, tmp_path_factory) -> tuple[Path, dict]:
    mem = tmp_path_factory.mktemp("clean") / "mem"
    rep = build_memory(dataset, mem, feature_settings=FAST)
    assert rep.num_images == 8 and rep.candidate_pairs == 28 and not rep.failures
    assert rep.num_edges >= 10
    return mem, snapshot(mem)


def test_store_settings(clean):
    mem, _ = clean
    with MemoryStore(mem, create=True) as s:  # a writer: WAL, synchronous NORMAL
        assert s.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert s.conn.execute("PRAGMA synchronous").fetchone()[0] == 1  # NORMAL
    assert not (mem / "memory.sqlite-wal").exists()  # at rest: one file
    with MemoryStore(mem) as s:
        assert s.conn.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
        assert s.conn.execute("SELECT version FROM schema_version").fetchone()[0] == SCHEMA_VERSION
    with VisualMemory.open(mem) as m:
        assert m.camera["px"] == 600.0 and m.camera["width"] == 640
        assert len(m.names) == 8 and m.graph.number_of_nodes() == 8
        for _, _, d in m.graph.edges(data=True):
            assert d["weight"] == pytest.approx(1.0 / d["matches"])
            assert d["matches"] >= m.match_settings.min_matches
        assert m.image(m.names[0]).shape == (480, 640)


def test_rebuild_skips_everything(clean, dataset):
    mem, snap = clean
    rep = build_memory(dataset, mem, feature_settings=FAST)
    assert rep.new_images == 0 and rep.skipped_images == 8 and rep.new_pairs == 0
    assert_same_memory(snapshot(mem), snap)


def test_unreadable_images_are_reported_and_skipped(clean, dataset, tmp_path):
    src = copy_dataset(dataset, tmp_path / "scene")
    (src / "images" / "0003b.png").write_bytes(b"\x89PNG\r\n\x1a\n this is not an image")
    good = (src / "images" / "0001.png").read_bytes()
    (src / "images" / "0005b.png").write_bytes(good[: len(good) // 3])  # truncated
    (src / "images" / "0006b.png").write_bytes(b"")
    lines: list[str] = []
    rep = build_memory(src, tmp_path / "mem", feature_settings=FAST, report=lines.append)
    bad = sorted(Path(p).name for p, _ in rep.failures)
    assert bad == ["0003b.png", "0005b.png", "0006b.png"]
    assert all(reason for _, reason in rep.failures)
    assert len(lines) == 3 and all(
        "0003b.png" in ln or "0005b" in ln or "0006b" in ln for ln in lines
    )
    with MemoryStore(tmp_path / "mem") as s:
        assert sorted(Path(p).name for p, _ in s.failures()) == bad
    assert_same_memory(snapshot(tmp_path / "mem"), clean[1])


class _Killed(Exception):
    pass


def test_resume_after_an_exception_in_the_pair_loop(clean, dataset, tmp_path):
    calls = {"n": 0}

    def dying_match(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 13:
            raise _Killed("simulated crash")
        return match_features(*args, **kwargs)

    mem = tmp_path / "mem"
    with pytest.raises(_Killed):
        build_memory(
            dataset, mem, feature_settings=FAST, batch_size=5, runner=MatchingWith(dying_match)
        )
    with MemoryStore(mem) as s:  # opens; whole batches only
        assert len(s.image_names()) == 8
        assert s.num_pairs() == 10
    with VisualMemory.open(mem) as m:
        assert m.graph.number_of_nodes() == 8
    rep = build_memory(dataset, mem, feature_settings=FAST, batch_size=5)
    assert rep.skipped_images == 8 and rep.new_pairs == 28 - 10
    assert_same_memory(snapshot(mem), clean[1])


@pytest.mark.slow
def test_resume_after_a_killed_process(clean, dataset, tmp_path):
    mem = tmp_path / "mem"
    script = textwrap.dedent(
        f"""
        import os, signal, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from memory_fixtures import FAST, MatchingWith
        from vmserv.memory.matching import match_features
        from vmserv.memory.build import build_memory
        n = [0]
        def match(*a, **k):
            n[0] += 1
            if n[0] == 20:
                os.kill(os.getpid(), signal.SIGKILL)
            return match_features(*a, **k)
        build_memory({str(dataset)!r}, {str(mem)!r}, feature_settings=FAST, batch_size=4,
                     runner=MatchingWith(match))
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == -9, proc.stderr.decode()
    with MemoryStore(mem) as s:
        assert s.num_pairs() == 16
    rep = build_memory(dataset, mem, feature_settings=FAST)
    assert rep.new_pairs == 12
    assert_same_memory(snapshot(mem), clean[1])


def test_a_store_of_a_newer_schema_is_refused(clean, tmp_path, capsys):
    mem = copy_dataset(clean[0], tmp_path / "mem")
    with sqlite3.connect(mem / "memory.sqlite") as c:
        c.execute("UPDATE schema_version SET version = ?", (SCHEMA_VERSION + 1,))
    newer = rf"schema version {SCHEMA_VERSION + 1}, newer than the version {SCHEMA_VERSION}"
    with pytest.raises(StoreVersionError, match=newer):
        MemoryStore(mem)
    with pytest.raises(StoreVersionError):
        VisualMemory.open(mem)
    assert cli.main(["memory", "locate", str(mem), str(mem / "images" / "0000.png")]) == 2
    assert "newer" in capsys.readouterr().err


def test_other_settings_are_refused_on_resume(clean, dataset):
    from vmserv.memory.features import FeatureSettings

    with pytest.raises(ValueError, match="another feature_settings"):
        build_memory(dataset, clean[0], feature_settings=FeatureSettings(max_points=100))


def test_missing_store_and_camera(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        VisualMemory.open(tmp_path / "nothing")
    (tmp_path / "imgs").mkdir()
    with pytest.raises(FileNotFoundError, match="camera"):
        build_memory(tmp_path / "imgs", tmp_path / "mem")


def test_cli_build_and_locate(dataset, tmp_path, capsys):
    mem = tmp_path / "mem"
    assert cli.main(["memory", "build", str(dataset), "--out", str(mem), "--quiet",
                     "--max-points", "300"]) == 0  # fmt: skip
    assert "8 images" in capsys.readouterr().out
    import json

    assert cli.main(["memory", "locate", str(mem), str(dataset / "images" / "0002.png"),
                     "--json"]) == 0  # fmt: skip
    res = json.loads(capsys.readouterr().out)
    assert (
        res["status"] == "located"
        and res["ranked"][0]["name"] == "0002.png"
        and res["best"] == "0002.png"
    )
    assert os.path.exists(mem / "memory.sqlite")
