"""The memory store: one SQLite database in the memory folder (``MEM/memory.sqlite``).

Tables (schema version 2, see docs/memory.md):

- ``schema_version(version)``: one row; a store of a newer version is refused. A store of an
  older version is read as it is and migrated in place when a build opens it for writing
  (:mod:`vmserv.memory.store_formats`, the one module that knows the old formats).
- ``meta(key, value)``: JSON values: ``camera``, ``feature_settings``, ``match_settings``, and
  ``build_state`` (``complete``, ``source``, images listed and done, pairs to match and done),
  written in the same transactions as the rows it counts.
- ``images(image_id, name, source_path, width, height, sha256, num_points, descriptor_dim,
  points, descriptors, descriptor_codec, descriptor_params)``: points (n, 2) pixels (u, v) and
  descriptors (n, d) as little-endian blobs, in one of the codecs of
  :mod:`vmserv.memory.store_codecs` (``float32``, or ``uint8`` with the rows' offsets and steps
  in ``descriptor_params``).
- ``pairs(image_a, image_b, num_putative, num_matches, matches, G, rms_error_px, model,
  fundamental)``: every pair that was matched (an edge or not, so that a resumed build skips
  it), with a's name before b's; matches (m, 2) int32 point indices (in a, in b), G (3, 3)
  float64 aGb (p_a ~ aGb p_b) or NULL; ``model`` the pair's two-view model (``homography``, the
  default) and ``fundamental`` its (3, 3) float64 fundamental matrix (NULL for a homography).
- ``failures(source_path, reason)``: images that could not be read, as last reported.
- ``retrieval_index(name, fingerprint, data)``: a saved retrieval index (``data``, bytes of
  ``vmserv.memory.image_index``) and the fingerprint of the images it was made from.

Every row read back is checked before it is used (:mod:`vmserv.memory.store_checks`;
:class:`StoreError` "memory store M is damaged: ..." naming the image or the pair otherwise). The
tables, the checks of the folder and the file, the lock and the errors are in
:mod:`vmserv.memory.store_file`.

A build writes in WAL mode with ``synchronous=NORMAL`` and foreign keys on, holding the
folder's lock file; its writes happen in explicit transactions that roll back on any error, so
a killed build leaves only whole images and whole batches of pairs. At rest (a build closed)
the store is the single file ``memory.sqlite``. Readers open it read-only and never write.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import sqlite3
import urllib.parse
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from vmserv.memory import store_checks, store_formats
from vmserv.memory.store_codecs import (
    CODECS,
    decode_descriptors,
    encode_descriptors,
    points_dtype,
    to_blob,
)
from vmserv.memory.store_file import (
    DB_NAME,
    LOCK_NAME,
    SCHEMA,
    SCHEMA_VERSION,
    StoreBusyError,
    StoreError,
    StoreVersionError,
    check_database,
    check_readable,
    describe_sqlite_error,
    lock_for_writing,
    sqlite_errors,
)

__all__ = [
    "CODECS",
    "DB_NAME",
    "LOCK_NAME",
    "SCHEMA_VERSION",
    "MemoryStore",
    "StoreBusyError",
    "StoreError",
    "StoreVersionError",
    "copy_path",
    "decode_descriptors",
    "describe_sqlite_error",
    "encode_descriptors",
]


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
        The store's schema version is newer than this vmserv's, or unknown. An older store is
        read as it is, and migrated when opened for writing.
    """

    def __init__(self, folder: str | Path, create: bool = False) -> None:
        self.folder = Path(folder)
        self.db_path = self.folder / DB_NAME
        self.writable = bool(create)
        self._lock: IO[bytes] | None = None
        self.conn: sqlite3.Connection | None = None
        #: The schema version of the store's file (an old one when an old store is read as it is).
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
        uri = f"file:{urllib.parse.quote(str(check_readable(self.folder).resolve()))}?mode=ro"
        self.conn = sqlite3.connect(uri, uri=True, isolation_level=None)
        self._check(full=False)
        if self.version != SCHEMA_VERSION:
            store_formats.read_as_current(self.conn, self.version)

    def _open_for_writing(self) -> None:
        self._lock = lock_for_writing(self.folder, self.image_dir)
        self.conn = sqlite3.connect(str(self.db_path), isolation_level=None)
        tables = self._check(full=True)
        c = self.conn
        c.execute("PRAGMA foreign_keys = ON")
        c.execute("PRAGMA journal_mode = WAL")
        c.execute("PRAGMA synchronous = NORMAL")
        if not tables:  # a new (or 0-byte) file: the schema
            with self.transaction():
                for stmt in SCHEMA.strip().split(";"):
                    if stmt.strip():
                        c.execute(stmt)
                c.execute("INSERT INTO schema_version(version) VALUES (?)", (SCHEMA_VERSION,))
        elif self.version != SCHEMA_VERSION:  # in place, in one transaction
            with self.transaction() as c:
                store_formats.migrate(c, self.version)
            self.version = SCHEMA_VERSION

    def _check(self, full: bool) -> set[str]:
        """:func:`~vmserv.memory.store_file.check_database` of the open database (a new file
        allowed for a writer): the tables found; the schema version in :attr:`version`."""
        tables, self.version = check_database(self.conn, self.folder, full, self.writable)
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

    @sqlite_errors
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

    @sqlite_errors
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
            "no pair matched yet"
            if pairs is None
            else f"{st.get('pairs_done', 0)} of {pairs} pairs"
        )
        return (
            f"this memory's build is incomplete ({st.get('images_done', 0)} of "
            f"{st.get('images_listed', '?')} images, {pairs_text}): resume it with "
            f"vmserv memory build {st.get('source', 'SOURCE')} --out {self.folder} "
            "(with the same settings)"
        )

    # --- images ----------------------------------------------------------------------------

    @sqlite_errors
    def image_rows(self) -> dict[str, tuple[int, str]]:
        """``{name: (image_id, sha256)}`` of the stored images."""
        rows = self.conn.execute("SELECT name, image_id, sha256 FROM images")
        return {n: (i, h) for n, i, h in rows}

    @sqlite_errors
    def image_names(self) -> list[str]:
        return [r[0] for r in self.conn.execute("SELECT name FROM images ORDER BY name")]

    @sqlite_errors
    def image_info(self, name: str) -> dict:
        row = self.conn.execute(
            f"SELECT {store_checks.IMAGE_INFO_COLUMNS} FROM images WHERE name = ?", (name,)
        ).fetchone()
        if row is None:
            raise KeyError(f"memory: no image named {name!r}")
        try:
            return store_checks.checked_image_info(row)
        except ValueError as exc:
            raise self._damaged(f"image {name!r}: {exc}") from None

    @sqlite_errors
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
                to_blob(points, points_dtype(codec)),
                blob,
                codec,
                params,
            ),
        )
        return int(cur.lastrowid)

    def _damaged(self, what: str) -> StoreError:
        return StoreError(f"memory store {self.folder} is damaged: {what}")

    def _checked_features(
        self, name: str, row: tuple, with_points: bool = True
    ) -> tuple[np.ndarray | None, np.ndarray]:
        """:func:`vmserv.memory.store_checks.checked_features` of an image's row, a damaged row
        a :class:`StoreError` naming the image."""
        try:
            return store_checks.checked_features(row, with_points)
        except ValueError as exc:
            raise self._damaged(f"image {name!r}: {exc}") from None

    @sqlite_errors
    def delete_image(self, name: str) -> None:
        """Remove an image and its pairs (call inside a transaction)."""
        self.conn.execute("DELETE FROM images WHERE name = ?", (name,))

    @sqlite_errors
    def features(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(points (n, 2) float64 pixels (u, v), descriptors (n, d) float32) of an image, checked
        (:class:`StoreError` when its row is damaged)."""
        row = self.conn.execute(
            f"SELECT {store_checks.FEATURE_COLUMNS} FROM images WHERE name = ?",
            (name,),
        ).fetchone()
        if row is None:
            raise KeyError(f"memory: no image named {name!r}")
        return self._checked_features(name, row)  # type: ignore[return-value]

    @sqlite_errors
    def iter_descriptors(self) -> Iterator[tuple[str, np.ndarray]]:
        """``(name, descriptors (n, d) float32)`` of every image, by name, one at a time (so
        that a large memory is never held in memory whole), each checked as in
        :meth:`features`."""
        rows = self.conn.execute(
            f"SELECT name, {store_checks.FEATURE_COLUMNS} FROM images ORDER BY name"
        )
        for name, *row in rows:
            yield name, self._checked_features(name, tuple(row), with_points=False)[1]

    @sqlite_errors
    def codecs(self) -> dict[str, int]:
        """``{codec: number of images}`` of the stored images."""
        rows = self.conn.execute("SELECT descriptor_codec, COUNT(*) FROM images GROUP BY 1")
        return {c: int(n) for c, n in rows}

    @sqlite_errors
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

    @sqlite_errors
    def done_pairs(self) -> set[tuple[str, str]]:
        rows = self.conn.execute(
            "SELECT a.name, b.name FROM pairs p JOIN images a ON a.image_id = p.image_a "
            "JOIN images b ON b.image_id = p.image_b"
        )
        return {(a, b) for a, b in rows}

    @sqlite_errors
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
        if model not in store_checks.MODELS:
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
                to_blob(matches, "int32"),
                None if G is None else to_blob(G, "float64"),
                None if not np.isfinite(rms_error_px) else float(rms_error_px),
                model,
                None if fundamental is None else to_blob(fundamental, "float64"),
            ),
        )

    @sqlite_errors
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
            putative, matches, G = store_checks.checked_pair(row, (a, b))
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

    @sqlite_errors
    def pair_model(self, name_a: str, name_b: str) -> tuple[str, np.ndarray | None] | None:
        """(model, aFb or None) of a matched pair, oriented a to b; None when the pair was not
        matched. Checked: the model is one of the two, with a finite, non-zero aFb exactly when
        it is ``fundamental``."""
        row, flip = self._pair_row(name_a, name_b, "p.model, p.fundamental")
        if row is None:
            return None
        try:
            model, F = store_checks.checked_model(*row)
        except ValueError as exc:
            a, b = sorted((name_a, name_b))
            raise self._damaged(f"the pair {a!r} - {b!r}: {exc}") from None
        return model, (None if F is None else (F.T.copy() if flip else F))

    @sqlite_errors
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
                out[(a, b)] = store_checks.count(m, "num_matches")
            except ValueError as exc:
                raise self._damaged(f"the pair {a!r} - {b!r}: {exc}") from None
        return out

    @sqlite_errors
    def num_fundamental_edges(self, min_matches: int) -> int:
        """Edges (pairs with a model and enough matches) verified by a fundamental matrix."""
        row = self.conn.execute(
            "SELECT COUNT(*) FROM pairs WHERE G IS NOT NULL AND num_matches >= ? "
            "AND model = 'fundamental'",
            (int(min_matches),),
        ).fetchone()
        return int(row[0])

    @sqlite_errors
    def fundamental_images(self, min_matches: int) -> set[str]:
        """Names of the images with at least one edge verified by a fundamental matrix."""
        rows = self.conn.execute(
            "SELECT a.name, b.name FROM pairs p "
            "JOIN images a ON a.image_id = p.image_a JOIN images b ON b.image_id = p.image_b "
            "WHERE p.G IS NOT NULL AND p.num_matches >= ? AND p.model = 'fundamental'",
            (int(min_matches),),
        )
        return {n for pair in rows for n in pair}

    @sqlite_errors
    def num_pairs(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM pairs").fetchone()[0])

    # --- the saved retrieval index ----------------------------------------------------------

    @sqlite_errors
    def images_fingerprint(self) -> str:
        """A digest of the stored images (names and content hashes): a saved index made from
        other images is stale."""
        h = hashlib.sha256()
        for name, sha in self.conn.execute("SELECT name, sha256 FROM images ORDER BY name"):
            h.update(f"{name}\0{sha}\n".encode())
        return h.hexdigest()

    @sqlite_errors
    def put_index(self, name: str, fingerprint: str, data: bytes) -> None:
        """Save a retrieval index (inside a transaction)."""
        self.conn.execute(
            "INSERT OR REPLACE INTO retrieval_index(name, fingerprint, data) VALUES (?, ?, ?)",
            (name, fingerprint, sqlite3.Binary(data)),
        )

    @sqlite_errors
    def delete_index(self, name: str) -> None:
        """Drop a saved retrieval index (inside a transaction)."""
        self.conn.execute("DELETE FROM retrieval_index WHERE name = ?", (name,))

    @sqlite_errors
    def get_index(self, name: str) -> tuple[str, bytes] | None:
        """(fingerprint, data) of a saved retrieval index, or None when none is saved."""
        row = self.conn.execute(
            "SELECT fingerprint, data FROM retrieval_index WHERE name = ?", (name,)
        ).fetchone()
        return None if row is None else (str(row[0]), bytes(row[1]))

    @sqlite_errors
    def size_bytes(self) -> dict[str, int]:
        """Bytes of the store's parts: ``descriptors``, ``points``, ``matches`` (blobs),
        ``index`` (saved retrieval indexes) and ``file`` (memory.sqlite on disk)."""

        def total(column: str, table: str) -> int:
            q = f"SELECT COALESCE(SUM(LENGTH({column})), 0) FROM {table}"
            return int(self.conn.execute(q).fetchone()[0])

        out = {
            "descriptors": total("descriptors", "images") + total("descriptor_params", "images"),
            "points": total("points", "images"),
            "matches": total("matches", "pairs"),
            "index": total("data", "retrieval_index"),
        }
        out["file"] = self.db_path.stat().st_size if self.db_path.exists() else 0
        return {k: int(v) for k, v in out.items()}

    # --- failures --------------------------------------------------------------------------

    @sqlite_errors
    def set_failures(self, failures: list[tuple[str, str]]) -> None:
        """Replace the failure list (inside a transaction)."""
        self.conn.execute("DELETE FROM failures")
        self.conn.executemany("INSERT OR REPLACE INTO failures VALUES (?, ?)", failures)

    @sqlite_errors
    def failures(self) -> list[tuple[str, str]]:
        return list(self.conn.execute("SELECT source_path, reason FROM failures ORDER BY 1"))


def copy_path(image_dir: Path, name: str) -> Path:
    """Where the memory keeps its grey PNG copy of the base image ``name``."""
    return image_dir / (name if name.lower().endswith(".png") else name + ".png")
