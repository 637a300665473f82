"""The memory store: one SQLite database in the memory folder (``MEM/memory.sqlite``).

Tables (schema version 1, see docs/memory.md):

- ``schema_version(version)``: one row; a store of a newer version is refused.
- ``meta(key, value)``: JSON values: ``camera``, ``feature_settings``, ``match_settings``.
- ``images(image_id, name, source_path, width, height, sha256, num_points, points, descriptors)``:
  points (n, 2) float64 pixels (u, v) and descriptors (n, d) float32 as little-endian blobs.
- ``pairs(image_a, image_b, num_putative, num_matches, matches, G, rms_error_px)``: every pair
  that was matched (an edge or not, so that a resumed build skips it), with a's name before b's;
  matches (m, 2) int32 point indices (in a, in b), G (3, 3) float64 aGb (p_a ~ aGb p_b) or NULL.
- ``failures(source_path, reason)``: images that could not be read, as last reported.

The database runs in WAL mode with ``synchronous=NORMAL`` and foreign keys on. Writes happen in
explicit transactions that roll back on any error, so a killed build leaves only whole images
and whole batches of pairs.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
from collections.abc import Iterator
from pathlib import Path

import numpy as np

SCHEMA_VERSION = 1
DB_NAME = "memory.sqlite"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS images (
    image_id INTEGER PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,
    source_path TEXT NOT NULL,
    width INTEGER NOT NULL,
    height INTEGER NOT NULL,
    sha256 TEXT NOT NULL,
    num_points INTEGER NOT NULL,
    descriptor_dim INTEGER NOT NULL,
    points BLOB NOT NULL,
    descriptors BLOB NOT NULL
);
CREATE TABLE IF NOT EXISTS pairs (
    image_a INTEGER NOT NULL REFERENCES images(image_id) ON DELETE CASCADE,
    image_b INTEGER NOT NULL REFERENCES images(image_id) ON DELETE CASCADE,
    num_putative INTEGER NOT NULL,
    num_matches INTEGER NOT NULL,
    matches BLOB NOT NULL,
    G BLOB,
    rms_error_px REAL,
    PRIMARY KEY (image_a, image_b)
);
CREATE INDEX IF NOT EXISTS pairs_b ON pairs(image_b);
CREATE TABLE IF NOT EXISTS failures (source_path TEXT PRIMARY KEY, reason TEXT NOT NULL);
"""


class StoreVersionError(ValueError):
    """The store was written by a newer (or unknown) schema version."""


class StoreError(ValueError):
    """The folder is not a memory store, or the store is inconsistent."""


def _blob(a: np.ndarray, dtype: str) -> bytes:
    return np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()


def _array(b: bytes, dtype: str, cols: int) -> np.ndarray:
    a = np.frombuffer(b, dtype=np.dtype(dtype).newbyteorder("<")).astype(dtype)
    return a.reshape(-1, cols) if cols else a


class MemoryStore:
    """An open memory store (a folder holding ``memory.sqlite`` and ``images/``).

    Parameters
    ----------
    folder : str or Path
        The memory folder.
    create : bool
        Create the folder and an empty store when missing; otherwise a missing store raises
        ``FileNotFoundError``.
    """

    def __init__(self, folder: str | Path, create: bool = False) -> None:
        self.folder = Path(folder)
        self.db_path = self.folder / DB_NAME
        if not self.db_path.exists():
            if not create:
                if self.folder.exists():
                    raise FileNotFoundError(f"not a memory store (no {DB_NAME}): {self.folder}")
                raise FileNotFoundError(f"memory store not found: {self.folder}")
            self.folder.mkdir(parents=True, exist_ok=True)
        if create:
            self.image_dir.mkdir(exist_ok=True)
        self.conn = sqlite3.connect(str(self.db_path), isolation_level=None)
        try:
            self._init()
        except Exception:
            self.conn.close()
            raise

    @property
    def image_dir(self) -> Path:
        return self.folder / "images"

    def _init(self) -> None:
        c = self.conn
        c.execute("PRAGMA foreign_keys = ON")
        c.execute("PRAGMA journal_mode = WAL")
        c.execute("PRAGMA synchronous = NORMAL")
        has_version = c.execute(
            "SELECT name FROM sqlite_master WHERE type='table' AND name='schema_version'"
        ).fetchone()
        if has_version:
            row = c.execute("SELECT MAX(version) FROM schema_version").fetchone()
            version = row[0] if row else None
            if version is None:
                raise StoreError(f"memory store {self.folder}: the schema version is missing")
            if version > SCHEMA_VERSION:
                raise StoreVersionError(
                    f"memory store {self.folder} has schema version {version}, newer than the "
                    f"version {SCHEMA_VERSION} this vmserv reads: upgrade vmserv or rebuild the "
                    "memory"
                )
            if version < SCHEMA_VERSION:  # no older versions exist yet
                raise StoreVersionError(
                    f"memory store {self.folder} has unknown schema version {version}"
                )
        with self.transaction():
            for stmt in _SCHEMA.strip().split(";"):
                if stmt.strip():
                    c.execute(stmt)
            if not has_version:
                c.execute("INSERT INTO schema_version(version) VALUES (?)", (SCHEMA_VERSION,))

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> MemoryStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """``with store.transaction():`` commits on success, rolls back on any exception."""
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield self.conn
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")

    # --- meta ------------------------------------------------------------------------------

    def get_meta(self, key: str) -> object | None:
        row = self.conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return json.loads(row[0]) if row else None

    def set_meta(self, key: str, value: object) -> None:
        self.conn.execute(
            "INSERT OR REPLACE INTO meta(key, value) VALUES (?, ?)", (key, json.dumps(value))
        )

    # --- images ----------------------------------------------------------------------------

    def image_rows(self) -> dict[str, tuple[int, str]]:
        """``{name: (image_id, sha256)}`` of the stored images."""
        rows = self.conn.execute("SELECT name, image_id, sha256 FROM images")
        return {n: (i, h) for n, i, h in rows}

    def image_names(self) -> list[str]:
        return [r[0] for r in self.conn.execute("SELECT name FROM images ORDER BY name")]

    def image_info(self, name: str) -> dict:
        row = self.conn.execute(
            "SELECT image_id, source_path, width, height, sha256, num_points FROM images "
            "WHERE name = ?",
            (name,),
        ).fetchone()
        if row is None:
            raise KeyError(f"memory: no image named {name!r}")
        keys = ("image_id", "source_path", "width", "height", "sha256", "num_points")
        return dict(zip(keys, row))

    def put_image(
        self,
        name: str,
        source_path: str,
        size: tuple[int, int],
        sha256: str,
        points: np.ndarray,
        descriptors: np.ndarray,
    ) -> int:
        """Insert an image's row (call inside a transaction). size = (width, height)."""
        cur = self.conn.execute(
            "INSERT INTO images(name, source_path, width, height, sha256, num_points, "
            "descriptor_dim, points, descriptors) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                name,
                source_path,
                int(size[0]),
                int(size[1]),
                sha256,
                len(points),
                int(descriptors.shape[1]),
                _blob(points, "float64"),
                _blob(descriptors, "float32"),
            ),
        )
        return int(cur.lastrowid)

    def delete_image(self, name: str) -> None:
        """Remove an image and its pairs (call inside a transaction)."""
        self.conn.execute("DELETE FROM images WHERE name = ?", (name,))

    def features(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(points (n, 2) float64 pixels (u, v), descriptors (n, d) float32) of an image."""
        row = self.conn.execute(
            "SELECT points, descriptors, descriptor_dim FROM images WHERE name = ?", (name,)
        ).fetchone()
        if row is None:
            raise KeyError(f"memory: no image named {name!r}")
        return _array(row[0], "float64", 2), _array(row[1], "float32", row[2])

    def all_descriptors(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """(names, descriptors (N, d) float32, owner (N,) int32 index into names)."""
        names, blocks, owners = [], [], []
        rows = self.conn.execute(
            "SELECT name, descriptors, descriptor_dim FROM images ORDER BY name"
        )
        for k, (name, blob, dim) in enumerate(rows):
            d = _array(blob, "float32", dim)
            names.append(name)
            blocks.append(d)
            owners.append(np.full(len(d), k, np.int32))
        if not blocks:
            return names, np.zeros((0, 1), np.float32), np.zeros(0, np.int32)
        return names, np.concatenate(blocks), np.concatenate(owners)

    # --- pairs -----------------------------------------------------------------------------

    def done_pairs(self) -> set[tuple[str, str]]:
        rows = self.conn.execute(
            "SELECT a.name, b.name FROM pairs p JOIN images a ON a.image_id = p.image_a "
            "JOIN images b ON b.image_id = p.image_b"
        )
        return {(a, b) for a, b in rows}

    def put_pair(
        self,
        ids: tuple[int, int],
        num_putative: int,
        matches: np.ndarray,
        G: np.ndarray | None,
        rms_error_px: float,
    ) -> None:
        """Insert a matched pair (ids of a and b, a's name first; inside a transaction)."""
        self.conn.execute(
            "INSERT OR REPLACE INTO pairs(image_a, image_b, num_putative, num_matches, matches, "
            "G, rms_error_px) VALUES (?, ?, ?, ?, ?, ?, ?)",
            (
                int(ids[0]),
                int(ids[1]),
                int(num_putative),
                len(matches),
                _blob(matches, "int32"),
                None if G is None else _blob(G, "float64"),
                None if not np.isfinite(rms_error_px) else float(rms_error_px),
            ),
        )

    def pair(self, name_a: str, name_b: str) -> tuple[int, np.ndarray, np.ndarray | None] | None:
        """(num_putative, matches (m, 2) int64 (in a, in b), aGb or None), or None when the pair
        was not matched. Either order of the names is accepted; the result is oriented a to b."""
        flip = name_a > name_b
        a, b = (name_b, name_a) if flip else (name_a, name_b)
        row = self.conn.execute(
            "SELECT p.num_putative, p.matches, p.G FROM pairs p "
            "JOIN images a ON a.image_id = p.image_a JOIN images b ON b.image_id = p.image_b "
            "WHERE a.name = ? AND b.name = ?",
            (a, b),
        ).fetchone()
        if row is None:
            return None
        matches = _array(row[1], "int32", 2).astype(np.int64)
        G = None if row[2] is None else _array(row[2], "float64", 3)
        if flip:
            matches = matches[:, ::-1].copy()
            G = None if G is None else np.linalg.inv(G)
            G = None if G is None else G / np.linalg.norm(G)
        return int(row[0]), matches, G

    def edges(self, min_matches: int) -> dict[tuple[str, str], int]:
        """``{(name_a, name_b): num_matches}`` of the pairs with a model and enough matches."""
        rows = self.conn.execute(
            "SELECT a.name, b.name, p.num_matches FROM pairs p "
            "JOIN images a ON a.image_id = p.image_a JOIN images b ON b.image_id = p.image_b "
            "WHERE p.G IS NOT NULL AND p.num_matches >= ?",
            (int(min_matches),),
        )
        return {(a, b): int(m) for a, b, m in rows}

    def num_pairs(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM pairs").fetchone()[0])

    # --- failures --------------------------------------------------------------------------

    def set_failures(self, failures: list[tuple[str, str]]) -> None:
        """Replace the failure list (inside a transaction)."""
        self.conn.execute("DELETE FROM failures")
        self.conn.executemany("INSERT OR REPLACE INTO failures VALUES (?, ?)", failures)

    def failures(self) -> list[tuple[str, str]]:
        return list(self.conn.execute("SELECT source_path, reason FROM failures ORDER BY 1"))


def copy_path(image_dir: Path, name: str) -> Path:
    """Where the memory keeps its grey PNG copy of the base image ``name``."""
    return image_dir / (name if name.lower().endswith(".png") else name + ".png")
