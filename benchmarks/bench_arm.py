"""Costs of the pybullet arm: one servo step (Jacobian + damped least squares + integration),
inverse kinematics of a start pose, and the TinyRenderer external view. Prints medians."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from vmserv.geometry.poses import pose_from_vector
from vmserv.robots.arm import PybulletArm


def median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    import cv2

    start = pose_from_vector([0.3, 0.2, 0.8, np.pi, 0.0, 0.0])
    with PybulletArm() as arm, tempfile.TemporaryDirectory() as tmp:
        arm.reset(start)
        rng = np.random.default_rng(0)
        twists = rng.normal(size=(400, 6)) * [0.03, 0.03, 0.01, 0.05, 0.05, 0.1]
        it = iter(twists)

        def step(dt):
            return lambda: arm.apply_twist(next(it), dt)

        print(f"apply_twist, dt 0.04 s (4 sub-steps): {median_ms(step(0.04), 200):.2f} ms")
        arm.reset(start)
        print(f"apply_twist, dt 0.01 s (1 sub-step):  {median_ms(step(0.01), 200):.2f} ms")
        q = arm.joint_positions

        def jac_dls():
            arm.set_joint_positions(q)
            e_j_e = arm.flange_jacobian()
            arm._joint_velocity(e_j_e, np.ones(6) * 0.01, arm._sigma_min(q))

        print(f"Jacobian + DLS (no integration):      {median_ms(jac_dls, 200):.2f} ms")
        poses = [pose_from_vector([x, y, 0.8, np.pi, 0, 0]) for x, y in rng.uniform(-1, 1, (20, 2))]
        pit = iter(poses)
        ik_ms = median_ms(lambda: arm.reset(next(pit)), 20)
        print(f"reset (IK to a start pose):           {ik_ms:.1f} ms")

        photo = Path(tmp) / "photo.png"
        cv2.imwrite(str(photo), rng.integers(0, 255, (480, 640, 3), dtype=np.uint8))
        for cx in (-0.8, 0.0, 0.8):
            arm.add_textured_quad(
                photo,
                np.array([[-0.3, 0.22], [0.3, 0.22], [0.3, -0.22], [-0.3, -0.22]]) + [cx, 0.3],
            )
        arm.reset(start)
        for w, h in ((320, 240), (640, 480)):
            ms = median_ms(lambda w=w, h=h: arm.render_external(w, h), 10)
            print(f"render_external {w}x{h} (TinyRenderer, 3 photos): {ms:.1f} ms")


if __name__ == "__main__":
    main()
