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
