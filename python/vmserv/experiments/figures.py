"""The paper's figures and the trajectory plots of a run (matplotlib, Agg backend, small PNGs),
for ``vmserv demo`` and ``vmserv reproduce`` alike.

- :func:`plot_reprojection_on_first_image`: every point and image border of the image path
  transferred onto the first image plane (the paper's Fig. 5).
- :func:`plot_principal_point_trajectory`: the current image's principal point on the first
  image plane along a run, from the controller's own homographies (Fig. 6).
- :func:`plot_trajectories_2d`: camera XY trajectories of runs over the scene's top view
  (Figs. 7 and 8).
- :func:`plot_camera_path_3d`: the camera's 3D path over the scene with the path images' poses.
- :func:`plot_scene_3d`: a 3D scene: its photographs as textured quads, base views, start, goal.

Homographies are pixel collineations in the path's convention: ``collineations[i]`` = iG_{i+1}
with p_i ~ iG_{i+1} p_{i+1}; the composed 0G_k = 0G_1 1G_2 ... (k-1)G_k maps image k onto image 0.
The controller's tG_i maps path image i into the current image t (p_t ~ tG_i p_i).
Every function writes ``out_png`` (its folder is created) and returns its path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vmserv import _core

__all__ = [
    "composed_collineations",
    "principal_point_trajectory",
    "reprojection_on_first_image",
    "plot_camera_path_3d",
    "plot_principal_point_trajectory",
    "plot_reprojection_on_first_image",
    "plot_scene_3d",
    "plot_trajectories_2d",
]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, out_png: str | Path, dpi: int) -> Path:
    plt = _pyplot()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def _transfer(G: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) mapped by the homography G (3, 3), p' ~ G p, by
    :func:`vmserv.transfer_points`; the points G sends to infinity (which that function refuses)
    come out as NaN, so that a figure can leave them out."""
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    H = _core.normalize_collineation(G)  # the scale at which transfer_points tests w
    w = uv @ H[2, :2] + H[2, 2]
    out = np.full(uv.shape, np.nan)
    finite = np.abs(w) > 1e-12
    if finite.any():
        out[finite] = _core.transfer_points(H, uv[finite])
    return out


def composed_collineations(path: Any) -> list[np.ndarray]:
    """[0G_0 = I, 0G_1, ..., 0G_N] (3, 3) each, from the path's iG_{i+1} by
    :func:`vmserv.compose_chain` (each normalised: middle singular value 1, det > 0)."""
    out = [np.eye(3)]
    for G in path.collineations:
        out.append(np.asarray(_core.compose_chain([out[-1], G])))
    return out


def _image_size(path: Any) -> tuple[float, float]:
    cam = path.camera
    return float(cam["width"]), float(cam["height"])


def _frame(w: float, h: float) -> np.ndarray:
    return np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])


def _colours(n: int) -> np.ndarray:
    plt = _pyplot()
    cmap = plt.get_cmap("viridis" if n > 10 else "tab10")
    return np.array([cmap(k / max(n - 1, 1)) if n > 10 else cmap(k % 10) for k in range(n)])


def reprojection_on_first_image(path: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """What Fig. 5 draws: for every image k of ``path``, (its points (n_k, 2), its border's four
    corners (4, 2)) transferred onto image 0 by 0G_k, in pixels of image 0; NaN where 0G_k sends
    a point to infinity. The border's corners are (0, 0), (w, 0), (w, h), (0, h)."""
    w, h = _image_size(path)
    return [
        (_transfer(G, pts), _transfer(G, _frame(w, h)))
        for G, pts in zip(composed_collineations(path), path.points)
    ]


def plot_reprojection_on_first_image(
    path: Any, out_png: str | Path, *, dpi: int = 100, title: str | None = None
) -> Path:
    """The paper's Fig. 5: the image path seen from the first image plane.

    Every point of every image k of ``path`` (an :class:`vmserv.memory.image_path.ImagePath`) is
    transferred onto image 0 with 0G_k and drawn in the colour of its image; the borders of
    image k (its four corners transferred) are drawn in the same colour; the first image's frame
    is drawn in black. Axes are pixels of image 0 (u right, v down).
    """
    plt = _pyplot()
    w, h = _image_size(path)
    n = path.num_images
    colours = _colours(n)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    everything = [_frame(w, h)]
    for k, (pts, border) in enumerate(reprojection_on_first_image(path)):
        ok = np.isfinite(pts).all(axis=1)
        ax.scatter(pts[ok, 0], pts[ok, 1], s=1.5, color=colours[k], linewidths=0, alpha=0.7)
        if np.isfinite(border).all():
            closed = np.vstack([border, border[:1]])
            ax.plot(closed[:, 0], closed[:, 1], color=colours[k], lw=0.8)
            everything.append(border)
        if ok.any():
            everything.append(pts[ok])
    f = np.vstack([_frame(w, h), _frame(w, h)[:1]])
    ax.plot(f[:, 0], f[:, 1], color="black", lw=2.0, label="first image")
    allp = np.vstack(everything)
    lo, hi = np.percentile(allp, 0.5, axis=0), np.percentile(allp, 99.5, axis=0)
    pad = 0.05 * (hi - lo)
    ax.set_xlim(min(lo[0], 0) - pad[0], max(hi[0], w) + pad[0])
    ax.set_ylim(max(hi[1], h) + pad[1], min(lo[1], 0) - pad[1])  # v down
    ax.set_aspect("equal")
    ax.set_xlabel("u (pixels of the first image)")
    ax.set_ylabel("v (pixels)")
    sm = plt.cm.ScalarMappable(cmap=plt.get_cmap("viridis"), norm=plt.Normalize(0, n - 1))
    if n > 10:
        fig.colorbar(sm, ax=ax, label="path image", fraction=0.04)
    else:
        for k in range(n):
            ax.plot([], [], color=colours[k], label=f"image {_view_label(k)}")
    ax.legend(loc="best", fontsize=6, markerscale=3)
    ax.set_title(title or f"{n} path images reprojected on the first image (0G_k)", fontsize=9)
    fig.tight_layout()
    return _save(fig, out_png, dpi)


def principal_point_trajectory(
    homographies: Sequence[np.ndarray | None], principal_point: tuple[float, float]
) -> np.ndarray:
    """(N, 2) positions on image 0 of the current image's principal point (u0, v0), one a step.

    ``homographies`` are the controller's tG_0 (3, 3) a step (p_t ~ tG_0 p_0); the principal
    point is transferred with tG_0^-1. Steps without a homography (None or non-finite) give NaN.
    """
    out = np.full((len(homographies), 2), np.nan)
    pp = np.asarray(principal_point, dtype=float).reshape(1, 2)
    for k, G in enumerate(homographies):
        if G is None:
            continue
        G = np.asarray(G, dtype=float)
        if G.shape != (3, 3):
            raise ValueError(f"homographies[{k}]: expected shape (3, 3), got {G.shape}")
        if not np.isfinite(G).all() or abs(np.linalg.det(G)) < 1e-15:
            continue
        out[k] = _transfer(np.linalg.inv(G), pp)[0]
    return out


def _homographies_of(run_or_homographies: Any) -> list:
    if hasattr(run_or_homographies, "homographies"):
        return list(run_or_homographies.homographies)
    if isinstance(run_or_homographies, np.ndarray):
        return list(run_or_homographies.reshape(-1, 3, 3))
    return list(run_or_homographies)


def plot_principal_point_trajectory(
    path: Any,
    run_or_homographies: Any,
    out_png: str | Path,
    *,
    dpi: int = 100,
    title: str | None = None,
) -> Path:
    """The paper's Fig. 6: the principal point's trajectory on the first image plane.

    Parameters
    ----------
    path : ImagePath
        The run's image path; its images' principal points (0G_k applied to (u0, v0)) are drawn
        as crosses labelled a, b, c, ..., with the first image's frame.
    run_or_homographies
        The controller's tG_0 (3, 3) recorded at every step (a sequence, an (N, 3, 3) array, or
        an object with a ``homographies`` attribute); None entries are skipped. No ground truth
        is used.
    """
    plt = _pyplot()
    w, h = _image_size(path)
    pp = (float(path.camera["u0"]), float(path.camera["v0"]))
    traj = principal_point_trajectory(_homographies_of(run_or_homographies), pp)
    Gs = composed_collineations(path)
    nodes = np.vstack([_transfer(G, np.array([pp]))[0] for G in Gs])
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    f = np.vstack([_frame(w, h), _frame(w, h)[:1]])
    ax.plot(f[:, 0], f[:, 1], color="black", lw=1.5, label="first image")
    ax.plot(traj[:, 0], traj[:, 1], color="tab:blue", lw=1.2, label="principal point (run)")
    ok = np.isfinite(traj).all(axis=1)
    if ok.any():
        first, last = traj[ok][0], traj[ok][-1]
        ax.plot(*first, "o", color="tab:green", ms=5, label="start")
        ax.plot(*last, "s", color="tab:blue", ms=5, label="end")
    ax.plot(nodes[:, 0], nodes[:, 1], "x", color="tab:red", ms=6, mew=1.5, label="path images")
    for k, (u, v) in enumerate(nodes):
        if np.isfinite([u, v]).all():
            ax.annotate(
                _view_label(k), (u, v), textcoords="offset points", xytext=(3, 3), fontsize=7
            )
    allp = np.vstack([_frame(w, h), nodes[np.isfinite(nodes).all(axis=1)], traj[ok]])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.05 * (hi - lo) + 1.0
    ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
    ax.set_ylim(hi[1] + pad[1], lo[1] - pad[1])
    ax.set_aspect("equal")
    ax.set_xlabel("u (pixels of the first image)")
    ax.set_ylabel("v (pixels)")
    ax.legend(loc="best", fontsize=6)
    ax.set_title(title or "principal point on the first image plane (tG_0^-1)", fontsize=9)
    fig.tight_layout()
    return _save(fig, out_png, dpi)


def _positions(traj: Any) -> np.ndarray:
    a = np.asarray(traj, dtype=float)
    if a.ndim == 3 and a.shape[1:] == (4, 4):
        return a[:, :3, 3]
    return a.reshape(-1, a.shape[-1])[:, :3] if a.shape[-1] >= 3 else a.reshape(-1, 2)


def _view_label(k: int) -> str:
    """The paper's names of the path images: a, b, c, ... (numbers past z)."""
    return chr(ord("a") + k) if k < 26 else str(k)


def _view_positions(views: Any) -> np.ndarray:
    if views is None:
        return np.zeros((0, 3))
    if isinstance(views, Mapping):
        views = list(views.values())
    return _positions(np.asarray(views, dtype=float))


#: margin of the scene's top view around its textures, and of the plot around the top view [m]
_TOP_VIEW_MARGIN = 0.15
_PLOT_MARGIN = 0.3


def _draw_top_view(ax: Any, scene: Any) -> tuple[float, float, float, float]:
    """The scene's top view (grey, z = 0 seen from above; a ceiling seen from below, the y axis
    pointing down) under the plot; returns the plot's (xmin, ymin, xmax, ymax) in metres."""
    m = _TOP_VIEW_MARGIN
    img = scene.top_view(metres_per_pixel=0.006, margin=m)
    xmin, ymin, xmax, ymax = scene.bounds()
    below = scene.ceiling_height is not None
    y_extent = (ymax + m, ymin - m) if below else (ymin - m, ymax + m)
    ax.imshow(img, cmap="gray", extent=(xmin - m, xmax + m, *y_extent), alpha=0.55)
    p = _PLOT_MARGIN
    return xmin - p, ymin - p, xmax + p, ymax + p


def plot_trajectories_2d(
    trajs: Mapping[str, Any],
    out_png: str | Path,
    scene: Any = None,
    views: Any = None,
    title: str = "camera trajectories (top view)",
    *,
    styles: Mapping[str, Mapping[str, Any]] | None = None,
    base_views: Any = None,
    dpi: int = 100,
) -> Path:
    """Figs. 7 and 8: camera XY trajectories of several runs over the scene, seen from above.

    Parameters
    ----------
    trajs : mapping name -> (N, 3) camera positions (world, m) or (N, 4, 4) poses wMc; each is
        drawn from a dot (start) to a star (end)
    scene : optional vmserv.sim.scene.Scene; its top view is drawn under the trajectories and the
        plot is bounded to it (30 cm around its textures): a trajectory that leaves the plot says
        so in its label
    views : optional ground-truth poses of the path images (a mapping name -> (4, 4), an
        (M, 4, 4) array or (M, 3) positions): drawn as dots a, b, c, ... joined in path order.
        Evaluation only.
    styles : optional mapping name -> matplotlib line keywords (colour, ls, lw) of a trajectory
    base_views : optional ground-truth poses of all the image base's views, as ``views``: drawn
        as small blue dots. Evaluation only.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    box = _draw_top_view(ax, scene) if scene is not None else None
    bp = _view_positions(base_views)
    if len(bp):
        ax.scatter(bp[:, 0], bp[:, 1], s=10, color="tab:blue", zorder=2, label="base views")
    vp = _view_positions(views)
    if len(vp):
        ax.plot(vp[:, 0], vp[:, 1], ":", color="0.3", lw=1)
        ax.scatter(vp[:, 0], vp[:, 1], s=22, color="k", zorder=3, label="path images")
        for k, (x, y) in enumerate(vp[:, :2]):
            ax.annotate(_view_label(k), (x, y), textcoords="offset points", xytext=(4, 4),
                        fontsize=8)  # fmt: skip
    for name, traj in trajs.items():
        p = _positions(traj)
        if not len(p):
            continue
        label = name
        if box is not None:
            outside = (p[:, 0] < box[0]) | (p[:, 1] < box[1]) | (p[:, 0] > box[2])
            if np.any(outside | (p[:, 1] > box[3])):
                label += " (leaves the figure)"
        style = {"lw": 1.6, **(styles or {}).get(name, {})}
        (line,) = ax.plot(p[:, 0], p[:, 1], label=label, zorder=4, **style)
        ax.plot(p[0, 0], p[0, 1], "o", color=line.get_color(), ms=4, zorder=5)
        ax.plot(p[-1, 0], p[-1, 1], "*", color=line.get_color(), ms=8, zorder=5)
    if box is not None:
        ax.set_xlim(box[0], box[2])
        below = scene.ceiling_height is not None
        ax.set_ylim(*((box[3], box[1]) if below else (box[1], box[3])))
        if below:
            title += " (the ceiling seen from below)"
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, out_png, dpi)


def _draw_frustum(ax: Any, wMc: np.ndarray, size: float, colour: Any, lw: float = 0.7) -> None:
    # A pyramid from the optical centre along +z, its base a 4:3 rectangle.
    c = wMc[:3, 3]
    base = np.array([[-1.0, -0.75, 1.0], [1.0, -0.75, 1.0], [1.0, 0.75, 1.0], [-1.0, 0.75, 1.0]])
    corners = (wMc[:3, :3] @ (base * size).T).T + c
    for q in corners:
        ax.plot(*np.stack([c, q]).T, color=colour, lw=lw)
    ring = np.vstack([corners, corners[:1]])
    ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color=colour, lw=lw)


def _frame_3d(ax: Any, lo: np.ndarray, hi: np.ndarray, elev: float, azim: float) -> None:
    """Limits [lo, hi] (3,) with equal metres on every axis, the view angle and the axis labels of
    a 3D figure."""
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(np.maximum(hi - lo, 1e-3))
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (m)", fontsize=7)
    ax.set_ylabel("y (m)", fontsize=7)
    ax.set_zlabel("z (m)", fontsize=7)
    ax.tick_params(labelsize=6)


def plot_camera_path_3d(
    traj: Any,
    out_png: str | Path,
    scene: Any = None,
    view_poses: Any = None,
    *,
    goal: np.ndarray | None = None,
    title: str = "camera path over the scene",
    dpi: int = 100,
) -> Path:
    """The camera's 3D path over the scene plane, with the path images' poses as frustums.

    Parameters
    ----------
    traj : (N, 4, 4) camera poses wMc of the run (or (N, 3) positions)
    scene : optional Scene; its textures are drawn as outlined patches on z = 0
    view_poses : optional poses (4, 4) of the path images (a mapping or a sequence); ground
        truth, for evaluation only
    goal : optional (4, 4) goal pose, drawn as a frustum in red
    """
    plt = _pyplot()
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(6.4, 4.8))
    ax = fig.add_subplot(111, projection="3d")
    pts = [np.zeros((0, 3))]
    if scene is not None:
        polys = [np.asarray(t.corners, dtype=float) for t in scene.textures]
        ax.add_collection3d(
            Poly3DCollection(polys, facecolor="0.85", edgecolor="0.4", linewidths=0.6, alpha=0.9)
        )
        pts += polys
    p = _positions(traj)
    ax.plot(p[:, 0], p[:, 1], p[:, 2], color="tab:blue", lw=1.5, label="camera")
    ax.plot(p[:, 0], p[:, 1], 0 * p[:, 2], color="tab:blue", lw=0.8, ls="--", alpha=0.6)
    for q in (p[0], p[-1]):  # drop lines: where the path stands over the plane
        ax.plot([q[0], q[0]], [q[1], q[1]], [0.0, q[2]], color="0.5", lw=0.6, ls=":")
    ax.scatter(*p[0], color="tab:green", s=20, label="start")
    ax.scatter(*p[-1], color="tab:blue", marker="*", s=40, label="end")
    pts.append(p)
    size = 0.08
    if view_poses is not None:
        vs = list(view_poses.values()) if isinstance(view_poses, Mapping) else list(view_poses)
        for m in vs:
            m = np.asarray(m, dtype=float)
            _draw_frustum(ax, m, size, "tab:orange")
            pts.append(m[None, :3, 3])
        ax.plot([], [], color="tab:orange", label="path images")
    if goal is not None:
        _draw_frustum(ax, np.asarray(goal, dtype=float), size * 1.3, "tab:red", lw=1.2)
        ax.plot([], [], color="tab:red", label="goal")
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    hi[2] = max(hi[2], 0.1) + size
    lo[2] = min(lo[2], 0.0)
    _frame_3d(ax, lo, hi, elev=50, azim=-65)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, out_png, dpi)


def plot_scene_3d(
    scene: Any,
    out_png: str | Path,
    base_poses: Sequence[np.ndarray] = (),
    *,
    start: np.ndarray | None = None,
    goal: np.ndarray | None = None,
    texels: int = 40,
    title: str = "",
    dpi: int = 110,
) -> Path:
    """A 3D scene in 3D: each photograph a quad coloured by its image (``texels`` x ``texels``
    cells, grey levels), the base views as frustums, the start and the goal.

    Parameters
    ----------
    scene : Scene; its textures' ``corners`` (4, 3) and ``image`` (H, W) uint8 are drawn
    base_poses : camera poses wMc (4, 4) of the image base, drawn in orange
    start, goal : optional (4, 4) poses wMc, drawn in green and red
    """
    import cv2
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    plt = _pyplot()
    fig = plt.figure(figsize=(7.2, 5.4))
    # One collection for every cell of every photograph, so that matplotlib sorts them by depth
    # together; the cameras are drawn over them.
    ax = fig.add_subplot(111, projection="3d", computed_zorder=False)
    pts = [np.zeros((0, 3))]
    n = max(2, int(texels))
    s = np.linspace(0.0, 1.0, n + 1)
    cells, colours = [], []
    for t in scene.textures:
        c = np.asarray(t.corners, dtype=float)
        grid = c[0] + s[None, :, None] * (c[1] - c[0]) + s[:, None, None] * (c[3] - c[0])
        quads = np.stack([grid[:-1, :-1], grid[:-1, 1:], grid[1:, 1:], grid[1:, :-1]], axis=2)
        cells.append(quads.reshape(-1, 4, 3))
        grey = cv2.resize(t.image, (n, n), interpolation=cv2.INTER_AREA).reshape(-1) / 255.0
        colours.append(np.column_stack([grey, grey, grey, np.ones_like(grey)]))
        pts.append(c)
    if cells:
        rgba = np.concatenate(colours)
        ax.add_collection3d(
            Poly3DCollection(
                np.concatenate(cells),
                facecolors=rgba,
                edgecolors=rgba,  # no seams between the cells
                linewidths=0.3,
                zorder=1,
            )
        )
    size = 0.08
    for m in base_poses:
        m = np.asarray(m, dtype=float)
        _draw_frustum(ax, m, size, "tab:orange")
        pts.append(m[None, :3, 3])
    if len(base_poses):
        ax.plot([], [], color="tab:orange", label=f"base views ({len(base_poses)})")
    for pose, colour, name in ((start, "tab:green", "start"), (goal, "tab:red", "goal")):
        if pose is not None:
            m = np.asarray(pose, dtype=float)
            _draw_frustum(ax, m, size * 1.5, colour, lw=1.4)
            ax.plot([], [], color=colour, label=name)
            pts.append(m[None, :3, 3])
    allp = np.vstack(pts)
    _frame_3d(ax, allp.min(axis=0), allp.max(axis=0), elev=30, azim=-70)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, out_png, dpi)
