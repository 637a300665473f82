"""Speed of one controller step against the KLT tracking alone on the same frames.

The frames are those of a closed-loop run on the default scene (bottom row of the U, ground-truth
image path). A fresh controller steps through the recorded frames; between its steps, the bare
tracker (vpKltOpencv + photometric check, what a step does first) tracks the same points between
the same two frames: that is the floor. The two are timed alternately, frame by frame, so that the
load of a shared machine weighs on both alike. Prints medians and 90th percentiles of both and the
ratio of the medians; the target is a step within 1.15x the tracking alone.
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

TARGET_RATIO = 1.15


def record_frames(n: int = 300) -> tuple[object, list[np.ndarray]]:
    """The image path and the (480, 640) uint8 frames of a closed-loop run of ``n`` steps."""
    scene = Scene.load("default")
    route = [(0.3, 0.3), (0.7, 0.28), (1.1, 0.3), (1.5, 0.27), (1.85, 0.3)]
    views = [look_down_pose(x, y, 0.8) for x, y in route]
    path = ground_truth_path(scene.render, views, scene.camera, max_points=250)
    ctl = make_controller(path, max_tracked=220)
    cam = FreeFlyingCamera(views[0])
    frames = []
    for _ in range(n):
        img = scene.render(cam.pose())
        r = ctl.step(img)
        frames.append(img)
        cam.apply_twist(r["twist"], 0.04)
    return path, frames


def main() -> None:
    path, frames = record_frames()
    ctl = make_controller(path, max_tracked=220)
    tracker = vmserv._core.FeatureTracker()
    step_ms, klt_ms, counts, stages = [], [], [], []
    ctl.step(frames[0])  # the initial image: no tracking
    for k in range(1, len(frames)):
        points = ctl.tracked_points()[1]  # the tracks the step is about to follow
        runs = ["step", "klt"] if k % 2 else ["klt", "step"]
        for what in runs:
            t0 = time.perf_counter()
            if what == "step":
                r = ctl.step(frames[k])
                step_ms.append(1e3 * (time.perf_counter() - t0))
            else:
                tracker.track(frames[k - 1], points, frames[k])
                klt_ms.append(1e3 * (time.perf_counter() - t0))
        counts.append(r["num_tracked"])
        stages.append(r["status"].name)
    s, k = float(np.median(step_ms)), float(np.median(klt_ms))
    print(f"frames: {len(frames)} (640x480), tracked points: median {int(np.median(counts))}")
    print(f"controller step: median {s:.2f} ms, p90 {np.percentile(step_ms, 90):.2f} ms")
    print(f"KLT tracking alone: median {k:.2f} ms, p90 {np.percentile(klt_ms, 90):.2f} ms")
    print(f"ratio step / tracking (medians): {s / k:.2f} (target <= {TARGET_RATIO})")
    for stage in sorted(set(stages)):
        pick = [i for i, st in enumerate(stages) if st == stage]
        ss = float(np.median([step_ms[i] for i in pick]))
        kk = float(np.median([klt_ms[i] for i in pick]))
        print(
            f"  {stage}: {len(pick)} steps, step {ss:.2f} ms, KLT {kk:.2f} ms, ratio {ss / kk:.2f}"
        )


if __name__ == "__main__":
    main()
