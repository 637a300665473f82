"""A retrieval index that scales: a vocabulary tree and an inverted file (bag of visual words).

The descriptors of a sample of the base are clustered by hierarchical k-means (OpenCV's
``cv2.kmeans``, k-means++ seeding, seeded): ``branching`` clusters at the root, each split
again into ``branching``, ``depth`` levels deep; the leaves are the visual words. A descriptor's
word is found by descending the tree (``branching`` distances a level, not one a word). Each
base image is a histogram of its words weighted by tf-idf (term frequency times
log(N / images holding the word)), scaled to unit L1 norm; a query is scored against every image
sharing a word with it by the L1 score of DBoW2 (Galvez-Lopez and Tardos 2012):
``s(q, v) = 1 - |q - v|_1 / 2``, which for unit-L1 vectors is the sum over the shared words of
``min(q_w, v_w)``. The scores come from the inverted file (a word -> images sparse matrix,
scipy's CSR), so that a query touches only the images that share its words.

The index also keeps each image's words in the order of its descriptors (DBoW2's direct
index): two images' putative matches are then sought only among descriptors that share a node
of the tree (:func:`vmserv.memory.matching.match_descriptors_by_node`), not among all pairs.

The index is saved as bytes (``numpy.savez``) in the memory store (``retrieval_index``) and
loaded in a fraction of a second. ``docs/memory.md`` gives why this index and its measured cost.
"""

from __future__ import annotations

import io
import math
import struct
import zipfile
from collections.abc import Iterable, Iterator

import cv2
import numpy as np
import scipy.sparse as sp

from vmserv.memory.retrieval import Vote
from vmserv.memory.store_formats import OLD_INDEX_FORMATS, word_counts_of_old_index

__all__ = ["INDEX_NAME", "VocabularyTreeIndex", "train_vocabulary"]

#: The name the index is saved under in the store.
INDEX_NAME = "vocabulary_tree"
#: The format of a saved index: 2 keeps the direct index and the word counts word by word (the
#: older ones are read by ``vmserv.memory.store_formats``, without a direct index).
_FORMAT = 2
_READABLE = (*OLD_INDEX_FORMATS, _FORMAT)
#: Coordinate of the padding centres of a node with fewer points than ``branching``: never the
#: nearest child of a real descriptor.
_FAR = 1e4


def _kmeans(data: np.ndarray, k: int, seed: int, iterations: int) -> np.ndarray:
    """(k, d) centres of ``data`` (float32); fewer points than k: the points, padded far."""
    d = data.shape[1]
    if len(data) <= k:
        out = np.full((k, d), _FAR, np.float32)
        out[: len(data)] = data
        return out
    cv2.setRNGSeed(int(seed))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, int(iterations), 1e-4)
    _, _, centres = cv2.kmeans(
        np.ascontiguousarray(data, np.float32), k, None, criteria, 1, cv2.KMEANS_PP_CENTERS
    )
    return np.asarray(centres, np.float32)


def train_vocabulary(
    sample: np.ndarray, branching: int = 16, depth: int = 4, seed: int = 0, iterations: int = 8
) -> list[np.ndarray]:
    """Hierarchical k-means of a descriptor sample.

    Parameters
    ----------
    sample : ndarray
        (S, d) float32 descriptors.
    branching, depth : int
        Children of each node, levels; the tree has ``branching ** depth`` leaves (words). The
        depth is reduced until there are at least 4 sample descriptors a word.
    seed : int
        Seed of the k-means++ initializations (node n of a level uses seed + n).
    iterations : int
        k-means iterations at each node.

    Returns
    -------
    list of ndarray
        Level l (0 = root) as an array (branching ** l, branching, d) float32: the children's
        centres of every node of that level.
    """
    sample = np.ascontiguousarray(sample, np.float32)
    if sample.ndim != 2 or len(sample) < branching:
        raise ValueError(
            f"vocabulary: need at least {branching} sample descriptors (rows of an (S, d) "
            f"array), got shape {sample.shape}"
        )
    if not np.all(np.isfinite(sample)):
        raise ValueError("vocabulary: the sample descriptors are not all finite")
    if branching < 2 or depth < 1:
        raise ValueError(f"vocabulary: branching >= 2 and depth >= 1, got {branching}, {depth}")
    while depth > 1 and branching**depth * 4 > len(sample):
        depth -= 1
    levels = []
    members = [np.arange(len(sample))]  # sample rows of each node of the current level
    for level in range(depth):
        centres = np.empty((len(members), branching, sample.shape[1]), np.float32)
        next_members = []
        for n, rows in enumerate(members):
            pts = sample[rows]
            c = _kmeans(pts, branching, seed + level * 1_000_003 + n, iterations)
            centres[n] = c
            if level + 1 < depth:
                child = _nearest_child(pts, c[None].repeat(len(pts), 0)) if len(pts) else rows
                next_members.extend(rows[child == j] for j in range(branching))
        levels.append(centres)
        members = next_members
    return levels


def _nearest_child(x: np.ndarray, centres: np.ndarray, sq: np.ndarray | None = None) -> np.ndarray:
    """Index of the nearest of each row's ``branching`` centres: x (n, d), centres (n, b, d),
    sq (n, b) their squared norms (computed when not given)."""
    if sq is None:
        sq = np.einsum("nbd,nbd->nb", centres, centres)
    d2 = sq - 2.0 * np.matmul(centres, x[:, :, None])[:, :, 0]
    return d2.argmin(axis=1)


class VocabularyTreeIndex:
    """Visual words of a vocabulary tree, and the inverted file of a set of images.

    Build with :meth:`build`; save with :meth:`to_bytes`, load with :meth:`from_bytes`.

    Attributes
    ----------
    names : list of str
        The images, in index order.
    levels : list of ndarray
        The tree (see :func:`train_vocabulary`).
    """

    def __init__(
        self,
        levels: list[np.ndarray],
        names: list[str],
        word_images: sp.csr_matrix,
        direct: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """``word_images``: the (words, images) word counts, word-major (the inverted file's
        layout, so that loading needs no transposition); ``direct``: (offsets (images + 1,),
        words) of each image's descriptors, or None."""
        _check_levels(levels)
        self.levels = [np.ascontiguousarray(c, np.float32) for c in levels]
        self._sq = [np.einsum("nbd,nbd->nb", c, c) for c in self.levels]
        self.branching = int(self.levels[0].shape[1])
        self.dim = int(self.levels[0].shape[2])
        self.num_words = self.branching ** len(self.levels)
        self.names = list(names)
        counts = sp.csr_matrix(word_images)  # word counts (any number type), words x images
        if counts.shape != (self.num_words, len(self.names)):
            raise ValueError(
                f"vocabulary index: the word counts are {counts.shape}, expected "
                f"({self.num_words}, {len(self.names)})"
            )
        _check_counts(counts)
        if not counts.has_canonical_format:  # (arrays read in place are read-only)
            counts = counts.copy()
            counts.sum_duplicates()
        self._word_counts = counts
        self._image_counts: sp.csr_matrix | None = None
        n = max(len(self.names), 1)
        holders = np.diff(counts.indptr)
        self.idf = np.where(holders > 0, np.log(n / np.maximum(holders, 1)), 0.0)
        # tf-idf weights, each image's histogram scaled to unit L1 norm, in place: a large index
        # is millions of entries, and every fresh array costs its pages.
        w = np.repeat(self.idf.astype(np.float32), holders)
        w *= counts.data
        norms = np.bincount(counts.indices, w, len(self.names))
        w *= (1.0 / np.where(norms > 0, norms, 1.0)).astype(np.float32)[counts.indices]
        #: word -> images: rows are words, the inverted file.
        self._inverted = sp.csr_matrix((w, counts.indices, counts.indptr), shape=counts.shape)
        self._inverted.sort_indices()
        self._direct: tuple[np.ndarray, np.ndarray] | None = None
        if direct is not None:
            offsets, words = (np.asarray(a) for a in direct)
            total = int(counts.data.sum(dtype=np.int64))
            if (
                offsets.shape != (len(self.names) + 1,)
                or offsets[0] != 0
                or offsets[-1] != len(words)
                or len(words) != total
                or np.any(np.diff(offsets) < 0)
            ):
                raise ValueError(
                    f"vocabulary index: the direct index has {offsets.shape[0]} offsets and "
                    f"{len(words)} words, expected {len(self.names) + 1} increasing offsets "
                    f"from 0 to the {total} words counted"
                )
            _check_direct(counts, offsets.astype(np.int64), words)
            self._direct = (offsets.astype(np.int64), words)

    @property
    def _counts(self) -> sp.csr_matrix:
        """(images, words) word counts, image-major (made when first needed)."""
        if self._image_counts is None:
            self._image_counts = self._word_counts.T.tocsr()
        return self._image_counts

    @property
    def num_images(self) -> int:
        return len(self.names)

    # ----------------------------------------------------------------- words

    def words(self, descriptors: np.ndarray) -> np.ndarray:
        """(n,) int64 word of each of (n, d) descriptors (descent of the tree)."""
        x = np.ascontiguousarray(descriptors, np.float32)
        if x.ndim != 2 or (len(x) and x.shape[1] != self.dim):
            raise ValueError(
                f"vocabulary index: expected (n, {self.dim}) descriptors, got shape {x.shape}"
            )
        node = np.zeros(len(x), np.int64)
        for centres, sq in zip(self.levels, self._sq):
            child = _nearest_child(x, centres[node], sq[node]) if len(x) else node
            node = node * self.branching + child
        return node

    @property
    def has_direct_index(self) -> bool:
        """Whether the words of each image's descriptors are kept (an index of format 2)."""
        return self._direct is not None

    def image_words(self, i: int) -> np.ndarray:
        """(n,) int64 words of the indexed image ``i``'s descriptors, in their stored order."""
        if self._direct is None:
            raise ValueError("vocabulary index: this index keeps no direct index (format 1)")
        offsets, words = self._direct
        return words[offsets[i] : offsets[i + 1]].astype(np.int64)

    def nodes(self, words: np.ndarray, level: int) -> np.ndarray:
        """The ancestors at ``level`` (1 = the root's children ... depth = the words) of words."""
        depth = len(self.levels)
        if not 1 <= level <= depth:
            raise ValueError(f"vocabulary index: level must lie in [1, {depth}], got {level}")
        return np.asarray(words, np.int64) // self.branching ** (depth - level)

    def histogram(self, descriptors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(words, counts) of a set of descriptors: the distinct words and how often each."""
        return np.unique(self.words(descriptors), return_counts=True)

    # ----------------------------------------------------------------- queries

    def scores(self, descriptors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(scores (num_images,) float64 in [0, 1], shared (num_images,) int64 distinct words in
        common) of a query's descriptors against every image."""
        if len(descriptors) == 0 or self.num_images == 0:
            return np.zeros(self.num_images), np.zeros(self.num_images, np.int64)
        return self._scores(*self.histogram(descriptors))

    def _scores(self, w: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        scores = np.zeros(self.num_images)
        shared = np.zeros(self.num_images, np.int64)
        if len(w) == 0 or self.num_images == 0:
            return scores, shared
        q = c * self.idf[w]
        total = q.sum()
        if total <= 0:
            return scores, shared
        q = q / total
        inv = self._inverted
        starts, ends = inv.indptr[w], inv.indptr[w + 1]
        lengths = ends - starts
        if lengths.sum() == 0:
            return scores, shared
        # the entries of every query word's posting list, in one gather
        first = np.repeat(starts - (np.cumsum(lengths) - lengths), lengths)
        rows = first + np.arange(int(lengths.sum()))
        images = inv.indices[rows]
        scores += np.bincount(
            images, np.minimum(np.repeat(q, lengths), inv.data[rows]), self.num_images
        )
        shared += np.bincount(images, minlength=self.num_images)
        return scores, shared

    def rank(self, query: np.ndarray, k: int = 5, top: int | None = None) -> list[Vote]:
        """Images sharing a word with the query, best L1 score first (ties by name).

        ``k`` is accepted for the interface of ``RetrievalIndex.rank`` and not used; ``votes``
        of a :class:`Vote` is the number of distinct words in common, ``score`` the L1 score.
        """
        return self.rank_words(self.words(query), top)

    def rank_words(self, words: np.ndarray, top: int | None = None) -> list[Vote]:
        """:meth:`rank` of a query whose descriptors' words (:meth:`words`) are known."""
        w, c = np.unique(np.asarray(words, np.int64), return_counts=True)
        return self._ranked(*self._scores(w, c), top)

    def rank_image(self, i: int, top: int | None = None) -> list[Vote]:
        """The ranking of the indexed image ``i``'s own words (itself first)."""
        row = self._counts[i]
        return self._ranked(*self._scores(row.indices.astype(np.int64), row.data), top)

    def _ranked(self, s: np.ndarray, shared: np.ndarray, top: int | None) -> list[Vote]:
        cand = np.nonzero(shared)[0]
        if top is not None and len(cand) > top:
            part = np.argpartition(-s[cand], top - 1)[:top]
            cutoff = s[cand][part].min()
            cand = cand[s[cand] >= cutoff]
        order = sorted(cand, key=lambda i: (-s[i], self.names[i]))
        if top is not None:
            order = order[:top]
        return [Vote(int(i), self.names[i], int(shared[i]), float(s[i])) for i in order]

    # ----------------------------------------------------------------- building, saving

    @classmethod
    def build(
        cls,
        images: Iterable[tuple[str, np.ndarray]] | None = None,
        *,
        sample: np.ndarray,
        branching: int = 16,
        depth: int = 4,
        seed: int = 0,
        levels: list[np.ndarray] | None = None,
    ) -> VocabularyTreeIndex:
        """Train the tree on ``sample`` (unless ``levels`` is given) and index ``images``
        (``(name, descriptors (n, d))`` pairs, any order; kept sorted by name)."""
        if levels is None:
            levels = train_vocabulary(sample, branching, depth, seed)
        probe = cls(levels, [], sp.csr_matrix((levels[0].shape[1] ** len(levels), 0)))
        names, rows, cols, vals, direct = [], [], [], [], []
        for name, desc in sorted(images or [], key=lambda t: t[0]):
            words = probe.words(desc)
            w, c = np.unique(words, return_counts=True)
            rows.append(np.full(len(w), len(names), np.int64))
            cols.append(w)
            vals.append(c)
            direct.append(words)
            names.append(name)
        shape = (len(names), probe.num_words)
        if names:
            counts = sp.csr_matrix(
                (np.concatenate(vals), (np.concatenate(cols), np.concatenate(rows))),
                shape=shape[::-1],
            )
        else:
            counts = sp.csr_matrix(shape[::-1])
        offsets = np.concatenate([[0], np.cumsum([len(w) for w in direct], dtype=np.int64)])
        words = np.concatenate(direct) if direct else np.zeros(0, np.int64)
        return cls(levels, names, counts, (offsets, words.astype(_word_dtype(probe.num_words))))

    def to_bytes(self) -> bytes:
        """The index as bytes (``numpy.savez``: the tree, the names, the word counts word by
        word, the direct index)."""
        buf = io.BytesIO()
        c = self._word_counts
        arrays = {f"level{i}": lv for i, lv in enumerate(self.levels)}
        if self._direct is not None:
            arrays["direct_offsets"] = self._direct[0].astype(np.int64)
            arrays["direct_words"] = self._direct[1].astype(_word_dtype(self.num_words))
        np.savez(
            buf,
            format=np.array(_FORMAT),
            names=np.array(self.names, dtype=str),
            word_indptr=c.indptr.astype(np.int64),
            word_images=c.indices.astype(np.int32),
            word_counts=c.data.astype(np.uint16),
            **arrays,
        )
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> VocabularyTreeIndex:
        """The index saved by :meth:`to_bytes` (or of format 1: the word counts image by image,
        no direct index); ValueError when the bytes are not one."""
        try:
            z = _stored_arrays(data)
            version = int(z["format"])
            if version not in _READABLE:
                raise ValueError(f"format {version}, this vmserv reads {_READABLE}")
            levels = [z[f"level{i}"] for i in range(sum(k.startswith("level") for k in z))]
            names = [str(n) for n in z["names"]]
            words = levels[0].shape[1] ** len(levels)
            if version in OLD_INDEX_FORMATS:
                counts, direct = word_counts_of_old_index(z, len(names), words), None
            else:
                by_word = (z["word_counts"], z["word_images"], z["word_indptr"])
                counts = sp.csr_matrix(by_word, shape=(words, len(names)))
                direct = (z["direct_offsets"], z["direct_words"])
        except (OSError, KeyError, ValueError, IndexError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"vocabulary index: not a saved index ({exc})") from None
        return cls(levels, names, counts, direct)

    def with_direct_index(self, images: Iterable[tuple[str, np.ndarray]]) -> VocabularyTreeIndex:
        """This index's tree with the direct index of ``images`` (the upgrade of a format-1
        index): the images' words are found again by the same descent, so that the word counts
        are those of the direct index (a descriptor within rounding of two centres may change
        word). ValueError when the images are not the indexed ones."""
        again = VocabularyTreeIndex.build(
            images, sample=np.zeros((0, self.dim)), levels=self.levels
        )
        if again.names != self.names:
            raise ValueError("vocabulary index: the images are not those of the index")
        return again


def _check_levels(levels: list[np.ndarray]) -> None:
    """ValueError unless ``levels`` is a tree: level i of shape (b^i, b, d), finite centres."""
    if not levels:
        raise ValueError("vocabulary index: the tree has no level")
    first = np.shape(levels[0])
    if len(first) != 3 or first[0] != 1 or first[1] < 2 or first[2] < 1:
        raise ValueError(f"vocabulary index: the tree's root level is {first}, expected (1, b, d)")
    b, d = first[1], first[2]
    if b ** len(levels) > 1 << 32:
        raise ValueError(f"vocabulary index: {b}^{len(levels)} words (at most 2^32)")
    for i, level in enumerate(levels):
        if np.shape(level) != (b**i, b, d):
            raise ValueError(
                f"vocabulary index: the tree's level {i} is {np.shape(level)}, expected "
                f"{(b**i, b, d)}"
            )
        if not np.issubdtype(np.asarray(level).dtype, np.floating) or not np.all(
            np.isfinite(level)
        ):
            raise ValueError(f"vocabulary index: the tree's level {i} holds non-finite centres")


def _check_counts(counts: sp.csr_matrix) -> None:
    """ValueError unless the (words, images) word counts are in range: the row pointers rise
    from 0 to the entries, each entry an image of the index with a positive count."""
    words, images = counts.shape
    ptr, idx, val = counts.indptr, counts.indices, counts.data
    if ptr.shape != (words + 1,) or ptr[0] != 0 or ptr[-1] != len(idx) or len(val) != len(idx):
        raise ValueError(
            f"vocabulary index: the word counts' pointers ({len(ptr)}, ending at {ptr[-1]}) do not "
            f"fit {words} words and {len(idx)} entries"
        )
    if np.any(np.diff(ptr) < 0):
        raise ValueError("vocabulary index: the word counts' pointers decrease")
    if len(idx) and (int(idx.min()) < 0 or int(idx.max()) >= images):
        raise ValueError(
            f"vocabulary index: the word counts name image {int(idx.max())} (or "
            f"{int(idx.min())}); the index has {images} images"
        )
    if len(val) and not (np.all(np.isfinite(val)) and np.min(val) > 0):
        raise ValueError("vocabulary index: the word counts are not all positive")


def _check_direct(counts: sp.csr_matrix, offsets: np.ndarray, words: np.ndarray) -> None:
    """ValueError unless each image's direct words are the words its counts say: in range, and
    per image the same number, sum and sum of squares of words as its column of the counts."""
    num_words, images = counts.shape
    if not np.issubdtype(words.dtype, np.integer):
        raise ValueError(f"vocabulary index: the direct words are {words.dtype}, not integers")
    if len(words) and (int(words.min()) < 0 or int(words.max()) >= num_words):
        raise ValueError(
            f"vocabulary index: the direct index holds word {int(words.max())} (or "
            f"{int(words.min())}); the tree has {num_words} words"
        )
    w = words.astype(np.int64)
    row = np.repeat(np.arange(num_words, dtype=np.float64), np.diff(counts.indptr))
    c = np.asarray(counts.data, dtype=np.float64)
    for power in (1, 2):
        cs = np.concatenate([[0.0], np.cumsum(w.astype(np.float64) ** power)])
        direct = cs[offsets[1:]] - cs[offsets[:-1]]
        counted = np.bincount(counts.indices, c * row**power, images)
        if not np.allclose(direct, counted, rtol=1e-9, atol=0.5):
            i = int(np.argmax(~np.isclose(direct, counted, rtol=1e-9, atol=0.5)))
            raise ValueError(
                f"vocabulary index: the direct index of image {i} is not the words it counts"
            )


def _stored_arrays(data: bytes) -> dict[str, np.ndarray]:
    """The arrays of an uncompressed ``numpy.savez`` archive, read in place: views into ``data``
    (read-only), not copies. ``numpy.load`` copies every member; a 10 000-image index is 77 MB,
    and on this platform fresh memory costs more than the reading itself."""
    out = {}
    view = memoryview(data)
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        for info in archive.infolist():
            if info.compress_type != zipfile.ZIP_STORED or not info.filename.endswith(".npy"):
                raise ValueError(f"member {info.filename!r} is not a stored .npy array")
            # the local header: 30 bytes, then the name and the extra field, then the data
            name_len, extra_len = struct.unpack(
                "<HH", data[info.header_offset + 26 : info.header_offset + 30]
            )
            start = info.header_offset + 30 + name_len + extra_len
            member = io.BytesIO(view[start : start + min(info.file_size, 65536)])
            version = np.lib.format.read_magic(member)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(member)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(member)
            else:
                raise ValueError(f"member {info.filename!r}: .npy version {version}")
            if dtype.hasobject or fortran:
                raise ValueError(f"member {info.filename!r} is not a C-ordered plain array")
            count = int(np.prod(shape, dtype=np.int64))
            offset = start + member.tell()
            if offset + count * dtype.itemsize > start + info.file_size:
                raise ValueError(f"member {info.filename!r} is shorter than its header says")
            arr = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
            out[info.filename[: -len(".npy")]] = arr.reshape(shape)
    return out


def _word_dtype(num_words: int) -> type:
    return np.uint16 if num_words <= 1 << 16 else np.uint32


def sample_descriptors(
    images: Iterator[tuple[str, np.ndarray]], num_images: int, size: int, seed: int = 0
) -> np.ndarray:
    """About ``size`` descriptors drawn evenly from ``num_images`` images (seeded), (S, d)."""
    rng = np.random.default_rng(seed)
    per = max(1, math.ceil(size / max(num_images, 1)))
    blocks = []
    for _, d in images:
        take = rng.permutation(len(d))[:per] if len(d) > per else np.arange(len(d))
        blocks.append(d[np.sort(take)])
    if not blocks:
        raise ValueError("vocabulary: no descriptors to sample")
    return np.concatenate(blocks).astype(np.float32)
