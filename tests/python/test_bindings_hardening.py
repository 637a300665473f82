"""The bindings and the controller under bad input: each defect an adversarial probe found, held
by a test. Code that once crashed or hung runs in a child interpreter (``isolated``)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from isolated import run_ok

import vmserv
from vmserv import ControllerStatus, _core
from vmserv.control.controller import controller_params, make_controller
from vmserv.geometry.poses import look_down_pose

BOTTOM_ROUTE = ((0.3, 0.3), (0.7, 0.28), (1.1, 0.3), (1.5, 0.27), (1.85, 0.3))
RNG = np.random.default_rng(7)
GRID = np.column_stack([RNG.uniform(0, 600, 20), RNG.uniform(0, 400, 20)])


# ---- two point sets of one length ------------------------------------------------------------


@pytest.mark.parametrize(
    "call",
    [
        "c.transfer_errors(np.eye(3), b, a)",
        "c.homography_dlt(b, a)",
        "c.estimate_homography(b, a)",
    ],
)
@pytest.mark.parametrize(("nb", "na"), [(20, 0), (0, 20), (20, 19), (5, 20)])
@pytest.mark.slow
def test_two_point_sets_of_different_lengths_are_refused(call, nb, na):
    out = run_ok(
        f"""
        import numpy as np, vmserv._core as c
        rng = np.random.default_rng(0)
        b, a = rng.uniform(0, 500, ({nb}, 2)), rng.uniform(0, 500, ({na}, 2))
        try:
            {call}
        except ValueError as e:
            print(e)
        """,
        timeout=60,
    )
    assert f"correspondences: points_b has {nb} rows but points_a has {na}" in out


def test_transfer_errors_are_never_nan():
    # a point mapped to infinity, and a transfer that overflows a double: infinite, not NaN
    G = np.array([[1.0, 0, 0], [0, 1, 0], [1, 0, 0]])
    e = _core.transfer_errors(G, np.array([[0.0, 5.0], [2.0, 2.0]]), np.zeros((2, 2)))
    assert np.isinf(e[0]) and e[1] == pytest.approx(np.hypot(1.0, 1.0))
    e = _core.transfer_errors(np.full((3, 3), 1e308), np.full((2, 2), 1e308), np.zeros((2, 2)))
    assert np.all(np.isinf(e))


# ---- the tracker on empty and mismatched images ----------------------------------------------


@pytest.mark.parametrize(
    ("reference", "current", "message"),
    [
        ((480, 640), (0, 0), r"current: the image is empty \(0x0\)"),
        ((480, 640), (0, 640), r"current: the image is empty \(0x0\)"),
        ((480, 640), (480, 0), r"current: the image is empty \(0x0\)"),
        ((0, 640), (480, 640), r"reference: the image is empty \(0x0\)"),
        ((480, 640), (240, 320), "current: the image is 240x320, the reference 480x640"),
    ],
)
@pytest.mark.slow
def test_the_tracker_refuses_empty_and_mismatched_images(reference, current, message):
    out = run_ok(
        f"""
        import numpy as np, vmserv._core as c
        t = c.FeatureTracker()
        rng = np.random.default_rng(0)
        ref = rng.integers(0, 256, {reference}, dtype=np.uint8)
        cur = rng.integers(0, 256, {current}, dtype=np.uint8)
        try:
            t.track(ref, np.array([[100.0, 100.0], [50.0, 60.0]]), cur)
        except ValueError as e:
            print(e)
        """,
        timeout=60,
    )
    assert re.search(message, out), out


def test_the_tracker_refuses_a_point_beyond_single_precision():
    img = RNG.integers(0, 256, (48, 64), dtype=np.uint8)
    with pytest.raises(ValueError, match="points: row 1 is not a finite single-precision"):
        _core.FeatureTracker().track(img, np.array([[10.0, 10.0], [1e300, 5.0]]), img)


# ---- one controller, several threads ---------------------------------------------------------

THREADED = """
    import threading
    import numpy as np
    from vmserv.control.controller import make_controller
    from vmserv.geometry.poses import look_down_pose
    from vmserv.sim.scene import Scene
    from vmserv.testing import ground_truth_path

    scene = Scene.load("default")
    views = [look_down_pose(x, y, 0.8) for x, y in {route}]
    path = ground_truth_path(scene.render, views, scene.camera)
    ctl = make_controller(path)
    frames = [scene.render(look_down_pose(0.3 + 0.002 * k, 0.3, 0.8)) for k in range(4)]
    results, errors = [], []

    def work(k):
        try:
            for _ in range({steps}):
                {body}
        except BaseException as e:  # reported by the parent
            errors.append(repr(e))

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    steps = sorted(r["step"] for r in results)
    finite = all(np.isfinite(r["twist"]).all() for r in results)
    names = sorted({{r["status"].name for r in results}})
    print(len(results), steps == list(range(len(results))), finite, names)
"""


@pytest.mark.slow
def test_one_controller_stepped_from_four_threads_runs_each_step_whole():
    body = "results.append(ctl.step(frames[k]))"
    out = run_ok(THREADED.format(route=BOTTOM_ROUTE, steps=25, body=body), timeout=300)
    count, consecutive, finite, statuses = out.split(" ", 3)
    # every step ran whole, one after the other: step indices 0..99, each once
    assert (count, consecutive, finite) == ("100", "True", "True"), out
    assert "RUNNING" in statuses, out


@pytest.mark.slow
def test_reset_and_queries_from_other_threads_during_steps():
    body = (
        "results.append(ctl.step(frames[k])) if k < 2 else "
        "(ctl.reset() if k == 2 else (ctl.tracked_points(), ctl.reprojected(1), ctl.is_direct(1)))"
    )
    out = run_ok(THREADED.format(route=BOTTOM_ROUTE, steps=25, body=body), timeout=300)
    assert out.split(" ")[2] == "True", out


@pytest.mark.slow
def test_one_tracker_from_four_threads():
    out = run_ok(
        """
        import threading
        import numpy as np, vmserv._core as c
        rng = np.random.default_rng(1)
        img = (rng.random((240, 320)) * 255).astype(np.uint8)
        import cv2
        img = cv2.GaussianBlur(img, (0, 0), 2.0)
        shifted = np.roll(img, (1, 2), axis=(0, 1))
        pts = np.column_stack([rng.uniform(40, 280, 100), rng.uniform(40, 200, 100)])
        t = c.FeatureTracker()
        counts, errors = [], []

        def work():
            try:
                for _ in range(30):
                    rows, q = t.track(img, pts, shifted)
                    counts.append((len(rows), bool(np.allclose(q - pts[rows], [2, 1], atol=0.3))))
            except BaseException as e:
                errors.append(repr(e))

        threads = [threading.Thread(target=work) for _ in range(4)]
        [th.start() for th in threads]
        [th.join() for th in threads]
        assert not errors, errors
        print(len(counts), len(set(counts)), counts[0])
        """,
        timeout=120,
    )
    n, distinct, first = out.split(" ", 2)
    # 120 calls, every one the same answer: the shift found for most points
    assert (n, distinct) == ("120", "1"), out
    assert "True" in first and int(first.strip("()\n").split(",")[0]) > 50, out


# ---- no silent NaN, no nonsense --------------------------------------------------------------

NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize(
    ("args", "kwargs", "message"),
    [
        ((0, NAN, 0, 1), {}, "u_max must be finite, got nan"),
        ((-INF, 1, 0, 1), {}, "u_min must be finite, got -inf"),
        ((1, 0, 0, 1), {}, "free area: expected u_min < u_max"),
        ((0, 1, 2, 2), {}, "free area: expected u_min < u_max and v_min < v_max"),
        ((0, 1, 0, 1), {"k": NAN}, "k must be positive and finite, got nan"),
        ((0, 1, 0, 1), {"k": -1.0}, "k must be positive and finite, got -1"),
        ((0, 1, 0, 1), {"t": NAN}, "t must be finite, got nan"),
        ((0, 1, 0, 1), {"t": INF}, "t must be finite, got inf"),
    ],
)
def test_visibility_potential_refuses_bad_bounds_and_gains(args, kwargs, message):
    with pytest.raises(ValueError, match=message):
        _core.VisibilityPotential(*args, **kwargs)


def test_visibility_potential_refuses_non_finite_points_and_overflow():
    p = _core.VisibilityPotential(0, 640, 0, 480, t=1e300)
    with pytest.raises(ValueError, match="x must be finite, got nan"):
        p.g(NAN)
    with pytest.raises(ValueError, match="x must be finite, got inf"):
        p.dg(INF)
    with pytest.raises(ValueError, match="g: the result is not finite"):
        p.g(1e300)
    with pytest.raises(ValueError, match="evaluate: the result is not finite"):
        p.evaluate(np.array([[1e300, 1.0]]))
    with pytest.raises(ValueError, match="pixels: non-finite value"):
        p.evaluate(np.array([[NAN, 1.0]]))


@pytest.mark.parametrize(
    ("vmax", "wmax", "message"),
    [
        (-1.0, 1.0, "max_linear must be positive and finite, got -1"),
        (1.0, -0.5, "max_angular must be positive and finite, got -0.5"),
        (NAN, 1.0, "max_linear must be positive and finite, got nan"),
        (1.0, INF, "max_angular must be positive and finite, got inf"),
    ],
)
def test_saturate_twist_refuses_negative_and_non_finite_limits(vmax, wmax, message):
    with pytest.raises(ValueError, match=message):
        _core.saturate_twist(np.ones(6), vmax, wmax)


def test_saturate_twist_keeps_the_direction():
    v, s = _core.saturate_twist(np.array([3.0, 4.0, 0, 0, 0, 0]), 1.0, 1.0)
    assert s == pytest.approx(0.2) and np.allclose(v[:3], [0.6, 0.8, 0])


@pytest.mark.parametrize(
    ("R", "message"),
    [
        (np.ones((3, 3)), "R: not a rotation matrix: not orthonormal"),
        (2 * np.eye(3), "R: not a rotation matrix: not orthonormal"),
        (np.diag([1.0, 1.0, -1.0]), r"R: not a rotation matrix: a reflection \(determinant -1\)"),
        (np.zeros((3, 3)), "R: not a rotation matrix"),
    ],
)
def test_theta_u_and_planar_motion_refuse_what_is_not_a_rotation(R, message):
    with pytest.raises(ValueError, match=message):
        _core.theta_u(R)
    with pytest.raises(ValueError, match=message):
        _core.PlanarMotion(R, np.zeros(3), np.array([0, 0, 1.0]))


def test_theta_u_of_a_rotation():
    c, s = np.cos(0.3), np.sin(0.3)
    assert np.allclose(_core.theta_u(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])), [0, 0, 0.3])


@pytest.mark.parametrize("dt", [1e300, 61.0, -1e-9, NAN, INF])
def test_apply_twist_refuses_a_time_step_out_of_range(dt):
    cam = _core.SimulatedCamera(np.eye(4))
    with pytest.raises(ValueError, match=r"dt: expected a time step in \[0, 60\] s"):
        cam.apply_twist(np.full(6, 0.1), dt)
    assert np.array_equal(cam.pose, np.eye(4))


def test_apply_twist_at_the_largest_time_step_stays_finite():
    cam = _core.SimulatedCamera(np.eye(4))
    lim = _core.SimulatedCamera.max_translation_velocity
    cam.apply_twist(np.array([lim, lim, lim, 1e6, 1e6, 1e6]), _core.SimulatedCamera.max_time_step)
    assert np.isfinite(cam.pose).all()


def test_out_of_range_enumerators_cannot_be_made_or_set():
    for cls in (vmserv.Method, vmserv.ControlMode, vmserv.ControllerStatus):
        with pytest.raises(ValueError, match=f"99 is not a valid {cls.__name__}"):
            cls(99)
    p = _core.ControllerParams()
    with pytest.raises(TypeError):
        p.method = 99
    with pytest.raises(TypeError):
        p.mode = -1


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"px": 1e300}, r"focal lengths px and py must lie in \[0.001, 1e\+07\] px, got 1e\+300"),
        ({"py": 1e-300}, "focal lengths px and py must lie in"),
        ({"u0": 1e300}, r"the principal point \(u0, v0\) must lie within 1e\+07 px"),
        ({"width": 100_000, "height": 100_000}, "a 100000x100000 image exceeds 100 megapixels"),
    ],
)
def test_camera_intrinsics_refuse_extreme_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        vmserv.CameraIntrinsics(**kwargs)


TINY_FOCAL = vmserv.CameraIntrinsics(px=1e-3, py=1e-3)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: _core.interaction_matrix(np.array([[1e300, 1.0]]), np.array([1e-300]), 1e-300),
         "interaction_matrix: the result is not finite"),
        (lambda: vmserv.CameraIntrinsics(px=1e-3).to_metric(np.array([[1e306, 0.0]])),
         "to_metric: the result is not finite"),
        (lambda: _core.metric_from_pixel(np.full((3, 3), 1e307), TINY_FOCAL),
         "metric_from_pixel: the result is not finite"),
    ],
)  # fmt: skip
def test_an_overflowing_result_is_refused_not_returned(call, message):
    with pytest.raises(ValueError, match=message):
        call()


# ---- the controller does not start on a frame that is not the initial image ------------------


@pytest.fixture(scope="module")
def bottom(gt_path_cache):
    return gt_path_cache(BOTTOM_ROUTE)


@pytest.mark.parametrize("frame", ["black", "grey", "noise", "unrelated", "shifted"])
def test_the_controller_does_not_start_on_a_frame_that_is_not_the_initial_image(
    scene, bottom, frame
):
    path, views = bottom
    first = {
        "black": lambda: np.zeros((480, 640), np.uint8),
        "grey": lambda: np.full((480, 640), 128, np.uint8),
        "noise": lambda: np.random.default_rng(0).integers(0, 256, (480, 640), dtype=np.uint8),
        "unrelated": lambda: scene.render(look_down_pose(1.865, 1.30, 0.8)),
        "shifted": lambda: scene.render(look_down_pose(0.45, 0.3, 0.8)),  # 0.15 m off, overlapping
    }[frame]()
    ctl = make_controller(path)
    for _ in range(3):  # it keeps refusing, and keeps the camera still
        r = ctl.step(first)
        assert r["status"] is ControllerStatus.INITIAL_VIEW_MISMATCH, r["message"]
        assert np.array_equal(r["twist"], np.zeros(6))
        assert "the first frame does not show the initial path image" in r["message"]
        assert r["num_tracked"] == 0
    # shown the initial image, it starts
    r = ctl.step(scene.render(views[0]))
    assert r["status"] is ControllerStatus.RUNNING and np.linalg.norm(r["twist"][:3]) > 0


def test_the_initial_image_itself_starts_with_every_point_found(scene, bottom):
    path, views = bottom
    r = make_controller(path).step(scene.render(views[0]))
    assert r["status"] is ControllerStatus.RUNNING, r["message"]
    assert r["num_tracked"] > 50


def test_without_path_images_the_first_frame_is_taken_as_it_is(bottom):
    path, _ = bottom
    cam = vmserv.CameraIntrinsics()
    ctl = _core.Controller(
        path.points, path.point_ids, path.collineations, cam, controller_params()
    )
    r = ctl.step(np.zeros((480, 640), np.uint8))
    assert r["status"] is not ControllerStatus.INITIAL_VIEW_MISMATCH


@pytest.mark.slow
def test_a_texture_far_larger_than_the_view_is_drawn_or_refused_never_lost():
    # a texture 1e300 m wide would render as the background (one texel magnified past what the
    # simulator resolves): refused by name; one 1e5 m wide around the view is drawn whole
    out = run_ok(
        """
        import numpy as np, vmserv._core as c
        cam = c.CameraIntrinsics(600, 600, 320, 240, 640, 480)
        wMc = np.eye(4)
        wMc[:3, :3] = np.diag([1.0, -1.0, -1.0])
        wMc[2, 3] = 0.8
        img = np.full((30, 40), 200, np.uint8)
        for s in (1e300, 1e5):
            r = c.SceneRenderer()
            r.set_background(7)
            corners = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]], float)
            try:
                r.add_texture(img, corners)
            except ValueError as e:
                print("refused", e)
                continue
            out = r.render(wMc, cam)
            print("drawn", int(out.min()), int(out.max()))
        """,
        timeout=60,
    )
    lines = out.strip().splitlines()
    assert lines[0].startswith("refused corners_world: a coordinate of 1e+300 m is beyond"), out
    assert lines[1] == "drawn 200 200", out


# ---- the second probe: overflow-sized finite values, integral ids, zero directions ----------


@pytest.mark.parametrize(
    ("twist", "expected"),
    [
        ([1e200, 0, 0, 0, 0, 0], [0.1, 0, 0, 0, 0, 0]),
        ([1e155, 1e155, 0, 0, 0, 0], [0.1 / np.sqrt(2), 0.1 / np.sqrt(2), 0, 0, 0, 0]),
        ([0, 0, 0, 0, 0, -1e308], [0, 0, 0, 0, 0, -0.4]),
        ([1e308, 1e308, 1e308, 1e-300, 0, 0], [0.1 / np.sqrt(3)] * 3 + [0, 0, 0]),
    ],
)
def test_saturate_twist_scales_an_overflowing_twist_instead_of_zeroing_it(twist, expected):
    v, s = _core.saturate_twist(np.array(twist, dtype=float), 0.1, 0.4)
    np.testing.assert_allclose(v, expected, rtol=1e-12, atol=1e-300)
    assert 0.0 < s < 1e-150


@pytest.mark.parametrize(
    ("command", "state"),
    [((1e308, 0.0, 1e308), (0.0, 0.0, 0.0)), ((1e200, 1e200, 1e200), (1.0, 2.0, 0.5))],
)
def test_the_unicycle_refuses_a_motion_that_leaves_the_finite_range(command, state):
    base = _core.UnicycleBase(*state)
    with pytest.raises(ValueError, match="beyond the finite range .* the state is unchanged"):
        base.apply_velocity(*command)
    assert base.state == state  # untouched, and later motions are finite
    base.apply_velocity(0.1, 0.2, 1.0)
    assert np.all(np.isfinite(base.pose))


def test_homography_dlt_of_overflowing_points_is_a_value_error():
    b = GRID[:30] if len(GRID) >= 30 else np.vstack([GRID, GRID[:10] + 3.0])
    a = b + 5.0
    np.testing.assert_allclose(_core.homography_dlt(b, a) / _core.homography_dlt(b, a)[2, 2],
                               [[1, 0, 5], [0, 1, 5], [0, 0, 1]], atol=1e-9)  # fmt: skip
    for scale in (1e200, 1e13):
        with pytest.raises(ValueError, match=r"points_b has a coordinate beyond 1e\+12"):
            _core.homography_dlt(b * scale, a * scale)
    with pytest.raises(ValueError, match=r"points_a has a coordinate beyond"):
        _core.estimate_homography(b, a * 1e200)


@pytest.mark.parametrize("window", [256, 100_000, 999_999])
def test_the_tracker_window_is_bounded_at_construction(window):
    with pytest.raises(ValueError, match=rf"window must lie in \[3, 255\], got {window}"):
        _core.FeatureTracker(window=window)
    p = _core.ControllerParams()
    p.klt_window = window
    with pytest.raises(ValueError, match="klt_window must lie in"):
        p.validate()


def test_the_tracker_window_is_bounded_by_the_image():
    t = _core.FeatureTracker(window=41)
    img = np.zeros((32, 64), np.uint8)
    with pytest.raises(ValueError, match="window: 41 px is larger than the 64x32 images"):
        t.track(img, np.array([[10.0, 10.0]]), img)


def test_a_controller_window_larger_than_the_camera_image_is_refused(bottom):
    path, _ = bottom
    with pytest.raises(ValueError, match="klt_window: 255 px is larger than the camera's 200x150"):
        _core.Controller(path.points, path.point_ids, path.collineations,
                         _core.CameraIntrinsics(150.0, 150.0, 100.0, 75.0, 200, 150),
                         controller_params(klt_window=255))  # fmt: skip


@pytest.mark.parametrize("value", [None, float("nan"), -1, 2.5, 1e308, 0, 1, "yes"])
def test_a_boolean_parameter_takes_booleans_only(value):
    p = _core.ControllerParams()
    with pytest.raises(TypeError, match=r"potential_yaw: expected a bool \(True or False\)"):
        p.potential_yaw = value
    assert p.potential_yaw is False
    p.potential_yaw = True
    assert p.potential_yaw is True
    p.potential_yaw = np.bool_(False)
    assert p.potential_yaw is False
    with pytest.raises(ValueError, match="potential_yaw"):
        controller_params(potential_yaw=value)


@pytest.mark.parametrize(("bad", "shown"), [(np.nan, "nan"), (1.9, "1.9"), (np.inf, "inf")])
def test_point_ids_must_be_integers(bottom, bad, shown):
    path, _ = bottom
    ids = [np.asarray(i, dtype=np.float64).copy() for i in path.point_ids]
    ctl = _core.Controller(path.points, ids, path.collineations, vmserv.CameraIntrinsics(),
                           controller_params())  # integral floats are ids  # fmt: skip
    assert ctl.num_images == path.num_images
    ids[0][1] = bad
    with pytest.raises(ValueError, match=rf"image path: point_ids\[0\]\[1\]: a point id must be an "
                                         rf"integer .*, got {shown}"):  # fmt: skip
        _core.Controller(path.points, ids, path.collineations, vmserv.CameraIntrinsics(),
                         controller_params())  # fmt: skip


@pytest.mark.parametrize("normal", [np.zeros(3), np.array([0.0, -0.0, 0.0])])
def test_decompose_collineation_refuses_a_zero_prior_normal(normal):
    m = _core.PlanarMotion(np.eye(3), np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    H = m.collineation()
    assert np.allclose(_core.decompose_collineation(H, np.array([0, 0, 1.0])).n, [0, 0, 1])
    with pytest.raises(
        ValueError, match="prior_normal: the plane normal must be finite and non-zero"
    ):
        _core.decompose_collineation(H, normal)
