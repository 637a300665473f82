"""Schema versions: a version-1 store is read as it is, migrated in place by a build, and a store
of an unknown version is refused."""

from __future__ import annotations

import hashlib
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from memory_fixtures import FAST, assert_same_memory, snapshot

from vmserv import cli
from vmserv.memory.build import build_memory
from vmserv.memory.store import SCHEMA_VERSION, MemoryStore, StoreVersionError
from vmserv.memory.visual_memory import VisualMemory

#: The version-1 layout, as vmserv 0.1 wrote it (docs/memory.md of that version).
V1_SCHEMA = """
CREATE TABLE schema_version (version INTEGER NOT NULL);
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE images (
    image_id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE, source_path TEXT NOT NULL,
    width INTEGER NOT NULL, height INTEGER NOT NULL, sha256 TEXT NOT NULL,
    num_points INTEGER NOT NULL, descriptor_dim INTEGER NOT NULL, points BLOB NOT NULL,
    descriptors BLOB NOT NULL);
CREATE TABLE pairs (
    image_a INTEGER NOT NULL REFERENCES images(image_id) ON DELETE CASCADE,
    image_b INTEGER NOT NULL REFERENCES images(image_id) ON DELETE CASCADE,
    num_putative INTEGER NOT NULL, num_matches INTEGER NOT NULL, matches BLOB NOT NULL,
    G BLOB, rms_error_px REAL, PRIMARY KEY (image_a, image_b));
CREATE INDEX pairs_b ON pairs(image_b);
CREATE TABLE failures (source_path TEXT PRIMARY KEY, reason TEXT NOT NULL);
"""


def write_v1(src: Path, dst: Path) -> Path:
    """A version-1 store holding the rows of the (float32) version-2 store ``src``."""
    dst.mkdir(parents=True)
    (dst / "images").symlink_to((src / "images").resolve())
    with sqlite3.connect(src / "memory.sqlite") as a, sqlite3.connect(dst / "memory.sqlite") as b:
        b.executescript(V1_SCHEMA)
        b.execute("INSERT INTO schema_version VALUES (1)")
        b.executemany(
            "INSERT INTO meta VALUES (?, ?)",
            a.execute("SELECT key, value FROM meta WHERE key != 'descriptor_codec'"),
        )
        b.executemany(
            "INSERT INTO images VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            a.execute(
                "SELECT image_id, name, source_path, width, height, sha256, num_points, "
                "descriptor_dim, points, descriptors FROM images"
            ),
        )
        b.executemany("INSERT INTO pairs VALUES (?, ?, ?, ?, ?, ?, ?)", a.execute(
            "SELECT image_a, image_b, num_putative, num_matches, matches, G, rms_error_px "
            "FROM pairs"))  # fmt: skip
    a.close()
    b.close()
    return dst


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def v2(small_base, tmp_path_factory) -> tuple[Path, dict]:
    mem = tmp_path_factory.mktemp("v2") / "mem"
    build_memory(small_base, mem, feature_settings=FAST)
    return mem, snapshot(mem)


def test_a_version_1_store_is_read_as_it_is(v2, tmp_path):
    mem = write_v1(v2[0], tmp_path / "v1")
    before = digest(mem / "memory.sqlite")
    with MemoryStore(mem) as s:
        assert s.version == 1 and s.get_index("vocabulary_tree") is None
        assert s.codecs() == {"float32": 8}
        # its edges are homographies, read through the current schema's columns
        assert s.num_fundamental_edges(0) == 0 and s.fundamental_images(0) == set()
        (a, b), _ = next(iter(s.edges(0).items()))
        assert s.pair_model(a, b) == ("homography", None)
        sizes = s.size_bytes()
    with MemoryStore(v2[0]) as ref:
        assert ref.num_fundamental_edges(0) == 0
        ref_sizes = ref.size_bytes()
    assert sizes["index"] == 0
    for part in ("descriptors", "points", "matches"):
        assert sizes[part] == ref_sizes[part] > 0
    assert_same_memory(snapshot(mem), v2[1])  # features, pairs, matches, G
    with VisualMemory.open(mem) as m, VisualMemory.open(v2[0]) as ref:
        img = m.image(m.names[3])
        a, b = m.locate(img), ref.locate(img)
        assert a.best() == b.best() == m.names[3]
        assert [v.name for v in a.ranked] == [v.name for v in b.ranked]
    assert digest(mem / "memory.sqlite") == before  # reading never writes


def test_a_build_migrates_a_version_1_store_in_place(v2, small_base, tmp_path):
    mem = write_v1(v2[0], tmp_path / "v1")
    rep = build_memory(small_base, mem, feature_settings=FAST)  # resumes: nothing to do
    assert rep.new_images == 0 and rep.new_pairs == 0 and rep.skipped_images == 8
    with sqlite3.connect(mem / "memory.sqlite") as c:
        assert c.execute("SELECT version FROM schema_version").fetchall() == [(SCHEMA_VERSION,)]
        pair_cols = [r[1] for r in c.execute("PRAGMA table_info(pairs)")]
        assert {"model", "fundamental"} <= set(pair_cols)
        models = set(c.execute("SELECT model, fundamental IS NULL FROM pairs"))
        assert models == {("homography", 1)}
        assert set(c.execute("SELECT descriptor_codec FROM images")) == {("float32",)}
        assert c.execute("SELECT value FROM meta WHERE key = 'descriptor_codec'").fetchone()
    c.close()
    assert_same_memory(snapshot(mem), v2[1])
    with MemoryStore(mem) as s:
        assert s.version == SCHEMA_VERSION
    # the migrated store takes new pairs with the version-2 columns' defaults
    rep = build_memory(small_base, mem, feature_settings=FAST, descriptor_codec="float32")
    assert rep.new_pairs == 0


def test_a_version_1_store_keeps_its_codec(v2, small_base, tmp_path):
    mem = write_v1(v2[0], tmp_path / "v1")
    with pytest.raises(ValueError, match=r"another descriptor_codec \(float32\)"):
        build_memory(small_base, mem, feature_settings=FAST, descriptor_codec="uint8")
    with MemoryStore(mem) as s:  # refused: its images are untouched
        assert s.codecs() == {"float32": 8} and len(s.image_names()) == 8


@pytest.mark.parametrize("version", [0, -3])
def test_an_unknown_version_is_refused(v2, tmp_path, version, capsys):
    mem = write_v1(v2[0], tmp_path / "v1")
    with sqlite3.connect(mem / "memory.sqlite") as c:
        c.execute("UPDATE schema_version SET version = ?", (version,))
    c.close()
    with pytest.raises(StoreVersionError, match=f"unknown schema version {version}"):
        MemoryStore(mem)
    with pytest.raises(StoreVersionError, match=f"unknown schema version {version}"):
        MemoryStore(mem, create=True)
    assert cli.main(["memory", "locate", str(mem), str(mem / "images" / "0000.png")]) == 2
    assert f"unknown schema version {version}" in capsys.readouterr().err


def test_the_codec_columns_round_trip(v2, tmp_path):
    from vmserv.memory.store import decode_descriptors, encode_descriptors

    with MemoryStore(v2[0]) as s:
        _, d = s.features(s.image_names()[0])
    blob, params = encode_descriptors(d, "uint8")
    back = decode_descriptors(blob, params, "uint8", d.shape[1])
    step = (d.max(1) - d.min(1)) / 255
    assert np.all(np.abs(back - d) <= step[:, None] / 2 + 1e-7)
    assert len(blob) == d.size and len(params) == 8 * len(d)
    with pytest.raises(ValueError, match="descriptor codec: expected one of"):
        encode_descriptors(d, "float16")
    with pytest.raises(ValueError, match="not all finite"):
        encode_descriptors(np.full((2, 4), np.nan, np.float32), "uint8")
