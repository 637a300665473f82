"""Local 3D along an image path: the ImagePath's edge models and structure, their file format,
and the reconstruction against the simulator's truth (the shipped 3D scene ``room``)."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from vmserv.memory.image_path import FORMAT_VERSION, ImagePath
from vmserv.memory.path_structure import PathStructure


def _toy_path(n: int = 3, with_structure: bool = True) -> ImagePath:
    rng = np.random.default_rng(0)
    points = [rng.uniform(0, 600, (5, 2)) for _ in range(n)]
    ids = [np.arange(i, i + 5) for i in range(n)]
    structure = None
    if with_structure:
        poses = []
        for i in range(n):
            M = np.eye(4)
            M[0, 3] = -float(i)
            poses.append(M)
        depths = [np.where(np.arange(5) < 3, 2.0 + i, np.nan) for i in range(n)]
        structure = PathStructure(
            poses=poses,
            depths=depths,
            reprojection_rms_px=[0.3] * (n - 1),
            point_ids=np.array([7, 8]),
            points_frame0=np.array([[0.1, 0.2, 2.0], [0.3, -0.1, 2.5]]),
            edge_notes=["essential matrix"] * (n - 1),
        )
    return ImagePath(
        names=[f"v{i}" for i in range(n)],
        points=points,
        point_ids=ids,
        collineations=[np.eye(3)] * (n - 1),
        camera={"px": 600, "py": 600, "u0": 320, "v0": 240, "width": 640, "height": 480},
        edge_models=["homography", "fundamental"][: n - 1] + ["fundamental"] * (n - 3),
        structure=structure,
    )


def test_edge_models_and_structure_survive_a_file(tmp_path):
    path = _toy_path()
    back = ImagePath.load(path.save(tmp_path / "p.npz"))
    assert back.edge_models == path.edge_models
    assert not back.is_planar
    s, t = path.structure, back.structure
    assert t.status == "ok" and t.ok
    for a, b in zip(s.poses, t.poses):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(s.depths, t.depths):
        np.testing.assert_array_equal(a, b)
    assert t.reprojection_rms_px == s.reprojection_rms_px
    assert t.edge_notes == s.edge_notes
    np.testing.assert_array_equal(t.point_in_frame0(8), [0.3, -0.1, 2.5])
    with pytest.raises(KeyError, match="point id 9"):
        t.point_in_frame0(9)
    assert np.isnan(t.points_in_frame0([9, 7])[0]).all()


def test_planar_path_defaults_and_a_version_1_file(tmp_path):
    path = _toy_path(with_structure=False)
    path.edge_models = []
    path.__post_init__()
    assert path.edge_models == ["homography", "homography"] and path.is_planar
    f = path.save(tmp_path / "p.npz")
    # the same path written as a version-1 file (no edge models, no structure)
    with np.load(f) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(bytes(arrays["header"]).decode())
    assert header["format_version"] == FORMAT_VERSION == 2
    header["format_version"] = 1
    del header["edge_models"], header["structure"]
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    old = tmp_path / "v1.npz"
    np.savez_compressed(old, **arrays)
    back = ImagePath.load(old)
    assert back.edge_models == ["homography", "homography"] and back.structure is None
    assert zipfile.is_zipfile(old)


def test_inconsistent_models_and_structure_are_refused():
    path = _toy_path()
    with pytest.raises(ValueError, match="edge model 1 is 'affine'"):
        ImagePath(**{**path.__dict__, "edge_models": ["homography", "affine"]})
    with pytest.raises(ValueError, match="needs? 2 edge models|need 2 edge models"):
        ImagePath(**{**path.__dict__, "edge_models": ["homography"]})
    bad = PathStructure(
        poses=path.structure.poses,
        depths=[np.zeros(4)] * 3,
        reprojection_rms_px=[0.0, 0.0],
    )
    with pytest.raises(ValueError, match="image 0 has 5 points, 4 depths"):
        ImagePath(**{**path.__dict__, "structure": bad})
    with pytest.raises(ValueError, match="2 reprojection errors"):
        PathStructure(poses=path.structure.poses, depths=path.structure.depths,
                      reprojection_rms_px=[0.0])  # fmt: skip
    with pytest.raises(ValueError, match="pose 1 is marked reconstructed but not finite"):
        PathStructure(
            poses=[np.eye(4), np.full((4, 4), np.nan), np.eye(4)],
            depths=path.structure.depths,
            reprojection_rms_px=[0.0, 0.0],
            reconstructed=[True, True, True],
        )


# --- the reconstruction against the simulator's truth (the room) -----------------------------

import room_views as rv  # noqa: E402

from vmserv.geometry.poses import invert_pose, se3_exp  # noqa: E402
from vmserv.memory.path_structure import (  # noqa: E402
    ReconstructionSettings,
    reconstruct_path_structure,
)
from vmserv.memory.planning import chain_point_ids  # noqa: E402


def _chain(poses: list[np.ndarray]):
    """points, ids, epipolar matches of a path through the given views."""
    feats = [rv.features(M) for M in poses]
    matches = [rv.epipolar_matches(a, b) for a, b in zip(feats[:-1], feats[1:])]
    points = [f.points for f in feats]
    return points, chain_point_ids([len(p) for p in points], matches), matches


def _check_against_truth(S: PathStructure, points, wMc: list[np.ndarray], skip=()):
    """Relative poses within 1 / 2 degrees, depths within 2 % after one scale alignment."""
    n = len(wMc)
    true_iM0 = [invert_pose(M) @ wMc[0] for M in wMc]
    for i in range(n - 1):
        if i in skip:
            continue
        est = S.poses[i + 1] @ invert_pose(S.poses[i])
        dr, dt = rv.pose_errors_deg(est, true_iM0[i + 1] @ invert_pose(true_iM0[i]))
        assert dr <= 1.0 and dt <= 2.0, (i, dr, dt)
    est, true = [], []
    for i in range(n):
        z = S.depths[i]
        zt = rv.true_depths(wMc[i], points[i])
        ok = np.isfinite(z) & np.isfinite(zt)
        assert ok.sum() >= 30, i
        est.append(z[ok])
        true.append(zt[ok])
    scale = np.median(np.concatenate(true) / np.concatenate(est))  # the path's global scale
    for i, (z, zt) in enumerate(zip(est, true)):
        err = np.abs(scale * z / zt - 1.0)
        assert np.median(err) < 0.005, i
        assert np.mean(err <= 0.02) >= 0.95, (i, np.mean(err <= 0.02))
    # the camera centres, scaled, against the truth (frame 0)
    for i in range(1, n):
        c_est = -S.poses[i][:3, :3].T @ S.poses[i][:3, 3] * scale
        c_true = -true_iM0[i][:3, :3].T @ true_iM0[i][:3, 3]
        assert np.linalg.norm(c_est - c_true) <= 0.03 * np.linalg.norm(c_true) + 0.01, i
    return scale


@pytest.mark.slow
def test_structure_along_the_rooms_base_views_matches_the_truth():
    wMc = list(rv.base_poses())
    points, ids, matches = _chain(wMc)
    S = reconstruct_path_structure(points, ids, matches, rv.camera())
    assert S.status == "ok" and all(S.reconstructed)
    assert all("essential matrix" in note for note in S.edge_notes)
    np.testing.assert_allclose(S.poses[0], np.eye(4), atol=1e-12)
    # the first edge's baseline is the unit of the path
    assert abs(np.linalg.norm((S.poses[1] @ invert_pose(S.poses[0]))[:3, 3]) - 1.0) < 1e-9
    assert max(S.reprojection_rms_px) < 1.0
    _check_against_truth(S, points, wMc)
    # depths and 3D points agree: Z of iM0 X0 is the point's depth in image i
    for i in (0, 5, 11):
        j = int(np.flatnonzero(np.isfinite(S.depths[i]))[0])
        X0 = S.point_in_frame0(ids[i][j])
        assert abs((S.poses[i] @ np.append(X0, 1.0))[2] - S.depths[i][j]) < 1e-9


def test_an_edge_with_too_little_parallax_is_bridged_by_pnp_and_reported():
    """A 3 mm step in the middle of a path: its translation direction is undefined, so its far
    image is placed from the points already reconstructed; the chain goes on."""
    b = rv.base_poses()
    wMc = [b[0], b[1], b[1] @ se3_exp(np.array([0.003, 0.0, 0.0, 0.0, 0.0, 0.0])), b[2]]
    points, ids, matches = _chain(wMc)
    S = reconstruct_path_structure(points, ids, matches, rv.camera())
    assert S.status == "ok" and all(S.reconstructed)
    assert "too little parallax" in S.edge_notes[1] and "PnP" in S.edge_notes[1]
    assert all(np.all(np.isfinite(M)) for M in S.poses)
    assert all(np.isfinite(r) for r in S.reprojection_rms_px)
    _check_against_truth(S, points, wMc, skip=(1,))
    c1 = -S.poses[1][:3, :3].T @ S.poses[1][:3, 3]
    c2 = -S.poses[2][:3, :3].T @ S.poses[2][:3, 3]
    assert np.linalg.norm(c2 - c1) < 0.05  # 3 mm in a path whose unit is 0.28 m


def test_a_path_with_no_usable_edge_and_a_broken_chain_give_clear_statuses():
    b = rv.base_poses()
    wMc = [b[0], b[0] @ se3_exp(np.array([0.002, 0.001, 0.0, 0.0, 0.0, 0.0]))]
    S = reconstruct_path_structure(*_chain(wMc), rv.camera(), names=["start", "near"])
    assert S.status.startswith("no edge of the path gives a relative pose")
    assert "edge 0 (start - near): too little parallax" in S.status
    assert not any(S.reconstructed) and not S.ok
    assert all(np.isnan(d).all() for d in S.depths)
    # a chain whose second edge keeps 8 matches only: images 0 and 1 stand, image 2 does not
    points, ids, matches = _chain([b[0], b[1], b[2]])
    matches[1] = matches[1][:8]
    ids = chain_point_ids([len(p) for p in points], matches)
    S = reconstruct_path_structure(points, ids, matches, rv.camera(), names=["a", "b", "c"])
    assert S.status.startswith("the chain breaks at edge 1 (b - c): no pose from its essential")
    assert S.status.endswith("image 2 is not reconstructed")
    assert S.reconstructed == [True, True, False]
    assert np.isnan(S.poses[2]).all() and np.isnan(S.depths[2]).all()
    assert np.isfinite(S.reprojection_rms_px[0]) and np.isnan(S.reprojection_rms_px[1])


def test_reconstruction_inputs_are_checked():
    with pytest.raises(ValueError, match="need N \\+ 1, N \\+ 1 and N"):
        reconstruct_path_structure([np.zeros((3, 2))] * 2, [np.arange(3)] * 2, [], rv.camera())
    with pytest.raises(ValueError, match="edge 0's matches index no point"):
        reconstruct_path_structure(
            [np.zeros((3, 2))] * 2, [np.arange(3)] * 2, [np.array([[0, 5]])], rv.camera()
        )
    with pytest.raises(ValueError, match=r"settings.min_points: expected an integer >= 6, got 3"):
        ReconstructionSettings(min_points=3)
    with pytest.raises(ValueError, match="settings.threshold_px: expected a finite number > 0"):
        ReconstructionSettings(threshold_px=float("nan"))


@pytest.fixture(scope="module")
def room_memory(tmp_path_factory):
    """The memory of the room's twelve base views (every pair matched), with the paper's Harris
    points (with the DoG default, the start's own edge to view 11 is a homography: GRIC scores
    its 226 homography and 75 more epipolar inliers 1345 against 1358)."""
    from vmserv.memory.build import PAPER_FEATURE_SETTINGS, build_memory
    from vmserv.memory.visual_memory import VisualMemory
    from vmserv.sim.acquisition import acquire

    root = tmp_path_factory.mktemp("room")
    acquire(rv.room(), root / "base", progress=False)
    build_memory(root / "base", root / "mem", pairs="all", feature_settings=PAPER_FEATURE_SETTINGS)
    return VisualMemory.open(root / "mem")


@pytest.mark.slow
def test_the_planner_records_the_edge_models_and_reconstructs_a_non_planar_path(
    room_memory, tmp_path
):
    """From near base view 11 to near base view 7 through the room: the store's edges carry
    their model, every edge of the path is a fundamental matrix, the structure matches the
    truth, and it survives the path's file."""
    from vmserv.memory.planning import plan_path
    from vmserv.sim.acquisition import load_poses

    models = {room_memory.store.pair_model(a, b)[0] for a, b in room_memory.store.edges(12)}
    assert models == {"homography", "fundamental"}
    b = rv.base_poses()
    off = np.array([0.03, 0.02, 0.04, 0.01, 0.03, 0.0])
    start, goal = b[11] @ se3_exp(off), b[7] @ se3_exp(-off)
    path = plan_path(room_memory, rv.room().render(start), rv.room().render(goal))
    assert path.num_images >= 4 and not path.is_planar
    assert path.edge_models == ["fundamental"] * (path.num_images - 1)
    for i, G in enumerate(path.collineations):  # the planar approximation is a real warp
        assert abs(np.linalg.det(G)) > 1e-12, i
    S = path.structure
    assert S is not None and S.ok, S.status
    truth = load_poses(room_memory.folder.parent / "base" / "poses.json")
    wMc = [start] + [truth[n] for n in path.names[1:-1]] + [goal]
    _check_against_truth(S, path.points, wMc)
    back = ImagePath.load(path.save(tmp_path / "room_path.npz")).structure
    for a, c in zip(S.depths, back.depths):
        np.testing.assert_array_equal(a, c)
    assert back.status == "ok" and back.edge_notes == S.edge_notes


def test_a_planar_path_has_no_structure(small_memory, scene):
    from vmserv.memory.planning import plan_path
    from vmserv.memory.visual_memory import VisualMemory

    mem = VisualMemory.open(small_memory)
    names = mem.names
    path = plan_path(mem, mem.image(names[0]), mem.image(names[-1]), initial_name="i",
                     desired_name="d")  # fmt: skip
    assert path.is_planar and path.structure is None
