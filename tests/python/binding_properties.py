"""Property-based checks of every function and class of ``vmserv._core`` (hypothesis): for
arguments of random shapes, dtypes, strides (non-contiguous views), sizes from 0 and values with
NaN, infinities and extremes, a call returns a finite result or raises ValueError or TypeError;
it never crashes, hangs, or returns a non-finite value.

The properties are run by ``test_bindings_properties.py``, each in a child interpreter (a crash
would otherwise kill pytest). ``VMSERV_PROPERTY_EXAMPLES`` sets the number of examples of each
(default 40); the examples are derandomized, so that a run is repeatable.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vmserv import _core

EXAMPLES = int(os.environ.get("VMSERV_PROPERTY_EXAMPLES", "40"))
SETTINGS = settings(
    max_examples=EXAMPLES,
    deadline=None,
    database=None,
    derandomize=True,
    suppress_health_check=list(HealthCheck),
)

# ---- values and arrays -----------------------------------------------------------------------

ORDINARY = st.floats(-1000.0, 1000.0, allow_nan=False)
SPECIAL = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    1e-300,
    -1e-300,
    1e300,
    -1e300,
    1.7e308,
    math.nan,
    math.inf,
    -math.inf,
]
#: mostly ordinary values, so that calls get past the checks into the core, and the specials
FLOATS = st.one_of(
    st.floats(-1000.0, 1000.0, allow_nan=False),
    st.sampled_from(SPECIAL),
    st.floats(allow_nan=True, allow_infinity=True),
)


@st.composite
def mostly(draw: st.DrawFn, good: st.SearchStrategy, bad: st.SearchStrategy) -> Any:
    """``good`` three times in four, else ``bad``: most calls get past the checks into the core."""
    return draw(bad) if draw(st.integers(0, 3)) == 0 else draw(good)


def number(good: st.SearchStrategy) -> st.SearchStrategy:
    """Mostly a value of ``good``, else any float (NaN, infinities, extremes)."""
    return mostly(good, FLOATS)


DTYPES = [np.float64, np.float32, np.int64, np.int32, np.uint8, np.bool_, np.complex128]


def _cast(a: np.ndarray, dtype: Any) -> np.ndarray:
    with np.errstate(all="ignore"):
        if np.issubdtype(dtype, np.integer) or dtype is np.bool_:
            a = np.nan_to_num(a, nan=0.0, posinf=1e9, neginf=-1e9).clip(-1e9, 1e9)
        return a.astype(dtype)


@st.composite
def arrays_like(
    draw: st.DrawFn, shape: tuple[int, ...], elements: st.SearchStrategy = FLOATS
) -> Any:
    """Mostly an array of ``shape`` (``-1`` in it: any size 0..30); else another shape, another
    dtype, a non-contiguous view, or no array at all."""
    kind = draw(
        st.sampled_from(["clean"] * 6 + ["good"] * 2 + ["view"] * 2 + ["dtype", "shape", "object"])
    )
    if kind == "clean":
        elements = ORDINARY
    if kind == "object":
        return draw(
            st.sampled_from([None, "text", 3.0, [1.0, 2.0], [[1.0, 2.0], [3.0]], {"a": 1}, b"\x00"])
        )
    concrete = tuple(draw(st.integers(0, 30)) if d == -1 else d for d in shape)
    if kind == "shape":
        concrete = tuple(draw(st.lists(st.integers(0, 5), min_size=0, max_size=3)))
    if kind == "view":  # the expected shape, as a strided view of a larger array
        big = draw(hnp.arrays(np.float64, tuple(2 * d + 1 for d in concrete), elements=elements))
        a = big[tuple(slice(1, None, 2) for _ in concrete)]
        return a.T.copy().T if draw(st.booleans()) and a.ndim == 2 else a
    a = draw(hnp.arrays(np.float64, concrete, elements=elements))
    if kind == "clean" and draw(st.booleans()):
        a = _cast(a, draw(st.sampled_from([np.float32, np.int64])))
    if kind == "dtype":
        a = _cast(a, draw(st.sampled_from(DTYPES)))
    return a


def points(n: int | None = None) -> st.SearchStrategy:
    return arrays_like((-1 if n is None else n, 2))


MATRIX3 = arrays_like((3, 3))
VEC3 = arrays_like((3,))
TWIST = arrays_like((6,))


def rotations() -> st.SearchStrategy:
    """A rotation (from a random theta u) most of the time, else anything for a 3x3 array."""
    return mostly(proper_rotations(), MATRIX3)


@st.composite
def proper_rotations(draw: st.DrawFn) -> np.ndarray:
    tu = np.array(draw(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3)))
    th = np.linalg.norm(tu)
    k = np.array([[0, -tu[2], tu[1]], [tu[2], 0, -tu[0]], [-tu[1], tu[0], 0]])
    if th < 1e-12:
        return np.eye(3)
    return np.eye(3) + math.sin(th) / th * k + (1 - math.cos(th)) / th**2 * k @ k


@st.composite
def poses(draw: st.DrawFn) -> Any:
    """A rigid pose (its translation anything finite or not) most of the time, else any array."""
    if draw(st.integers(0, 4)) == 0:
        return draw(arrays_like((4, 4)))
    M = np.eye(4)
    M[:3, :3] = draw(proper_rotations())
    M[:3, 3] = draw(st.lists(FLOATS, min_size=3, max_size=3))
    return M


@st.composite
def cameras(draw: st.DrawFn, max_size: int = 64) -> Any:
    """Small intrinsics, or None when the drawn values are refused (the refusal is checked)."""
    args = [draw(FLOATS) if draw(st.integers(0, 7)) == 0 else v for v in (60.0, 60.0, 32.0, 24.0)]
    size = [draw(mostly(st.just(max_size), st.integers(-2, max_size))) for _ in range(2)]
    return call_checked(_core.CameraIntrinsics, *args, *size)


@st.composite
def homographies(draw: st.DrawFn) -> np.ndarray:
    """A pixel homography near the identity (a small motion seen by a 640x480 camera)."""
    d = draw(hnp.arrays(np.float64, (3, 3), elements=st.floats(-0.2, 0.2)))
    return np.eye(3) + d * np.array([[1.0, 1.0, 100.0], [1.0, 1.0, 100.0], [1e-4, 1e-4, 0.0]])


@st.composite
def correspondences(draw: st.DrawFn) -> tuple:
    """(points_b, points_a): N points through a homography, with noise and some outliers."""
    n = draw(st.integers(0, 30))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    b = rng.uniform(0, 640, (n, 2))
    q = np.column_stack([b, np.ones(n)]) @ draw(homographies()).T
    a = q[:, :2] / q[:, 2:3] + rng.normal(0.0, 0.5, (n, 2))
    k = draw(st.integers(0, n))
    a[:k] = rng.uniform(0, 640, (k, 2))
    return b, a


#: finite values whose squares (or products) overflow a double
OVERFLOWING = st.sampled_from([1e155, -1e155, 1e200, -1e200, 1e300, 1e308, -1e308])
PAIRS = mostly(
    correspondences(),
    st.one_of(
        st.tuples(points(), points()),
        st.tuples(correspondences(), OVERFLOWING).map(lambda c: (c[0][0] * c[1], c[0][1] * c[1])),
    ),
)
HOMOGRAPHY = mostly(homographies(), MATRIX3)


@st.composite
def collineations(draw: st.DrawFn) -> np.ndarray:
    """A metric collineation R + t n^T of a plane in front of both cameras."""
    R = draw(proper_rotations()) if draw(st.booleans()) else np.eye(3)
    t = np.array(draw(st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3)))
    n = np.array([draw(st.floats(-0.3, 0.3)), draw(st.floats(-0.3, 0.3)), 1.0])
    return R + np.outer(t, n / np.linalg.norm(n))


def grey_images(max_side: int = 40) -> st.SearchStrategy:
    def make(args: tuple) -> Any:
        h, w, seed, kind = args
        img = np.random.default_rng(seed).integers(0, 256, (h, w), dtype=np.uint8)
        if kind == 1:
            return np.ascontiguousarray(np.repeat(np.repeat(img, 2, 0), 2, 1)[::2, ::2])[:, :]
        if kind == 2:
            return np.repeat(np.repeat(img, 2, 0), 2, 1)[::2, ::2].T  # non-contiguous
        if kind == 3:
            return img.astype(np.float32)
        if kind == 4:
            return img[..., None]
        return img

    side = mostly(st.just(max_side), st.integers(0, max_side))
    kind = mostly(st.sampled_from([0, 1, 2]), st.integers(0, 5))
    return st.tuples(side, side, st.integers(0, 2**16), kind).map(make)


# ---- the property ----------------------------------------------------------------------------

REFUSALS = (ValueError, TypeError)


def check_finite(value: Any, where: str = "result", allow_inf: bool = False) -> None:
    """Every float in ``value`` (arrays, tuples, lists, dicts, bound objects) is finite (or at
    least not NaN when ``allow_inf``)."""
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "fc":
            bad = np.isnan(value) if allow_inf else ~np.isfinite(value)
            assert not bad.any(), f"{where}: non-finite values in {value!r}"
    elif isinstance(value, float):
        assert (not math.isnan(value)) if allow_inf else math.isfinite(value), f"{where}: {value!r}"
    elif isinstance(value, (tuple, list)):
        for i, v in enumerate(value):
            check_finite(v, f"{where}[{i}]", allow_inf)
    elif isinstance(value, dict):
        for k, v in value.items():
            check_finite(v, f"{where}[{k!r}]", allow_inf)
    elif isinstance(value, (_core.HomographyFit, _core.PlanarMotion)):
        for name in dir(value):
            if not name.startswith("_") and not callable(getattr(value, name)):
                check_finite(getattr(value, name), f"{where}.{name}", allow_inf)


def call_checked(fn: Callable, *args: Any, allow_inf: bool = False, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)``: a finite result, or None when it raised ValueError or TypeError
    with a message. Any other exception fails the property."""
    try:
        out = fn(*args, **kwargs)
    except REFUSALS as e:
        assert str(e), f"{fn}: an error without a message"
        return None
    check_finite(out, getattr(fn, "__name__", str(fn)), allow_inf)
    return out


# ---- geometry --------------------------------------------------------------------------------


@SETTINGS
@given(
    PAIRS,
    number(st.floats(0.5, 5.0)),
    mostly(st.integers(1, 50), st.integers(-2, 3)),
    number(st.floats(0.5, 0.999)),
    mostly(st.integers(4, 10), st.integers(-2, 3)),
    st.integers(0, 9),
)
def estimate_homography(pair, thr, it, conf, mi, seed):
    call_checked(_core.estimate_homography, *pair, thr, it, conf, mi, seed)


@SETTINGS
@given(PAIRS)
def homography_dlt(pair):
    call_checked(_core.homography_dlt, *pair)


@SETTINGS
@given(HOMOGRAPHY, PAIRS)
def transfer_errors(G, pair):
    b, a = pair
    # documented: infinite for a point mapped to infinity; never NaN
    call_checked(_core.transfer_errors, G, b, a, allow_inf=True)


@SETTINGS
@given(HOMOGRAPHY, cameras())
def metric_and_pixel(G, cam):
    if cam is not None:
        call_checked(_core.metric_from_pixel, G, cam)
        call_checked(_core.pixel_from_metric, G, cam)


@SETTINGS
@given(mostly(collineations(), MATRIX3))
def normalize_collineation(H):
    call_checked(_core.normalize_collineation, H)


@SETTINGS
@given(
    mostly(
        st.lists(mostly(collineations(), MATRIX3), max_size=4),
        st.sampled_from([None, "abc", 3, [[1]]]),
    )
)
def compose_chain(chain):
    call_checked(_core.compose_chain, chain)


@SETTINGS
@given(HOMOGRAPHY, points())
def transfer_points(H, p):
    call_checked(_core.transfer_points, H, p)


@SETTINGS
@given(
    mostly(collineations(), MATRIX3),
    mostly(st.none(), arrays_like((-1, 2), st.floats(-0.5, 0.5))),
    mostly(st.none(), st.one_of(VEC3, st.just(np.zeros(3)), st.just(np.array([0.0, -0.0, 0.0])))),
    st.booleans(),
)
def decompose_collineation(H, pts, normal, with_previous):
    call_checked(_core.decompose_collineation_all, H, pts)
    previous = None
    if with_previous:
        previous = call_checked(
            _core.PlanarMotion, np.eye(3), np.zeros(3), np.array([0.0, 0.0, 1.0])
        )
    out = call_checked(_core.decompose_collineation, H, normal, previous, pts)
    if isinstance(normal, np.ndarray) and normal.shape == (3,) and not normal.any():
        assert out is None, "a zero prior normal is no direction: refused"


@SETTINGS
@given(rotations(), VEC3, VEC3, points())
def planar_motion(R, t, n, pts):
    m = call_checked(_core.PlanarMotion, R, t, n)
    if m is not None:
        call_checked(m.collineation)
        call_checked(_core.partial_pose, m)
        call_checked(_core.depth_ratios, m, pts)


@SETTINGS
@given(rotations())
def theta_u(R):
    call_checked(_core.theta_u, R)


@SETTINGS
@given(
    st.one_of(FLOATS, st.integers(-(2**70), 2**70), st.none()),
    FLOATS, FLOATS, FLOATS,
    st.one_of(st.integers(-5, 70000), st.just(2**40)), st.integers(-5, 70000), points(),
)  # fmt: skip
def camera_intrinsics(px, py, u0, v0, w, h, p):
    cam = call_checked(_core.CameraIntrinsics, px, py, u0, v0, w, h)
    if cam is not None:
        call_checked(lambda: cam.K)
        call_checked(cam.to_metric, p)
        call_checked(cam.to_pixels, p)
        call_checked(repr, cam)


# ---- the law ---------------------------------------------------------------------------------


@st.composite
def interaction_inputs(draw: st.DrawFn) -> tuple:
    n = draw(st.integers(0, 20))
    p = draw(hnp.arrays(np.float64, (n, 2), elements=st.floats(-1.0, 1.0)))
    rho = draw(hnp.arrays(np.float64, (n,), elements=st.floats(0.1, 3.0)))
    return p, rho, draw(st.floats(0.1, 5.0))


@SETTINGS
@given(mostly(interaction_inputs(), st.tuples(points(), arrays_like((-1,)), FLOATS)))
def interaction_matrix(args):
    call_checked(_core.interaction_matrix, *args)


@st.composite
def overflowing_twists(draw: st.DrawFn) -> np.ndarray:
    """A finite twist with components whose squares overflow (1e155 and beyond)."""
    t = np.array(draw(st.lists(st.sampled_from([0.0, 1.0, -0.5]), min_size=6, max_size=6)))
    for i in draw(st.lists(st.integers(0, 5), min_size=1, max_size=6)):
        t[i] = draw(OVERFLOWING)
    return t


@SETTINGS
@given(
    mostly(TWIST, overflowing_twists()),
    number(st.floats(0.01, 10.0)),
    number(st.floats(0.01, 10.0)),
)
def saturate_twist(t, vmax, wmax):
    out = call_checked(_core.saturate_twist, t, vmax, wmax)
    if out is not None:
        v, s = out
        assert np.linalg.norm(v[:3]) <= vmax * (1 + 1e-12) and np.linalg.norm(v[3:]) <= wmax * (
            1 + 1e-12
        )
        assert 0.0 <= s <= 1.0
        # a finite twist keeps its direction: scaled, never zeroed (|(1e200, 0, ...)| overflowed)
        t = np.asarray(t, dtype=float)
        for part in (slice(0, 3), slice(3, 6)):
            if np.any(t[part]) and s > 0:
                big = np.max(np.abs(t[part]))
                unit_in, unit_out = t[part] / big, v[part] / np.max(np.abs(v[part]))
                np.testing.assert_allclose(unit_out, unit_in, atol=1e-9)
        if np.any(t):
            assert s > 0.0, (t, v, s)


@SETTINGS
@given(
    number(st.just(0.0)), number(st.just(640.0)), number(st.just(0.0)), number(st.just(480.0)),
    number(st.floats(0.01, 10.0)), number(st.floats(-2.0, 2.0)), number(ORDINARY), points(),
)  # fmt: skip
def visibility_potential(u0, u1, v0, v1, k, t, x, p):
    pot = call_checked(_core.VisibilityPotential, u0, u1, v0, v1, k, t)
    if pot is not None:
        call_checked(pot.g, x)
        call_checked(pot.dg, x)
        call_checked(pot.evaluate, p)


@st.composite
def tracking_inputs(draw: st.DrawFn) -> tuple:
    """A textured reference, the same shifted by a few pixels, points inside it."""
    h, w = draw(st.integers(8, 64)), draw(st.integers(8, 64))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    ref = np.kron(rng.integers(0, 256, (h // 4 + 1, w // 4 + 1)), np.ones((4, 4)))[:h, :w].astype(
        np.uint8
    )
    cur = np.roll(ref, (draw(st.integers(-3, 3)), draw(st.integers(-3, 3))), axis=(0, 1))
    pts = rng.uniform(0, 1, (draw(st.integers(0, 30)), 2)) * [w, h]
    return ref, pts, cur


@SETTINGS
@given(
    mostly(st.integers(3, 21), st.one_of(st.integers(-2, 40), st.sampled_from([256, 10**6]))),
    mostly(st.integers(0, 3), st.integers(-2, 6)),
    number(st.floats(1e-6, 1e-2)), number(st.floats(-0.9, 0.9)),
    mostly(tracking_inputs(), st.tuples(grey_images(), points(), grey_images())),
)  # fmt: skip
def feature_tracker(window, levels, min_eig, min_ncc, inputs):
    ref, pts, cur = inputs
    t = call_checked(_core.FeatureTracker, window, levels, min_eig, min_ncc)
    if isinstance(window, int) and window > 255:  # refused before KLT allocates window^2 a point
        assert t is None, window
    t = t if t is not None else _core.FeatureTracker()
    out = call_checked(t.track, ref, pts, cur)
    if out is not None:
        rows, q = out
        assert len(rows) == len(q) and q.shape[1:] == (2,)


# ---- the simulator ---------------------------------------------------------------------------


@st.composite
def texture_corners(draw: st.DrawFn) -> np.ndarray:
    """Top-left, top-right, bottom-right, bottom-left of a rectangle on z = 0, seen from above."""
    c = np.array([draw(st.floats(-1.0, 1.0)), draw(st.floats(-1.0, 1.0))])
    w, h, a = draw(st.floats(0.05, 2.0)), draw(st.floats(0.05, 2.0)), draw(st.floats(-3.2, 3.2))
    ex, ey = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    xy = [c + s * w / 2 * ex + r * h / 2 * ey for s, r in ((-1, 1), (1, 1), (1, -1), (-1, -1))]
    return np.column_stack([np.array(xy), np.zeros(4)])


@st.composite
def views(draw: st.DrawFn) -> np.ndarray:
    """A camera over the plane looking down (tilted, turned), or anywhere at all."""
    M = np.eye(4)
    M[:3, :3] = (
        np.diag([1.0, -1.0, -1.0]) @ draw(proper_rotations())
        if draw(st.booleans())
        else np.diag([1.0, -1.0, -1.0])
    )
    M[:3, 3] = [draw(st.floats(-1.5, 1.5)), draw(st.floats(-1.5, 1.5)), draw(st.floats(-1.0, 3.0))]
    return M


@SETTINGS
@given(
    grey_images(12), mostly(texture_corners(), arrays_like((4, 3))),
    mostly(st.integers(0, 255), st.integers(-300, 300)), mostly(views(), poses()), cameras(48),
    st.integers(-2, 3),
)  # fmt: skip
def scene_renderer(img, corners, level, wMc, cam, index):
    r = _core.SceneRenderer()
    call_checked(r.add_texture, img, corners)
    # a valid texture too, so that the render has something to draw
    square = np.array([[-0.5, 0.5, 0], [0.5, 0.5, 0], [0.5, -0.5, 0], [-0.5, -0.5, 0.0]])
    r.add_texture(np.random.default_rng(0).integers(0, 256, (8, 8), dtype=np.uint8), square)
    call_checked(r.set_background, level)
    call_checked(r.texture_corners, index)
    if cam is not None:
        out = call_checked(r.render, wMc, cam)
        if out is not None:
            assert out.shape == (cam.height, cam.width) and out.dtype == np.uint8
    assert len(r) == r.texture_count


SIDE = st.floats(0.01, 3.0)


@SETTINGS
@given(
    grey_images(12), mostly(texture_corners(), arrays_like((4, 3))), mostly(views(), poses()),
    cameras(48), poses(), number(SIDE), number(SIDE), st.integers(-2, 3),
)  # fmt: skip
def scene3d_renderer(img, corners, wMc, cam, wMt, width, height, index):
    r = _core.Scene3dRenderer()
    call_checked(r.add_texture, img, corners)
    tilted = call_checked(_core.texture_corners_from_pose, wMt, width, height)
    if tilted is not None:
        texture = np.random.default_rng(1).integers(0, 256, (8, 8), dtype=np.uint8)
        call_checked(r.add_texture, texture, tilted)
    call_checked(r.texture_corners, index)
    if cam is not None:
        out = call_checked(r.render, wMc, cam)
        labelled = call_checked(r.render_labels, wMc, cam)
        if labelled is not None:
            image, labels = labelled
            assert image.shape == labels.shape == (cam.height, cam.width)
            assert labels.min(initial=-1) >= -1 and labels.max(initial=-1) < len(r)
            assert out is not None and np.array_equal(out, image)
    assert len(r) == r.texture_count and r.is_planar in (True, False)


@SETTINGS
@given(
    poses(),
    poses(),
    mostly(arrays_like((6,), st.floats(-2.0, 2.0)), TWIST),
    number(st.floats(0.0, 1.0)),
)
def simulated_camera(start, other, twist, dt):
    cam = call_checked(_core.SimulatedCamera, start)
    cam = cam if cam is not None else _core.SimulatedCamera(np.eye(4))
    call_checked(cam.set_pose, other)
    call_checked(cam.apply_twist, twist, dt)
    check_finite(cam.pose, "pose")


@SETTINGS
@given(
    st.tuples(number(st.floats(-10.0, 10.0)), number(st.floats(-10.0, 10.0)), FLOATS),
    st.lists(
        st.tuples(
            mostly(number(st.floats(-2.0, 2.0)), OVERFLOWING),
            mostly(number(st.floats(-2.0, 2.0)), OVERFLOWING),
            mostly(number(st.floats(0.0, 1.0)), OVERFLOWING),
        ),
        max_size=5,
    ),
)
def unicycle_base(start, commands):
    base = call_checked(_core.UnicycleBase, *start)
    base = base if base is not None else _core.UnicycleBase()
    for v, omega, dt in commands:
        call_checked(base.apply_velocity, v, omega, dt)
        check_finite(base.state, "state")
        check_finite(base.pose, "pose")
    check_finite(base.eJe(), "eJe")


@SETTINGS
@given(poses())
def velocity_twist_matrix(aMb):
    V = call_checked(_core.velocity_twist_matrix, aMb)
    if V is not None:
        assert V.shape == (6, 6)


@SETTINGS
@given(
    st.tuples(*[mostly(number(st.floats(0.01, 2.0)), OVERFLOWING) for _ in range(3)]),
    st.one_of(
        arrays_like((-1, 2)),
        st.lists(st.tuples(number(st.floats(-5.0, 5.0)), number(st.floats(-5.0, 5.0))),
                 min_size=0, max_size=6).map(lambda r: np.array(r, float).reshape(-1, 2)),
    ),
    st.tuples(*[mostly(number(st.floats(-5.0, 5.0)), OVERFLOWING) for _ in range(3)]),
    mostly(st.integers(0, 3), st.integers(-3, 10)),
    mostly(number(st.floats(0.0, 10.0)), OVERFLOWING),
    st.one_of(st.none(), FLOATS),
)  # fmt: skip
def route_following_law(params, route, pose, hint, beyond, end_heading):
    law = call_checked(_core.RouteFollowingLaw, *params)
    law = law if law is not None else _core.RouteFollowingLaw()
    cmd = call_checked(law.compute, route, *pose, hint=hint, beyond=beyond, end_heading=end_heading)
    if cmd is not None:  # a command: finite, within the speed and turn-rate bounds
        for name in ("v", "omega", "lateral", "heading", "along", "remaining"):
            check_finite(getattr(cmd, name), f"RouteFollowingCommand.{name}")
        assert 0.0 <= cmd.v <= law.speed + 1e-12
        assert not cmd.arrived or (cmd.v == 0.0 and cmd.omega == 0.0)


# ---- the controller --------------------------------------------------------------------------

PARAM_NAMES = [n for n in dir(_core.ControllerParams) if not n.startswith("_") and n != "validate"]


@SETTINGS
@given(
    st.lists(
        st.tuples(
            st.sampled_from(PARAM_NAMES),
            st.one_of(
                FLOATS, st.integers(-(2**40), 2**40), st.booleans(), st.none(), st.text(max_size=3)
            ),
        ),
        max_size=4,
    )
)
def controller_params(changes):
    p = _core.ControllerParams()
    for name, value in changes:
        was_bool = isinstance(getattr(p, name), bool)
        try:
            setattr(p, name, value)
        except REFUSALS as e:
            assert str(e), f"{name}: an error without a message"
            continue
        if was_bool:  # a boolean field takes booleans only (None was False, 2.5 True)
            assert isinstance(value, (bool, np.bool_)) and getattr(p, name) == value, (name, value)
    call_checked(p.validate)
    call_checked(repr, p)


def _texture(seed: int, side: int = 64) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.kron(rng.integers(0, 256, (side // 4, side // 4)), np.ones((4, 4))).astype(np.uint8)


@st.composite
def fractional_ids(draw: st.DrawFn, m: int) -> np.ndarray:
    """Float ids 0..m-1 with one made NaN, infinite or fractional."""
    ids = np.arange(m, dtype=np.float64)
    if m:
        ids[draw(st.integers(0, m - 1))] = draw(st.sampled_from([math.nan, math.inf, 1.9, 0.5]))
    return ids


@st.composite
def image_paths(draw: st.DrawFn) -> tuple:
    """(points, ids, collineations, images, frames) of a path over one 64x64 texture, its points
    inside C_free, and frames that show it (shifted a little) or not; else anything."""
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    tex = _texture(seed)
    good = draw(st.integers(0, 3)) > 0  # a valid path, else any field may be anything

    def field(valid: Any, other: st.SearchStrategy) -> Any:
        return valid if good else draw(mostly(st.just(valid), other))

    n = draw(st.integers(2, 3)) if good else draw(st.integers(0, 3))
    pts, ids = [], []
    for _ in range(n):
        m = draw(st.integers(0, 40))
        pts.append(field(rng.uniform(20, 44, (m, 2)), points()))
        ids.append(field(np.arange(m), st.one_of(arrays_like((-1,)), fractional_ids(m))))
    Gs = [field(np.eye(3), MATRIX3) for _ in range(max(0, n - 1))]
    images = field([tex] * n, st.one_of(st.none(), st.lists(grey_images(64), max_size=n)))
    shown = st.tuples(st.integers(-1, 1), st.integers(-1, 1)).map(
        lambda d: np.roll(tex, d, axis=(0, 1))
    )
    frames = draw(st.lists(mostly(shown, grey_images(64)), min_size=1, max_size=4))
    return pts, ids, Gs, images, frames


#: the robots a controller may solve on: none (a 6-DOF camera), a generic robot moving the camera
#: in x, y and yaw, a unicycle base; with their velocity bounds
ROBOTS = {
    "camera": None,
    "generic": (np.eye(6)[:, [0, 1, 5]], np.array([0.05, 0.05, 0.3]), _core.RobotKind.GENERIC),
    "unicycle": (
        np.array(_core.UnicycleBase.eJe()),
        np.array([0.1, 0.4]),
        _core.RobotKind.UNICYCLE,
    ),
}


@SETTINGS
@given(
    image_paths(),
    mostly(st.none(), cameras(64)),
    st.integers(-1, 3),
    st.sampled_from(list(ROBOTS)),
)
def controller(path, cam, i, robot):
    pts, ids, Gs, images, frames = path
    cam = cam if cam is not None else _core.CameraIntrinsics(60.0, 60.0, 32.0, 32.0, 64, 64)
    params = _core.ControllerParams()
    params.min_tracked = 4
    params.n_h = 4
    params.final_min_points = 4
    ctl = call_checked(_core.Controller, pts, ids, Gs, cam, params, images)
    if ctl is None:
        return
    if ROBOTS[robot] is not None:
        eJe, qdot_max, kind = ROBOTS[robot]
        ctl.set_robot_jacobian(np.eye(6), eJe, qdot_max, kind)
    for i_ids in ids:  # ids must be integers: NaN or 1.9 cast to some integer would merge points
        a = np.asarray(i_ids)
        if a.dtype.kind == "f":
            assert np.all(np.isfinite(a) & (a == np.floor(a))), a
    for f in frames:
        r = call_checked(ctl.step, f)
        if r is not None:
            assert isinstance(r["status"], _core.ControllerStatus)
            assert r["twist"].shape == (6,)
            assert np.linalg.norm(r["twist"][:3]) <= params.max_linear_speed * (1 + 1e-9)
            assert np.linalg.norm(r["twist"][3:]) <= params.max_angular_speed * (1 + 1e-9)
            moving = r["status"] in (
                _core.ControllerStatus.RUNNING,
                _core.ControllerStatus.FINAL_APPROACH,
            )
            assert moving or not r["twist"].any(), r
            if ROBOTS[robot] is not None:  # qdot within its bounds, and the twist it gives
                qdot = r["robot_velocity"]
                assert qdot.shape == (eJe.shape[1],), r
                assert np.all(np.abs(qdot) <= qdot_max * (1 + 1e-9)), r
                assert np.allclose(r["twist"], eJe @ qdot, atol=1e-12), r
    call_checked(ctl.tracked_points)
    call_checked(ctl.reprojected, i)
    call_checked(ctl.is_direct, i)
    call_checked(ctl.current_homography, i)
    call_checked(lambda: (ctl.num_images, ctl.free_area, ctl.params))
    ctl.reset()


#: each property, and the names of ``_core`` it calls
PROPERTIES: dict[str, tuple[Callable, tuple[str, ...]]] = {
    "estimate_homography": (estimate_homography, ("estimate_homography", "HomographyFit")),
    "homography_dlt": (homography_dlt, ("homography_dlt",)),
    "transfer_errors": (transfer_errors, ("transfer_errors",)),
    "metric_and_pixel": (metric_and_pixel, ("metric_from_pixel", "pixel_from_metric")),
    "normalize_collineation": (normalize_collineation, ("normalize_collineation",)),
    "compose_chain": (compose_chain, ("compose_chain",)),
    "transfer_points": (transfer_points, ("transfer_points",)),
    "decompose_collineation": (
        decompose_collineation,
        ("decompose_collineation", "decompose_collineation_all"),
    ),
    "planar_motion": (planar_motion, ("PlanarMotion", "partial_pose", "depth_ratios")),
    "theta_u": (theta_u, ("theta_u",)),
    "camera_intrinsics": (camera_intrinsics, ("CameraIntrinsics",)),
    "interaction_matrix": (interaction_matrix, ("interaction_matrix",)),
    "saturate_twist": (saturate_twist, ("saturate_twist",)),
    "visibility_potential": (visibility_potential, ("VisibilityPotential",)),
    "feature_tracker": (feature_tracker, ("FeatureTracker",)),
    "scene_renderer": (scene_renderer, ("SceneRenderer",)),
    "simulated_camera": (simulated_camera, ("SimulatedCamera",)),
    "unicycle_base": (unicycle_base, ("UnicycleBase",)),
    "velocity_twist_matrix": (velocity_twist_matrix, ("velocity_twist_matrix",)),
    "route_following_law": (
        route_following_law,
        ("RouteFollowingLaw", "RouteFollowingCommand"),
    ),
    "scene3d_renderer": (scene3d_renderer, ("Scene3dRenderer", "texture_corners_from_pose")),
    "controller_params": (controller_params, ("ControllerParams", "Method", "ControlMode")),
    "controller": (controller, ("Controller", "ControllerStatus", "RobotKind")),
}
