"""The figures module against independent truth: the ground-truth homographies of a rendered
path (Fig. 5), the true camera poses of a run (Fig. 6), and the figures demo and reproduce draw.

Ground truth here is the simulator's: pixels lifted to the plane z = 0 along the true camera
rays and projected into the true first view (``vmserv.testing``), never the homographies the
figures compose."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vmserv.experiments import figures
from vmserv.memory.image_path import ImagePath
from vmserv.testing import lift_to_plane, project_plane

CAMERA = {"px": 600.0, "py": 600.0, "u0": 320.0, "v0": 240.0, "width": 640, "height": 480}
ROUTE = ((0.3, 0.3), (0.7, 0.28), (1.1, 0.3), (1.5, 0.27), (1.85, 0.3))


def intrinsics(camera) -> np.ndarray:
    c = camera if isinstance(camera, dict) else {k: getattr(camera, k) for k in CAMERA}
    return np.array([[c["px"], 0.0, c["u0"]], [0.0, c["py"], c["v0"]], [0.0, 0.0, 1.0]])


def to_first_view_truth(pixels: np.ndarray, wMc: np.ndarray, first_wMc: np.ndarray, K):
    """Pixels of a view wMc carried onto the first view through the plane z = 0 (ground truth)."""
    return project_plane(lift_to_plane(pixels, wMc, K), first_wMc, K)


def translation(du: float, dv: float) -> np.ndarray:
    return np.array([[1.0, 0.0, du], [0.0, 1.0, dv], [0.0, 0.0, 1.0]])


def synthetic_path(n: int = 4, shift: float = 200.0) -> ImagePath:
    """n images, each seeing the scene shifted by ``shift`` pixels along u from the previous
    one: p_i = p_{i+1} + (shift, 0), so iG_{i+1} is a translation."""
    rng = np.random.default_rng(0)
    points, ids = [], []
    world = rng.uniform([0, 0], [640 + shift * (n - 1), 480], size=(400, 2))  # image-0 frame
    for k in range(n):
        p = world - [shift * k, 0.0]
        inside = (p[:, 0] >= 0) & (p[:, 0] < 640)
        points.append(p[inside])
        ids.append(np.flatnonzero(inside))
    Gs = [translation(shift, 0.0) for _ in range(n - 1)]
    return ImagePath([f"im{k}" for k in range(n)], points, ids, Gs, dict(CAMERA))


def png_size(path) -> tuple[int, int]:
    import imageio.v2 as iio

    im = iio.imread(path)
    return im.shape[1], im.shape[0]


def test_composed_collineations_chain_the_path():
    path = synthetic_path(4, 200.0)
    Gs = figures.composed_collineations(path)
    assert len(Gs) == 4
    np.testing.assert_allclose(Gs[0], np.eye(3))
    # 0G_3 is the translation by 600 px, up to scale.
    np.testing.assert_allclose(Gs[3] / Gs[3][2, 2], translation(600.0, 0.0), atol=1e-12)
    pts, border = figures.reprojection_on_first_image(path)[3]
    np.testing.assert_allclose(pts, path.points[3] + [600.0, 0.0])
    np.testing.assert_allclose(border, [[600, 0], [1240, 0], [1240, 480], [600, 480]])


def test_reprojection_follows_the_ground_truth_homographies(scene, gt_path_cache):
    path, views = gt_path_cache(ROUTE)
    K = intrinsics(path.camera)
    w, h = path.camera["width"], path.camera["height"]
    corners = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
    reprojected = figures.reprojection_on_first_image(path)
    assert len(reprojected) == path.num_images
    for k, (pts, border) in enumerate(reprojected):
        truth = to_first_view_truth(path.points[k], views[k], views[0], K)
        err = np.linalg.norm(pts - truth, axis=1)
        # 0G_k is composed from k estimated homographies: the error grows along the path.
        assert np.median(err) < 0.1 + 0.4 * k, (k, np.median(err))  # measured 1.25 px at k = 4
        b_err = np.linalg.norm(border - to_first_view_truth(corners, views[k], views[0], K), axis=1)
        assert b_err.max() < 0.5 + 1.5 * k, (k, b_err)  # measured 4.6 px at k = 4
    # image 4 is 1.55 m along x from image 0: about 1160 px to the right of it.
    assert 1000 < np.median(reprojected[-1][0][:, 0]) - np.median(path.points[-1][:, 0]) < 1300


@pytest.mark.slow
def test_principal_point_trajectory_follows_the_true_camera(scene, gt_path_cache):
    from vmserv.control.controller import make_controller
    from vmserv.control.servo import run_servo
    from vmserv.robots.free_camera import FreeFlyingCamera

    path, views = gt_path_cache(ROUTE)
    ctl = make_controller(path)
    tG0 = []

    def keep(k, result, wMc, image):
        G = ctl.current_homography(0)
        tG0.append(None if G is None else np.array(G, dtype=float))

    run = run_servo(ctl, FreeFlyingCamera(views[0]), scene.render, max_steps=250, on_step=keep)
    assert len(tG0) == len(run.poses) == 250
    K = intrinsics(path.camera)
    pp = (path.camera["u0"], path.camera["v0"])
    traj = figures.principal_point_trajectory(tG0, pp)
    truth = np.vstack([to_first_view_truth(np.array([pp]), P, views[0], K) for P in run.poses])
    ok = np.isfinite(traj).all(axis=1)
    assert ok.mean() > 0.95
    err = np.linalg.norm(traj[ok] - truth[ok], axis=1)
    # Once image 0 is behind the images the law works on, tG_0 is composed (eq. 4) from a direct
    # collineation further along the path, so its error grows with the chain: a few pixels at
    # most over this 250-step run (4.8 px measured), a tenth of a pixel typically.
    assert np.median(err) < 0.5 and err.max() < 8.0, (np.median(err), err.max())
    moved = np.linalg.norm(truth[-1] - truth[0])
    assert moved > 100.0  # the run went somewhere: the comparison is not of a still camera


def test_principal_point_trajectory_inverts_the_current_homography():
    # The camera moved by +50 px along u with respect to image 0: p_t = p_0 - (50, 0).
    Gs = [translation(-50.0 * k, 0.0) for k in range(3)] + [None, np.full((3, 3), np.nan)]
    traj = figures.principal_point_trajectory(Gs, (320.0, 240.0))
    np.testing.assert_allclose(traj[:3], [[320, 240], [370, 240], [420, 240]])
    assert np.isnan(traj[3:]).all()
    # a tG_0 whose inverse sends the principal point to infinity gives NaN, not an error
    at_infinity = np.linalg.inv([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, -320.0]])
    assert np.isnan(figures.principal_point_trajectory([at_infinity], (320.0, 240.0))).all()
    with pytest.raises(ValueError, match=r"homographies\[1\]: expected shape \(3, 3\)"):
        figures.principal_point_trajectory([np.eye(3), np.eye(2)], (320.0, 240.0))


def test_figures_are_small_pngs_of_the_asked_size(tmp_path, scene):
    path = synthetic_path()
    poses = np.array([np.eye(4) for _ in range(30)])
    poses[:, 2, 3] = 0.8
    poses[:, 0, 3] = np.linspace(0.2, 1.8, 30)
    poses[:, 1, 3] = 0.3
    poses[:, :3, :3] = np.diag([1.0, -1.0, -1.0])  # looking down
    views = poses[::10]
    Gs = [translation(-20.0 * k, 0.0) for k in range(30)]
    outs = [
        figures.plot_reprojection_on_first_image(path, tmp_path / "a" / "fig5.png"),
        figures.plot_principal_point_trajectory(path, Gs, tmp_path / "fig6.png"),
        figures.plot_trajectories_2d(
            {"run": poses, "other": poses[:, :3, 3] + 0.05},
            tmp_path / "t2d.png",
            scene,
            views,
            styles={"other": {"color": "tab:red", "ls": "--"}},
        ),
        figures.plot_camera_path_3d(poses, tmp_path / "p3d.png", scene, views, goal=poses[-1]),
    ]
    for out in outs:
        assert out.is_file()
        assert 5_000 < out.stat().st_size < 300_000
        assert png_size(out) in ((640, 420), (640, 480))


def test_trajectory_leaving_the_scene_is_labelled(tmp_path, scene, monkeypatch):
    labels = []
    plt = figures._pyplot()
    real_legend = plt.Axes.legend

    def legend(ax, *args, **kwargs):
        labels.extend(ax.get_legend_handles_labels()[1])
        return real_legend(ax, *args, **kwargs)

    monkeypatch.setattr(plt.Axes, "legend", legend)
    inside = np.array([[0.3, 0.3, 0.8], [1.8, 0.3, 0.8]])
    outside = np.array([[0.3, 0.3, 0.8], [9.0, 0.3, 0.8]])
    figures.plot_trajectories_2d({"in": inside, "out": outside}, tmp_path / "t.png", scene)
    assert labels == ["in", "out (leaves the figure)"]


class Spy:
    """Records which figure functions of :mod:`vmserv.experiments.figures` are called (and
    calls them)."""

    NAMES = (
        "plot_reprojection_on_first_image",
        "plot_principal_point_trajectory",
        "plot_trajectories_2d",
        "plot_camera_path_3d",
    )

    def __init__(self, monkeypatch):
        self.calls: list[str] = []
        for name in self.NAMES:
            monkeypatch.setattr(figures, name, self._wrap(name, getattr(figures, name)))

    def _wrap(self, name, fn):
        def spy(*args, **kwargs):
            self.calls.append(name)
            return fn(*args, **kwargs)

        return spy


@pytest.mark.slow
def test_demo_and_reproduce_draw_with_the_same_figure_functions(
    tmp_path, scene, gt_path_cache, monkeypatch
):
    import vmserv.memory.planning
    import vmserv.memory.visual_memory
    from vmserv.experiments import demo, study_figures
    from vmserv.geometry.poses import vector_from_pose

    path, views = gt_path_cache(ROUTE)
    # A study's folder with the default scene's path, its base's poses and two short runs.
    scene_dir = tmp_path / "study" / "scenes" / "default"
    (scene_dir / "base").mkdir(parents=True)
    (scene_dir / "runs").mkdir()
    poses = {n: vector_from_pose(P).tolist() for n, P in zip(path.names, views)}
    (scene_dir / "base" / "poses.json").write_text(json.dumps(poses))
    path.save(scene_dir / "path.npz")
    line = np.array([np.array(views[0]) for _ in range(5)])
    line[:, 0, 3] += np.linspace(0.0, 0.5, 5)
    np.save(scene_dir / "runs" / "proposed_plain.npy", line)
    np.save(scene_dir / "runs" / "proposed_plain_tG0.npy", np.array([np.eye(3)] * 5))
    runs = [
        {"scene": "default", "method": "proposed", "rotated": rotated,
         "trajectory_file": "scenes/default/runs/proposed_plain.npy"}
        for rotated in (False, True)
    ]  # fmt: skip
    spy = Spy(monkeypatch)
    files = study_figures.write_figures(tmp_path / "study", {"runs": runs})
    assert files == {
        "fig5": "fig5_reprojection.png",
        "fig6": "fig6_principal_point.png",
        "fig7": "fig7_methods.png",
        "fig8": "fig8_rotated.png",
    }
    reproduce_calls = list(spy.calls)

    # The demo, on the same path: its memory and planning replaced, its run short and real.
    base = tmp_path / "demo-base"
    base.mkdir()
    (base / "poses.json").write_text(json.dumps(poses))

    class NoMemory:
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

    import copy

    from vmserv.sim.scene import Scene

    on_route = copy.copy(scene)
    on_route.demo = {"start": views[0], "goal": views[-1]}
    monkeypatch.setattr(Scene, "load", staticmethod(lambda name: on_route))
    monkeypatch.setattr(demo, "prepare_memory", lambda sc, **kw: (base, tmp_path, True))
    monkeypatch.setattr(vmserv.memory.visual_memory.VisualMemory, "open", lambda d: NoMemory())
    # as the planner names a path's ends (the replanner locates the run's view against them)
    import dataclasses

    planned = dataclasses.replace(path, names=["initial", *path.names[1:-1], "desired"])
    monkeypatch.setattr(vmserv.memory.planning, "plan_path", lambda mem, a, b: planned)
    spy.calls.clear()
    summary = demo.run_demo(
        tmp_path / "demo", robot="camera", progress=False, video=False, max_steps=20
    )
    assert summary["iterations"] == 20  # it ran (RUNNING at the cap)
    demo_calls = list(spy.calls)
    assert reproduce_calls == [
        "plot_reprojection_on_first_image",
        "plot_principal_point_trajectory",
        "plot_trajectories_2d",
        "plot_trajectories_2d",
    ]
    assert set(reproduce_calls) <= set(demo_calls)
    for f in ("fig5_reprojection.png", "fig6_principal_point.png", "trajectory_2d.png"):
        assert (tmp_path / "demo" / f).stat().st_size > 5_000
