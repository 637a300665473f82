"""Repeat a taught route: each frame, the base's pose relative to the key frame it is at, then the
route-following law's (v, omega) along the taught key frames.

The stages of a step (:meth:`RouteFollower.step`):

1. **tracking**: the points of the last frame, each bound to a landmark of a key frame near the
   base, tracked by the core's KLT with its photometric check (``vmserv._core.FeatureTracker``);
2. **pose**: the camera's pose in the frame of the current key frame k by robust PnP (OpenCV's
   ``solvePnPRansac`` on the landmarks' metric 3D points, moved into k's frame by the odometry
   between neighbouring key frames), seeded by the last pose, then refined as the base's pose on
   the floor (three unknowns) with the last pose moved by the last command as a prior, and
   refused unless the base can be there (on the floor at the camera's taught height and tilt,
   near k, within a frame's motion of the last pose);
3. **re-acquisition**, when the pose is lost, or when the tracks thin out (below
   ``reacquire_below``, at most every ``reacquire_every`` frames: a description costs tens of
   milliseconds):
   the frame's features (the memory's detector and descriptor) matched to the landmarks of the
   window of key frames k-1 .. k+2, gated by the last pose's prediction, verified by PnP;
4. **hand-over**: the base's projection on the taught path passes key frame k+1: k advances;
5. **law**: the route-following law (``vmserv._core.RouteFollowingLaw``, pure pursuit) on the
   taught key frames k-1 .. k+4 expressed in k's base frame, at the route's speed, stopping on
   the last key frame (or ``to``) on its heading.

Everything a step touches is a window of key frames around k: its cost does not grow with the
route (docs/teach_repeat.md measures it at key frames 10 and 140). A frame whose pose cannot be
measured gets a zero command (``HOLDING``); ``max_lost_frames`` of them in a row end the repeat
(``LOST``): the base stops rather than drive blind.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from vmserv import _core
from vmserv.memory.taught_route import Landmarks, TaughtRoute, base_pose, camera_matrix
from vmserv.memory.visual_memory import VisualMemory
from vmserv.schema import check_int, check_number

__all__ = ["START_OVERLAP_SHARE", "FollowerAnswer", "FollowerStatus", "RouteFollower"]

START_OVERLAP_SHARE = 0.5


class FollowerStatus(enum.StrEnum):
    FOLLOWING = "FOLLOWING"  # a pose, a command
    HOLDING = "HOLDING"  # no pose this frame: zero command
    ARRIVED = "ARRIVED"  # on the last key frame: zero command, done
    LOST = "LOST"  # no pose for max_lost_frames frames: zero command, done

    @property
    def done(self) -> bool:
        return self in (FollowerStatus.ARRIVED, FollowerStatus.LOST)


@dataclass
class FollowerAnswer:
    """One frame's answer: the command and where the base is on the route."""

    status: FollowerStatus
    v: float = 0.0
    omega: float = 0.0
    keyframe: int = 0
    tracked: int = 0
    inliers: int = 0
    lateral: float = math.nan
    heading: float = math.nan
    remaining: float = math.nan
    reacquired: bool = False
    step_ms: float = 0.0

    def record(self) -> dict:
        d = asdict(self)
        d["status"] = str(self.status)
        return d


def _planar(M: np.ndarray) -> tuple[float, float, float]:
    return float(M[0, 3]), float(M[1, 3]), float(math.atan2(M[1, 0], M[0, 0]))


class RouteFollower:
    """The repeat's controller for one taught route (see the module docstring).

    Parameters
    ----------
    route : TaughtRoute
    memory : VisualMemory
        The route's memory (``route.memory_folder``): its features' settings describe a frame.
    to : int, optional
        The key frame to stop on (default the last).
    speed : float, optional
        Forward speed (m/s; default the route's).
    lookahead : float
        The law's look-ahead distance (m).
    """

    WINDOW_BEHIND, WINDOW_AHEAD = 1, 4  # key frames of the law's polyline around k
    LANDMARKS_BEHIND, LANDMARKS_AHEAD = 2, 3  # landmarks of key frames k-2 .. k+3
    GATE_PX, GATED_RATIO = 20.0, 0.9  # re-acquisition near the predicted positions
    # a measured pose is refused (see _plausible) off the floor by more than these...
    MAX_HEIGHT_CHANGE_M, MAX_TILT_RAD = 0.05, math.radians(3.0)
    # ... farther than this from key frame k, or farther than this from the last pose
    MAX_KEYFRAME_DISTANCE_M, MAX_JUMP_M, MAX_JUMP_RAD = 3.0, 0.15, math.radians(8.0)
    PRIOR_SIGMA = np.array([0.02, 0.01, 0.01])  # m along, m across, rad: odometry over a frame

    def __init__(
        self,
        route: TaughtRoute,
        memory: VisualMemory,
        *,
        to: int | None = None,
        speed: float | None = None,
        lookahead: float = 0.6,
        max_angular_speed: float = 1.0,
        reacquire_below: int = 60,
        reacquire_every: int = 5,
        max_lost_frames: int = 125,
        min_inliers: int = 10,
        reprojection_px: float = 2.0,
        dt: float = 0.04,
    ) -> None:
        self.route = route
        self.memory = memory
        n = len(route)
        self.end = n - 1 if to is None else check_int(to, "to", 1, n - 1)
        self.speed = check_number(
            route.speed if speed is None else speed, "speed", 0.0, 2.0, above=True
        )
        self.law = _core.RouteFollowingLaw(
            speed=self.speed,
            lookahead=check_number(lookahead, "lookahead", 0.0, 10.0, above=True),
            max_angular_speed=check_number(max_angular_speed, "max_angular_speed", 0.0, above=True),
            min_speed=min(0.02, self.speed),
        )
        self.reacquire_below = check_int(reacquire_below, "reacquire_below", 4)
        self.reacquire_every = check_int(reacquire_every, "reacquire_every", 1)
        self._since_reacquire = 0
        self.max_lost_frames = check_int(max_lost_frames, "max_lost_frames", 1)
        self.min_inliers = check_int(min_inliers, "min_inliers", 6)
        self.reprojection_px = check_number(reprojection_px, "reprojection_px", 0.0, above=True)
        self._last_command = (0.0, 0.0)
        self.dt = check_number(dt, "dt", 0.0, 1.0, above=True)
        self.K = camera_matrix(route.camera)
        self.tracker = _core.FeatureTracker()
        self._clahe = cv2.createCLAHE(clipLimit=3.0, tileGridSize=(8, 8))
        self.eMc = route.eMc
        self.cMe = np.linalg.inv(route.eMc)
        self.k = 0
        self.kMc: np.ndarray | None = None  # the camera in key frame k's camera frame
        self._pts = np.zeros((0, 2))
        self._lm_kf = np.zeros(0, dtype=int)  # each track's landmark: its key frame ...
        self._lm_xyz = np.zeros((0, 3))  # ... and its point in that key frame's camera frame
        self._prev: np.ndarray | None = None
        self._lost = 0
        self._done: FollowerStatus | None = None
        self.passed: list[int] = []

    # ------------------------------------------------------------------ geometry
    def _kMj(self, j: int) -> np.ndarray:
        return np.linalg.inv(self.route.wMc(self.k)) @ self.route.wMc(j)

    def _points_in_k(self) -> np.ndarray:
        out = np.empty_like(self._lm_xyz)
        for j in np.unique(self._lm_kf):
            sel = self._lm_kf == j
            M = self._kMj(int(j))
            out[sel] = self._lm_xyz[sel] @ M[:3, :3].T + M[:3, 3]
        return out

    def _pnp(self, X: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """kMc and the inlier mask, or None."""
        if len(X) < self.min_inliers:
            return None
        guess = self.kMc is not None
        rvec = tvec = None
        if guess:
            cMk = np.linalg.inv(self.kMc)
            rvec = cv2.Rodrigues(cMk[:3, :3])[0]
            tvec = cMk[:3, 3].reshape(3, 1).copy()
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            X.astype(np.float64),
            p.astype(np.float64),
            self.K,
            None,
            rvec,
            tvec,
            useExtrinsicGuess=guess,
            iterationsCount=200,
            reprojectionError=self.reprojection_px,
            confidence=0.999,
            flags=cv2.SOLVEPNP_ITERATIVE,
        )
        if not ok or inl is None or len(inl) < self.min_inliers:
            return None
        mask = np.zeros(len(X), bool)
        mask[inl.ravel()] = True
        cMk = np.eye(4)
        cMk[:3, :3] = cv2.Rodrigues(rvec)[0]
        cMk[:3, 3] = tvec.ravel()
        if not np.all(np.isfinite(cMk)):
            return None
        kMc = self._planar_refinement(np.linalg.inv(cMk), X[mask], p[mask])
        return (kMc, mask) if kMc is not None and self._plausible(kMc) else None

    def _predict(self, v: float, omega: float) -> None:
        """The odometry's prediction of the next frame's pose: :attr:`kMc` moved by the command
        over a period (the unicycle's integration)."""
        x, y, th = _planar(self.eMc @ self.kMc @ self.cMe)
        q = (x + v * self.dt * math.cos(th), y + v * self.dt * math.sin(th), th + omega * self.dt)
        self.kMc = self._camera_of(np.array(q))

    def _camera_of(self, q: np.ndarray) -> np.ndarray:
        """kMc of the base at q = (x, y, theta) in key frame k's base frame."""
        return self.cMe @ base_pose(*q) @ self.eMc

    def _planar_refinement(
        self, kMc: np.ndarray, X: np.ndarray, p: np.ndarray
    ) -> np.ndarray | None:
        """The base's pose on the floor (x, y, theta: three unknowns, not PnP's six) that best
        reprojects the inliers, with the odometry's prediction (:attr:`kMc`, moved by each
        command) as a prior within ``PRIOR_SIGMA`` (along, across, heading). Far points seen
        over a narrow field leave a lateral offset and a heading nearly interchangeable; the
        prior holds that valley where the wheels put the base, the images fix the rest.
        Gauss-Newton, a few iterations."""
        q = np.array(_planar(self.eMc @ kMc @ self.cMe))
        prior = None
        if self.kMc is not None:
            prior = np.array(_planar(self.eMc @ self.kMc @ self.cMe))
        sig_px = 1.0

        def residuals(q: np.ndarray) -> np.ndarray:
            cMk = np.linalg.inv(self._camera_of(q))
            Xc = X @ cMk[:3, :3].T + cMk[:3, 3]
            with np.errstate(divide="ignore", invalid="ignore"):
                uv = (Xc @ self.K.T)[:, :2] / Xc[:, 2:3]
            r = ((uv - p) / sig_px).ravel()
            if prior is not None:
                d = q - prior
                d[2] = math.remainder(d[2], 2 * math.pi)
                c, sn = math.cos(prior[2]), math.sin(prior[2])
                along, across = c * d[0] + sn * d[1], -sn * d[0] + c * d[1]
                r = np.concatenate([r, np.array([along, across, d[2]]) / self.PRIOR_SIGMA])
            return r

        steps = np.array([1e-5, 1e-5, 1e-6])
        for _ in range(6):
            r0 = residuals(q)
            if not np.all(np.isfinite(r0)):
                return None
            J = np.empty((len(r0), 3))
            for i in range(3):
                dq = np.zeros(3)
                dq[i] = steps[i]
                J[:, i] = (residuals(q + dq) - residuals(q - dq)) / (2 * steps[i])
            try:
                delta = np.linalg.lstsq(J, -r0, rcond=None)[0]
            except np.linalg.LinAlgError:
                return None
            q = q + delta
            if np.max(np.abs(delta)) < 1e-7:
                break
        out = self._camera_of(q)
        return out if np.all(np.isfinite(out)) else None

    def _plausible(self, kMc: np.ndarray) -> bool:
        """Whether a measured pose is one the base can be at: on the floor (the camera at its
        taught height and tilt, the base moving on a plane), near key frame k, and within
        ``MAX_JUMP_M`` and ``MAX_JUMP_RAD`` of the odometry's prediction (:attr:`kMc`: the last
        measured pose moved by every command since, none while the base holds). A pose that
        fails is not used: a wrong PnP solution would otherwise steer the base; a base whose
        images keep disagreeing with its wheels stops (``LOST``)."""
        M = self.eMc @ kMc @ self.cMe  # the base in key frame k's base frame
        if abs(M[2, 3]) > self.MAX_HEIGHT_CHANGE_M or M[2, 2] < math.cos(self.MAX_TILT_RAD):
            return False
        if np.hypot(M[0, 3], M[1, 3]) > self.MAX_KEYFRAME_DISTANCE_M:
            return False
        if self.kMc is not None:
            D = np.linalg.inv(self.eMc @ self.kMc @ self.cMe) @ M
            turn = abs(math.atan2(D[1, 0], D[0, 0]))
            if np.hypot(D[0, 3], D[1, 3]) > self.MAX_JUMP_M or turn > self.MAX_JUMP_RAD:
                return False
        return True

    def _window(self) -> range:
        lo = max(0, self.k - self.LANDMARKS_BEHIND)
        return range(lo, min(self.end, self.k + self.LANDMARKS_AHEAD) + 1)

    # ------------------------------------------------------------------ perception
    def _in_k(self, kfs: np.ndarray, xyz: np.ndarray) -> np.ndarray:
        """Landmarks (their key frames, their points) in key frame k's camera frame."""
        saved = (self._lm_kf, self._lm_xyz)
        self._lm_kf, self._lm_xyz = kfs, xyz
        try:
            return self._points_in_k()
        finally:
            self._lm_kf, self._lm_xyz = saved

    def _reacquire(self, image: np.ndarray, gate: bool) -> bool:
        """Match the frame's features to the window's landmarks; replace the tracks on success.

        With ``gate`` (a pose this frame), each landmark is matched among the frame's points
        within ``GATE_PX`` of its predicted position (the best two descriptors there, Lowe's
        ratio ``GATED_RATIO``): far more matches than a ratio test over the whole frame when the
        light has changed. Without, a ratio test over the whole frame. The frame's grey levels
        are stretched to its 1st-99th percentiles first, so that a darker run finds as many
        points as the bright teach did."""
        lo, hi = np.percentile(image, (1, 99))
        stretched = cv2.convertScaleAbs(
            image, alpha=255.0 / max(hi - lo, 1.0), beta=-lo * 255.0 / max(hi - lo, 1.0)
        )
        feats = self.memory.query_features(stretched)
        if len(feats) < self.min_inliers:
            return False
        window = list(self._window())
        lms: list[Landmarks] = [self.route.landmarks[j] for j in window]
        kfs = np.concatenate(
            [np.full(len(lm.points), j, int) for j, lm in zip(window, lms, strict=True)]
        )
        if len(kfs) < self.min_inliers:
            return False
        xyz = np.concatenate([lm.xyz for lm in lms])
        X = self._in_k(kfs, xyz)
        desc = np.ascontiguousarray(np.concatenate([lm.descriptors for lm in lms]), np.float32)
        query = np.ascontiguousarray(feats.descriptors, np.float32)
        matcher = cv2.BFMatcher(cv2.NORM_L2)
        if gate and self.kMc is not None:
            cMk = np.linalg.inv(self.kMc)
            Xc = X @ cMk[:3, :3].T + cMk[:3, 3]
            with np.errstate(divide="ignore", invalid="ignore"):
                q = Xc @ self.K.T
                pred = q[:, :2] / q[:, 2:3]
            w, h = self.route.camera["width"], self.route.camera["height"]
            m = self.GATE_PX
            seen = (Xc[:, 2] > 0.05) & np.all(np.isfinite(pred), axis=1)
            seen &= (
                (pred[:, 0] > -m) & (pred[:, 0] < w + m) & (pred[:, 1] > -m) & (pred[:, 1] < h + m)
            )
            rows = np.flatnonzero(seen)  # the landmarks in view
            if len(rows) < self.min_inliers:
                return False
            d2 = np.sum((pred[rows, None, :] - feats.points[None, :, :]) ** 2, axis=2)
            near = d2 < m**2
            cols = np.flatnonzero(near.any(axis=0))  # the frame's points near one of them
            if len(cols) < self.min_inliers:
                return False
            knn = matcher.knnMatch(
                desc[rows], query[cols], k=2, mask=near[:, cols].astype(np.uint8)
            )
            pairs = [
                (int(cols[mm[0].trainIdx]), int(rows[mm[0].queryIdx]))
                for mm in knn
                if len(mm) == 1
                or (len(mm) == 2 and mm[0].distance < self.GATED_RATIO * mm[1].distance)
            ]
        else:
            knn = matcher.knnMatch(query, desc, k=2)
            pairs = [
                (m[0].queryIdx, m[0].trainIdx)
                for m in knn
                if len(m) == 2 and m[0].distance < 0.8 * m[1].distance
            ]
        if len(pairs) < self.min_inliers:
            return False
        qi, li = np.array(pairs).T
        fit = self._pnp(X[li], feats.points[qi])
        if fit is None:
            return False
        self.kMc, mask = fit
        self._pts = feats.points[qi[mask]].astype(float)
        self._lm_kf, self._lm_xyz = kfs[li[mask]], xyz[li[mask]]
        return True

    def _track(self, image: np.ndarray) -> bool:
        """Track the points into ``image`` and measure the pose from them."""
        if self._prev is None or len(self._pts) < self.min_inliers:
            return False
        rows, pts = self.tracker.track(self._prev, self._pts, image)
        self._pts, self._lm_kf, self._lm_xyz = pts, self._lm_kf[rows], self._lm_xyz[rows]
        fit = self._pnp(self._points_in_k(), self._pts)
        if fit is None:
            return False
        self.kMc, mask = fit
        self._pts, self._lm_kf, self._lm_xyz = (
            self._pts[mask],
            self._lm_kf[mask],
            self._lm_xyz[mask],
        )
        return True

    # ------------------------------------------------------------------ the loop
    def start(self, image: np.ndarray) -> int:
        """Locate ``image`` in the route's memory and measure the first pose; the key frame it
        is at. ``ValueError`` when it cannot be located or its pose not measured."""
        loc = self.memory.locate(image)
        if not loc.located:
            raise ValueError("repeat: the start view is not located in the taught route's memory")
        # A loop passes twice by its start: of the key frames that see the view about as well
        # as the best one, the earliest along the route (the repeat drives the whole route).
        ranked = loc.ranked_by_overlap()
        best = loc.overlap.get(ranked[0], 0.0)
        near = [n for n in ranked if loc.overlap.get(n, 0.0) >= START_OVERLAP_SHARE * best]
        order = sorted(near, key=self.route.index) + [n for n in ranked if n not in near]
        for name in order:
            k = self.route.index(name)
            if k >= self.end:
                continue
            self.k, self.kMc = k, None
            if self._reacquire(self._normalised(image), gate=False):
                self._prev = self._normalised(image)
                return k
        raise ValueError(
            "repeat: the start view is located but its pose relative to the key frames cannot be "
            "measured (too few landmarks match)"
        )

    def _normalised(self, image: np.ndarray) -> np.ndarray:
        """The frame as perception sees it: contrast-limited adaptive histogram equalisation
        (OpenCV's CLAHE, 8 x 8 tiles), so that a run under darker light, or light falling off
        across the building, finds and tracks points as the teach did (docs/teach_repeat.md
        measures it: 3 to 30 times the matches of the raw frame under ``changed``)."""
        return self._clahe.apply(np.ascontiguousarray(image, dtype=np.uint8))

    def base_in_k(self) -> tuple[float, float, float]:
        """The base's (x, y, theta) in key frame k's base frame."""
        return _planar(self.eMc @ self.kMc @ self.cMe)

    def step(
        self, image: np.ndarray, odometry: tuple[float, float] | None = None
    ) -> FollowerAnswer:
        """The command for ``image``, the frame after the last one (see the module docstring).

        ``odometry``: the base's (v, omega) since the last frame as its wheels measured it;
        default the last command. It moves the last pose to this frame's prediction (the PnP's
        prior and the reference of its plausibility)."""
        t0 = time.perf_counter()
        if self._done is not None:
            return FollowerAnswer(self._done, keyframe=self.k)
        if self.kMc is None:
            raise RuntimeError("repeat: call start() with the first frame first")
        v, w = self._last_command if odometry is None else odometry
        check_number(v, "odometry v")
        check_number(w, "odometry omega")
        self._predict(float(v), float(w))
        image = self._normalised(image)
        ok = self._track(image)
        reacquired = False
        self._since_reacquire += 1
        thin = len(self._pts) < self.reacquire_below
        if not ok or (thin and self._since_reacquire >= self.reacquire_every):
            # gated by this frame's pose, or the last one's (the base held still since)
            reacquired = self._reacquire(image, gate=True)
            if not reacquired and not ok:
                reacquired = self._reacquire(image, gate=False)
            self._since_reacquire = 0
            ok = ok or reacquired
        self._prev = image
        if not ok:
            self._lost += 1
            self._last_command = (0.0, 0.0)
            status = FollowerStatus.HOLDING
            if self._lost >= self.max_lost_frames:
                status = self._done = FollowerStatus.LOST
            return FollowerAnswer(status, keyframe=self.k, tracked=len(self._pts), step_ms=_ms(t0))
        self._lost = 0
        cmd, answer = self._command()
        self._last_command = (answer.v, answer.omega)
        answer.reacquired = reacquired
        answer.tracked = len(self._pts)
        answer.step_ms = _ms(t0)
        return answer

    def _command(self) -> tuple[object, FollowerAnswer]:
        lo = max(0, self.k - self.WINDOW_BEHIND)
        hi = min(self.end, self.k + self.WINDOW_AHEAD)
        wMek = self.route.wMe(self.k)
        inv = np.linalg.inv(wMek)
        poly = np.array([(inv @ self.route.wMe(j))[:2, 3] for j in range(lo, hi + 1)])
        end_heading = _planar(inv @ self.route.wMe(hi))[2]
        beyond = float(self.route.arc_length[self.end] - self.route.arc_length[hi])
        x, y, th = self.base_in_k()
        cmd = self.law.compute(
            poly, x, y, th, hint=max(0, self.k - lo - 1), beyond=beyond, end_heading=end_heading
        )
        passed = lo + cmd.segment  # the key frame the base has passed
        if passed > self.k:  # hand over to the key frame passed: the pose into its frame
            M = np.linalg.inv(self.route.wMc(passed)) @ self.route.wMc(self.k)
            self.kMc = M @ self.kMc
            self.passed.extend(range(self.k + 1, passed + 1))
            self.k = passed
        status = FollowerStatus.FOLLOWING
        if cmd.arrived:  # on the end key frame: it is passed too
            status = self._done = FollowerStatus.ARRIVED
            self.passed.extend(range(self.k + 1, self.end + 1))
        return cmd, FollowerAnswer(
            status,
            v=0.0 if cmd.arrived else float(cmd.v),
            omega=0.0 if cmd.arrived else float(cmd.omega),
            keyframe=self.k,
            inliers=len(self._pts),
            lateral=float(cmd.lateral),
            heading=float(cmd.heading),
            remaining=float(cmd.remaining),
        )


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0
