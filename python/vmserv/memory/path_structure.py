"""Local 3D structure along an image path: the path images' poses and their points' depths.

For a path whose scene is not planar, the planner reconstructs, up to one global scale, the pose
of each path image's camera and the 3D position of the points the path images share
(docs/nonplanar.md). This module holds the reconstruction, ``reconstruct_path_structure``, and
its settings; the result, ``PathStructure`` (its frames and scale), is the record of
:mod:`vmserv.memory.path_structure_record`.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar

import cv2
import numpy as np
from pydantic import BeforeValidator

from vmserv.geometry.poses import invert_pose
from vmserv.memory.path_structure_record import STATUS_OK, PathStructure
from vmserv.memory.point_pairs import camera_matrix, normalized
from vmserv.memory.relative_pose import RelativePose, relative_pose
from vmserv.schema import Settings, check_number, integer_in, number_in


def _parallax(value: Any) -> float:
    """A parallax angle in [0, 90) degrees."""
    angle = check_number(value)
    if not 0.0 <= angle < 90.0:
        raise ValueError(f"expected an angle in [0, 90) degrees, got {value!r}")
    return angle


class ReconstructionSettings(Settings):
    """How a path's structure is reconstructed.

    Attributes
    ----------
    threshold_px : float
        RANSAC threshold of the essential matrix (epipolar distance) and of PnP (reprojection).
    min_parallax_deg : float
        An edge whose median rotation-compensated parallax is below it is degenerate: its
        pose comes from the points already reconstructed (PnP), not from E.
    min_point_parallax_deg : float
        A point is triangulated only from two views whose rays meet at least at this angle.
    max_reprojection_px : float
        A triangulated point is kept only if it reprojects within this in every view seeing it.
    min_points : int
        Fewest points for an essential matrix, for the scale from one pair to the next, for PnP.
    seed : int
        RANSAC seed (OpenCV's ``cv2.setRNGSeed``), for repeatable results.
    """

    where: ClassVar[str] = "reconstruction settings"
    threshold_px: number_in(0.0, above=True) = 1.0
    min_parallax_deg: Annotated[float, BeforeValidator(_parallax)] = 1.0
    min_point_parallax_deg: Annotated[float, BeforeValidator(_parallax)] = 0.5
    max_reprojection_px: number_in(0.0, above=True) = 2.0
    min_points: integer_in(6) = 12
    seed: integer_in() = 0


def _project(M: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalized (x, y) (k, 2) and depths (k,) of points X (k, 3) seen from pose M (4, 4)."""
    Xc = X @ M[:3, :3].T + M[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        return Xc[:, :2] / Xc[:, 2:], Xc[:, 2]


def _triangulate_views(Ms: list[np.ndarray], xs: list[np.ndarray]) -> np.ndarray:
    """Linear (DLT) triangulation of k points from v >= 2 views: poses Ms (cMw) and
    normalized coordinates xs (each (k, 2)); (k, 3) world points."""
    k = len(xs[0])
    A = np.zeros((k, 2 * len(Ms), 4))
    for v, (M, x) in enumerate(zip(Ms, xs)):
        P = M[:3]
        A[:, 2 * v] = x[:, :1] * P[2] - P[0]
        A[:, 2 * v + 1] = x[:, 1:2] * P[2] - P[1]
    _, _, Vt = np.linalg.svd(A)
    Xh = Vt[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        return Xh[:, :3] / Xh[:, 3:]


def _ray_angle_deg(Ma: np.ndarray, Mb: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(k,) angle at X between the rays to the two camera centres, degrees."""
    ca = -Ma[:3, :3].T @ Ma[:3, 3]
    cb = -Mb[:3, :3].T @ Mb[:3, 3]
    ra, rb = X - ca, X - cb
    cos = np.sum(ra * rb, axis=1) / (np.linalg.norm(ra, axis=1) * np.linalg.norm(rb, axis=1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


class _Reconstruction:
    """The incremental reconstruction of one path, in the frame of its seed image."""

    def __init__(self, points, point_ids, matches, camera, names, settings):
        self.K = camera_matrix(camera)
        self.f = 0.5 * (self.K[0, 0] + self.K[1, 1])
        self.x = [normalized(p, self.K) for p in points]
        self.ids = point_ids
        self.matches = matches
        self.names = names
        self.s = settings
        n = len(points)
        self.M: list[np.ndarray | None] = [None] * n
        self.X: dict[int, np.ndarray] = {}  # point id -> position in the seed frame

    def edge(self, i: int) -> str:
        return f"edge {i} ({self.names[i]} - {self.names[i + 1]})"

    def triangulate_edge(self, i: int, inliers: np.ndarray) -> None:
        """Triangulate the matches of edge i (its E inliers) not reconstructed yet."""
        m = self.matches[i][inliers]
        ids = self.ids[i][m[:, 0]]
        new = np.array([int(k) not in self.X for k in ids], bool)
        if not new.any():
            return
        m, ids = m[new], ids[new]
        Ma, Mb = self.M[i], self.M[i + 1]
        xa, xb = self.x[i][m[:, 0]], self.x[i + 1][m[:, 1]]
        X = _triangulate_views([Ma, Mb], [xa, xb])
        ok = self._good(X, [(Ma, xa), (Mb, xb)])
        ok &= _ray_angle_deg(Ma, Mb, X) >= self.s.min_point_parallax_deg
        for k, Xk in zip(ids[ok], X[ok]):
            self.X[int(k)] = Xk

    def _good(self, X: np.ndarray, views) -> np.ndarray:
        ok = np.all(np.isfinite(X), axis=1)
        for M, x in views:
            proj, z = _project(M, X)
            err = self.f * np.linalg.norm(proj - x, axis=1)
            ok &= (z > 0) & (err <= self.s.max_reprojection_px)
        return ok

    def known(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(indices of image i's points that are reconstructed, their 3D positions)."""
        js = [j for j, k in enumerate(self.ids[i]) if int(k) in self.X]
        if not js:
            return np.zeros(0, np.int64), np.zeros((0, 3))
        return np.array(js), np.array([self.X[int(self.ids[i][j])] for j in js])

    def pnp(self, i: int) -> tuple[np.ndarray | None, str]:
        """Image i's pose from its reconstructed points (RANSAC PnP, refined)."""
        js, X = self.known(i)
        if len(js) < self.s.min_points:
            return None, f"only {len(js)} of its points are reconstructed (< {self.s.min_points})"
        cv2.setRNGSeed(self.s.seed)
        img = np.ascontiguousarray(self.x[i][js], np.float64)
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            X, img, np.eye(3), None, reprojectionError=self.s.threshold_px / self.f,
            iterationsCount=1000, confidence=0.999, flags=cv2.SOLVEPNP_EPNP,
        )  # fmt: skip
        if not ok or inl is None or len(inl) < self.s.min_points:
            n_in = 0 if inl is None else len(inl)
            return None, f"PnP found {n_in} consistent points (< {self.s.min_points})"
        inl = inl.ravel()
        rvec, tvec = cv2.solvePnPRefineLM(X[inl], img[inl], np.eye(3), None, rvec, tvec)
        M = np.eye(4)
        M[:3, :3] = cv2.Rodrigues(rvec)[0]
        M[:3, 3] = tvec.ravel()
        return M, "ok"

    def chain_scale(self, i: int, rel: RelativePose) -> tuple[float | None, str]:
        """The length of edge i's baseline in the reconstruction's scale, from the depths in
        image i of the points edge i shares with the points already reconstructed."""
        m = self.matches[i][rel.inliers]
        ids = self.ids[i][m[:, 0]]
        shared = np.array([int(k) in self.X for k in ids], bool)
        if shared.sum() < self.s.min_points:
            return None, (
                f"it shares only {int(shared.sum())} reconstructed points with the previous "
                f"edges (< {self.s.min_points})"
            )
        m = m[shared]
        X_known = np.array([self.X[int(k)] for k in ids[shared]])
        _, z_known = _project(self.M[i], X_known)
        Mb = rel.bMa  # unit baseline, frame a = image i
        X_unit = _triangulate_views([np.eye(4), Mb], [self.x[i][m[:, 0]], self.x[i + 1][m[:, 1]]])
        z_unit = X_unit[:, 2]
        ok = (z_unit > 0) & (z_known > 0) & np.isfinite(z_unit)
        ok &= _ray_angle_deg(np.eye(4), Mb, X_unit) >= self.s.min_point_parallax_deg
        if ok.sum() < self.s.min_points:
            return None, (
                f"only {int(ok.sum())} of its shared points triangulate in front of both "
                f"cameras (< {self.s.min_points})"
            )
        return float(np.median(z_known[ok] / z_unit[ok])), "ok"

    def refine_points(self) -> None:
        """Triangulate every point again from all the posed views that see it; drop the points
        that then reproject beyond max_reprojection_px in a view or lie behind one."""
        obs: dict[int, list[tuple[int, int]]] = {}
        for i, M in enumerate(self.M):
            if M is None:
                continue
            for j, k in enumerate(self.ids[i]):
                if int(k) in self.X:
                    obs.setdefault(int(k), []).append((i, j))
        for k, views in obs.items():
            if len(views) < 2:
                continue
            Ms = [self.M[i] for i, _ in views]
            xs = [self.x[i][j][None] for i, j in views]
            X = _triangulate_views(Ms, xs)
            if self._good(X, list(zip(Ms, xs)))[0]:
                self.X[k] = X[0]
            elif not self._good(self.X[k][None], list(zip(Ms, xs)))[0]:
                del self.X[k]

    def bundle_adjust(self, fixed: int) -> None:
        """Refine every posed image (but ``fixed``, the gauge) and every point with two views or
        more by robust least squares on the reprojection errors (scipy's ``least_squares``,
        Huber loss at 1 px, sparse Jacobian); then drop the points that still reproject beyond
        ``max_reprojection_px`` in a view."""
        from scipy.optimize import least_squares
        from scipy.sparse import lil_matrix
        from scipy.spatial.transform import Rotation

        posed = [i for i, M in enumerate(self.M) if M is not None]
        free = [i for i in posed if i != fixed]
        slot = {i: k for k, i in enumerate(free)}
        obs_img, obs_pt, obs_x = [], [], []
        pids = sorted(self.X)
        pslot = {k: j for j, k in enumerate(pids)}
        for i in posed:
            for j, k in enumerate(self.ids[i]):
                if int(k) in pslot:
                    obs_img.append(i)
                    obs_pt.append(pslot[int(k)])
                    obs_x.append(self.x[i][j])
        if not free or 2 * len(obs_img) <= 6 * len(free) + 3 * len(pids):
            return  # fewer residuals than unknowns
        obs_img, obs_pt, obs_x = np.array(obs_img), np.array(obs_pt), np.array(obs_x)
        n_cam, n_pt = len(free), len(pids)
        x0 = np.concatenate(
            [np.concatenate([Rotation.from_matrix(self.M[i][:3, :3]).as_rotvec(), self.M[i][:3, 3]])
             for i in free]
            + [np.array([self.X[k] for k in pids]).ravel()]
        )  # fmt: skip
        fixed_R, fixed_t = self.M[fixed][:3, :3], self.M[fixed][:3, 3]
        cam_of_obs = np.array([slot.get(int(i), -1) for i in obs_img])

        def residuals(q: np.ndarray) -> np.ndarray:
            cams = q[: 6 * n_cam].reshape(n_cam, 6)
            X = q[6 * n_cam :].reshape(n_pt, 3)[obs_pt]
            R = np.empty((len(obs_img), 3, 3))
            t = np.empty((len(obs_img), 3))
            own = cam_of_obs >= 0
            R[own] = Rotation.from_rotvec(cams[cam_of_obs[own], :3]).as_matrix()
            t[own] = cams[cam_of_obs[own], 3:]
            R[~own], t[~own] = fixed_R, fixed_t
            Xc = np.einsum("nij,nj->ni", R, X) + t
            z = np.where(np.abs(Xc[:, 2]) < 1e-9, 1e-9, Xc[:, 2])
            return (self.f * (Xc[:, :2] / z[:, None] - obs_x)).ravel()

        J = lil_matrix((2 * len(obs_img), len(x0)), dtype=np.int8)
        rows = np.arange(len(obs_img))
        for c in range(6):
            own = cam_of_obs >= 0
            J[2 * rows[own], 6 * cam_of_obs[own] + c] = 1
            J[2 * rows[own] + 1, 6 * cam_of_obs[own] + c] = 1
        for c in range(3):
            J[2 * rows, 6 * n_cam + 3 * obs_pt + c] = 1
            J[2 * rows + 1, 6 * n_cam + 3 * obs_pt + c] = 1
        sol = least_squares(
            residuals, x0, jac_sparsity=J, loss="huber", f_scale=1.0, method="trf",
            x_scale="jac", max_nfev=50,
        )  # fmt: skip
        if not np.all(np.isfinite(sol.x)):
            return
        cams = sol.x[: 6 * n_cam].reshape(n_cam, 6)
        for i in free:
            M = np.eye(4)
            M[:3, :3] = Rotation.from_rotvec(cams[slot[i], :3]).as_matrix()
            M[:3, 3] = cams[slot[i], 3:]
            self.M[i] = M
        X = sol.x[6 * n_cam :].reshape(n_pt, 3)
        err = np.linalg.norm(residuals(sol.x).reshape(-1, 2), axis=1)
        worst = np.zeros(n_pt)
        np.maximum.at(worst, obs_pt, err)
        for k, Xk, w in zip(pids, X, worst):
            if w <= self.s.max_reprojection_px:
                self.X[k] = Xk
            else:
                del self.X[k]


def reconstruct_path_structure(
    points: list[np.ndarray],
    point_ids: list[np.ndarray],
    matches: list[np.ndarray],
    camera: dict,
    names: list[str] | None = None,
    settings: ReconstructionSettings | None = None,
) -> PathStructure:
    """Local 3D along a path: the poses iM0 and the points' depths, up to one global scale.

    For each edge (i, i + 1) the relative pose comes from the essential matrix of its matches
    (``relative_pose.relative_pose``: five-point RANSAC, cheirality, the parallax check).
    The first edge with enough parallax fixes the frame and the scale (its baseline is 1) and
    its matches are triangulated; each next edge's baseline is scaled by the points it shares
    with those already reconstructed (the median ratio of their depths in image i), and its
    new points are triangulated. An edge with too little parallax (a pure rotation, too short
    a baseline) has no usable translation direction: its far image is placed by PnP on the
    points already reconstructed instead; so are the images before the first usable edge.
    Every point is finally triangulated again from all the posed views that see it and kept
    only if it lies in front of them and reprojects within ``max_reprojection_px``; a bundle
    adjustment (robust least squares on all the reprojection errors, the seed image fixed)
    then refines the poses and the points together, and the seed edge's baseline is set back
    to 1.

    Parameters
    ----------
    points : list of ndarray
        Per path image, (n_i, 2) pixel coordinates (u, v).
    point_ids : list of ndarray
        Per image, (n_i,) int64 global ids chained along the path.
    matches : list of ndarray
        N arrays (m_i, 2) of point indices (in image i, in image i + 1) of the verified
        matches of each edge.
    camera : dict
        Intrinsics ``{"px", "py", "u0", "v0", ...}`` of all the images.
    names : list of str, optional
        Image names, for the status.
    settings : ReconstructionSettings, optional

    Returns
    -------
    PathStructure
        ``status`` "ok" when every image is placed; otherwise a sentence naming the edge where
        the chain broke and why (the images beyond it have all-NaN poses and NaN depths).
        ``edge_notes`` says, per edge, how its far image was placed.
    """
    s = settings or ReconstructionSettings()
    points, point_ids, matches, names = _checked_path(points, point_ids, matches, names)
    r = _Reconstruction(points, point_ids, matches, camera, names, s)
    rel = _edge_poses(points, matches, camera, s)
    seed_edge = next((i for i, p in enumerate(rel) if not p.degenerate), None)
    if seed_edge is None:
        why = "; ".join(f"{r.edge(i)}: {p.status}" for i, p in enumerate(rel))
        return _unreconstructed(
            points, f"no edge of the path gives a relative pose from its essential matrix ({why})"
        )
    notes = ["" for _ in rel]
    _place_seed_edge(r, rel, seed_edge, notes)
    status = _place_forward(r, rel, seed_edge, notes)
    broken = _place_backward(r, rel, seed_edge, notes)
    if broken is not None:
        return _unreconstructed(points, broken, notes)
    r.refine_points()
    r.bundle_adjust(fixed=seed_edge)
    _restore_unit_baseline(r, seed_edge)
    return _structure_in_frame0(r, status, notes)


def _checked_path(
    points: list[np.ndarray],
    point_ids: list[np.ndarray],
    matches: list[np.ndarray],
    names: list[str] | None,
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[str]]:
    """The path's arrays as (n_i, 2) float64, (n_i,) int64 and (m_i, 2) int64, and its names
    (``psi_i`` when not given); ValueError when their numbers disagree or a match indexes no
    point."""
    n = len(points)
    if n < 2 or len(point_ids) != n or len(matches) != n - 1:
        raise ValueError(
            f"reconstruct_path_structure: {n} point arrays, {len(point_ids)} id arrays and "
            f"{len(matches)} match arrays (need N + 1, N + 1 and N, N >= 1)"
        )
    names = list(names) if names is not None else [f"psi_{i}" for i in range(n)]
    points = [np.asarray(p, np.float64).reshape(-1, 2) for p in points]
    point_ids = [np.asarray(k, np.int64).ravel() for k in point_ids]
    matches = [np.asarray(m, np.int64).reshape(-1, 2) for m in matches]
    for i, m in enumerate(matches):
        if len(m) and (
            m.min() < 0 or m[:, 0].max() >= len(points[i]) or m[:, 1].max() >= len(points[i + 1])
        ):
            raise ValueError(f"reconstruct_path_structure: edge {i}'s matches index no point")
    return points, point_ids, matches, names


def _edge_poses(
    points: list[np.ndarray], matches: list[np.ndarray], camera: dict, s: ReconstructionSettings
) -> list[RelativePose]:
    """Each edge's relative pose from the essential matrix of its matches."""
    return [
        relative_pose(
            points[i][matches[i][:, 0]], points[i + 1][matches[i][:, 1]], camera,
            threshold_px=s.threshold_px, min_inliers=s.min_points,
            min_parallax_deg=s.min_parallax_deg, seed=s.seed,
        )
        for i in range(len(matches))
    ]  # fmt: skip


def _place_seed_edge(r: _Reconstruction, rel: list[RelativePose], k: int, notes: list[str]) -> None:
    """The seed edge k fixes the frame (image k's) and the scale (its baseline is 1); its
    matches are triangulated."""
    r.M[k] = np.eye(4)
    r.M[k + 1] = rel[k].bMa.copy()
    r.triangulate_edge(k, rel[k].inliers)
    notes[k] = (
        f"essential matrix (median parallax {rel[k].median_parallax_deg:.1f} deg), baseline 1"
    )


def _place_forward(r: _Reconstruction, rel: list[RelativePose], k: int, notes: list[str]) -> str:
    """Place the images after the seed edge k, edge by edge: from the edge's essential matrix,
    its baseline scaled by the shared points, or else by PnP on the points reconstructed so
    far; then triangulate the edge's new points. The status: ``STATUS_OK``, or where the chain
    broke (the images beyond it stay unplaced)."""
    n = len(r.M)
    for i in range(k + 1, n - 1):
        p = rel[i]
        placed = None
        why = p.status
        if not p.degenerate:
            scale, why = r.chain_scale(i, p)
            if scale is not None:
                step = p.bMa.copy()
                step[:3, 3] *= scale
                placed = step @ r.M[i]
                notes[i] = (
                    f"essential matrix (median parallax {p.median_parallax_deg:.1f} deg), "
                    f"scale chained by the shared points"
                )
        if placed is None:
            placed, why_pnp = r.pnp(i + 1)
            if placed is None:
                notes[i] = "chain broken"
                return (
                    f"the chain breaks at {r.edge(i)}: no pose from its essential matrix "
                    f"({why}) and none from the points reconstructed so far ({why_pnp}); "
                    + (
                        f"image {i + 1} is not reconstructed"
                        if i + 1 == n - 1
                        else f"images {i + 1} to {n - 1} are not reconstructed"
                    )
                )
            notes[i] = f"{why}: the pose of image {i + 1} from its reconstructed points (PnP)"
        r.M[i + 1] = placed
        if not p.degenerate:
            r.triangulate_edge(i, p.inliers)
    return STATUS_OK


def _place_backward(
    r: _Reconstruction, rel: list[RelativePose], k: int, notes: list[str]
) -> str | None:
    """Place the images before the seed edge k by PnP on the points reconstructed after them;
    None, or the status saying where the chain broke (then no pose can be expressed in image
    0's frame)."""
    for i in range(k - 1, -1, -1):
        placed, why_pnp = r.pnp(i)
        if placed is None:
            notes[i] = "chain broken"
            return (
                f"the chain breaks at {r.edge(i)}: {rel[i].status}, and image {i} cannot be "
                f"placed from the points reconstructed after it ({why_pnp}); no pose is "
                f"expressed in image 0's frame"
            )
        r.M[i] = placed
        notes[i] = f"{rel[i].status}: the pose of image {i} from its reconstructed points (PnP)"
    return None


def _restore_unit_baseline(r: _Reconstruction, k: int) -> None:
    """Scale the poses and the points so that the seed edge k's baseline is 1 again (the bundle
    adjustment may have changed it)."""
    base = np.linalg.norm((r.M[k + 1] @ invert_pose(r.M[k]))[:3, 3])
    if np.isfinite(base) and base > 0:
        for i, M in enumerate(r.M):
            if M is not None:
                r.M[i] = M.copy()
                r.M[i][:3, 3] /= base
        r.X = {key: X / base for key, X in r.X.items()}


def _unreconstructed(points, status: str, notes: list[str] | None = None) -> PathStructure:
    n = len(points)
    return PathStructure(
        poses=[np.full((4, 4), np.nan) for _ in range(n)],
        depths=[np.full(len(p), np.nan) for p in points],
        reprojection_rms_px=[float("nan")] * (n - 1),
        status=status,
        reconstructed=[False] * n,
        edge_notes=notes or ["not reconstructed"] * (n - 1),
    )


def _structure_in_frame0(r: _Reconstruction, status: str, notes: list[str]) -> PathStructure:
    n = len(r.M)
    kM0 = invert_pose(r.M[0])
    poses = [np.full((4, 4), np.nan) if M is None else M @ kM0 for M in r.M]
    ids = np.array(sorted(r.X), np.int64)
    Xk = np.array([r.X[int(k)] for k in ids]).reshape(-1, 3)
    X0 = Xk @ r.M[0][:3, :3].T + r.M[0][:3, 3] if len(ids) else np.zeros((0, 3))
    depths, errs = [], []
    for i in range(n):
        d = np.full(len(r.ids[i]), np.nan)
        if r.M[i] is not None:
            js, X = r.known(i)
            if len(js):
                d[js] = _project(r.M[i], X)[1]
        depths.append(d)
    for i in range(n - 1):
        if r.M[i] is None or r.M[i + 1] is None:
            errs.append(float("nan"))
            continue
        m = r.matches[i]
        ids_i = r.ids[i][m[:, 0]] if len(m) else np.zeros(0, np.int64)
        sel = np.array([int(k) in r.X for k in ids_i], bool)
        if not sel.any():
            errs.append(float("nan"))
            continue
        X = np.array([r.X[int(k)] for k in ids_i[sel]])
        e = []
        for img, col in ((i, 0), (i + 1, 1)):
            proj, _ = _project(r.M[img], X)
            e.append(r.f * np.linalg.norm(proj - r.x[img][m[sel, col]], axis=1))
        errs.append(float(np.sqrt(np.mean(np.concatenate(e) ** 2))))
    return PathStructure(
        poses=poses,
        depths=depths,
        reprojection_rms_px=errs,
        status=status,
        point_ids=ids,
        points_frame0=X0,
        reconstructed=[M is not None for M in r.M],
        edge_notes=notes,
    )


__all__ = [
    "STATUS_OK",
    "PathStructure",
    "ReconstructionSettings",
    "reconstruct_path_structure",
]
