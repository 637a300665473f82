"""Draw docs/images/architecture.png: the data flow of vmserv, one way, with each box's module.

python examples/make_architecture_figure.py [--out docs/images/architecture.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

# (x, y, width, height, title, module, colour)
OFFLINE, TASK, ONLINE, WORLD = "#dbe9f6", "#e3f1dc", "#fdebd3", "#eeeeee"
BOXES = {
    "images": (
        0.2,
        5.2,
        2.6,
        1.0,
        "images + calibration",
        "sim.acquisition,\nmemory.image_sources",
        WORLD,
    ),
    "build": (
        3.4,
        5.2,
        3.0,
        1.0,
        "memory build",
        "memory.build, features,\nmatching (H or F)",
        OFFLINE,
    ),
    "store": (7.0, 5.2, 2.6, 1.0, "visual memory", "memory.store (SQLite)", OFFLINE),
    "locate": (10.2, 5.2, 3.2, 1.0, "locate + plan", "memory.visual_memory, planning", TASK),
    "path": (
        10.2,
        3.5,
        3.2,
        1.0,
        "image path",
        "memory.image_path\n(+ path_structure: local 3D)",
        TASK,
    ),
    "geometry": (0.2, 1.6, 2.5, 1.1, "view geometry", "KLT; homography |\nstructure (PnP)", ONLINE),
    "visibility": (3.0, 1.6, 2.5, 1.1, "visibility", "control/visibility", ONLINE),
    "selection": (5.8, 1.6, 2.5, 1.1, "set selection", "control/matching_set_selection", ONLINE),
    "law": (
        8.6,
        1.6,
        2.6,
        1.1,
        "law",
        "potential | final servo\n(hybrid | 2.5D) | comparison",
        ONLINE,
    ),
    "robot": (11.6, 1.6, 1.8, 1.1, "robot", "robots.registry", WORLD),
    "camera": (5.0, 0.0, 3.4, 0.9, "camera image", "sim.scene renderer / camera", WORLD),
}
ARROWS = [
    ("images", "build", ""),
    ("build", "store", ""),
    ("store", "locate", ""),
    ("locate", "path", "Dijkstra"),
    ("path", "law", ""),
    ("geometry", "visibility", ""),
    ("visibility", "selection", ""),
    ("selection", "law", ""),
    ("law", "robot", "twist"),
    ("robot", "camera", "pose"),
    ("camera", "geometry", "KLT"),
]


def _anchor(box: tuple, side: str) -> tuple[float, float]:
    x, y, w, h = box[:4]
    return {
        "left": (x, y + h / 2),
        "right": (x + w, y + h / 2),
        "top": (x + w / 2, y + h),
        "bottom": (x + w / 2, y),
    }[side]


def _sides(a: tuple, b: tuple) -> tuple[str, str]:
    ax, ay = a[0] + a[2] / 2, a[1] + a[3] / 2
    bx, by = b[0] + b[2] / 2, b[1] + b[3] / 2
    if abs(ay - by) < 0.3:
        return ("right", "left") if bx > ax else ("left", "right")
    return ("bottom", "top") if by < ay else ("top", "bottom")


def draw(out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(11.5, 5.6))
    ax.set_xlim(-0.1, 13.7)
    ax.set_ylim(-0.3, 6.6)
    ax.axis("off")
    ax.add_patch(
        FancyBboxPatch(
            (0.05, 1.35), 11.35, 1.75, boxstyle="round,pad=0.05", fc="none", ec="#c07020", ls="--"
        )
    )
    ax.text(
        0.15, 2.95, "C++ Controller::step (vmserv._core), every frame", fontsize=8, color="#c07020"
    )
    for x, y, w, h, title, module, colour in BOXES.values():
        ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.04", fc=colour, ec="0.3"))
        ax.text(
            x + w / 2, y + h * 0.64, title, ha="center", va="center", fontsize=10, weight="bold"
        )
        ax.text(
            x + w / 2, y + h * 0.24, module, ha="center", va="center", fontsize=7.2, color="0.25"
        )
    for a, b, label in ARROWS:
        sa, sb = _sides(BOXES[a], BOXES[b])
        if (a, b) == ("path", "law"):
            sa, sb = "bottom", "top"
        if (a, b) == ("robot", "camera"):
            sa, sb = "bottom", "right"
        if (a, b) == ("camera", "geometry"):
            sa, sb = "left", "bottom"
        p, q = _anchor(BOXES[a], sa), _anchor(BOXES[b], sb)
        style = (
            "arc3,rad=0"
            if sa in ("left", "right") and sb in ("left", "right")
            else "arc3,rad=-0.15"
        )
        ax.add_patch(
            FancyArrowPatch(
                p,
                q,
                arrowstyle="-|>",
                mutation_scale=14,
                lw=1.3,
                color="0.2",
                connectionstyle=style,
            )
        )
        if label:
            horizontal = sa in ("left", "right") and sb in ("left", "right")
            x, y = (p[0] + q[0]) / 2, (p[1] + q[1]) / 2
            ax.text(
                x,
                y + 0.22 if horizontal else y,
                label,
                fontsize=8,
                style="italic",
                ha="center" if horizontal else "left",
            )
    ax.text(0.2, 6.45, "offline", color="#2060a0", fontsize=9, weight="bold")
    ax.text(10.2, 6.45, "per task", color="#308030", fontsize=9, weight="bold")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/images/architecture.png"))
    print(draw(parser.parse_args().out))


if __name__ == "__main__":
    main()
