"""Image retrieval by k-NN voting (Section II.B).

Every descriptor of the base is indexed with the image it belongs to. Each descriptor of a query
votes for the images of its k nearest base descriptors (Euclidean distance; one vote per query
descriptor and image); the images are ranked by votes. The index is an approximate one:
OpenCV's FLANN randomized kd-trees (``"flann"``, the default), or an exact brute-force search
(``"exact"``, for comparisons). docs/memory.md gives the measured times.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

BACKENDS = ("flann", "exact")

#: The most neighbours a query descriptor votes for. A point is seen by a few base images; with
#: hundreds of neighbours a descriptor votes for nearly every image, the votes tie and the
#: ranking (hence locating) silently fails, so larger values are refused.
MAX_VOTE_K = 64


@dataclass
class Vote:
    """One ranked base image: its index in the index's image list, its name and votes (and the
    score it was ranked by: the votes here, the L1 score of a vocabulary-tree index)."""

    index: int
    name: str
    votes: int
    score: float = 0.0


class RetrievalIndex:
    """A k-NN index over the descriptors of a set of images.

    Parameters
    ----------
    names : list of str
        The image names, in the order ``owners`` refers to.
    descriptors : ndarray
        (N, d) float32, all base descriptors stacked.
    owners : ndarray
        (N,) int, the index in ``names`` of the image each descriptor belongs to.
    backend : str
        ``"flann"`` (randomized kd-trees, approximate) or ``"exact"``.
    trees : int
        Number of randomized kd-trees (FLANN).
    checks : int
        Leaves visited a query (FLANN): more is slower and closer to exact.
    """

    def __init__(
        self,
        names: list[str],
        descriptors: np.ndarray,
        owners: np.ndarray,
        backend: str = "flann",
        trees: int = 4,
        checks: int = 64,
    ) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"retrieval: backend must be one of {BACKENDS}, got {backend!r}")
        self.names = list(names)
        self.descriptors = np.ascontiguousarray(descriptors, np.float32)
        self.owners = np.ascontiguousarray(owners, np.int64)
        if len(self.descriptors) != len(self.owners):
            raise ValueError("retrieval: descriptors and owners differ in length")
        self.backend = backend
        self.checks = int(checks)
        self._flann = None
        self._sq: np.ndarray | None = None
        if len(self.descriptors) == 0:
            return
        if backend == "flann":
            # FLANN draws its random trees from OpenCV's global generator: seed it for
            # repeatable indexes.
            cv2.setRNGSeed(0)
            self._flann = cv2.flann_Index(self.descriptors, {"algorithm": 1, "trees": int(trees)})
        else:
            self._sq = np.einsum("ij,ij->i", self.descriptors, self.descriptors)

    @property
    def num_images(self) -> int:
        return len(self.names)

    def nearest(self, query: np.ndarray, k: int) -> np.ndarray:
        """(n, k') int64 indices of the k nearest base descriptors of each query descriptor
        (k' = min(k, N))."""
        q = np.ascontiguousarray(query, np.float32)
        k = min(int(k), len(self.descriptors))
        if len(q) == 0 or k == 0:
            return np.zeros((len(q), 0), np.int64)
        if self._flann is not None:
            idx, _ = self._flann.knnSearch(q, k, params={"checks": self.checks})
            return np.asarray(idx, np.int64).reshape(len(q), k)
        out = np.empty((len(q), k), np.int64)
        for s in range(0, len(q), 256):  # exact: squared distances by blocks of queries
            d2 = self._sq[None, :] - 2.0 * (q[s : s + 256] @ self.descriptors.T)
            part = np.argpartition(d2, k - 1, axis=1)[:, :k]
            order = np.take_along_axis(d2, part, axis=1).argsort(axis=1)
            out[s : s + 256] = np.take_along_axis(part, order, axis=1)
        return out

    def votes(self, query: np.ndarray, k: int = 5) -> np.ndarray:
        """(num_images,) int64 votes: each query descriptor votes once for each image among its
        k nearest base descriptors."""
        nn = self.nearest(query, k)
        counts = np.zeros(self.num_images, np.int64)
        if nn.size == 0:
            return counts
        own = self.owners[np.clip(nn, 0, len(self.owners) - 1)]
        own = np.where(nn >= 0, own, -1)
        own.sort(axis=1)
        first = np.ones_like(own, bool)
        first[:, 1:] = own[:, 1:] != own[:, :-1]
        own = own[first & (own >= 0)]
        np.add.at(counts, own, 1)
        return counts

    def rank(self, query: np.ndarray, k: int = 5, top: int | None = None) -> list[Vote]:
        """Images with at least one vote, most votes first (ties by name)."""
        v = self.votes(query, k)
        order = sorted(np.nonzero(v)[0], key=lambda i: (-v[i], self.names[i]))
        if top is not None:
            order = order[:top]
        return [Vote(int(i), self.names[i], int(v[i]), float(v[i])) for i in order]
