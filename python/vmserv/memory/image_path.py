"""The image path: what the planner hands to the controller (Sections II.C and III).

An image path is the ordered sequence psi_0 (initial) ... psi_N (desired) of N + 1 images, each
with its interest points in pixels and a global point id per point. Ids chain along the path: the
same 3D point seen in several images of the path has one id, so the matching set M_i between
psi_i and psi_{i+1} is the set of ids the two images share. The N pixel homographies
``collineations[i]`` = iG_{i+1} map psi_{i+1} to psi_i: p_i ~ iG_{i+1} p_{i+1}.

Beyond the plane, ``edge_models[i]`` says which model verified the pair (i, i + 1):
``"homography"`` or ``"fundamental"``; for a fundamental edge ``collineations[i]`` is the
homography fitted to that edge's inliers (its best planar approximation, a local warp only).
``structure`` holds the local 3D reconstruction of a non-planar path
(``vmserv.memory.path_structure.PathStructure``), None for a planar one.

File format: version 2 adds ``edge_models`` and ``structure``; a version-1 file reads as a
planar path (all edges homographies, no structure).
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vmserv.memory.path_structure import PathStructure

FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
EDGE_MODELS = ("homography", "fundamental")


class _VersionError(ValueError):
    """An image path file of another format version."""


@dataclass
class ImagePath:
    """An image path.

    Attributes
    ----------
    names : list of str
        N + 1 image names (base image names, or the query images' file names).
    points : list of ndarray
        Per image, (n_i, 2) float64 pixel coordinates (u, v) of its interest points.
    point_ids : list of ndarray
        Per image, (n_i,) int64 global point ids, unique within an image, chained along the path.
    collineations : list of ndarray
        N (3, 3) float64 pixel homographies iG_{i+1}: p_i ~ iG_{i+1} p_{i+1}.
    camera : dict
        Intrinsics ``{"px", "py", "u0", "v0", "width", "height"}`` of all the images.
    images : list of ndarray, optional
        Per image, the (H, W) uint8 grey image, for figures and for checks; may be empty.
    meta : dict
        Free-form provenance (memory path, votes, ...), saved as JSON.
    edge_models : list of str
        N models, one per consecutive pair (i, i + 1): "homography" or "fundamental" (default
        all "homography").
    structure : PathStructure or None
        Poses iM0 and per-point depths of a non-planar path, None for a planar path.
    """

    names: list[str]
    points: list[np.ndarray]
    point_ids: list[np.ndarray]
    collineations: list[np.ndarray]
    camera: dict
    images: list[np.ndarray] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    edge_models: list[str] = field(default_factory=list)
    structure: PathStructure | None = None

    def __post_init__(self) -> None:
        if not self.edge_models:
            self.edge_models = ["homography"] * max(len(self.names) - 1, 0)
        self.edge_models = [str(m) for m in self.edge_models]
        self.points = [np.ascontiguousarray(p, np.float64).reshape(-1, 2) for p in self.points]
        self.point_ids = [np.ascontiguousarray(i, dtype=np.int64).ravel() for i in self.point_ids]
        self.collineations = [np.asarray(G, dtype=np.float64) for G in self.collineations]
        self.validate()

    @property
    def num_images(self) -> int:
        return len(self.names)

    def validate(self) -> None:
        """Raise ValueError naming the first inconsistency."""
        n = len(self.names)
        if n < 2:
            raise ValueError(f"image path: needs at least 2 images, got {n}")
        if len(self.points) != n or len(self.point_ids) != n:
            raise ValueError(
                f"image path: {n} names but {len(self.points)} point arrays and "
                f"{len(self.point_ids)} id arrays"
            )
        if len(self.collineations) != n - 1:
            raise ValueError(
                f"image path: {n} images need {n - 1} collineations, got {len(self.collineations)}"
            )
        for i, (p, ids) in enumerate(zip(self.points, self.point_ids)):
            if len(p) != len(ids):
                raise ValueError(f"image path: image {i} has {len(p)} points but {len(ids)} ids")
            if not np.all(np.isfinite(p)):
                raise ValueError(f"image path: image {i} has non-finite point coordinates")
            if len(np.unique(ids)) != len(ids):
                raise ValueError(f"image path: image {i} has repeated point ids")
        for i, G in enumerate(self.collineations):
            if G.shape != (3, 3) or not np.all(np.isfinite(G)):
                raise ValueError(f"image path: collineation {i} is not a finite 3x3 matrix")
        for key in ("px", "py", "u0", "v0", "width", "height"):
            if key not in self.camera:
                raise ValueError(f"image path: camera intrinsics lack '{key}'")
        if self.images and len(self.images) != n:
            raise ValueError(f"image path: {n} names but {len(self.images)} images")
        if len(self.edge_models) != n - 1:
            raise ValueError(
                f"image path: {n} images need {n - 1} edge models, got {len(self.edge_models)}"
            )
        for i, m in enumerate(self.edge_models):
            if m not in EDGE_MODELS:
                raise ValueError(
                    f"image path: edge model {i} is {m!r}, not one of {', '.join(EDGE_MODELS)}"
                )
        if self.structure is not None:
            try:
                self.structure.validate([len(p) for p in self.points])
            except ValueError as exc:
                raise ValueError(f"image path: {exc}") from None

    @property
    def is_planar(self) -> bool:
        """Every edge is a homography."""
        return all(m == "homography" for m in self.edge_models)

    def matching_set(self, i: int) -> np.ndarray:
        """Ids of M_i, the points matched between psi_i and psi_{i+1} (sorted)."""
        return np.intersect1d(self.point_ids[i], self.point_ids[i + 1])

    def save(self, path: str | Path) -> Path:
        """Write the path to one ``.npz`` file (written to a temporary name, then renamed)."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        arrays: dict[str, np.ndarray] = {}
        for i in range(self.num_images):
            arrays[f"points_{i}"] = self.points[i]
            arrays[f"ids_{i}"] = self.point_ids[i]
            if self.images:
                arrays[f"image_{i}"] = np.asarray(self.images[i], dtype=np.uint8)
        for i, G in enumerate(self.collineations):
            arrays[f"G_{i}"] = G
        header = {
            "format_version": FORMAT_VERSION,
            "names": self.names,
            "camera": self.camera,
            "has_images": bool(self.images),
            "meta": self.meta,
            "edge_models": self.edge_models,
            "structure": None,
        }
        if self.structure is not None:
            header["structure"], s_arrays = self.structure.to_arrays()
            arrays.update(s_arrays)
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> ImagePath:
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"image path file not found: {path}")
        try:
            with np.load(path) as z:
                header = json.loads(bytes(z["header"]).decode())
                version = header.get("format_version")
                if version not in READABLE_VERSIONS:
                    raise _VersionError(
                        f"image path {path}: format version {version} is not supported "
                        f"(this vmserv reads versions {', '.join(map(str, READABLE_VERSIONS))})"
                    )
                n = len(header["names"])
                structure = None
                if version >= 2 and header.get("structure") is not None:
                    structure = PathStructure.from_arrays(header["structure"], z, n)
                return cls(
                    names=list(header["names"]),
                    points=[z[f"points_{i}"] for i in range(n)],
                    point_ids=[z[f"ids_{i}"] for i in range(n)],
                    collineations=[z[f"G_{i}"] for i in range(n - 1)],
                    camera=dict(header["camera"]),
                    images=[z[f"image_{i}"] for i in range(n)] if header["has_images"] else [],
                    meta=dict(header.get("meta", {})),
                    edge_models=list(header["edge_models"]) if version >= 2 else [],
                    structure=structure,
                )
        except _VersionError:
            raise
        except (ValueError, KeyError, TypeError, AttributeError, EOFError, zipfile.BadZipFile,
                UnicodeDecodeError) as exc:  # fmt: skip
            reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            raise ValueError(
                f"image path {path}: not a readable image path file ({reason}); write it again "
                "with vmserv plan"
            ) from None
