"""Draw the figures of docs/scene.md: the default scene from above with the demo's start and goal
footprints and the base's view centres, and the camera's view from the demo start.

    python examples/make_scene_figures.py [--out docs/images]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from vmserv.sim.acquisition import AcquisitionSettings, plan_views
from vmserv.sim.scene import Scene


def project(wMc: np.ndarray, cam, pw: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) of world points (N, 3) seen by a camera at wMc."""
    cMw = np.linalg.inv(wMc)
    pc = pw @ cMw[:3, :3].T + cMw[:3, 3]
    return np.column_stack(
        [cam.px * pc[:, 0] / pc[:, 2] + cam.u0, cam.py * pc[:, 1] / pc[:, 2] + cam.v0]
    )


def footprint(wMc: np.ndarray, cam) -> np.ndarray:
    """World corners (4, 3) of the area a camera at wMc sees on z = 0."""
    u = np.array([-0.5, cam.width - 0.5, cam.width - 0.5, -0.5])
    v = np.array([-0.5, -0.5, cam.height - 0.5, cam.height - 0.5])
    rays = (
        np.column_stack([(u - cam.u0) / cam.px, (v - cam.v0) / cam.py, np.ones(4)]) @ wMc[:3, :3].T
    )
    lam = -wMc[2, 3] / rays[:, 2]
    return wMc[:3, 3] + lam[:, None] * rays


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/images")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scene = Scene.default()
    top_wMc, top_cam = scene.top_view_camera(metres_per_pixel=0.004, margin=0.25)
    top = cv2.cvtColor(scene.render(top_wMc, top_cam), cv2.COLOR_GRAY2BGR)

    settings = AcquisitionSettings.from_dict(scene.acquisition)
    for v in plan_views(scene, settings):
        c = project(top_wMc, top_cam, v.wMc[:3, 3][None, :] * [1, 1, 0])[0]
        colour = (255, 200, 0) if v.kept else (120, 120, 120)
        cv2.circle(top, tuple(int(round(x)) for x in c), 3, colour, -1, cv2.LINE_AA)
    for key, colour in (("start", (60, 200, 60)), ("goal", (60, 60, 230))):
        poly = project(top_wMc, top_cam, footprint(scene.demo[key], scene.camera))
        cv2.polylines(top, [np.round(poly).astype(np.int32)], True, colour, 2, cv2.LINE_AA)
        c = project(top_wMc, top_cam, scene.demo[key][:3, 3][None, :] * [1, 1, 0])[0]
        cv2.putText(top, key, (int(c[0]) - 22, int(c[1]) + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    colour, 2, cv2.LINE_AA)  # fmt: skip
    a = project(top_wMc, top_cam, scene.demo["start"][:3, 3][None, :] * [1, 1, 0])[0]
    b = project(top_wMc, top_cam, scene.demo["goal"][:3, 3][None, :] * [1, 1, 0])[0]
    for t in np.arange(0.08, 0.92, 0.04):  # the straight route, dotted
        p = a + t * (b - a)
        cv2.circle(top, (int(p[0]), int(p[1])), 2, (255, 255, 255), -1, cv2.LINE_AA)
    cv2.imwrite(str(out / "default_scene.png"), top, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    cv2.imwrite(str(out / "default_scene_start_view.png"), scene.render(scene.demo["start"]),
                [cv2.IMWRITE_PNG_COMPRESSION, 9])  # fmt: skip
    for name in ("default_scene.png", "default_scene_start_view.png"):
        print(f"wrote {out / name} ({(out / name).stat().st_size // 1024} KB)")


if __name__ == "__main__":
    main()
