"""The memory store's old formats, in one place: a store of schema version 1 read and migrated,
a vocabulary-tree index of format 1 read.

Schema version 1 has no descriptor codec (its descriptors are float32), no pair model (its edges
are homographies) and no saved retrieval index. Opened for reading, such a store is read as it
is and never written: temporary views and tables (in the connection's own temporary database,
whose names SQLite resolves before the file's) give it the tables and columns of the current
schema, with the values its migration would give, so that every query of
:mod:`vmserv.memory.store` is written for the current schema alone. Opened for writing (a build),
it is migrated in place, in the caller's transaction.

An index of format 1 keeps its word counts image by image and no direct index: it is read into
the current layout without one, and a build that finds it adds one
(:meth:`vmserv.memory.image_index.VocabularyTreeIndex.with_direct_index`).
"""

from __future__ import annotations

import sqlite3
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = [
    "OLD_INDEX_FORMATS",
    "OLD_SCHEMAS",
    "migrate",
    "read_as_current",
    "word_counts_of_old_index",
]

#: Schema versions before the current one (2) that a store may have: read and migrated here.
OLD_SCHEMAS = (1,)
#: Index formats before the current one (2) that a saved index may have: read here.
OLD_INDEX_FORMATS = (1,)

#: Each old version's step to the next: version 1's codec columns (its descriptors are float32),
#: the pair's model (its edges are homographies), the saved retrieval index.
_MIGRATIONS = {
    1: (
        "ALTER TABLE images ADD COLUMN descriptor_codec TEXT NOT NULL DEFAULT 'float32'",
        "ALTER TABLE images ADD COLUMN descriptor_params BLOB",
        "ALTER TABLE pairs ADD COLUMN model TEXT NOT NULL DEFAULT 'homography'",
        "ALTER TABLE pairs ADD COLUMN fundamental BLOB",
        "CREATE TABLE IF NOT EXISTS retrieval_index (name TEXT PRIMARY KEY, "
        "fingerprint TEXT NOT NULL, data BLOB NOT NULL)",
        "UPDATE schema_version SET version = 2",
    ),
}

#: Each old version read as the current one: the columns and values its migration gives.
_READ_AS_CURRENT = {
    1: (
        "CREATE TEMP VIEW images AS SELECT *, 'float32' AS descriptor_codec, "
        "NULL AS descriptor_params FROM main.images",
        "CREATE TEMP VIEW pairs AS SELECT *, 'homography' AS model, NULL AS fundamental "
        "FROM main.pairs",
        "CREATE TEMP TABLE retrieval_index (name TEXT PRIMARY KEY, fingerprint TEXT NOT NULL, "
        "data BLOB NOT NULL)",
    ),
}


def _check_old(version: int) -> None:
    if version not in OLD_SCHEMAS:
        raise ValueError(f"memory store: schema version {version} is not one of {OLD_SCHEMAS}")


def migrate(conn: sqlite3.Connection, version: int) -> None:
    """Migrate a store of the old schema ``version`` in place to the current one (inside the
    caller's transaction: a failure leaves the old version intact)."""
    _check_old(version)
    for step in sorted(v for v in _MIGRATIONS if v >= version):
        for stmt in _MIGRATIONS[step]:
            conn.execute(stmt)


def read_as_current(conn: sqlite3.Connection, version: int) -> None:
    """Let a read-only connection to a store of the old schema ``version`` read it through the
    current schema's tables and columns (temporary objects: the store's file is not written)."""
    _check_old(version)
    for stmt in _READ_AS_CURRENT[version]:
        conn.execute(stmt)


def word_counts_of_old_index(
    arrays: Mapping[str, np.ndarray], num_images: int, num_words: int
) -> Any:
    """The (words, images) counts (a SciPy CSR matrix) of a saved index of format 1 (stored
    image by image)."""
    import scipy.sparse as sp

    by_image = (arrays["counts"], arrays["indices"], arrays["indptr"])
    return sp.csr_matrix(by_image, shape=(num_images, num_words)).T.tocsr()
