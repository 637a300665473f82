"""The building's views for docs/teach_repeat.md: the camera at six places of the loop (top
row), and the same places as a repeat under the ``changed`` conditions sees them at step 300
(bottom row: darker, light falling off across the building, noise; the frame equalised by the
route follower (CLAHE) on the right of each pair).

    python examples/make_building_figure.py      # writes docs/images/building_views.png
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from vmserv.sim.conditions import Conditions, RunView
from vmserv.sim.route import forward_camera_pose
from vmserv.sim.scene import Scene

OUT = Path(__file__).resolve().parents[1] / "docs/images/building_views.png"
PLACES = [
    (4.0, 0.0, 0.0),
    (11.6, 0.4, 0.8),
    (12.0, 4.0, 1.57),
    (8.0, 7.0, 1.57),
    (4.0, 10.0, 3.14),
    (0.0, 4.0, -1.57),
]


def main() -> None:
    scene = Scene.load("building")
    start = forward_camera_pose(2.0, 0.0, 0.0, 0.3)
    view = RunView(scene, Conditions.load("changed"), start=start, goal=start)
    clahe = cv2.createCLAHE(clipLimit=3.0, tileGridSize=(8, 8))
    top, bottom = [], []
    for x, y, h in PLACES:
        wMc = forward_camera_pose(x, y, h, 0.3)
        top.append(scene.render(wMc))
        changed = view.frame(wMc, 300)
        bottom.append(np.hstack([changed[:, :320], clahe.apply(changed)[:, 320:]]))
    grid = np.vstack(
        [np.hstack(top[:3]), np.hstack(top[3:]), np.hstack(bottom[:3]), np.hstack(bottom[3:])]
    )
    cv2.imwrite(str(OUT), cv2.resize(grid, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA))
    print(OUT)


if __name__ == "__main__":
    main()
