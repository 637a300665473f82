"""A taught route: the key frames of a drive, their odometry, the memory built from them, and the
local 3D points (landmarks) that the repeat localises against.

A teach folder (``vmserv teach ... --out TEACH``)::

    TEACH/teach.json            the key frames in route order (name, frame, odometry x, y, theta),
                                the camera mount eMc, the intrinsics, the route's speed
    TEACH/keyframes/images/     the key frames (an image folder with its camera.json)
    TEACH/memory/               the visual memory built from them (vmserv.memory.build)
    TEACH/landmarks.npz         per key frame: points, their 3D position in its camera frame,
                                their descriptors
    TEACH/recording/            the drive: frames.mkv (every frame), odometry.csv (and, from the
                                simulator, truth.npy: the true wMc of every frame)

Landmarks: each key frame's features are matched to those of its neighbours up to three key
frames ahead and behind, triangulated with the odometry's relative pose (metric, so the repeat's
lateral error is in metres), and kept where both reprojections fall within
``LANDMARK_REPROJECTION_PX``, in front of both cameras, with a parallax of at least
``MIN_PARALLAX_DEG``; a point is kept with its widest-parallax estimate when a third view
sees it where that estimate puts it (:func:`merge_landmarks`) (a forward drive's baseline
runs along the optical axis: the points ahead need the longer one).
Odometry is trusted only between neighbouring key frames (a few metres), never along the whole
route: the repeat measures its pose relative to the key frame it is at.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vmserv.memory.features import Features

__all__ = [
    "LANDMARK_REPROJECTION_PX",
    "MIN_PARALLAX_DEG",
    "Keyframe",
    "TaughtRoute",
    "base_pose",
    "camera_matrix",
    "merge_landmarks",
    "triangulate_landmarks",
]

FORMAT = 1
LANDMARK_REPROJECTION_PX = 1.5
MIN_PARALLAX_DEG = 1.5
MATCH_RATIO = 0.8
SINGLE_VIEW_PARALLAX_DEG = 4.0  # a landmark one neighbour sees needs this parallax


def base_pose(x: float, y: float, theta: float) -> np.ndarray:
    """wMe (4, 4) of a base at (x, y) with heading theta on the floor."""
    c, s = math.cos(theta), math.sin(theta)
    M = np.eye(4)
    M[:2, :2] = [[c, -s], [s, c]]
    M[:2, 3] = (x, y)
    return M


@dataclass(frozen=True)
class Keyframe:
    name: str  # the image's name in the memory
    frame: int  # its index in the recording
    odometry: tuple[float, float, float]  # the base's (x, y, theta) by odometry


@dataclass
class Landmarks:
    """One key frame's landmarks: pixel points, 3D points in its camera frame, descriptors."""

    points: np.ndarray  # (L, 2)
    xyz: np.ndarray  # (L, 3)
    descriptors: np.ndarray  # (L, D) float32
    index: np.ndarray | None = None  # (L,) the features' rows (while teaching)
    parallax: np.ndarray | None = None  # (L,) degrees (while teaching)
    seen: np.ndarray | None = None  # (L, 2) where the other key frame sees them (while teaching)
    aMb: np.ndarray | None = None  # the other key frame's camera in this one's (while teaching)


class TaughtRoute:
    """A teach folder (see the module docstring), read with :meth:`load`."""

    def __init__(
        self,
        folder: Path,
        keyframes: list[Keyframe],
        eMc: np.ndarray,
        camera: dict[str, Any],
        speed: float,
        landmarks: list[Landmarks],
        extra: dict[str, Any] | None = None,
    ) -> None:
        self.folder = Path(folder)
        self.keyframes = keyframes
        self.eMc = np.asarray(eMc, dtype=float)
        self.camera = dict(camera)
        self.speed = float(speed)
        self.landmarks = landmarks
        self.extra = dict(extra or {})
        xy = np.array([k.odometry[:2] for k in keyframes])
        steps = np.linalg.norm(np.diff(xy, axis=0), axis=1) if len(xy) > 1 else np.zeros(0)
        self.arc_length = np.concatenate([[0.0], np.cumsum(steps)])

    # ------------------------------------------------------------------ geometry
    def wMe(self, k: int) -> np.ndarray:
        """Key frame ``k``'s base pose by odometry."""
        return base_pose(*self.keyframes[k].odometry)

    def wMc(self, k: int) -> np.ndarray:
        """Key frame ``k``'s camera pose by odometry."""
        return self.wMe(k) @ self.eMc

    def index(self, name: str) -> int:
        for i, k in enumerate(self.keyframes):
            if k.name == name:
                return i
        raise ValueError(f"taught route {self.folder}: no key frame named {name!r}")

    def __len__(self) -> int:
        return len(self.keyframes)

    def true_base_path(self, first: int = 0, last: int | None = None) -> np.ndarray | None:
        """(M, 2) the base's true positions while teaching, from key frame ``first``'s frame to
        ``last``'s (default the last), from the recording's ``truth.npy`` (the simulator's);
        None for a recording without truth."""
        path = Path(self.extra.get("recording", self.folder / "recording")) / "truth.npy"
        if not path.is_file():
            return None
        truth = np.load(path)
        a = self.keyframes[first].frame
        b = self.keyframes[-1 if last is None else last].frame
        eMc_inv = np.linalg.inv(self.eMc)
        return np.array([(M @ eMc_inv)[:2, 3] for M in truth[a : b + 1]])

    @property
    def memory_folder(self) -> Path:
        return self.folder / "memory"

    # ------------------------------------------------------------------ files
    def save(self) -> None:
        """Write teach.json and landmarks.npz (each written whole, then renamed)."""
        doc = {
            "format": FORMAT,
            "camera": self.camera,
            "eMc": self.eMc.tolist(),
            "speed": self.speed,
            "keyframes": [
                {"name": k.name, "frame": k.frame, "odometry": list(k.odometry)}
                for k in self.keyframes
            ],
            **self.extra,
        }
        tmp = self.folder / "teach.json.tmp"
        tmp.write_text(json.dumps(doc, indent=1) + "\n")
        tmp.replace(self.folder / "teach.json")
        arrays: dict[str, np.ndarray] = {}
        for i, lm in enumerate(self.landmarks):
            arrays[f"points_{i}"] = lm.points
            arrays[f"xyz_{i}"] = lm.xyz
            arrays[f"descriptors_{i}"] = lm.descriptors
        tmp = self.folder / "landmarks.tmp.npz"
        np.savez_compressed(tmp, count=np.array(len(self.landmarks)), **arrays)
        tmp.replace(self.folder / "landmarks.npz")

    @classmethod
    def load(cls, folder: str | Path) -> TaughtRoute:
        """Read a teach folder; ``ValueError`` naming the file and what is wrong."""
        folder = Path(folder)
        path = folder / "teach.json"
        if not path.is_file():
            raise FileNotFoundError(f"taught route: {path} not found (made by `vmserv teach`)")
        try:
            doc = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path}: not a teach file ({exc})") from None
        try:
            if doc.get("format") != FORMAT:
                raise ValueError(f"format {doc.get('format')!r}, this vmserv reads {FORMAT}")
            kfs = [
                Keyframe(str(k["name"]), int(k["frame"]), tuple(float(v) for v in k["odometry"]))
                for k in doc["keyframes"]
            ]
            eMc = np.array(doc["eMc"], dtype=float)
            if eMc.shape != (4, 4) or not np.all(np.isfinite(eMc)):
                raise ValueError("eMc: expected a finite (4, 4) pose")
            if len(kfs) < 2 or any(len(k.odometry) != 3 for k in kfs):
                raise ValueError("keyframes: expected at least two, each with (x, y, theta)")
            if not all(math.isfinite(v) for k in kfs for v in k.odometry):
                raise ValueError("keyframes: an odometry value is not finite")
            camera, speed = dict(doc["camera"]), float(doc["speed"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {exc}") from None
        extra = {
            k: v
            for k, v in doc.items()
            if k not in ("format", "camera", "eMc", "speed", "keyframes")
        }
        lm_path = folder / "landmarks.npz"
        try:
            with np.load(lm_path, allow_pickle=False) as z:
                n = int(z["count"])
                if n != len(kfs):
                    raise ValueError(f"{n} key frames of landmarks, teach.json lists {len(kfs)}")
                landmarks = []
                for i in range(n):
                    lm = Landmarks(z[f"points_{i}"], z[f"xyz_{i}"], z[f"descriptors_{i}"])
                    m = len(lm.points)
                    ok = lm.points.shape == (m, 2) and lm.xyz.shape == (m, 3)
                    ok = ok and lm.descriptors.ndim == 2 and len(lm.descriptors) == m
                    ok = ok and bool(np.all(np.isfinite(lm.xyz)) and np.all(np.isfinite(lm.points)))
                    if not ok:
                        raise ValueError(f"key frame {i}'s arrays do not agree or are not finite")
                    landmarks.append(lm)
        except FileNotFoundError:
            raise FileNotFoundError(f"taught route: {lm_path} not found") from None
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(f"{lm_path}: damaged ({exc})") from None
        return cls(folder, kfs, eMc, camera, speed, landmarks, extra)


def camera_matrix(camera: dict[str, Any]) -> np.ndarray:
    """K (3, 3) of a camera record (px, py, u0, v0)."""
    return np.array(
        [[camera["px"], 0.0, camera["u0"]], [0.0, camera["py"], camera["v0"]], [0.0, 0.0, 1.0]]
    )


def triangulate_landmarks(
    features_a: Features,
    features_b: Features,
    aMb: np.ndarray,
    camera: dict[str, Any],
) -> Landmarks:
    """Landmarks of image a from its matches with image b, b's camera at ``aMb`` (metric).

    SIFT-style matching (mutual nearest neighbours passing Lowe's ratio), triangulation (OpenCV's
    DLT), then the checks of the module docstring."""
    K = camera_matrix(camera)
    empty = Landmarks(
        np.zeros((0, 2)),
        np.zeros((0, 3)),
        np.zeros((0, features_a.descriptors.shape[1]), np.float32),
        np.zeros(0, int),
        np.zeros(0),
    )
    if len(features_a) < 2 or len(features_b) < 2:
        return empty
    da = np.ascontiguousarray(features_a.descriptors, dtype=np.float32)
    db = np.ascontiguousarray(features_b.descriptors, dtype=np.float32)
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    knn = matcher.knnMatch(da, db, k=2)
    back = {m[0].queryIdx: m[0].trainIdx for m in matcher.knnMatch(db, da, k=1) if m}
    pairs = [
        (m[0].queryIdx, m[0].trainIdx)
        for m in knn
        if len(m) == 2
        and m[0].distance < MATCH_RATIO * m[1].distance
        and back.get(m[0].trainIdx) == m[0].queryIdx
    ]
    if len(pairs) < 8:
        return empty
    ia, ib = np.array(pairs).T
    pa, pb = features_a.points[ia], features_b.points[ib]
    bMa = np.linalg.inv(aMb)
    Pa = K @ np.eye(4)[:3]
    Pb = K @ bMa[:3]
    X = cv2.triangulatePoints(Pa, Pb, pa.T.astype(float), pb.T.astype(float))
    with np.errstate(divide="ignore", invalid="ignore"):
        X = (X[:3] / X[3]).T
    Xb = X @ bMa[:3, :3].T + bMa[:3, 3]
    ok = np.all(np.isfinite(X), axis=1) & (X[:, 2] > 0.05) & (Xb[:, 2] > 0.05)

    def reprojection(Xc: np.ndarray, p: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            q = Xc @ K.T
            return np.linalg.norm(q[:, :2] / q[:, 2:3] - p, axis=1)

    ok &= reprojection(X, pa) < LANDMARK_REPROJECTION_PX
    ok &= reprojection(Xb, pb) < LANDMARK_REPROJECTION_PX
    ray_a = X / np.linalg.norm(X, axis=1, keepdims=True)
    ray_b = X - aMb[:3, 3]
    ray_b /= np.linalg.norm(ray_b, axis=1, keepdims=True)
    parallax = np.degrees(np.arccos(np.clip(np.sum(ray_a * ray_b, axis=1), -1.0, 1.0)))
    ok &= parallax >= MIN_PARALLAX_DEG
    return Landmarks(
        pa[ok].copy(), X[ok].copy(), da[ia[ok]].copy(), ia[ok], parallax[ok], pb[ok].copy(), aMb
    )


def merge_landmarks(estimates: list[Landmarks], camera: dict[str, Any]) -> Landmarks:
    """One landmark a feature, from the estimates of one key frame's features with several
    neighbours: its widest-parallax estimate, kept when it reprojects within
    ``LANDMARK_REPROJECTION_PX`` into every other neighbour that matched the feature (a third
    view at least), or, seen by one neighbour only, when its parallax reaches
    ``SINGLE_VIEW_PARALLAX_DEG``. A point where two edges at different depths cross (a wall's
    edge over another wall) matches from view to view as well as a real point, but it is not
    one: it moves along the edges, and a third view does not see it where the first two put it."""
    K = camera_matrix(camera)
    found: dict[int, list[tuple[float, Landmarks, int]]] = {}
    for lm in estimates:
        for r, (i, par) in enumerate(zip(lm.index, lm.parallax, strict=True)):
            found.setdefault(int(i), []).append((float(par), lm, r))
    rows = []
    for i in sorted(found):
        est = found[i]
        best = max(est, key=lambda e: e[0])
        X = best[1].xyz[best[2]]
        if len(est) == 1:
            if best[0] >= SINGLE_VIEW_PARALLAX_DEG:
                rows.append((i, best))
            continue
        ok = True
        for _, lm, r in est:
            if lm is best[1]:
                continue
            bMa = np.linalg.inv(lm.aMb)
            Xb = bMa[:3, :3] @ X + bMa[:3, 3]
            if Xb[2] <= 0.05:
                ok = False
                break
            q = K @ Xb
            if np.linalg.norm(q[:2] / q[2] - lm.seen[r]) > LANDMARK_REPROJECTION_PX:
                ok = False
                break
        if ok:
            rows.append((i, best))
    if not rows:
        return Landmarks(
            np.zeros((0, 2)),
            np.zeros((0, 3)),
            np.zeros((0, estimates[0].descriptors.shape[1] if estimates else 128), np.float32),
            np.zeros(0, int),
            np.zeros(0),
        )
    return Landmarks(
        np.array([lm.points[r] for _, (_, lm, r) in rows]),
        np.array([lm.xyz[r] for _, (_, lm, r) in rows]),
        np.array([lm.descriptors[r] for _, (_, lm, r) in rows], dtype=np.float32),
        np.array([i for i, _ in rows]),
        np.array([p for _, (p, _, _) in rows]),
    )
