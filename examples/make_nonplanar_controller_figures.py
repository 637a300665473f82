"""The figures and numbers of docs/nonplanar.md's sections on the controller, the 3D demo and the
comparison: runs ``vmserv demo --robot camera --scene corner`` into out/corner (video, figures,
summary.json), ``vmserv demo --robot mobile --scene corner_drive`` into out/corner_drive, and the
comparison of the two laws with the faults
(``vmserv.experiments.nonplanar.compare_laws``) into out/nonplanar, then copies the figures the
page shows into docs/nonplanar/ and prints the table of the runs.

    python examples/make_nonplanar_controller_figures.py     # about 3 minutes on 2 cores
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import cv2

from vmserv.experiments.demo import run_demo
from vmserv.experiments.nonplanar import compare_laws

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "nonplanar"


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    demo = run_demo(ROOT / "out" / "corner", robot="camera", scene="corner", progress=False)
    DOCS.mkdir(parents=True, exist_ok=True)
    # the eye-in-hand half of a video frame (the free camera has no external view)
    frame = cv2.imread(str(ROOT / "out" / "corner" / "frame_0150.png"))
    cv2.imwrite(str(DOCS / "corner_demo_frame.png"), frame[:, frame.shape[1] // 2 :])
    for src, dst in [
        ("camera_path_3d.png", "corner_camera_path_3d.png"),
    ]:
        shutil.copy(ROOT / "out" / "corner" / src, DOCS / dst)
    print(
        f"demo: {demo['status']} after {demo['iterations']} steps, {demo['path_length_m']:.2f} m, "
        f"{1e3 * demo['final_translation_error_m']:.2f} mm, "
        f"{demo['final_rotation_error_deg']:.3f} deg, at least {demo['min_visible_points']} "
        "points tracked"
    )
    mobile = run_demo(
        ROOT / "out" / "corner_drive", robot="mobile", scene="corner_drive", progress=False
    )
    frame = cv2.imread(str(ROOT / "out" / "corner_drive" / "frame_0150.png"))
    cv2.imwrite(str(DOCS / "corner_drive_frame.png"), frame)
    shutil.copy(
        ROOT / "out" / "corner_drive" / "trajectory_2d.png", DOCS / "corner_drive_trajectory.png"
    )
    print(
        f"mobile: {mobile['status']} after {mobile['iterations']} steps, "
        f"{mobile['path_length_m']:.2f} m, {1e3 * mobile['final_translation_error_m']:.1f} mm, "
        f"{mobile['final_rotation_error_deg']:.2f} deg, wheels at most "
        f"{mobile['max_wheel_speed_rad_s']:.2f} of {mobile['wheel_speed_limit_rad_s']:.1f} rad/s, "
        f"sideways at most {mobile['max_lateral_speed_m_s']:.1e} m/s"
    )
    report = compare_laws("corner", ROOT / "out" / "nonplanar")
    shutil.copy(
        ROOT / "out" / "nonplanar" / "comparison_top.png", DOCS / "corner_comparison_top.png"
    )
    print("| run | status | steps | path (m) | rotation (deg) | final error | fewest tracked |")
    print("|---|---|---|---|---|---|---|")
    for name, r in report["runs"].items():
        t_mm, r_deg = 1e3 * r["final_translation_error_m"], r["final_rotation_error_deg"]
        err = f"{t_mm:.1f} mm, {r_deg:.2f} deg"
        status = r["status"] + (f" ({r['message']})" if r["message"] else "")
        print(
            f"| {name} | {status} | {r['steps']} | {r['path_length_m']:.2f} | "
            f"{r['total_rotation_deg']:.0f} | {err} | {r['min_tracked']} |"
        )


if __name__ == "__main__":
    main()
