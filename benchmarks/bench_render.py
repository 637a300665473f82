"""Render time of the scene simulator, floor and 3D scenes (prints figures; asserts nothing).

The 3D part renders the shipped 'room' scene (ten photographs on a floor, three walls and a
box) from its demo and base views, and for comparison times cv2.warpPerspective alone of each
texture and its coverage (two channels) over its projected bounding box: the warping step of the
other design considered (warp each texture, then a per-pixel depth test), a lower bound of its
cost.

python benchmarks/bench_render.py [--repeat 50]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

import vmserv
from vmserv.geometry.poses import look_down_pose
from vmserv.sim.acquisition import AcquisitionSettings, plan_views
from vmserv.sim.scene import Scene


def median_ms(fn, repeat: int) -> tuple[float, float]:
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1000.0)
    return statistics.median(times), max(times)


def warp_lower_bound(scene: Scene, wMc: np.ndarray) -> list:
    """One call per texture in front of the camera: (texture, 3x3 pixel -> texel homography,
    bounding box (x0, y0, w, h)); the whole image when a corner is behind the camera."""

    cam = scene.camera
    K = np.array([[cam.px, 0, cam.u0], [0, cam.py, cam.v0], [0, 0, 1.0]])
    R, centre = wMc[:3, :3], wMc[:3, 3]
    calls = []
    for t in scene.textures:
        tl, tr, bl = t.corners[0], t.corners[1], t.corners[3]
        h, w = t.image.shape
        eu, ev = (tr - tl) / w, (bl - tl) / h
        Eu, Ev = eu / (eu @ eu), ev / (ev @ ev)
        n = np.cross(ev, eu)
        n /= np.linalg.norm(n)
        dist = n @ (centre - tl)
        if dist <= 0:
            continue  # its back faces the camera
        c0, r0 = (centre - tl) @ Eu - 0.5, (centre - tl) @ Ev - 0.5
        rows = np.array([c0 * n - dist * Eu, r0 * n - dist * Ev, n])
        G = rows @ R @ np.linalg.inv(K)  # pixel (u, v, 1) -> texel (c, r, 1), up to scale
        pc = (t.corners - centre) @ R
        if np.all(pc[:, 2] <= 0):
            continue
        box = (0, 0, cam.width, cam.height)
        if np.all(pc[:, 2] > 1e-3):
            uv = pc[:, :2] / pc[:, 2:] * [cam.px, cam.py] + [cam.u0, cam.v0]
            lo = np.clip(np.floor(uv.min(axis=0)), 0, [cam.width, cam.height]).astype(int)
            hi = np.clip(np.ceil(uv.max(axis=0)) + 1, 0, [cam.width, cam.height]).astype(int)
            box = (lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1])
        if box[2] > 0 and box[3] > 0:
            T = np.array([[1.0, 0, box[0]], [0, 1, box[1]], [0, 0, 1]])
            calls.append((t.image, G @ T, box))
    return calls


def cpu_ms(fn, repeat: int) -> float:
    """Median CPU time of the process (all threads) per call, ms: less sensitive than wall time
    to other jobs on a shared machine."""
    fn()
    times = []
    for _ in range(repeat):
        t = time.process_time()
        fn()
        times.append((time.process_time() - t) * 1000.0)
    return statistics.median(times)


def bench_3d(repeat: int) -> None:
    import cv2

    scene = Scene.load(ROOM)
    cam = scene.camera
    base = plan_views(scene, AcquisitionSettings.from_dict(scene.acquisition))
    views = [scene.demo["start"], scene.demo["goal"], *(v.wMc for v in base)]
    print(
        f"room scene (3D): {len(scene.textures)} textures, camera {cam.width}x{cam.height}, "
        f"{len(views)} views (demo start, goal, base views)"
    )
    n = max(5, repeat // 5)
    wall, cpu, warp_cpu = [], [], []
    for wMc in views:
        wall.append(median_ms(lambda w=wMc: scene.render(w), n)[0])
        cpu.append(cpu_ms(lambda w=wMc: scene.render(w), n))
        # The warping design's main step: each texture with its coverage as a second channel.
        calls = [
            (np.dstack([img, np.full_like(img, 255)]), G, box)
            for img, G, box in warp_lower_bound(scene, wMc)
        ]

        def warp_all(calls=calls) -> None:
            for img, G, (_, _, w, h) in calls:
                cv2.warpPerspective(img, G, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)

        warp_cpu.append(cpu_ms(warp_all, n))
    med = statistics.median(wall)
    print(
        f"  render, depth-tested loop: {med:6.2f} ms median over the views "
        f"({1000.0 / med:.0f} frames/s), worst view {max(wall):6.2f} ms "
        f"({1000.0 / max(wall):.0f} frames/s); CPU time {statistics.median(cpu):6.2f} ms median"
    )
    print(
        "  cv2.warpPerspective alone of (texel, coverage) over the textures' bounding boxes: "
        f"CPU time {statistics.median(warp_cpu):6.2f} ms median, worst {max(warp_cpu):6.2f} ms"
    )
    wMc = views[0]
    med, _ = median_ms(lambda: scene.coverage(wMc), repeat)
    print(f"  textured fraction of a view (32x24 label grid): {med:6.3f} ms")


ROOM = Path(vmserv.__file__).resolve().parent / "data" / "scenes" / "room" / "scene.yaml"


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
    bench_3d(args.repeat)
    bench_building()


def bench_building() -> None:
    """The building's loop: every fifth frame of the taught route's drive, as a camera on the
    base sees it (the route's waypoints, a view every 0.1 m, looking along the corridor)."""
    from vmserv.sim.route import Route, forward_camera_pose

    scene = Scene.load("building")
    route = Route.load(Path(scene.path).parent / "route.yaml")
    views = []
    for a, b in zip(route.waypoints[:-1], route.waypoints[1:], strict=True):
        d = b - a
        heading = float(np.arctan2(d[1], d[0]))
        for t in np.arange(0.0, 1.0, 0.1 / np.linalg.norm(d)):
            x, y = a + t * d
            views.append(forward_camera_pose(float(x), float(y), heading, route.height))
    scene.render(views[0])
    times = []
    for wMc in views:
        t0 = time.perf_counter()
        scene.render(wMc)
        times.append((time.perf_counter() - t0) * 1e3)
    print(
        f"building: {len(scene.textures)} textures, {len(views)} views along the loop: "
        f"{statistics.median(times):.2f} ms median, {np.percentile(times, 95):.2f} ms p95, "
        f"{max(times):.2f} ms max ({1e3 / statistics.mean(times):.0f} frames a second)"
    )


if __name__ == "__main__":
    main()
