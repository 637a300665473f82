"""The local 3D structure along an image path, as a record: the path images' poses and their
points' depths (``PathStructure``), made by
:func:`vmserv.memory.path_structure.reconstruct_path_structure` and kept in an ``ImagePath``.

Frames follow ViSP's notation: ``poses[i]`` is iM0, the pose of path image 0's camera frame in
path image i's camera frame, so that a point X0 of frame 0 is ``X_i = iM0 @ [X0, 1]`` in image
i's frame. Translations are in the path's global scale: the baseline of the first reconstructed
edge (edge 0, between psi_0 and psi_1, unless that edge has too little parallax) is 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["STATUS_OK", "PathStructure"]

STATUS_OK = "ok"


@dataclass
class PathStructure:
    """The reconstructed poses and depths of the N + 1 images of a path.

    Attributes
    ----------
    poses : list of ndarray
        N + 1 (4, 4) float64 poses iM0 (image 0's camera frame in image i's camera frame).
        An image the reconstruction could not place (``reconstructed[i]`` False) has an
        all-NaN pose.
    depths : list of ndarray
        Per image, (n_i,) float64 depth Z of each of its points in its own camera frame (same
        order as ``ImagePath.points[i]``), in the path's scale; NaN where not reconstructed.
    reprojection_rms_px : list of float
        N values: per edge (i, i + 1), the RMS reprojection error (pixels) of the reconstructed
        points the two images share, in both images (NaN when the edge has none).
    status : str
        ``"ok"``, or a sentence saying where the chain broke and why.
    point_ids : ndarray
        (m,) int64 global point ids (``ImagePath.point_ids``) of the reconstructed points.
    points_frame0 : ndarray
        (m, 3) float64 their positions in path frame 0 (path scale).
    reconstructed : list of bool
        N + 1 flags: the image's pose is known.
    edge_notes : list of str
        N notes: how each edge's far image was placed (essential matrix, PnP, broken).
    """

    poses: list[np.ndarray]
    depths: list[np.ndarray]
    reprojection_rms_px: list[float]
    status: str = STATUS_OK
    point_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    points_frame0: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    reconstructed: list[bool] = field(default_factory=list)
    edge_notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.poses = [np.asarray(M, dtype=np.float64) for M in self.poses]
        self.depths = [np.asarray(d, dtype=np.float64).ravel() for d in self.depths]
        self.reprojection_rms_px = [float(r) for r in self.reprojection_rms_px]
        self.point_ids = np.asarray(self.point_ids, dtype=np.int64).ravel()
        self.points_frame0 = np.asarray(self.points_frame0, dtype=np.float64).reshape(-1, 3)
        if not self.reconstructed:
            self.reconstructed = [bool(np.all(np.isfinite(M))) for M in self.poses]
        self.reconstructed = [bool(r) for r in self.reconstructed]
        if not self.edge_notes:
            self.edge_notes = [""] * max(len(self.poses) - 1, 0)
        self.edge_notes = [str(t) for t in self.edge_notes]
        self._index = {int(k): j for j, k in enumerate(self.point_ids)}
        self.validate()

    @property
    def ok(self) -> bool:
        """The whole path is reconstructed."""
        return self.status == STATUS_OK

    def validate(self, num_points: list[int] | None = None) -> None:
        """Raise ValueError naming the first inconsistency (``num_points``: n_i per image)."""
        n = len(self.poses)
        if n < 2:
            raise ValueError(f"path structure: needs at least 2 poses, got {n}")
        if len(self.depths) != n or len(self.reconstructed) != n:
            raise ValueError(
                f"path structure: {n} poses but {len(self.depths)} depth arrays and "
                f"{len(self.reconstructed)} reconstructed flags"
            )
        if len(self.reprojection_rms_px) != n - 1:
            raise ValueError(
                f"path structure: {n} images need {n - 1} reprojection errors, got "
                f"{len(self.reprojection_rms_px)}"
            )
        if len(self.edge_notes) != n - 1:
            raise ValueError(
                f"path structure: {n} images need {n - 1} edge notes, got {len(self.edge_notes)}"
            )
        for i, (M, done) in enumerate(zip(self.poses, self.reconstructed)):
            if M.shape != (4, 4):
                raise ValueError(f"path structure: pose {i} has shape {M.shape}, not (4, 4)")
            if done and not np.all(np.isfinite(M)):
                raise ValueError(f"path structure: pose {i} is marked reconstructed but not finite")
            if done and not np.allclose(M[3], [0, 0, 0, 1]):
                raise ValueError(f"path structure: pose {i} is not a rigid transformation")
        if num_points is not None:
            if len(num_points) != n:
                raise ValueError(f"path structure: {n} images, but the path has {len(num_points)}")
            for i, (d, m) in enumerate(zip(self.depths, num_points)):
                if len(d) != m:
                    raise ValueError(f"path structure: image {i} has {m} points, {len(d)} depths")
        if len(self.point_ids) != len(self.points_frame0):
            raise ValueError(
                f"path structure: {len(self.point_ids)} point ids but "
                f"{len(self.points_frame0)} 3D points"
            )
        if not np.all(np.isfinite(self.points_frame0)):
            raise ValueError("path structure: non-finite 3D points")
        if not self.status:
            raise ValueError("path structure: empty status")

    def point_in_frame0(self, point_id: int) -> np.ndarray:
        """(3,) position in path frame 0 of the reconstructed point of global id ``point_id``.

        Raises
        ------
        KeyError
            The point was not reconstructed.
        """
        j = self._index.get(int(point_id))
        if j is None:
            raise KeyError(f"path structure: point id {point_id} was not reconstructed")
        return self.points_frame0[j].copy()

    def points_in_frame0(self, point_ids: np.ndarray) -> np.ndarray:
        """(k, 3) positions in frame 0 of the given ids; NaN rows for ids not reconstructed."""
        ids = np.asarray(point_ids, np.int64).ravel()
        out = np.full((len(ids), 3), np.nan)
        for r, k in enumerate(ids):
            j = self._index.get(int(k))
            if j is not None:
                out[r] = self.points_frame0[j]
        return out

    def to_arrays(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(JSON header, arrays) for a file; inverse of :meth:`from_arrays`."""
        arrays = {f"S_pose_{i}": M for i, M in enumerate(self.poses)}
        arrays.update({f"S_depth_{i}": d for i, d in enumerate(self.depths)})
        arrays["S_point_ids"] = self.point_ids
        arrays["S_points_frame0"] = self.points_frame0
        header = {
            "status": self.status,
            "reprojection_rms_px": [
                None if not np.isfinite(r) else r for r in self.reprojection_rms_px
            ],
            "reconstructed": self.reconstructed,
            "edge_notes": self.edge_notes,
        }
        return header, arrays

    @classmethod
    def from_arrays(cls, header: dict, arrays, num_images: int) -> PathStructure:
        return cls(
            poses=[arrays[f"S_pose_{i}"] for i in range(num_images)],
            depths=[arrays[f"S_depth_{i}"] for i in range(num_images)],
            reprojection_rms_px=[
                float("nan") if r is None else float(r) for r in header["reprojection_rms_px"]
            ],
            status=str(header["status"]),
            point_ids=arrays["S_point_ids"],
            points_frame0=arrays["S_points_frame0"],
            reconstructed=list(header["reconstructed"]),
            edge_notes=list(header.get("edge_notes", [])),
        )
