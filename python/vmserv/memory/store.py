"""The memory store: one SQLite database in the memory folder (``MEM/memory.sqlite``).

Tables (schema version 2, see docs/memory.md):

- ``schema_version(version)``: one row; a store of a newer version is refused.
- ``meta(key, value)``: JSON values: ``camera``, ``feature_settings``, ``match_settings``, and
  ``build_state`` (``complete``, ``source``, images listed and done, pairs to match and done),
  written in the same transactions as the rows it counts.
- ``images(image_id, name, source_path, width, height, sha256, num_points, points, descriptors)``:
  points (n, 2) float64 pixels (u, v) and descriptors (n, d) float32 as little-endian blobs.
- ``pairs(image_a, image_b, num_putative, num_matches, matches, G, rms_error_px)``: every pair
  that was matched (an edge or not, so that a resumed build skips it), with a's name before b's;
  matches (m, 2) int32 point indices (in a, in b), G (3, 3) float64 aGb (p_a ~ aGb p_b) or NULL.
  Since version 2: ``model`` ('homography' or 'fundamental', the model that verified the pair)
  and ``fundamental`` (3, 3) float64 aFb (p_a^T aFb p_b = 0), NULL for a homography edge; a
  version-1 store reads as all homographies (read-only: a build does not resume it).
- ``failures(source_path, reason)``: images that could not be read, as last reported.

A build writes in WAL mode with ``synchronous=NORMAL`` and foreign keys on, holding the
folder's lock file; its writes happen in explicit transactions that roll back on any error, so
a killed build leaves only whole images and whole batches of pairs. At rest (a build closed)
the store is the single file ``memory.sqlite``. Readers open it read-only and never write.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import json
import sqlite3
import urllib.parse
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any, TypeVar

import numpy as np

SCHEMA_VERSION = 2
#: Older versions a reader still opens (read-only).
READABLE_SCHEMA_VERSIONS = (1, 2)
DB_NAME = "memory.sqlite"
F = TypeVar("F", bound=Callable[..., Any])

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
    model TEXT NOT NULL DEFAULT 'homography',
    fundamental BLOB,
    PRIMARY KEY (image_a, image_b)
);
CREATE INDEX IF NOT EXISTS pairs_b ON pairs(image_b);
CREATE TABLE IF NOT EXISTS failures (source_path TEXT PRIMARY KEY, reason TEXT NOT NULL);
"""


class StoreVersionError(ValueError):
    """The store was written by a newer (or unknown) schema version."""


class StoreError(ValueError):
    """The folder is not a memory store, the store is damaged, or it cannot be written."""


class StoreBusyError(StoreError):
    """Another build holds the store's write lock."""


_TABLES = ("schema_version", "meta", "images", "pairs", "failures")
LOCK_NAME = "build.lock"


def _blob(a: np.ndarray, dtype: str) -> bytes:
    return np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()


def _array(b: bytes, dtype: str, cols: int) -> np.ndarray:
    a = np.frombuffer(b, dtype=np.dtype(dtype).newbyteorder("<")).astype(dtype)
    return a.reshape(-1, cols) if cols else a


def describe_sqlite_error(folder: Path, exc: sqlite3.Error) -> StoreError:
    """The :class:`StoreError` that says what an SQLite error means for the store ``folder``."""
    text = str(exc)
    if "disk is full" in text:
        return StoreError(
            f"memory store {folder}: cannot write, the disk is full ({text}); the last "
            "transaction was rolled back: free some space and run the build again to resume"
        )
    if type(exc) is sqlite3.DatabaseError or "malformed" in text or "not a database" in text:
        return StoreError(
            f"memory store {folder} is damaged ({text}): build the memory again into a new folder"
        )
    return StoreError(f"memory store {folder}: SQLite error: {text}")


def _sqlite_errors(method: F) -> F:
    """Decorator of the store's methods: an ``sqlite3.Error`` becomes a :class:`StoreError`."""

    @functools.wraps(method)
    def wrapper(self: MemoryStore, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except sqlite3.Error as exc:
            raise describe_sqlite_error(self.folder, exc) from exc

    return wrapper  # type: ignore[return-value]


class MemoryStore:
    """An open memory store (a folder holding ``memory.sqlite`` and ``images/``).

    A store opened for reading (the default) is opened read-only (SQLite ``mode=ro``): it is
    checked (SQLite's ``quick_check``, the tables, the schema version) and never created,
    migrated or written. A store opened for writing holds the folder's lock file
    (``build.lock``, an advisory ``flock`` released when the process ends, even when killed),
    is checked in full (``integrity_check``) and is created when missing; on close it is
    checkpointed back into the single file ``memory.sqlite``.

    Parameters
    ----------
    folder : str or Path
        The memory folder.
    create : bool
        Open for writing, creating the folder and an empty store when missing; otherwise the
        store is opened read-only and a missing store raises ``FileNotFoundError``.

    Raises
    ------
    FileNotFoundError
        No store in the folder (reading).
    StoreError
        The store is damaged, empty, or cannot be created; ``StoreBusyError`` when another
        build holds the lock.
    StoreVersionError
        The store's schema version is not the one this vmserv reads.
    """

    def __init__(self, folder: str | Path, create: bool = False) -> None:
        self.folder = Path(folder)
        self.db_path = self.folder / DB_NAME
        self.writable = bool(create)
        self._lock: IO[bytes] | None = None
        self.conn: sqlite3.Connection | None = None
        self.schema_version = SCHEMA_VERSION
        try:
            if self.writable:
                self._open_for_writing()
            else:
                self._open_read_only()
        except sqlite3.Error as exc:
            self.close()
            raise describe_sqlite_error(self.folder, exc) from exc
        except BaseException:
            self.close()
            raise

    def _open_read_only(self) -> None:
        if not self.db_path.exists():
            if self.folder.is_dir():
                raise FileNotFoundError(f"not a memory store (no {DB_NAME}): {self.folder}")
            raise FileNotFoundError(f"memory store not found: {self.folder}")
        if not self.db_path.is_file():
            raise StoreError(f"memory store {self.folder}: {DB_NAME} is not a file")
        if self.db_path.stat().st_size == 0:
            raise StoreError(
                f"memory store {self.folder} is empty (a 0-byte {DB_NAME}): build it with "
                "vmserv memory build"
            )
        uri = f"file:{urllib.parse.quote(str(self.db_path.resolve()))}?mode=ro"
        self.conn = sqlite3.connect(uri, uri=True, isolation_level=None)
        self._check(full=False)

    def _open_for_writing(self) -> None:
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self.image_dir.mkdir(exist_ok=True)
            self._lock = open(self.folder / LOCK_NAME, "ab")  # noqa: SIM115 - held while open
        except OSError as exc:
            raise StoreError(
                f"cannot create the memory store {self.folder}: "
                f"{exc.strerror or exc} ({exc.filename or self.folder})"
            ) from None
        try:
            fcntl.flock(self._lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StoreBusyError(
                f"another build is writing {self.folder}: wait for it to end (its lock is "
                f"{self.folder / LOCK_NAME})"
            ) from None
        if self.db_path.exists() and not self.db_path.is_file():
            raise StoreError(f"memory store {self.folder}: {DB_NAME} is not a file")
        self.conn = sqlite3.connect(str(self.db_path), isolation_level=None)
        tables = self._check(full=True)
        c = self.conn
        c.execute("PRAGMA foreign_keys = ON")
        c.execute("PRAGMA journal_mode = WAL")
        c.execute("PRAGMA synchronous = NORMAL")
        if not tables:  # a new (or 0-byte) file: the schema
            with self.transaction():
                for stmt in _SCHEMA.strip().split(";"):
                    if stmt.strip():
                        c.execute(stmt)
                c.execute("INSERT INTO schema_version(version) VALUES (?)", (SCHEMA_VERSION,))

    def _check(self, full: bool) -> set[str]:
        """Check the open database: SQLite's own check (quick or full), the tables, the schema
        version; return the tables found (none for a new file)."""
        c = self.conn
        try:
            rows = c.execute("PRAGMA integrity_check(3)" if full else "PRAGMA quick_check(3)")
            problems = [r[0] for r in rows if r[0] != "ok"]
        except sqlite3.DatabaseError as exc:
            raise StoreError(
                f"memory store {self.folder} is damaged: {DB_NAME} is not a readable SQLite "
                f"database ({exc}): build the memory again into a new folder"
            ) from None
        if problems:
            raise StoreError(
                f"memory store {self.folder} is damaged (SQLite reports: {'; '.join(problems)})"
                ": build the memory again into a new folder"
            )
        tables = {r[0] for r in c.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not tables and self.writable:
            return tables
        missing = [t for t in _TABLES if t not in tables]
        if missing:
            what = "holds no memory" if not tables & set(_TABLES) else "is damaged"
            raise StoreError(
                f"memory store {self.folder} {what}: table(s) {', '.join(missing)} missing "
                f"from {DB_NAME}; build the memory again into a new folder"
            )
        versions = [r[0] for r in c.execute("SELECT version FROM schema_version")]
        if len(versions) != 1:
            raise StoreError(
                f"memory store {self.folder}: expected one schema version, found {len(versions)}"
            )
        version = versions[0]
        if isinstance(version, bool) or not isinstance(version, int):
            raise StoreVersionError(
                f"memory store {self.folder}: the schema version {version!r} is not a number"
            )
        if version > SCHEMA_VERSION:
            raise StoreVersionError(
                f"memory store {self.folder} has schema version {version}, newer than the "
                f"version {SCHEMA_VERSION} this vmserv reads: upgrade vmserv or rebuild the memory"
            )
        if version not in READABLE_SCHEMA_VERSIONS:
            raise StoreVersionError(
                f"memory store {self.folder} has unknown schema version {version}"
            )
        if version < SCHEMA_VERSION and self.writable:
            raise StoreVersionError(
                f"memory store {self.folder} has schema version {version}: this vmserv reads it "
                f"but writes version {SCHEMA_VERSION} only; build the memory again into a new "
                "folder"
            )
        self.schema_version = version
        return tables

    @property
    def image_dir(self) -> Path:
        return self.folder / "images"

    def close(self) -> None:
        """Close the store; a writer folds its write-ahead log back into ``memory.sqlite`` and
        releases the lock."""
        if self.conn is not None:
            try:
                if self.writable:
                    self.conn.execute("PRAGMA journal_mode = DELETE")
            except sqlite3.Error:
                pass  # the log stays beside the store; the next writer replays it
            self.conn.close()
            self.conn = None
        if self._lock is not None:
            self._lock.close()  # releases the flock
            self._lock = None

    def __enter__(self) -> MemoryStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """``with store.transaction():`` commits on success, rolls back on any exception (an
        ``sqlite3.Error`` becomes a :class:`StoreError`)."""
        if not self.writable:
            raise StoreError(f"memory store {self.folder} is open read-only")
        try:
            self.conn.execute("BEGIN IMMEDIATE")
        except sqlite3.Error as exc:
            raise describe_sqlite_error(self.folder, exc) from exc
        try:
            yield self.conn
        except BaseException as exc:
            with contextlib.suppress(sqlite3.Error):
                self.conn.execute("ROLLBACK")
            if isinstance(exc, sqlite3.Error):
                raise describe_sqlite_error(self.folder, exc) from exc
            raise
        try:
            self.conn.execute("COMMIT")
        except sqlite3.Error as exc:
            with contextlib.suppress(sqlite3.Error):
                self.conn.execute("ROLLBACK")
            raise describe_sqlite_error(self.folder, exc) from exc

    # --- meta ------------------------------------------------------------------------------

    @_sqlite_errors
    def get_meta(self, key: str) -> object | None:
        row = self.conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        if row is None:
            return None
        try:
            return json.loads(row[0])
        except (TypeError, json.JSONDecodeError):
            raise StoreError(
                f"memory store {self.folder} is damaged: its {key!r} entry is not JSON"
            ) from None

    @_sqlite_errors
    def set_meta(self, key: str, value: object) -> None:
        self.conn.execute(
            "INSERT OR REPLACE INTO meta(key, value) VALUES (?, ?)", (key, json.dumps(value))
        )

    def set_build_state(self, **state: Any) -> None:
        """Record how far the build went (inside a transaction): ``complete``, ``source``,
        ``images_listed``, ``images_done``, ``pairs_total`` (None until known), ``pairs_done``."""
        self.set_meta("build_state", state)

    def build_state(self) -> dict | None:
        """The recorded build state (None for a store written before it was recorded)."""
        state = self.get_meta("build_state")
        return state if isinstance(state, dict) else None

    def incomplete_message(self) -> str | None:
        """ "this memory's build is incomplete (...): resume it with ..." or None when complete
        (or when the store records no build state)."""
        st = self.build_state()
        if st is None or st.get("complete", True):
            return None
        pairs = st.get("pairs_total")
        pairs_text = (
            f"{st.get('pairs_done', 0)} of {pairs} pairs"
            if pairs is not None
            else "no pair matched yet"
        )
        return (
            f"this memory's build is incomplete ({st.get('images_done', 0)} of "
            f"{st.get('images_listed', '?')} images, {pairs_text}): resume it with "
            f"vmserv memory build {st.get('source', 'SOURCE')} --out {self.folder} "
            "(with the same settings)"
        )

    # --- images ----------------------------------------------------------------------------

    @_sqlite_errors
    def image_rows(self) -> dict[str, tuple[int, str]]:
        """``{name: (image_id, sha256)}`` of the stored images."""
        rows = self.conn.execute("SELECT name, image_id, sha256 FROM images")
        return {n: (i, h) for n, i, h in rows}

    @_sqlite_errors
    def image_names(self) -> list[str]:
        return [r[0] for r in self.conn.execute("SELECT name FROM images ORDER BY name")]

    @_sqlite_errors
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

    @_sqlite_errors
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

    @_sqlite_errors
    def delete_image(self, name: str) -> None:
        """Remove an image and its pairs (call inside a transaction)."""
        self.conn.execute("DELETE FROM images WHERE name = ?", (name,))

    @_sqlite_errors
    def features(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(points (n, 2) float64 pixels (u, v), descriptors (n, d) float32) of an image."""
        row = self.conn.execute(
            "SELECT points, descriptors, descriptor_dim FROM images WHERE name = ?", (name,)
        ).fetchone()
        if row is None:
            raise KeyError(f"memory: no image named {name!r}")
        try:
            return _array(row[0], "float64", 2), _array(row[1], "float32", row[2])
        except (TypeError, ValueError):
            raise StoreError(
                f"memory store {self.folder} is damaged: the features of {name!r} do not "
                "have the stored size"
            ) from None

    @_sqlite_errors
    def all_descriptors(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """(names, descriptors (N, d) float32, owner (N,) int32 index into names)."""
        names, blocks, owners = [], [], []
        rows = self.conn.execute(
            "SELECT name, descriptors, descriptor_dim FROM images ORDER BY name"
        )
        for k, (name, blob, dim) in enumerate(rows):
            try:
                d = _array(blob, "float32", dim)
            except (TypeError, ValueError):
                raise StoreError(
                    f"memory store {self.folder} is damaged: the descriptors of {name!r} do "
                    "not have the stored size"
                ) from None
            names.append(name)
            blocks.append(d)
            owners.append(np.full(len(d), k, np.int32))
        if not blocks:
            return names, np.zeros((0, 1), np.float32), np.zeros(0, np.int32)
        return names, np.concatenate(blocks), np.concatenate(owners)

    # --- pairs -----------------------------------------------------------------------------

    @_sqlite_errors
    def done_pairs(self) -> set[tuple[str, str]]:
        rows = self.conn.execute(
            "SELECT a.name, b.name FROM pairs p JOIN images a ON a.image_id = p.image_a "
            "JOIN images b ON b.image_id = p.image_b"
        )
        return {(a, b) for a, b in rows}

    @_sqlite_errors
    def put_pair(
        self,
        ids: tuple[int, int],
        num_putative: int,
        matches: np.ndarray,
        G: np.ndarray | None,
        rms_error_px: float,
        model: str = "homography",
        fundamental: np.ndarray | None = None,
    ) -> None:
        """Insert a matched pair (ids of a and b, a's name first; inside a transaction), with
        the model that verified it and, for a fundamental edge, aFb."""
        if model not in ("homography", "fundamental"):
            raise ValueError(f"memory store: a pair's model must be homography or fundamental, "
                             f"got {model!r}")  # fmt: skip
        self.conn.execute(
            "INSERT OR REPLACE INTO pairs(image_a, image_b, num_putative, num_matches, matches, "
            "G, rms_error_px, model, fundamental) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                int(ids[0]),
                int(ids[1]),
                int(num_putative),
                len(matches),
                _blob(matches, "int32"),
                None if G is None else _blob(G, "float64"),
                None if not np.isfinite(rms_error_px) else float(rms_error_px),
                model,
                None if fundamental is None else _blob(fundamental, "float64"),
            ),
        )

    @_sqlite_errors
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

    @_sqlite_errors
    def pair_model(self, name_a: str, name_b: str) -> tuple[str, np.ndarray | None] | None:
        """(model, aFb or None) of a matched pair, oriented a to b (a version-1 store:
        ("homography", None)); None when the pair was not matched."""
        flip = name_a > name_b
        a, b = (name_b, name_a) if flip else (name_a, name_b)
        cols = "p.model, p.fundamental" if self.schema_version >= 2 else "'homography', NULL"
        row = self.conn.execute(
            f"SELECT {cols} FROM pairs p "
            "JOIN images a ON a.image_id = p.image_a JOIN images b ON b.image_id = p.image_b "
            "WHERE a.name = ? AND b.name = ?",
            (a, b),
        ).fetchone()
        if row is None:
            return None
        F = None if row[1] is None else _array(row[1], "float64", 3)
        return str(row[0]), (None if F is None else (F.T.copy() if flip else F))

    @_sqlite_errors
    def edges(self, min_matches: int) -> dict[tuple[str, str], int]:
        """``{(name_a, name_b): num_matches}`` of the pairs with a model and enough matches."""
        rows = self.conn.execute(
            "SELECT a.name, b.name, p.num_matches FROM pairs p "
            "JOIN images a ON a.image_id = p.image_a JOIN images b ON b.image_id = p.image_b "
            "WHERE p.G IS NOT NULL AND p.num_matches >= ?",
            (int(min_matches),),
        )
        return {(a, b): int(m) for a, b, m in rows}

    @_sqlite_errors
    def num_pairs(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM pairs").fetchone()[0])

    # --- failures --------------------------------------------------------------------------

    @_sqlite_errors
    def set_failures(self, failures: list[tuple[str, str]]) -> None:
        """Replace the failure list (inside a transaction)."""
        self.conn.execute("DELETE FROM failures")
        self.conn.executemany("INSERT OR REPLACE INTO failures VALUES (?, ?)", failures)

    @_sqlite_errors
    def failures(self) -> list[tuple[str, str]]:
        return list(self.conn.execute("SELECT source_path, reason FROM failures ORDER BY 1"))


def copy_path(image_dir: Path, name: str) -> Path:
    """Where the memory keeps its grey PNG copy of the base image ``name``."""
    return image_dir / (name if name.lower().endswith(".png") else name + ".png")
