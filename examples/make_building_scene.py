"""Generate the shipped scene ``building``: a 44 m loop of 2 m wide corridors, photographs on
their walls, and its teaching route.

The corridors' centre line is the loop (0, 0) -> (12, 0) -> (12, 6) -> (8, 6) -> (8, 10) ->
(0, 10) -> (0, 0), driven counter-clockwise: five left turns and one right turn (at (8, 6)),
every one 90 degrees. The walls (1.2 m high, uniform grey) stand 1 m each side of the centre line,
the floor is a darker grey; neither carries any texture to track. The photographs (posters, 1 m
wide, centred 0.55 m up, 1 cm in front of their wall) hang every 2.5 m on each wall, the two
walls staggered by 1.25 m, and one on each wall that faces a corridor's end; a doorway (two
panels with a 1 m opening) crosses the corridor from (8, 6) to (8, 10) at y = 8. The posters are
halves of scikit-image's bundled sample images (see third_party_notes.md), every poster a
different one, so that no two places of the loop look alike.

    python examples/make_building_scene.py      # needs scikit-image (pip install scikit-image)

writes python/vmserv/data/scenes/building/{scene.yaml, route.yaml, posters/*.png, walls/*.png}.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import skimage.data
from scipy.spatial.transform import Rotation

OUT = Path(__file__).resolve().parents[1] / "python/vmserv/data/scenes/building"
LOOP = [(0.0, 0.0), (12.0, 0.0), (12.0, 6.0), (8.0, 6.0), (8.0, 10.0), (0.0, 10.0)]
HALF_WIDTH = 1.0  # metres from the centre line to a wall
WALL_HEIGHT = 1.2
WALL_GREY, FLOOR_GREY, BACKGROUND = 160, 90, 128
POSTER_WIDTH, POSTER_Z, POSTER_SPACING = 1.0, 0.55, 2.0
# a side poster's centre this far from a turn at least, along the corridor: on the turn's inner
# side the wall ends 1 m before the turn; on its outer side it goes on 1 m past it
INNER_CLEARANCE, OUTER_CLEARANCE = 1.6, 0.6
CAMERA_HEIGHT = 0.3
DOORWAY_Y, DOORWAY_OPENING = 8.0, 1.0


def grey(image: np.ndarray) -> np.ndarray:
    if image.ndim == 2:
        return image
    return cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)


def poster_images() -> list[tuple[str, np.ndarray]]:
    """Every poster's image: the four quadrants of each sample image, 320 px wide."""
    hubble = grey(skimage.data.hubble_deep_field())
    sources = {
        "astronaut": grey(skimage.data.astronaut()),
        "brick": grey(skimage.data.brick()),
        "cell": grey(skimage.data.cell()),
        "chelsea": grey(skimage.data.chelsea()),
        "coffee": grey(skimage.data.coffee()),
        "coins": grey(skimage.data.coins()),
        "grass": grey(skimage.data.grass()),
        "gravel": grey(skimage.data.gravel()),
        "hubble_top": hubble[:436],
        "hubble_bottom": hubble[436:],
        "ihc": grey(skimage.data.immunohistochemistry()),
        "microaneurysms": grey(skimage.data.microaneurysms()),
        "retina": grey(skimage.data.retina()),
        "rocket": grey(skimage.data.rocket()),
        "text": grey(skimage.data.text()),
        "coins_flipped": grey(skimage.data.coins())[::-1],
        "chelsea_flipped": grey(skimage.data.chelsea())[:, ::-1],
    }
    out = []
    for name, image in sources.items():
        h, w = image.shape[:2]
        quadrants = {
            "tl": image[: h // 2, : w // 2],
            "tr": image[: h // 2, w // 2 :],
            "bl": image[h // 2 :, : w // 2],
            "br": image[h // 2 :, w // 2 :],
        }
        for where, q in quadrants.items():
            rows = min(q.shape[0], q.shape[1])  # at most square: a poster is at most 1 m high
            q = q[:rows]
            size = (320, max(8, round(320 * q.shape[0] / q.shape[1])))
            q = cv2.resize(q, size, interpolation=cv2.INTER_AREA).astype(float)
            lo, hi = np.percentile(q, (1, 99))  # printed: the full range of grey
            q = np.clip((q - lo) * 255.0 / max(hi - lo, 1.0), 0, 255).astype(np.uint8)
            out.append((f"{name}_{where}", q))
    # the most textured first (corners to track), in the sources' order among them
    found = [cv2.goodFeaturesToTrack(q, 400, 0.01, 8, blockSize=5) for _, q in out]
    corners = [0 if f is None else len(f) for f in found]
    keep = sorted(np.argsort(corners)[::-1][:48])
    return [out[i] for i in keep]


def wall_pose(centre: np.ndarray, normal: np.ndarray) -> list[float]:
    """wMt of an upright texture centred at ``centre`` facing ``normal`` (horizontal)."""
    up = np.array([0.0, 0.0, 1.0])
    n = np.array([normal[0], normal[1], 0.0])
    R = np.column_stack([np.cross(up, n), up, n])
    return [*map(float, centre), *map(float, Rotation.from_matrix(R).as_rotvec())]


def offset_polygon(points: list[tuple[float, float]], d: float) -> list[np.ndarray]:
    """The loop offset by ``d`` to the left of its direction (an orthogonal polygon)."""
    P = [np.asarray(p) for p in points]
    n = len(P)
    out = []
    for i in range(n):
        a, b, c = P[i - 1], P[i], P[(i + 1) % n]
        d_in = (b - a) / np.linalg.norm(b - a)
        d_out = (c - b) / np.linalg.norm(c - b)
        left_in = np.array([-d_in[1], d_in[0]])
        left_out = np.array([-d_out[1], d_out[0]])
        out.append(b + d * (left_in + left_out))  # orthogonal corners: both offsets add
    return out


def main() -> None:
    (OUT / "posters").mkdir(parents=True, exist_ok=True)
    (OUT / "walls").mkdir(parents=True, exist_ok=True)
    images = poster_images()
    tile = int(round(WALL_HEIGHT * 10))
    cv2.imwrite(str(OUT / "walls/wall.png"), np.full((tile, tile), WALL_GREY, np.uint8))
    lines = [
        "# Generated by examples/make_building_scene.py (see its docstring): a 44 m loop of",
        "# 2 m wide corridors with photographs on their walls, driven counter-clockwise from",
        "# (2, 0) heading +x; five left turns and one right turn, a doorway at (8, 8).",
        "# route.yaml is its teaching route; `vmserv demo --robot mobile --scene building`",
        "# teaches it and repeats it.",
        "description: a 44 m loop of corridors with posters on the walls, a doorway, "
        "turns both ways",
        "camera: {width: 640, height: 480, px: 500.0, py: 500.0, u0: 320.0, v0: 240.0}",
        f"background: {BACKGROUND}",
        "textures:",
    ]
    # the floor: one uniform quad under the whole building
    fw, fh = 16.0, 14.0
    cv2.imwrite(
        str(OUT / "walls/floor.png"),
        np.full((int(fh * 4), int(fw * 4)), FLOOR_GREY, np.uint8),
    )
    lines.append(f"  - {{image: walls/floor.png, center: [6.0, 5.0], width: {fw}}}")
    # the walls: tiles along the outer (right) and inner (left) offsets of the loop
    n = len(LOOP)
    walls = {"left": offset_polygon(LOOP, HALF_WIDTH), "right": offset_polygon(LOOP, -HALF_WIDTH)}
    for side, poly in walls.items():
        for i in range(n):
            a, b = poly[i], poly[(i + 1) % n]
            length = float(np.linalg.norm(b - a))
            u = (b - a) / length
            normal = np.array([u[1], -u[0]]) if side == "left" else np.array([-u[1], u[0]])
            count = int(np.ceil(length / WALL_HEIGHT))
            for k in range(count):
                s = min(WALL_HEIGHT * (k + 0.5), length - WALL_HEIGHT / 2)
                c = a + s * u
                pose = wall_pose(np.array([c[0], c[1], WALL_HEIGHT / 2]), normal)
                lines.append(
                    f"  - {{image: walls/wall.png, pose: {fmt(pose)}, width: {WALL_HEIGHT}}}"
                )
    # the posters
    used = 0

    def poster(centre_xy: np.ndarray, normal: np.ndarray, width: float = POSTER_WIDTH) -> None:
        nonlocal used
        name = images[used % len(images)][0]
        used += 1
        c = np.array([centre_xy[0] + 0.01 * normal[0], centre_xy[1] + 0.01 * normal[1], POSTER_Z])
        pose = wall_pose(c, normal)
        lines.append(f"  - {{image: posters/{name}.png, pose: {fmt(pose)}, width: {width}}}")

    P = [np.asarray(p) for p in LOOP]

    def turn(i: int) -> float:
        """+1 for a left turn at LOOP[i], -1 for a right one."""
        a, b, c = P[i - 1], P[i], P[(i + 1) % n]
        d1, d2 = b - a, c - b
        return float(np.sign(d1[0] * d2[1] - d1[1] * d2[0]))

    for i in range(n):
        a, b = P[i], P[(i + 1) % n]
        length = float(np.linalg.norm(b - a))
        u = (b - a) / length
        left = np.array([-u[1], u[0]])
        for sign, phase in ((1.0, 0.0), (-1.0, POSTER_SPACING / 2)):
            # the left wall (sign +1) is the inner side of a left turn
            first = INNER_CLEARANCE if turn(i) == sign else OUTER_CLEARANCE
            last = INNER_CLEARANCE if turn((i + 1) % n) == sign else OUTER_CLEARANCE
            s = first + phase
            while s <= length - last:
                if not (i == 3 and abs(s - (DOORWAY_Y - 6.0)) < 1.0):  # clear of the doorway
                    poster(a + s * u + sign * HALF_WIDTH * left, -sign * left)
                s += POSTER_SPACING
        # the wall that faces the corridor's end, at the turn b
        poster(b + HALF_WIDTH * u, -u)
    # the doorway across the corridor (8, 6) -> (8, 10): two panels facing -y, a 1 m opening
    half = (2 * HALF_WIDTH - DOORWAY_OPENING) / 2
    for x in (8.0 - DOORWAY_OPENING / 2 - half / 2, 8.0 + DOORWAY_OPENING / 2 + half / 2):
        poster(np.array([x, DOORWAY_Y]), np.array([0.0, -1.0]), width=half)
    if used > len(images):
        raise SystemExit(f"{used} posters but only {len(images)} distinct images")
    for name, image in images[:used]:
        cv2.imwrite(str(OUT / "posters" / f"{name}.png"), image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    # the base views (none: the memory is taught) and the demo's start and goal (the route's)
    start = camera_pose(2.0, 0.0, 0.0)
    lines += [
        "acquisition:",
        "  poses:",
        f"    - {fmt(start)}",
        "demo:",
        f"  start: {fmt(start)}",
        f"  goal: {fmt(start)}",
    ]
    (OUT / "scene.yaml").write_text("\n".join(lines) + "\n")
    waypoints = [(2.0, 0.0), *LOOP[1:], (0.0, 0.0), (2.0, 0.0)]
    route = [
        "# The building's loop, taught counter-clockwise from (2, 0) heading +x back to the same",
        "# place (44 m): `vmserv teach building --route route.yaml --robot mobile --out TEACH`.",
        "speed: 0.5",
        f"height: {CAMERA_HEIGHT}",
        "waypoints:",
        *(f"  - [{x:.1f}, {y:.1f}]" for x, y in waypoints),
    ]
    (OUT / "route.yaml").write_text("\n".join(route) + "\n")
    print(f"{OUT}: {used} posters ({len(images)} images), {len(lines)} scene lines")


def camera_pose(x: float, y: float, heading: float) -> list[float]:
    """wMc of the forward-looking camera CAMERA_HEIGHT above (x, y), looking along ``heading``."""
    h = np.array([np.cos(heading), np.sin(heading), 0.0])
    y_c = np.array([0.0, 0.0, -1.0])
    R = np.column_stack([np.cross(y_c, h), y_c, h])
    return [x, y, CAMERA_HEIGHT, *map(float, Rotation.from_matrix(R).as_rotvec())]


def fmt(v: list[float]) -> str:
    return "[" + ", ".join(f"{x:.6f}".rstrip("0").rstrip(".") or "0" for x in v) + "]"


if __name__ == "__main__":
    main()
