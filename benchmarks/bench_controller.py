"""Speed of one controller step against the KLT tracking alone on the same frames.

The frames are those of a closed-loop run on the default scene (bottom row of the U, ground-truth
image path). Each frame is stepped by a fresh controller fed the same sequence, then the same
tracks are re-tracked by the bare tracker (vpKltOpencv + photometric check) between the same
frames: that is the floor. Prints medians; the target is a step within 1.3x the tracking alone.
"""

from __future__ import annotations

import time

import numpy as np

import vmserv
from vmserv.control.controller import make_controller
from vmserv.geometry.poses import look_down_pose
from vmserv.robots.free_camera import FreeFlyingCamera
from vmserv.sim.scene import Scene
from vmserv.testing import ground_truth_path


def main() -> None:
    scene = Scene.load("default")
    route = [(0.3, 0.3), (0.7, 0.28), (1.1, 0.3), (1.5, 0.27), (1.85, 0.3)]
    views = [look_down_pose(x, y, 0.8) for x, y in route]
    path = ground_truth_path(scene.render, views, scene.camera, max_points=250)
    # record the frames of a run
    ctl = make_controller(path, max_tracked=220)
    cam = FreeFlyingCamera(views[0])
    frames, tracks = [], []
    for _ in range(300):
        img = scene.render(cam.pose())
        r = ctl.step(img)
        frames.append(img)
        tracks.append(ctl.tracked_points()[1])
        cam.apply_twist(r["twist"], 0.04)
    # controller steps on the recorded frames
    ctl = make_controller(path, max_tracked=220)
    step_ms, counts = [], []
    for img in frames:
        t0 = time.perf_counter()
        r = ctl.step(img)
        step_ms.append(1e3 * (time.perf_counter() - t0))
        counts.append(r["num_tracked"])
    # the tracker alone between the same frames, on the same points
    tracker = vmserv._core.FeatureTracker()
    klt_ms = []
    for k in range(1, len(frames)):
        t0 = time.perf_counter()
        tracker.track(frames[k - 1], tracks[k - 1], frames[k])
        klt_ms.append(1e3 * (time.perf_counter() - t0))
    s, k = float(np.median(step_ms[1:])), float(np.median(klt_ms))
    print(f"frames: {len(frames)} (640x480), tracked points: median {int(np.median(counts))}")
    print(f"controller step: median {s:.2f} ms, p90 {np.percentile(step_ms[1:], 90):.2f} ms")
    print(f"KLT tracking alone: median {k:.2f} ms")
    print(f"ratio step / tracking: {s / k:.2f} (target <= 1.3)")


if __name__ == "__main__":
    main()
