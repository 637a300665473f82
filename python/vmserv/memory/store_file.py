"""The memory store's file: the tables of the current schema version, the checks the folder and
the file pass before they are used as a store, the folder's write lock, and the store's errors.

The tables are described in :mod:`vmserv.memory.store`; the versions before the current one are
read and migrated by :mod:`vmserv.memory.store_formats`.
"""

from __future__ import annotations

import fcntl
import functools
import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, TypeVar

from vmserv.memory.store_formats import OLD_SCHEMAS

SCHEMA_VERSION = 2
DB_NAME = "memory.sqlite"
#: The lock file a build holds in the memory folder.
LOCK_NAME = "build.lock"
#: The tables every version has (``retrieval_index`` came with version 2).
TABLES = ("schema_version", "meta", "images", "pairs", "failures")

#: The tables of a new store.
SCHEMA = """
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


class StoreVersionError(ValueError):
    """The store was written by a newer (or unknown) schema version."""


class StoreError(ValueError):
    """The folder is not a memory store, the store is damaged, or it cannot be written."""


class StoreBusyError(StoreError):
    """Another build holds the store's write lock."""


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


F = TypeVar("F", bound=Callable[..., Any])


def sqlite_errors(method: F) -> F:
    """Decorator of a store's methods (an object with a ``folder``): an ``sqlite3.Error``
    becomes the :class:`StoreError` of :func:`describe_sqlite_error`."""

    @functools.wraps(method)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except sqlite3.Error as exc:
            raise describe_sqlite_error(self.folder, exc) from exc

    return wrapper  # type: ignore[return-value]


def check_readable(folder: Path) -> Path:
    """The store file of ``folder``, checked to exist as a non-empty file (a reader never
    creates it): ``FileNotFoundError`` or :class:`StoreError` saying what is missing."""
    db_path = folder / DB_NAME
    if not db_path.exists():
        if folder.is_dir():
            raise FileNotFoundError(f"not a memory store (no {DB_NAME}): {folder}")
        raise FileNotFoundError(f"memory store not found: {folder}")
    if not db_path.is_file():
        raise StoreError(f"memory store {folder}: {DB_NAME} is not a file")
    if db_path.stat().st_size == 0:
        raise StoreError(
            f"memory store {folder} is empty (a 0-byte {DB_NAME}): build it with "
            "vmserv memory build"
        )
    return db_path


def lock_for_writing(folder: Path, image_dir: Path) -> IO[bytes]:
    """Create ``folder`` and ``image_dir`` when missing and take the folder's lock file
    (``LOCK_NAME``, an advisory ``flock`` held until the returned file is closed or the process
    ends): :class:`StoreError` when they cannot be created, :class:`StoreBusyError` when
    another build holds the lock."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        image_dir.mkdir(exist_ok=True)
        lock = open(folder / LOCK_NAME, "ab")  # noqa: SIM115 - held while the store is open
    except OSError as exc:
        raise StoreError(
            f"cannot create the memory store {folder}: "
            f"{exc.strerror or exc} ({exc.filename or folder})"
        ) from None
    try:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        raise StoreBusyError(
            f"another build is writing {folder}: wait for it to end (its lock is "
            f"{folder / LOCK_NAME})"
        ) from None
    if (folder / DB_NAME).exists() and not (folder / DB_NAME).is_file():
        lock.close()
        raise StoreError(f"memory store {folder}: {DB_NAME} is not a file")
    return lock


def check_database(
    conn: sqlite3.Connection, folder: Path, full: bool, new_allowed: bool
) -> tuple[set[str], int]:
    """Check an open store's database: SQLite's own check (``integrity_check`` when ``full``,
    else ``quick_check``), the tables, the schema version (newer or unknown: refused). Return
    the tables found and the version; a file with no table (a new store, when ``new_allowed``)
    gives no table and the current version."""
    try:
        rows = conn.execute("PRAGMA integrity_check(3)" if full else "PRAGMA quick_check(3)")
        problems = [r[0] for r in rows if r[0] != "ok"]
    except sqlite3.DatabaseError as exc:
        raise StoreError(
            f"memory store {folder} is damaged: {DB_NAME} is not a readable SQLite "
            f"database ({exc}): build the memory again into a new folder"
        ) from None
    if problems:
        raise StoreError(
            f"memory store {folder} is damaged (SQLite reports: {'; '.join(problems)})"
            ": build the memory again into a new folder"
        )
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    if not tables and new_allowed:
        return tables, SCHEMA_VERSION
    missing = [t for t in TABLES if t not in tables]
    if missing:
        what = "holds no memory" if not tables & set(TABLES) else "is damaged"
        raise StoreError(
            f"memory store {folder} {what}: table(s) {', '.join(missing)} missing "
            f"from {DB_NAME}; build the memory again into a new folder"
        )
    return tables, _schema_version(conn, folder)


def _schema_version(conn: sqlite3.Connection, folder: Path) -> int:
    """The store's one schema version, the current one or an old one that can be read."""
    versions = [r[0] for r in conn.execute("SELECT version FROM schema_version")]
    if len(versions) != 1:
        raise StoreError(
            f"memory store {folder}: expected one schema version, found {len(versions)}"
        )
    version = versions[0]
    if isinstance(version, bool) or not isinstance(version, int):
        raise StoreVersionError(
            f"memory store {folder}: the schema version {version!r} is not a number"
        )
    if version > SCHEMA_VERSION:
        raise StoreVersionError(
            f"memory store {folder} has schema version {version}, newer than the "
            f"version {SCHEMA_VERSION} this vmserv reads: upgrade vmserv or rebuild the memory"
        )
    if version != SCHEMA_VERSION and version not in OLD_SCHEMAS:
        raise StoreVersionError(f"memory store {folder} has unknown schema version {version}")
    return version
