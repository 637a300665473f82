"""Robust, then exact, estimation of a plane homography between two images' pixels.

:func:`estimate_homography` takes matched pixels of two images a and b and returns aGb with
p_a ~ aGb p_b, the inlier mask and the RMS transfer error. Two stages:

1. **Robust**: a consensus among the putative matches, by one of two estimators
   (``HomographySettings.estimator``):

   - ``"msac"``: the core's seeded MSAC (``vmserv._core.estimate_homography``, on ViSP's
     normalized DLT), refit by least squares on its consensus;
   - ``"magsac"``: OpenCV's USAC with MAGSAC++ scoring (``cv2.USAC_MAGSAC``), its random
     generator seeded from ``seed`` (``cv2.UsacParams.randomGeneratorState``), so that it is
     repeatable.

2. **Exact** (``HomographySettings.refine``): the robust stage is run ``hypotheses`` times
   from seeds derived from ``seed`` and its models ranked by their MSAC cost (one run can stop
   in a partial consensus, another set of matches than the right one's); the two cheapest are
   refined: the normalized DLT through their matches, then Levenberg-Marquardt on the 8
   parameters (h33 = 1 in conditioned coordinates; ``scipy.optimize.least_squares(method="lm")``
   with the analytic Jacobian) on the transfer errors p_a - aGb p_b. First with the matches
   within 2 and 1.5 times ``threshold_px`` (each refit kept only if it lowers the MSAC cost at
   the threshold), then with the inliers at the threshold, selected again with each refined
   model until their set no longer changes (at most ``max_refinements`` rounds). The refined
   model of lowest MSAC cost is returned.

Without ``refine`` the result is the robust stage's model after one least-squares refit kept
only if it does not lose inliers: the behaviour the memory had before the refinement existed,
kept bit for bit as the default of :class:`vmserv.memory.matching.MatchSettings`.

The measured comparison of the two estimators and of the refinement is in
``docs/perception.md``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from vmserv._core import estimate_homography as _core_msac
from vmserv._core import homography_dlt, transfer_errors
from vmserv.schema import check_number

__all__ = [
    "ESTIMATORS",
    "HomographyEstimate",
    "HomographySettings",
    "estimate_homography",
    "is_usable_homography",
    "refine_homography",
]

#: The robust estimators, the first the default.
ESTIMATORS: tuple[str, ...] = ("msac", "magsac")
#: With ``refine``: the robust runs of lowest MSAC cost that are refined.
_REFINED_RUNS = 2


#: The largest inlier threshold (pixels): beyond an image's diagonal every match is an inlier,
#: and the MSAC cost's squared threshold overflows near 1e154.
MAX_THRESHOLD_PX = 1e4


@dataclass(frozen=True)
class HomographySettings:
    """How a homography is estimated from matched pixels.

    Attributes
    ----------
    threshold_px : float
        Inlier threshold on the transfer error in image a, pixels.
    max_iterations : int
        Cap on the robust estimator's iterations.
    min_inliers : int
        Fewer inliers than this is no model.
    estimator : str
        ``"msac"`` (the core's seeded MSAC) or ``"magsac"`` (OpenCV's USAC MAGSAC++).
    refine : bool
        Refit on all inliers, Levenberg-Marquardt on the transfer error, inliers re-selected
        until stable.
    max_refinements : int
        Rounds of (re-select, refit) at most.
    confidence : float
        The robust estimator's confidence, in (0, 1).
    hypotheses : int
        With ``refine``: robust runs (seeds derived from the seed); the two of lowest MSAC cost
        are refined and the refined model of lowest cost is kept (one run can stop in a model
        that fits only part of the true matches; docs/perception.md).
    """

    threshold_px: float = 2.5
    max_iterations: int = 2000
    min_inliers: int = 12
    estimator: str = "msac"
    refine: bool = False
    max_refinements: int = 10
    confidence: float = 0.999
    hypotheses: int = 8

    def __post_init__(self) -> None:
        check_number(
            self.threshold_px, "homography settings: threshold_px", 0.0, MAX_THRESHOLD_PX,
            above=True,
        )  # fmt: skip
        if int(self.max_iterations) < 1:
            raise ValueError("homography settings: max_iterations must be at least 1")
        if int(self.min_inliers) < 4:
            raise ValueError("homography settings: min_inliers must be at least 4")
        if self.estimator not in ESTIMATORS:
            raise ValueError(
                f"homography settings: estimator must be one of {ESTIMATORS}, "
                f"got {self.estimator!r}"
            )
        if int(self.max_refinements) < 1:
            raise ValueError("homography settings: max_refinements must be at least 1")
        if int(self.hypotheses) < 1:
            raise ValueError("homography settings: hypotheses must be at least 1")
        if not 0.0 < self.confidence < 1.0:
            raise ValueError("homography settings: confidence must lie in (0, 1)")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class HomographyEstimate:
    """A homography aGb with p_a ~ aGb p_b and its support.

    Attributes
    ----------
    G : ndarray
        (3, 3) float64 aGb, pixels of b to pixels of a, scaled to unit Frobenius norm.
    inliers : ndarray
        (n,) bool, the matches whose transfer error in a is at most the threshold.
    rms_error_px : float
        RMS transfer error |p_a - aGb p_b| of the inliers, pixels.
    refinements : int
        Rounds of the exact stage (0 without ``refine``).
    """

    G: np.ndarray
    inliers: np.ndarray
    rms_error_px: float
    refinements: int = 0

    @property
    def num_inliers(self) -> int:
        return int(np.count_nonzero(self.inliers))


def _check_points(points: np.ndarray, what: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{what}: expected an (n, 2) array of pixels, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what}: the pixels must be finite numbers")
    return p


def is_usable_homography(G: np.ndarray) -> bool:
    """Finite and not near-singular."""
    if not np.all(np.isfinite(G)):
        return False
    s = np.linalg.svd(G / np.linalg.norm(G), compute_uv=False)
    return bool(s[2] > 1e-8 * s[0])


def _errors(G: np.ndarray, pb: np.ndarray, pa: np.ndarray) -> np.ndarray:
    return np.asarray(transfer_errors(G, pb, pa), np.float64).reshape(-1)


def _robust_msac(pb, pa, s: HomographySettings, seed: int):
    try:
        fit = _core_msac(
            pb,
            pa,
            threshold_px=s.threshold_px,
            max_iterations=s.max_iterations,
            min_inliers=s.min_inliers,
            seed=seed,
        )
    except ValueError:  # no consensus, or a degenerate sample set
        return None
    return np.asarray(fit.G, np.float64), np.asarray(fit.inliers, bool)


def _robust_magsac(pb, pa, s: HomographySettings, seed: int):
    params = cv2.UsacParams()
    params.confidence = s.confidence
    params.maxIterations = int(s.max_iterations)
    params.threshold = float(s.threshold_px)
    params.randomGeneratorState = int(seed) & 0x7FFFFFFF
    params.sampler = cv2.SAMPLING_UNIFORM
    params.score = cv2.SCORE_METHOD_MAGSAC
    params.loMethod = cv2.LOCAL_OPTIM_SIGMA
    params.loIterations = 10
    params.loSampleSize = 14
    params.final_polisher = cv2.MAGSAC
    params.final_polisher_iterations = 10
    params.isParallel = False
    try:
        G, mask = cv2.findHomography(pb.astype(np.float64), pa.astype(np.float64), params)
    except cv2.error:
        return None
    if G is None or G.shape != (3, 3) or mask is None:
        return None
    return np.asarray(G, np.float64), mask.reshape(-1).astype(bool)


def _conditioning(p: np.ndarray) -> np.ndarray:
    """Hartley's normalization: centroid to the origin, mean distance sqrt(2)."""
    c = p.mean(axis=0)
    d = np.mean(np.linalg.norm(p - c, axis=1))
    k = np.sqrt(2.0) / d if d > 1e-12 else 1.0
    return np.array([[k, 0.0, -k * c[0]], [0.0, k, -k * c[1]], [0.0, 0.0, 1.0]])


def refine_homography(G: np.ndarray, pb: np.ndarray, pa: np.ndarray) -> np.ndarray:
    """Levenberg-Marquardt on the 8 parameters of aGb minimizing sum |p_a - aGb p_b|^2.

    Parameters
    ----------
    G : ndarray
        (3, 3) starting aGb.
    pb, pa : ndarray
        (n, 2) matched pixels of b and a, n >= 4 (the inliers).

    Returns
    -------
    ndarray
        (3, 3) refined aGb (the start when the refinement fails or does not lower the cost).
    """
    Ta, Tb = _conditioning(pa), _conditioning(pb)
    Hn = Ta @ G @ np.linalg.inv(Tb)  # conditioned coordinates
    if abs(Hn[2, 2]) < 1e-12:
        return G
    Hn = Hn / Hn[2, 2]
    qb = np.c_[pb, np.ones(len(pb))] @ Tb.T
    qa = (np.c_[pa, np.ones(len(pa))] @ Ta.T)[:, :2]
    scale = 1.0 / Ta[0, 0]  # residuals back in pixels of a

    def residuals(h: np.ndarray) -> np.ndarray:
        H = np.append(h, 1.0).reshape(3, 3)
        m = qb @ H.T
        return ((m[:, :2] / m[:, 2:3]) - qa).ravel() * scale

    def jacobian(h: np.ndarray) -> np.ndarray:
        # d(x', y')/dh of x' = (h1 u + h2 v + h3) / w, y' = (h4 u + h5 v + h6) / w,
        # w = h7 u + h8 v + 1, (u, v) the conditioned pixel of b.
        H = np.append(h, 1.0).reshape(3, 3)
        m = qb @ H.T
        w = m[:, 2:3]
        xy = m[:, :2] / w
        J = np.zeros((len(qb), 2, 8))
        J[:, 0, 0:3] = qb / w
        J[:, 1, 3:6] = qb / w
        J[:, 0, 6:8] = -xy[:, 0:1] * qb[:, :2] / w
        J[:, 1, 6:8] = -xy[:, 1:2] * qb[:, :2] / w
        return J.reshape(-1, 8) * scale

    h0 = Hn.ravel()[:8]
    r0 = residuals(h0)
    if not np.all(np.isfinite(r0)):
        return G
    try:
        sol = least_squares(
            residuals, h0, jac=jacobian, method="lm", xtol=1e-10, ftol=1e-10, max_nfev=100
        )
    except ValueError:
        return G
    if not (np.all(np.isfinite(sol.x)) and sol.cost <= 0.5 * float(r0 @ r0)):
        return G
    H = np.append(sol.x, 1.0).reshape(3, 3)
    return np.linalg.inv(Ta) @ H @ Tb


def _msac_cost(G: np.ndarray, pb: np.ndarray, pa: np.ndarray, threshold: float) -> float:
    """MSAC's cost: sum of min(e^2, t^2) over all matches (e the transfer error in a)."""
    e = _errors(G, pb, pa)
    return float(np.sum(np.minimum(np.nan_to_num(e, nan=np.inf) ** 2, threshold**2)))


def _refit(G: np.ndarray, pb: np.ndarray, pa: np.ndarray) -> np.ndarray:
    """The normalized DLT through the matches (kept if it fits them better than G), then
    Levenberg-Marquardt on their transfer errors."""
    try:
        G0 = np.asarray(homography_dlt(pb, pa), np.float64)
        if np.sum(_errors(G0, pb, pa) ** 2) > np.sum(_errors(G, pb, pa) ** 2):
            G0 = G
    except ValueError:
        G0 = G
    return refine_homography(G0, pb, pa)


def _exact_fit(G: np.ndarray, pb: np.ndarray, pa: np.ndarray, s: HomographySettings):
    """The refinement of one robust model: (G, rounds).

    The matches within a widened threshold (2 then 1.5 times ``threshold_px``) are refit first,
    each refit kept only if it lowers the MSAC cost at the threshold; then the inliers at the
    threshold are refit until their set no longer changes.
    """
    t = s.threshold_px
    need = max(4, s.min_inliers)
    cost = _msac_cost(G, pb, pa, t)
    rounds = 0
    for widen in (2.0, 1.5):
        sel = _errors(G, pb, pa) <= widen * t
        if sel.sum() < need:
            continue
        rounds += 1
        G_try = _refit(G, pb[sel], pa[sel])
        c = _msac_cost(G_try, pb, pa, t)
        if is_usable_homography(G_try) and c < cost:
            G, cost = G_try, c
    inl = _errors(G, pb, pa) <= t
    for _ in range(s.max_refinements):
        if inl.sum() < need:
            break
        rounds += 1
        G_try = _refit(G, pb[inl], pa[inl])
        if not is_usable_homography(G_try):
            break
        G = G_try
        new = _errors(G, pb, pa) <= t
        if np.array_equal(new, inl):
            break
        inl = new
    return G, rounds


def estimate_homography(
    points_a: np.ndarray,
    points_b: np.ndarray,
    settings: HomographySettings | None = None,
    seed: int = 0,
) -> HomographyEstimate | None:
    """aGb with p_a ~ aGb p_b from matched pixels, robustly, optionally refined to the exact fit.

    Parameters
    ----------
    points_a, points_b : ndarray
        (n, 2) float pixels (u, v) of the matches in images a and b (row i of each is one match).
    settings : HomographySettings, optional
    seed : int
        Seed of the robust estimator: the same inputs and seed give the same result.

    Returns
    -------
    HomographyEstimate or None
        None when no model has ``settings.min_inliers`` inliers (not an error: the two images
        may show nothing in common).

    Raises
    ------
    ValueError
        Points that are not (n, 2) finite pixels, or two arrays of different lengths.
    """
    s = settings or HomographySettings()
    pa = _check_points(points_a, "points_a")
    pb = _check_points(points_b, "points_b")
    if len(pa) != len(pb):
        raise ValueError(
            f"points_a and points_b: expected as many matches in each, got {len(pa)} and {len(pb)}"
        )
    if len(pa) < max(4, s.min_inliers):
        return None
    robust = _robust_msac if s.estimator == "msac" else _robust_magsac
    rounds = 0
    if s.refine:
        # Robust runs from derived seeds, ranked by their MSAC cost; the cheapest few refined.
        runs = []
        for k in range(s.hypotheses):
            found = robust(pb, pa, s, (seed + k * 0x9E3779B1) & 0xFFFFFFFF)
            if found is not None and is_usable_homography(found[0]):
                runs.append((_msac_cost(found[0], pb, pa, s.threshold_px), k, found[0]))
        if not runs:
            return None
        best = None
        for _, _, G_k in sorted(runs, key=lambda r: (r[0], r[1]))[:_REFINED_RUNS]:
            G_k, rounds_k = _exact_fit(G_k, pb, pa, s)
            cost = _msac_cost(G_k, pb, pa, s.threshold_px)
            if best is None or cost < best[0]:
                best = (cost, G_k, rounds_k)
        G, rounds = best[1], best[2]
    else:  # least squares through all inliers, kept only if it does not lose inliers
        found = robust(pb, pa, s, seed)
        if found is None:
            return None
        G, inl = found
        try:
            G_ls = np.asarray(homography_dlt(pb[inl], pa[inl]), np.float64)
            if np.count_nonzero(_errors(G_ls, pb, pa) <= s.threshold_px) >= inl.sum():
                G = G_ls
        except ValueError:
            pass
    err = _errors(G, pb, pa)
    inl = err <= s.threshold_px
    if inl.sum() < s.min_inliers or not is_usable_homography(G):
        return None
    G = G / np.linalg.norm(G)
    return HomographyEstimate(G, inl, float(np.sqrt(np.mean(err[inl] ** 2))), rounds)
