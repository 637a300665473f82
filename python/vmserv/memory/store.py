"""The memory store: one SQLite database in the memory folder (``MEM/memory.sqlite``).

Tables (schema version 2, see docs/memory.md):

- ``schema_version(version)``: one row; a store of a newer version is refused. A store of
  version 1 is read as it is (its descriptors are float32, its edges homographies) and migrated
  in place to version 2 when a build opens it for writing.
- ``meta(key, value)``: JSON values: ``camera``, ``feature_settings``, ``match_settings``, and
  ``build_state`` (``complete``, ``source``, images listed and done, pairs to match and done),
  written in the same transactions as the rows it counts.
- ``images(image_id, name, source_path, width, height, sha256, num_points, descriptor_dim,
  points, descriptors, descriptor_codec, descriptor_params)``: points (n, 2) pixels (u, v) and
  descriptors (n, d) as little-endian blobs, in one of the codecs of :data:`CODECS`:
  ``float32`` (points float64, descriptors float32, as version 1) or ``uint8`` (points float32,
  each descriptor row quantized to 256 levels between its own minimum and maximum, the (n, 2)
  float32 (offset, step) of the rows in ``descriptor_params``).
- ``pairs(image_a, image_b, num_putative, num_matches, matches, G, rms_error_px, model,
  fundamental)``: every pair that was matched (an edge or not, so that a resumed build skips
  it), with a's name before b's; matches (m, 2) int32 point indices (in a, in b), G (3, 3)
  float64 aGb (p_a ~ aGb p_b) or NULL; ``model`` the pair's two-view model (``homography``, the
  default) and ``fundamental`` its (3, 3) float64 fundamental matrix (NULL for a homography).
- ``failures(source_path, reason)``: images that could not be read, as last reported.
- ``retrieval_index(name, fingerprint, data)``: a saved retrieval index (``data``, bytes of
  ``vmserv.memory.image_index``) and the fingerprint of the images it was made from.

Every row read back is checked before it is used (:class:`StoreError` "memory store M is
damaged: ..." otherwise): an image's sizes and codec, its points ((n, 2), finite, within a pixel
of the image) and descriptors ((n, d) of the stored dimension, finite; the uint8 codec's
offsets finite and steps positive), n the stored ``num_points``; a pair's counts (integers,
0 <= matches <= putative), its matches ((m, 2), m the stored ``num_matches``, each index a
point of its image), G and aFb ((3, 3), finite, G of rank 3, aFb not zero), its model one of
the two, with aFb exactly when it is ``fundamental``.

A build writes in WAL mode with ``synchronous=NORMAL`` and foreign keys on, holding the
folder's lock file; its writes happen in explicit transactions that roll back on any error, so
a killed build leaves only whole images and whole batches of pairs. At rest (a build closed)
the store is the single file ``memory.sqlite``. Readers open it read-only and never write.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import json
import sqlite3
import urllib.parse
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any, TypeVar

import numpy as np

SCHEMA_VERSION = 2
#: Descriptor codecs of the images table (see the module description).
CODECS = ("float32", "uint8")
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
    descriptors BLOB NOT NULL,
    descriptor_codec TEXT NOT NULL DEFAULT 'float32',
    descriptor_params BLOB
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
CREATE TABLE IF NOT EXISTS retrieval_index (
    name TEXT PRIMARY KEY,
    fingerprint TEXT NOT NULL,
    data BLOB NOT NULL
);
"""

#: Version 1 to 2, in one transaction: the codec columns (v1 descriptors are float32), the
#: pair's model (v1 edges are homographies), the saved retrieval index.
_MIGRATE_1_TO_2 = (
    "ALTER TABLE images ADD COLUMN descriptor_codec TEXT NOT NULL DEFAULT 'float32'",
    "ALTER TABLE images ADD COLUMN descriptor_params BLOB",
    "ALTER TABLE pairs ADD COLUMN model TEXT NOT NULL DEFAULT 'homography'",
    "ALTER TABLE pairs ADD COLUMN fundamental BLOB",
    "CREATE TABLE IF NOT EXISTS retrieval_index (name TEXT PRIMARY KEY, "
    "fingerprint TEXT NOT NULL, data BLOB NOT NULL)",
    "UPDATE schema_version SET version = 2",
)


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


#: The largest descriptor dimension a stored image may declare (SIFT: 128).
MAX_DESCRIPTOR_DIM = 4096
#: How far (px) a stored point may lie outside its image (detectors keep them inside).
POINT_MARGIN_PX = 1.0


def _count(value: Any, what: str, low: int = 0, high: int | None = None) -> int:
    """``value`` as an int in [low, high]; ValueError naming ``what`` (a damaged row)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{what} is {value!r}, not an integer")
    if value < low or (high is not None and value > high):
        bound = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{what} is {value}, expected {bound}")
    return value


def _sized(b: Any, dtype: str, shape: tuple[int, ...], what: str) -> np.ndarray:
    """The little-endian blob ``b`` as an array of ``shape``; ValueError naming ``what`` unless
    it holds exactly that many values (or a non-finite one, for floats)."""
    if not isinstance(b, (bytes, bytearray, memoryview)):
        raise ValueError(f"{what}: {type(b).__name__}, not a blob")
    item = np.dtype(dtype).itemsize
    expected = int(np.prod(shape)) * item
    if len(b) != expected:
        raise ValueError(f"{what}: {len(b)} bytes, {expected} expected for {shape} {dtype} values")
    a = np.frombuffer(b, dtype=np.dtype(dtype).newbyteorder("<")).astype(dtype).reshape(shape)
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: non-finite values")
    return a


def _homography(b: Any, what: str) -> np.ndarray:
    """A stored (3, 3) G: finite and of rank 3 (it is inverted to turn a pair around)."""
    G = _sized(b, "float64", (3, 3), what)
    if np.linalg.matrix_rank(G) < 3:
        raise ValueError(f"{what} is singular (rank {np.linalg.matrix_rank(G)})")
    return G


def _fundamental(b: Any, what: str) -> np.ndarray:
    """A stored (3, 3) aFb: finite, not zero."""
    F = _sized(b, "float64", (3, 3), what)
    if not np.any(F):
        raise ValueError(f"{what} is zero")
    return F


def encode_descriptors(descriptors: np.ndarray, codec: str) -> tuple[bytes, bytes | None]:
    """The ``descriptors`` and ``descriptor_params`` blobs of (n, d) descriptors in ``codec``.

    ``uint8``: each row r is stored as q = round((r - min r) / step), step = (max r - min r) /
    255 (1 for a constant row), with (min r, step) as float32; :func:`decode_descriptors` gives
    back min r + q step, within step / 2 of every component (any descriptor kind, signed or not).
    """
    d = np.asarray(descriptors, np.float32)
    if d.ndim != 2:
        raise ValueError(f"descriptors: expected an (n, d) array, got shape {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ValueError("descriptors: not all finite")
    if codec == "float32":
        return _blob(d, "float32"), None
    if codec != "uint8":
        raise ValueError(f"descriptor codec: expected one of {CODECS}, got {codec!r}")
    lo = d.min(axis=1, initial=0.0) if d.shape[1] == 0 else d.min(axis=1)
    hi = d.max(axis=1, initial=0.0) if d.shape[1] == 0 else d.max(axis=1)
    step = (hi - lo) / np.float32(255.0)
    step = np.where(step > 0, step, np.float32(1.0)).astype(np.float32)
    q = np.rint((d - lo[:, None]) / step[:, None])
    q = np.clip(q, 0, 255).astype(np.uint8)
    return q.tobytes(), _blob(np.column_stack([lo, step]), "float32")


def decode_descriptors(blob: bytes, params: bytes | None, codec: str, dim: int) -> np.ndarray:
    """(n, dim) float32 descriptors from their blobs (see :func:`encode_descriptors`)."""
    if codec == "float32":
        return _array(blob, "float32", dim)
    if codec != "uint8":
        raise ValueError(f"descriptor codec {codec!r} is not one of {CODECS}")
    q = np.frombuffer(blob, np.uint8).reshape(-1, dim)
    p = _array(params, "float32", 2)
    if len(p) != len(q):
        raise ValueError("descriptor parameters do not match the descriptors")
    return (p[:, :1] + q.astype(np.float32) * p[:, 1:]).astype(np.float32)


def points_dtype(codec: str) -> str:
    """The dtype points are stored in beside descriptors of ``codec``."""
    return "float32" if codec == "uint8" else "float64"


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
        The store's schema version is newer than this vmserv's, or unknown. A version-1 store is
        read as it is, and migrated to version 2 when opened for writing.
    """

    def __init__(self, folder: str | Path, create: bool = False) -> None:
        self.folder = Path(folder)
        self.db_path = self.folder / DB_NAME
        self.writable = bool(create)
        self._lock: IO[bytes] | None = None
        self.conn: sqlite3.Connection | None = None
        #: The schema version of the open store (1 when an old store is read as it is).
        self.version = SCHEMA_VERSION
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
            self.version = SCHEMA_VERSION
        elif self.version == 1:
            self._migrate_from_1()

    def _migrate_from_1(self) -> None:
        """Version 1 to 2 in place, in one transaction (a failure leaves version 1 intact)."""
        with self.transaction() as c:
            for stmt in _MIGRATE_1_TO_2:
                c.execute(stmt)
        self.version = 2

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
        if version < 1:
            raise StoreVersionError(
                f"memory store {self.folder} has unknown schema version {version}"
            )
        self.version = version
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
        try:
            for key, value in zip(keys[2:4], row[2:4]):
                _count(value, f"its {key}", 1)
            _count(row[5], "num_points")
        except ValueError as exc:
            raise self._damaged(f"image {name!r}: {exc}") from None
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
        codec: str = "float32",
    ) -> int:
        """Insert an image's row (call inside a transaction). size = (width, height); codec
        one of :data:`CODECS`."""
        blob, params = encode_descriptors(descriptors, codec)
        cur = self.conn.execute(
            "INSERT INTO images(name, source_path, width, height, sha256, num_points, "
            "descriptor_dim, points, descriptors, descriptor_codec, descriptor_params) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                name,
                source_path,
                int(size[0]),
                int(size[1]),
                sha256,
                len(points),
                int(descriptors.shape[1]),
                _blob(points, points_dtype(codec)),
                blob,
                codec,
                params,
            ),
        )
        return int(cur.lastrowid)

    @property
    def _codec_columns(self) -> str:
        """The codec columns of the images table (constants for a version-1 store)."""
        if self.version >= 2:
            return "descriptor_codec, descriptor_params"
        return "'float32', NULL"

    def _damaged(self, what: str) -> StoreError:
        return StoreError(f"memory store {self.folder} is damaged: {what}")

    #: The images table's columns :meth:`_checked_features` reads (before the codec's).
    _FEATURE_COLUMNS = "num_points, descriptor_dim, width, height, points, descriptors"

    def _checked_features(
        self, name: str, row: tuple, with_points: bool = True
    ) -> tuple[np.ndarray | None, np.ndarray]:
        """(points (n, 2) float64 or None, descriptors (n, d) float32) of an image's row
        (``_FEATURE_COLUMNS`` then the codec's two), each checked: :class:`StoreError` naming
        the image and what is wrong."""
        num_points, dim, width, height, points_blob, desc_blob, codec, params = row
        try:
            n = _count(num_points, "num_points")
            d = _count(dim, "descriptor_dim", 1, MAX_DESCRIPTOR_DIM)
            if codec not in CODECS:
                raise ValueError(f"its descriptor codec is {codec!r}, not one of {CODECS}")
            if codec == "float32":
                desc = _sized(desc_blob, "float32", (n, d), "its descriptors")
            else:
                _sized(desc_blob, "uint8", (n, d), "its descriptors")
                steps = _sized(params, "float32", (n, 2), "its descriptor parameters")[:, 1]
                if n and not np.all(steps > 0):
                    raise ValueError("its descriptor parameters hold a step <= 0")
                desc = decode_descriptors(desc_blob, params, codec, d)
                if not np.all(np.isfinite(desc)):
                    raise ValueError("its descriptors decode to non-finite values")
            points = None
            if with_points:
                w, h = _count(width, "its width", 1), _count(height, "its height", 1)
                points = _sized(points_blob, points_dtype(codec), (n, 2), "its points")
                points = points.astype(np.float64)
                m = POINT_MARGIN_PX
                out = (points < -m).any(axis=1) | (points[:, 0] > w + m) | (points[:, 1] > h + m)
                if out.any():
                    k = int(np.flatnonzero(out)[0])
                    raise ValueError(
                        f"its point {k} ({points[k, 0]:.6g}, {points[k, 1]:.6g}) lies outside "
                        f"its {w}x{h} image"
                    )
        except ValueError as exc:
            raise self._damaged(f"image {name!r}: {exc}") from None
        return points, desc

    @_sqlite_errors
    def delete_image(self, name: str) -> None:
        """Remove an image and its pairs (call inside a transaction)."""
        self.conn.execute("DELETE FROM images WHERE name = ?", (name,))

    @_sqlite_errors
    def features(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(points (n, 2) float64 pixels (u, v), descriptors (n, d) float32) of an image, checked
        (:class:`StoreError` when its row is damaged)."""
        row = self.conn.execute(
            f"SELECT {self._FEATURE_COLUMNS}, {self._codec_columns} FROM images WHERE name = ?",
            (name,),
        ).fetchone()
        if row is None:
            raise KeyError(f"memory: no image named {name!r}")
        return self._checked_features(name, row)  # type: ignore[return-value]

    @_sqlite_errors
    def iter_descriptors(self) -> Iterator[tuple[str, np.ndarray]]:
        """``(name, descriptors (n, d) float32)`` of every image, by name, one at a time (so
        that a large memory is never held in memory whole), each checked as in
        :meth:`features`."""
        rows = self.conn.execute(
            f"SELECT name, {self._FEATURE_COLUMNS}, {self._codec_columns} FROM images ORDER BY name"
        )
        for name, *row in rows:
            yield name, self._checked_features(name, tuple(row), with_points=False)[1]

    @_sqlite_errors
    def codecs(self) -> dict[str, int]:
        """``{codec: number of images}`` of the stored images."""
        col = self._codec_columns.split(",")[0]
        rows = self.conn.execute(f"SELECT {col}, COUNT(*) FROM images GROUP BY 1")
        return {c: int(n) for c, n in rows}

    @_sqlite_errors
    def all_descriptors(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """(names, descriptors (N, d) float32, owner (N,) int32 index into names)."""
        names, blocks, owners = [], [], []
        for k, (name, d) in enumerate(self.iter_descriptors()):
            if blocks and d.shape[1] != blocks[0].shape[1]:
                raise self._damaged(
                    f"image {name!r}: its descriptors have {d.shape[1]} dimensions, those of "
                    f"{names[0]!r} {blocks[0].shape[1]}"
                )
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
        was not matched. Either order of the names is accepted; the result is oriented a to b.
        The row is checked (:class:`StoreError` naming the pair when it is damaged)."""
        row, flip = self._pair_row(
            name_a, name_b, "p.num_putative, p.num_matches, p.matches, p.G, a.num_points, "
            "b.num_points",
        )  # fmt: skip
        if row is None:
            return None
        a, b = sorted((name_a, name_b))
        try:
            putative = _count(row[0], "num_putative")
            m = _count(row[1], "num_matches", 0, putative)
            matches = _sized(row[2], "int32", (m, 2), "its matches").astype(np.int64)
            for side, image, n in ((0, a, row[4]), (1, b, row[5])):
                n = _count(n, f"the num_points of {image!r}")
                if m and (matches[:, side].min() < 0 or matches[:, side].max() >= n):
                    bad = matches[:, side][(matches[:, side] < 0) | (matches[:, side] >= n)][0]
                    raise ValueError(f"its matches name point {bad} of {image!r}, which has {n}")
            G = None if row[3] is None else _homography(row[3], "its G")
        except ValueError as exc:
            raise self._damaged(f"the pair {a!r} - {b!r}: {exc}") from None
        if flip:
            matches = matches[:, ::-1].copy()
            G = None if G is None else np.linalg.inv(G)
            G = None if G is None else G / np.linalg.norm(G)
        return putative, matches, G

    def _pair_row(self, name_a: str, name_b: str, columns: str) -> tuple[tuple | None, bool]:
        """(the ``columns`` of the pair's row or None, whether a and b are stored b, a)."""
        flip = name_a > name_b
        a, b = (name_b, name_a) if flip else (name_a, name_b)
        row = self.conn.execute(
            f"SELECT {columns} FROM pairs p "
            "JOIN images a ON a.image_id = p.image_a JOIN images b ON b.image_id = p.image_b "
            "WHERE a.name = ? AND b.name = ?",
            (a, b),
        ).fetchone()
        return row, flip

    @_sqlite_errors
    def pair_model(self, name_a: str, name_b: str) -> tuple[str, np.ndarray | None] | None:
        """(model, aFb or None) of a matched pair, oriented a to b (a version-1 store:
        ("homography", None)); None when the pair was not matched. Checked: the model is one
        of the two, with a finite, non-zero aFb exactly when it is ``fundamental``."""
        cols = "p.model, p.fundamental" if self.version >= 2 else "'homography', NULL"
        row, flip = self._pair_row(name_a, name_b, cols)
        if row is None:
            return None
        model, blob = row
        try:
            if model not in ("homography", "fundamental"):
                raise ValueError(f"its model is {model!r}, not homography or fundamental")
            if (blob is None) != (model == "homography"):
                have = "no" if blob is None else "a"
                raise ValueError(f"its model is {model} with {have} fundamental matrix")
            F = None if blob is None else _fundamental(blob, "its fundamental matrix")
        except ValueError as exc:
            a, b = sorted((name_a, name_b))
            raise self._damaged(f"the pair {a!r} - {b!r}: {exc}") from None
        return str(model), (None if F is None else (F.T.copy() if flip else F))

    @_sqlite_errors
    def edges(self, min_matches: int) -> dict[tuple[str, str], int]:
        """``{(name_a, name_b): num_matches}`` of the pairs with a model and enough matches
        (each count checked to be an integer: :class:`StoreError` otherwise)."""
        rows = self.conn.execute(
            "SELECT a.name, b.name, p.num_matches FROM pairs p "
            "JOIN images a ON a.image_id = p.image_a JOIN images b ON b.image_id = p.image_b "
            "WHERE p.G IS NOT NULL AND p.num_matches >= ?",
            (int(min_matches),),
        )
        out = {}
        for a, b, m in rows:
            try:
                out[(a, b)] = _count(m, "num_matches")
            except ValueError as exc:
                raise self._damaged(f"the pair {a!r} - {b!r}: {exc}") from None
        return out

    @_sqlite_errors
    def num_fundamental_edges(self, min_matches: int) -> int:
        """Edges (pairs with a model and enough matches) verified by a fundamental matrix (a
        store of version 1 has none: its edges are homographies)."""
        if self.version < 2:
            return 0
        row = self.conn.execute(
            "SELECT COUNT(*) FROM pairs WHERE G IS NOT NULL AND num_matches >= ? "
            "AND model = 'fundamental'",
            (int(min_matches),),
        ).fetchone()
        return int(row[0])

    @_sqlite_errors
    def fundamental_images(self, min_matches: int) -> set[str]:
        """Names of the images with at least one edge verified by a fundamental matrix (none in
        a store of version 1)."""
        if self.version < 2:
            return set()
        rows = self.conn.execute(
            "SELECT a.name, b.name FROM pairs p "
            "JOIN images a ON a.image_id = p.image_a JOIN images b ON b.image_id = p.image_b "
            "WHERE p.G IS NOT NULL AND p.num_matches >= ? AND p.model = 'fundamental'",
            (int(min_matches),),
        )
        return {n for pair in rows for n in pair}

    @_sqlite_errors
    def num_pairs(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM pairs").fetchone()[0])

    # --- the saved retrieval index ----------------------------------------------------------

    @_sqlite_errors
    def images_fingerprint(self) -> str:
        """A digest of the stored images (names and content hashes): a saved index made from
        other images is stale."""
        h = hashlib.sha256()
        for name, sha in self.conn.execute("SELECT name, sha256 FROM images ORDER BY name"):
            h.update(f"{name}\0{sha}\n".encode())
        return h.hexdigest()

    @_sqlite_errors
    def put_index(self, name: str, fingerprint: str, data: bytes) -> None:
        """Save a retrieval index (inside a transaction)."""
        self.conn.execute(
            "INSERT OR REPLACE INTO retrieval_index(name, fingerprint, data) VALUES (?, ?, ?)",
            (name, fingerprint, sqlite3.Binary(data)),
        )

    @_sqlite_errors
    def delete_index(self, name: str) -> None:
        """Drop a saved retrieval index (inside a transaction)."""
        self.conn.execute("DELETE FROM retrieval_index WHERE name = ?", (name,))

    @_sqlite_errors
    def get_index(self, name: str) -> tuple[str, bytes] | None:
        """(fingerprint, data) of a saved retrieval index, or None (none saved, or a version-1
        store)."""
        if self.version < 2:
            return None
        row = self.conn.execute(
            "SELECT fingerprint, data FROM retrieval_index WHERE name = ?", (name,)
        ).fetchone()
        return None if row is None else (str(row[0]), bytes(row[1]))

    @_sqlite_errors
    def size_bytes(self) -> dict[str, int]:
        """Bytes of the store's parts: ``descriptors``, ``points``, ``matches`` (blobs),
        ``index`` (saved retrieval indexes) and ``file`` (memory.sqlite on disk)."""
        c = self.conn
        out = {
            "descriptors": c.execute(
                "SELECT COALESCE(SUM(LENGTH(descriptors)), 0) + "
                f"COALESCE(SUM(LENGTH({self._codec_columns.split(',')[1].strip()})), 0) "
                "FROM images"
            ).fetchone()[0],
            "points": c.execute("SELECT COALESCE(SUM(LENGTH(points)), 0) FROM images").fetchone()[
                0
            ],
            "matches": c.execute("SELECT COALESCE(SUM(LENGTH(matches)), 0) FROM pairs").fetchone()[
                0
            ],
            "index": 0
            if self.version < 2
            else c.execute("SELECT COALESCE(SUM(LENGTH(data)), 0) FROM retrieval_index").fetchone()[
                0
            ],
            "file": self.db_path.stat().st_size if self.db_path.exists() else 0,
        }
        return {k: int(v) for k, v in out.items()}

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
