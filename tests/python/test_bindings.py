"""The compiled module vmserv._core as Python sees it: its type stub, its docstrings, its
enumerations, the controller's parameters as declared in C++, and argument checks."""

from __future__ import annotations

import ast
import enum
import inspect
from pathlib import Path

import numpy as np
import pytest

import vmserv
from vmserv import _core
from vmserv.control.controller import controller_params


def public_names(obj) -> list[str]:
    return [n for n in dir(obj) if not n.startswith("_")]


def module_members() -> dict[str, object]:
    return {n: getattr(_core, n) for n in public_names(_core)}


def stub_tree() -> ast.Module:
    stub = Path(_core.__file__).with_name("_core.pyi")
    assert stub.is_file(), f"no type stub beside {_core.__file__}"
    return ast.parse(stub.read_text())


def test_the_stub_is_installed_and_names_every_public_class_and_function():
    tree = stub_tree()
    stub_classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    stub_functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    members = module_members()
    classes = {n for n, v in members.items() if inspect.isclass(v)}
    functions = {n for n, v in members.items() if callable(v) and not inspect.isclass(v)}
    assert classes and functions
    assert classes <= set(stub_classes), classes - set(stub_classes)
    assert functions <= stub_functions, functions - stub_functions
    # Every public method and property of every class is in its stub class too.
    for name in classes:
        cls = members[name]
        stub_members = {
            n.name
            for n in ast.walk(stub_classes[name])
            if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)
        } | {
            t.id
            for n in ast.walk(stub_classes[name])
            if isinstance(n, ast.AnnAssign | ast.Assign)
            for t in (n.targets if isinstance(n, ast.Assign) else [n.target])
            if isinstance(t, ast.Name)
        }
        own = {n for n in public_names(cls) if n in vars(cls)}
        if issubclass(cls, enum.Enum):
            own = {m.name for m in cls}
        assert own <= stub_members, (name, own - stub_members)


def test_stub_signatures_are_numpy_typed():
    text = Path(_core.__file__).with_name("_core.pyi").read_text()
    assert "numpy.typing.ArrayLike" in text  # array arguments
    assert "numpy.typing.NDArray[numpy.float64]" in text  # array results
    assert "def step(self, image: numpy.typing.ArrayLike) -> dict" in text
    assert Path(vmserv.__file__).with_name("py.typed").is_file()


def _documented_objects():
    for name, value in module_members().items():
        yield name, value
        if inspect.isclass(value):
            if issubclass(value, enum.Enum):
                for member in value:
                    yield f"{name}.{member.name}", member
                continue
            for attr, raw in vars(value).items():
                if attr.startswith("_") and attr not in ("__init__", "__len__", "__repr__"):
                    continue
                yield f"{name}.{attr}", raw


def doc_text(name: str, obj) -> str:
    """The docstring of a bound object without the signature line pybind11 puts first."""
    if isinstance(obj, staticmethod | classmethod):
        obj = obj.__func__
    lines = (obj.__doc__ or "").strip().splitlines()
    short = name.split(".")[-1]
    if lines and lines[0].startswith(f"{short}("):
        lines = lines[1:]
    return "\n".join(lines).strip()


def is_constant(obj) -> bool:
    return isinstance(obj, int | float | str) and not isinstance(obj, enum.Enum)


def test_every_bound_name_has_a_docstring():
    objects = list(_documented_objects())
    missing = []
    for name, obj in objects:
        if is_constant(obj):  # a class constant: its class's docstring must state it
            owner = getattr(_core, name.split(".")[0])
            if name.split(".")[-1] not in (owner.__doc__ or ""):
                missing.append(name)
        elif not doc_text(name, obj):
            missing.append(name)
    assert len(objects) > 120
    assert not missing, missing


def test_statuses_modes_and_methods_are_python_enums():
    for cls in (vmserv.ControllerStatus, vmserv.ControlMode, vmserv.Method):
        assert issubclass(cls, enum.Enum)
        assert cls.__module__ == "vmserv._core"
    assert [s.name for s in vmserv.ControllerStatus] == [
        "RUNNING",
        "FINAL_APPROACH",
        "CONVERGED",
        "FEATURES_LOST",
        "GEOMETRY_FAILED",
        "NON_POSITIVE_DEPTH",
        "STALLED",
        "NUMERICAL_FAILURE",
        "INVALID_INPUT",
        "INITIAL_VIEW_MISMATCH",
    ]
    # the status's other name, read back from logs and summaries that carry it
    assert vmserv.ControllerStatus["COLLINEATION_FAILED"] is vmserv.ControllerStatus.GEOMETRY_FAILED
    assert [m.name for m in vmserv.Method] == ["PROPOSED", "INTERPOLATION", "SWITCHING"]
    assert [m.name for m in vmserv.ControlMode] == ["PAPER", "DEFAULT"]
    # A plain Enum: never equal to its name or its value, so a comparison with a string is caught.
    assert vmserv.ControllerStatus.CONVERGED != "CONVERGED"
    assert vmserv.ControllerStatus.CONVERGED != 2


def test_params_fields_default_and_round_trip():
    p = _core.ControllerParams()
    assert p.method is vmserv.Method.PROPOSED and p.mode is vmserv.ControlMode.DEFAULT
    assert (p.n_m, p.n_h, p.free_margin_px, p.eps) == (6, 25, 20.0, 2e-3)
    p.method = vmserv.Method.SWITCHING
    p.n_h = 30
    assert p.method is vmserv.Method.SWITCHING and p.n_h == 30
    text = repr(p)
    assert "n_h=30," in text and "method=Method.SWITCHING," in text and "eps=0.002," in text
    assert "klt_min_eig=0.0001," in text and "potential_yaw=False," in text
    doc = type(p).free_margin_px.__doc__
    assert "[px]" in doc and "Default 20.0." in doc and "Must be >= 0" in doc
    with pytest.raises(TypeError):
        p.n_h = 2.5
    with pytest.raises(TypeError):
        p.method = 1


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("eps", 0.0, "controller parameter eps must be positive and finite, got 0"),
        ("n_h", 3, "controller parameter n_h must be >= 4, got 3"),
        ("min_ncc", 1.0, r"controller parameter min_ncc must lie in \(-1, 1\), got 1"),
        ("refine_min_score", 0.0, r"refine_min_score must lie in \(0, 1\], got 0"),
        ("max_tracked", 5, r"max_tracked \(5\) must be >= min_tracked \(8\)"),
        ("tracking_noise_px", float("nan"), "tracking_noise_px must be >= 0, got nan"),
    ],
)
def test_bad_params_are_refused_by_their_python_name(name, value, message):
    with pytest.raises(ValueError, match=message):
        controller_params(**{name: value})


def test_the_step_status_is_the_enum_and_index_arguments_are_checked():
    cam = vmserv.CameraIntrinsics()
    rng = np.random.default_rng(3)
    pts = rng.uniform(50, 590, (40, 2))
    ids = np.arange(40)
    ctl = _core.Controller([pts, pts], [ids, ids], [np.eye(3)], cam, _core.ControllerParams())
    r = ctl.step(np.zeros((10, 10), np.uint8))
    assert r["status"] is vmserv.ControllerStatus.INVALID_INPUT
    assert np.array_equal(r["twist"], np.zeros(6))
    assert ctl.params.n_h == 25
    for method in (ctl.reprojected, ctl.is_direct, ctl.current_homography):
        with pytest.raises(ValueError, match=r"i: path image index 2 out of range \[0, 2\)"):
            method(2)
    with pytest.raises(ValueError, match=r"image path: point_ids\[1\] must be one-dimensional"):
        _core.Controller([pts, pts], [ids, ids[None]], [np.eye(3)], cam, _core.ControllerParams())


def test_the_robot_s_kind_is_said_with_its_jacobian_and_checked():
    cam = vmserv.CameraIntrinsics()
    pts = np.random.default_rng(3).uniform(50, 590, (40, 2))
    ids = np.arange(40)
    ctl = _core.Controller([pts, pts], [ids, ids], [np.eye(3)], cam, _core.ControllerParams())
    unicycle = np.array(_core.UnicycleBase.eJe())
    kind = _core.RobotKind.UNICYCLE
    assert [k.name for k in _core.RobotKind] == ["GENERIC", "UNICYCLE"]
    ctl.set_robot_jacobian(np.eye(6), unicycle, [0.5, 1.0], kind)
    ctl.set_robot_jacobian(np.eye(6), unicycle, [0.5, 1.0])  # any eJe is a generic robot's
    with pytest.raises(ValueError, match=r"a unicycle's eJe must be \[e_vx, e_wz\]"):
        ctl.set_robot_jacobian(np.eye(6), unicycle[:, ::-1], [0.5, 1.0], kind=kind)
    with pytest.raises(ValueError, match=r"a unicycle's eJe"):
        ctl.set_robot_jacobian(np.eye(6), np.eye(6), np.ones(6), kind=kind)


def test_tracker_potential_and_saturation_check_their_arguments():
    with pytest.raises(ValueError, match=r"window must lie in \[3, 255\], got 2"):
        _core.FeatureTracker(window=2)
    with pytest.raises(ValueError, match=r"min_ncc must lie in \(-1, 1\), got 1"):
        _core.FeatureTracker(min_ncc=1.0)
    with pytest.raises(ValueError, match="u_min < u_max"):
        _core.VisibilityPotential(10.0, 5.0, 0.0, 100.0)
    with pytest.raises(ValueError, match="k must be positive and finite"):
        _core.VisibilityPotential(0.0, 5.0, 0.0, 100.0, k=0.0)
    with pytest.raises(ValueError, match="max_linear must be positive"):
        _core.saturate_twist(np.ones(6), 0.0, 1.0)
    with pytest.raises(ValueError, match=r"rho: expected shape \(N,\)"):
        _core.interaction_matrix(np.zeros((2, 2)), np.ones((2, 1)), 1.0)
    v, s = _core.saturate_twist(np.array([0.3, 0.4, 0.0, 0.0, 0.0, 0.1]), 0.1, 1.0)
    assert s == pytest.approx(0.2) and np.allclose(v, [0.06, 0.08, 0, 0, 0, 0.02])


def test_an_unpickled_grey_image_is_accepted_like_the_original():
    import pickle

    img = (np.arange(48 * 64) % 251).astype(np.uint8).reshape(48, 64)
    copy = pickle.loads(pickle.dumps(img))
    tracker = vmserv._core.FeatureTracker()
    pts = np.array([[20.0, 20.0], [40.0, 30.0]])
    a = tracker.track(img, pts, img)
    b = tracker.track(copy, pts, copy)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
