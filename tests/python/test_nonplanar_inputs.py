"""The structure's way into the controller: the bound constructor's checks (each bad input a
ValueError naming it), the geometry chosen from the path, and a path whose edges have too little
parallax for a structure: a clear error before any motion, never a NaN."""

from __future__ import annotations

import numpy as np
import pytest

from vmserv import _core
from vmserv.control.controller import controller_params, make_controller
from vmserv.geometry.camera import Camera
from vmserv.geometry.poses import pose_from_vector
from vmserv.memory.path_structure import reconstruct_path_structure
from vmserv.sim.scene import Scene


@pytest.fixture(scope="module")
def corner() -> Scene:
    return Scene.load("corner")


@pytest.fixture(scope="module")
def truth(corner):
    from structure_truth import truth_path

    views = [pose_from_vector(v) for v in corner.acquisition["poses"]]
    return truth_path(corner, views[:4])


def _controller(path, **structure):
    return _core.Controller(
        path.points,
        path.point_ids,
        path.collineations,
        Camera.from_dict(path.camera).to_intrinsics(),
        controller_params(),
        **structure,
    )


def test_the_structure_selects_the_non_planar_geometry(truth, corner):
    ctl = make_controller(truth)
    assert ctl.has_structure
    assert ctl.current_pose(0) is None  # before the first frame
    res = ctl.step(corner.render(pose_from_vector(corner.acquisition["poses"][0])))
    assert res["status"] == _core.ControllerStatus.RUNNING, res["message"]
    # the first frame is psi_0: its pose to every path image is the structure's own iM0^-1 ...
    for i in range(truth.num_images):
        expected = np.linalg.inv(truth.structure.poses[i])
        assert np.allclose(ctl.current_pose(i), expected, atol=1e-9)
    # ... and the planar path gives the planar geometry, no pose
    planar = make_controller(truth, planar=True)
    planar.step(corner.render(pose_from_vector(corner.acquisition["poses"][0])))
    assert not planar.has_structure and planar.current_pose(1) is None
    assert planar.current_homography(1) is not None


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d, p: (d, None), "depths given without poses"),
        (lambda d, p: (None, p), "poses given without depths"),
        (lambda d, p: (d[:-1], p), "4 images need 4 depth arrays, got 3"),
        (lambda d, p: (d, p[:-1]), "4 images need 4 poses iM0, got 3"),
        (lambda d, p: (d, [p[0], p[1][:3], *p[2:]]), "poses[1]: expected shape (4, 4), got (3, 4)"),
        (lambda d, p: (d, [p[0], p[1] * 2, *p[2:]]), "poses[1]"),
        (lambda d, p: (d, [p[1], *p[1:]]), "poses[0] (0M0) must be the identity"),
        (lambda d, p: ([d[0], d[1][:5], *d[2:]], p), "depths[1]: expected"),
        (lambda d, p: ([d[0], -d[1], *d[2:]], p), "depths[1]: depth 0 is -"),
        (lambda d, p: ([d[0], d[1] * np.inf, *d[2:]], p), "depths[1]: depth 0 is infinite"),
        (lambda d, p: ([d[0], d[1].reshape(-1, 1), *d[2:]], p), "depths[1]: expected shape (N,)"),
        (lambda d, p: ([d[0], d[1] * np.nan, *d[2:]], p), "only 0 points have a depth"),
    ],
)
def test_bad_structures_are_refused_naming_the_input(truth, edit, message):
    d = [np.array(x) for x in truth.structure.depths]
    p = [np.array(x) for x in truth.structure.poses]
    depths, poses = edit(d, p)
    kwargs = {k: v for k, v in (("depths", depths), ("poses", poses)) if v is not None}
    with pytest.raises(ValueError, match="image path: structure") as e:
        _controller(truth, **kwargs)
    assert message in str(e.value)


def _matches(path):
    out = []
    for i in range(path.num_images - 1):
        _, ia, ib = np.intersect1d(path.point_ids[i], path.point_ids[i + 1], return_indices=True)
        out.append(np.column_stack([ia, ib]))
    return out


def test_edges_with_too_little_parallax_stop_before_any_motion(corner):
    from structure_truth import truth_path

    # four views turning in place (1 mm apart): no edge has a translation direction
    views = [pose_from_vector([0.6 + 0.001 * k, 1.0, 0.5, 0, 0, 0]) for k in range(4)]
    for k, P in enumerate(views):
        P[:3, :3] = pose_from_vector(corner.acquisition["poses"][k])[:3, :3]
    path = truth_path(corner, views)
    path.structure = reconstruct_path_structure(
        path.points, path.point_ids, _matches(path), path.camera
    )
    assert not path.structure.ok
    with pytest.raises(ValueError, match="local 3D structure is unusable: .*parallax"):
        make_controller(path)
    # the planar law, asked for, still runs on the path's homographies
    assert not make_controller(path, planar=True).has_structure
