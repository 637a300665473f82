"""Render time of the planar scene simulator (prints figures; asserts nothing).

python benchmarks/bench_render.py [--repeat 50]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import vmserv
from vmserv.geometry.poses import look_down_pose
from vmserv.sim.scene import Scene


def median_ms(fn, repeat: int) -> tuple[float, float]:
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1000.0)
    return statistics.median(times), max(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=50)
    args = parser.parse_args()
    scene = Scene.default()
    cam = scene.camera
    print(f"default scene: {len(scene.textures)} textures, camera {cam.width}x{cam.height}")
    views = {
        "demo start (60% textured)": scene.demo["start"],
        "bottom row, fully textured": look_down_pose(1.06, 0.26, 0.8, yaw=0.2),
        "tilted over two photos": look_down_pose(1.6, 0.5, 0.8, yaw=-0.5, tilt=(0.15, -0.1)),
        "empty middle of the U": look_down_pose(1.06, 1.2, 0.8),
    }
    for name, wMc in views.items():
        med, worst = median_ms(lambda w=wMc: scene.render(w), args.repeat)
        print(
            f"  render {name:30s} {med:6.2f} ms median, {worst:6.2f} ms max "
            f"(coverage {scene.coverage(wMc):.0%})"
        )
    wMc, top_cam = scene.top_view_camera(0.004)
    med, _ = median_ms(lambda: scene.render(wMc, top_cam), max(3, args.repeat // 10))
    print(f"  top view {top_cam.width}x{top_cam.height} at 4 mm/px      {med:6.2f} ms median")

    camera = vmserv.SimulatedCamera(scene.demo["start"])
    twist = np.array([0.05, -0.02, 0.01, 0.01, 0.02, 0.1])
    n = 10000
    t = time.perf_counter()
    for _ in range(n):
        camera.apply_twist(twist, 0.01)
    print(f"SimulatedCamera.apply_twist: {(time.perf_counter() - t) / n * 1e6:.1f} us per call")


if __name__ == "__main__":
    main()
