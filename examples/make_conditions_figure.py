"""Draw docs/images/conditions.png: one camera frame of the default scene's start view under no
conditions and under each preset (step 250: the walker mid-way, the lighting reached).

python examples/make_conditions_figure.py [--out docs/images/conditions.png] [--step 250]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from vmserv.sim.conditions import PRESETS, Conditions
from vmserv.sim.scene import Scene

OUT = Path(__file__).resolve().parents[1] / "docs" / "images" / "conditions.png"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--step", type=int, default=250)
    args = ap.parse_args()
    scene = Scene.load("default")
    start, goal = scene.demo["start"], scene.demo["goal"]
    tiles = []
    for name in ("none", *PRESETS):
        c = Conditions() if name == "none" else Conditions.load(name)
        frame = c.view(scene, start=start, goal=goal, seed=1).frame(start, args.step)
        tile = cv2.cvtColor(cv2.resize(frame, (320, 240), interpolation=cv2.INTER_AREA),
                            cv2.COLOR_GRAY2BGR)  # fmt: skip
        cv2.rectangle(tile, (0, 0), (110, 22), (255, 255, 255), -1)
        cv2.putText(tile, name, (5, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    tiles.append(np.full_like(tiles[0], 255))
    grid = np.vstack([np.hstack(tiles[i : i + 4]) for i in (0, 4)])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), grid)
    print(args.out)


if __name__ == "__main__":
    main()
