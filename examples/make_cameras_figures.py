"""The figures and figures of docs/cameras.md: a recorded (distorted) walk over the default
scene, its undistortion, the key frames chosen by overlap against the true overlap, and the
controller replayed open-loop on it against the simulator's poses.

    python examples/make_cameras_figures.py [--out docs/cameras]

Prints the measured figures; writes undistortion.png, keyframes.png and replay.png.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from vmserv.control.replay import replay_recording
from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera import Camera
from vmserv.geometry.poses import look_down_pose, rotation_angle
from vmserv.memory.build import build_memory
from vmserv.memory.image_sources import ImageSource, OverlapTracker, select_keyframes
from vmserv.sim.scene import Scene

LENS = (-0.3, 0.09, 0.0, 0.0, 0.0)  # a wide-angle lens's barrel distortion (OpenCV's order)
N = 60
THRESHOLD = 0.6


def plane_to_image(cam: Camera, wMc: np.ndarray) -> np.ndarray:
    K = np.array([[cam.px, 0, cam.u0], [0, cam.py, cam.v0], [0, 0, 1.0]])
    cMw = np.linalg.inv(wMc)
    return K @ np.column_stack([cMw[:3, 0], cMw[:3, 1], cMw[:3, 3]])


def true_overlap(cam: Camera, wMa: np.ndarray, wMb: np.ndarray) -> float:
    """Fraction of view a's frame inside view b's through the plane z = 0."""
    aGb = plane_to_image(cam, wMa) @ np.linalg.inv(plane_to_image(cam, wMb))
    w, h = cam.width, cam.height
    rect = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)
    p = np.column_stack([rect, np.ones(4)]) @ aGb.T
    area, _ = cv2.intersectConvexConvex(
        rect.astype(np.float32), (p[:, :2] / p[:, 2:]).astype(np.float32)
    )
    return float(area) / (w * h)


def record(scene: Scene, cal: Calibration, poses) -> list[np.ndarray]:
    """What the lens records: each raw pixel shows the pinhole render where it undistorts to."""
    c = cal.camera
    u, v = np.meshgrid(np.arange(c.width, dtype=float), np.arange(c.height, dtype=float))
    at = cal.undistort_points(np.column_stack([u.ravel(), v.ravel()]), c)
    mx = at[:, 0].reshape(c.height, c.width).astype(np.float32)
    my = at[:, 1].reshape(c.height, c.width).astype(np.float32)
    return [cv2.remap(scene.render(p), mx, my, cv2.INTER_LINEAR) for p in poses]


class LoggingTracker(OverlapTracker):
    """An overlap tracker that keeps what it measured, frame by frame."""

    def __init__(self, frames):
        super().__init__()
        self.frames = frames
        self.key = 0
        self.log: list[tuple[int, int, float]] = []  # (frame, key frame, measured)

    def reset(self, key):
        self.key = next(i for i, f in enumerate(self.frames) if f is key)
        return super().reset(key)

    def update(self, frame):
        ov = super().update(frame)
        k = next(i for i, f in enumerate(self.frames) if f is frame)
        self.log.append((k, self.key, ov))
        return ov


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/cameras")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    scene = Scene.load("default")
    cam = Camera.from_intrinsics(scene.camera)
    cal = Calibration(camera=cam, distortion=LENS, model="opencv")
    xs = np.linspace(0.3, 1.6, N)
    poses = [look_down_pose(x, 0.26 + 0.03 * np.sin(3 * x), 0.8, yaw=0.1 * (x - 0.3)) for x in xs]
    raw = record(scene, cal, poses)
    tmp = Path(tempfile.mkdtemp(prefix="vmserv-cameras-"))
    video = tmp / "walk.avi"
    writer = cv2.VideoWriter(
        str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (cam.width, cam.height), isColor=False
    )
    for f in raw:
        writer.write(f)
    writer.release()

    # 1. undistortion
    undistort = cal.undistorter()
    k = 20
    und = undistort.image(raw[k])
    truth = scene.render(poses[k])
    inner = (slice(40, -40), slice(40, -40))
    print(f"pinhole camera of the lens: {cal.pinhole().to_dict()} (the calibration's own)")
    d_raw = np.median(np.abs(raw[k].astype(int) - truth)[inner])
    d_und = np.median(np.abs(und.astype(int) - truth)[inner])
    print(
        f"frame {k}: median |grey - pinhole render| recorded {d_raw:.1f}, "
        f"undistorted {d_und:.1f} grey levels"
    )
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.9))
    for a, img, title in (
        (ax[0], raw[k], "recorded (barrel distortion; black: outside the render)"),
        (ax[1], und, "undistorted to the pinhole camera"),
    ):
        a.imshow(img, cmap="gray", vmin=0, vmax=255)
        a.set_title(title)
        a.axis("off")
    fig.tight_layout()
    fig.savefig(out / "undistortion.png", dpi=90, bbox_inches="tight")
    plt.close(fig)

    # 2. key frames
    frames = list(ImageSource(video).frames(undistort))
    imgs = [im for _, im in frames]
    tracker = LoggingTracker(imgs)
    keys = [im.index for im, _ in select_keyframes(frames, THRESHOLD, tracker)]
    measured = np.array(
        [(f, kf, ov, true_overlap(cam, poses[f], poses[kf])) for f, kf, ov in tracker.log]
    )
    err = np.abs(measured[:, 2] - measured[:, 3])
    print(f"key frames at overlap {THRESHOLD}: {keys} ({len(keys)} of {N} frames)")
    print(
        f"measured overlap - true overlap: max {err.max():.3f}, median {np.median(err):.4f} "
        f"over {len(err)} frames"
    )
    fig, ax = plt.subplots(figsize=(8, 3.4))
    ax.plot(measured[:, 0], measured[:, 3], "k-", lw=3, alpha=0.3, label="true overlap (simulator)")
    ax.plot(measured[:, 0], measured[:, 2], "b.", ms=4, label="measured (KLT + homography)")
    ax.axhline(THRESHOLD, color="r", ls="--", lw=1, label=f"threshold {THRESHOLD}")
    for kf in keys:
        ax.axvline(kf, color="g", lw=0.8)
    ax.set_xlabel("frame (green: key frames)")
    ax.set_ylabel("overlap with the last key frame")
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "keyframes.png", dpi=90)
    plt.close(fig)

    # 3. replay
    build_memory(video, tmp / "mem", camera=cal, keyframe_overlap=THRESHOLD)
    path, run = replay_recording(tmp / "mem", video, raw[-1])
    true_err, norm, vx = [], [], []
    for s, wMc in zip(run.steps, poses):
        cMg = np.linalg.inv(wMc) @ poses[-1]
        true_err.append(np.hypot(np.linalg.norm(cMg[:3, 3]) / 0.8, rotation_angle(cMg[:3, :3])))
        norm.append(s["error_norm"] if s["status"].name == "FINAL_APPROACH" else np.nan)
        vx.append(s["twist"][0])
    statuses = run.summary()["status_counts"]
    print(f"replay: path {path.names}; statuses {statuses}")
    fa = ~np.isnan(norm)
    rel = np.abs(np.array(norm)[fa] - np.array(true_err)[fa]) / np.maximum(
        np.array(true_err)[fa], 1e-3
    )
    print(
        f"final stage ||X|| against the truth: median relative error {np.median(rel):.3f} "
        f"over {fa.sum()} frames"
    )
    fig, ax = plt.subplots(figsize=(8, 3.4))
    ax.plot(true_err, "k-", lw=3, alpha=0.3, label="true ||[t/d, theta u]|| to the goal")
    ax.plot(norm, "b.", ms=4, label="controller's ||X|| (final stage)")
    ax.plot(np.array(vx) * 10, "m-", lw=1, label="commanded vx (x 10 m/s)")
    ax.set_xlabel("frame")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "replay.png", dpi=90)
    plt.close(fig)
    print(f"wrote {out}/undistortion.png, keyframes.png, replay.png")


if __name__ == "__main__":
    main()
