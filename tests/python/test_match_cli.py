"""``vmserv match A B``: the JSON's homography maps B's pixels to A's as the simulator's truth
does, the drawing is written, and bad input ends in one line naming the file."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from planar_views import CAMERA, default_scene, down_pose, image_from_plane

from vmserv import cli


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    d = tmp_path_factory.mktemp("match")
    scene = default_scene()
    wMa, wMb = down_pose(0.0, 0.0, 0.8, 0.2), down_pose(0.08, 0.03, 0.5, -0.5, (0.15, 0.0))
    cv2.imwrite(str(d / "a.png"), scene.render(wMa, seed=1))
    cv2.imwrite(str(d / "b.png"), scene.render(wMb, seed=2))
    true = image_from_plane(wMa) @ np.linalg.inv(image_from_plane(wMb))  # p_a ~ true p_b
    return d, true / true[2, 2]


def _run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_json_homography_maps_b_to_a_as_the_truth(views, capsys):
    d, true = views
    code, out, err = _run(capsys, "match", d / "a.png", d / "b.png", "--json",
                          "--draw", d / "m.png")  # fmt: skip
    assert code == 0, err
    r = json.loads(out)
    assert r["model"] == "homography"
    assert set(r) >= {"homography", "num_matches", "num_putative", "rms_error_px"}
    G = np.array(r["homography"])
    assert G.shape == (3, 3) and G[2, 2] == pytest.approx(1.0)
    c = np.array([[0, 0, 1], [640, 0, 1], [640, 480, 1], [0, 480, 1]], np.float64).T
    p, q = G @ c, true @ c
    assert np.mean(np.linalg.norm(p[:2] / p[2] - q[:2] / q[2], axis=0)) < 1.5
    assert 30 <= r["num_matches"] <= r["num_putative"]
    assert 0 < r["rms_error_px"] < 1.5
    drawing = cv2.imread(str(d / "m.png"))
    assert drawing is not None and drawing.shape[1] == 2 * 640


def test_options_and_text_output(views, capsys):
    d, _ = views
    code, out, _ = _run(capsys, "match", d / "a.png", d / "b.png", "--detector", "harris",
                        "--estimator", "magsac", "--no-refine", "--max-points", "300")  # fmt: skip
    assert code in (0, 1) and "a.png ~ G" in out


def test_no_model_exits_1(views, capsys):
    d, _ = views
    cv2.imwrite(str(d / "flat.png"), np.full((480, 640), 128, np.uint8))
    code, out, _ = _run(capsys, "match", d / "a.png", d / "flat.png", "--json")
    assert code == 1 and json.loads(out)["model"] is None


@pytest.mark.parametrize(
    "make, fragment",
    [
        (lambda d: d / "missing.png", "image B: file not found"),
        (lambda d: (d / "junk.png").write_bytes(b"not a png") and d / "junk.png",
         "image B: cannot read"),
    ],
)  # fmt: skip
def test_unreadable_images_name_the_file(views, capsys, make, fragment):
    d, _ = views
    code, out, err = _run(capsys, "match", d / "a.png", make(d))
    assert code == 2 and out == ""
    assert fragment in err and len(err.strip().splitlines()) == 1


def test_camera_size_mismatch_and_bad_drawing_name(views, capsys):
    d, _ = views
    cam = d / "camera.json"
    cam.write_text(json.dumps({**CAMERA, "width": 800, "height": 600}))
    code, _, err = _run(capsys, "match", d / "a.png", d / "b.png", "--camera", cam)
    assert code == 2 and "a.png: the image is 640x480" in err and "800x600" in err
    code, _, err = _run(capsys, "match", d / "a.png", d / "b.png", "--draw", d / "m.xyz")
    assert code == 2 and "--draw" in err
    code, _, err = _run(capsys, "match", d / "a.png", d / "b.png", "--threshold", "0")
    assert code == 2 and "--threshold" in err


def test_model_auto_gives_the_fundamental_matrix_of_a_non_planar_pair(tmp_path, capsys):
    """Two base views of the room (walls, floor, a box): with --model auto the JSON holds a
    fundamental matrix whose epipolar lines pass through the true correspondences."""
    import room_views as rv

    from vmserv.memory.point_pairs import camera_matrix

    poses = rv.base_poses()
    wMa, wMb = poses[0], poses[1]
    for name, wMc in (("a", wMa), ("b", wMb)):
        cv2.imwrite(str(tmp_path / f"{name}.png"), rv.room().render(wMc))
    code, out, err = _run(capsys, "match", tmp_path / "a.png", tmp_path / "b.png", "--json",
                          "--model", "auto")  # fmt: skip
    assert code == 0, err
    r = json.loads(out)
    assert r["model"] == "fundamental" and len(r["fundamental"]) == 3
    # truth: aFb = K^-T [t]x R K^-1 of the true motion bMa, for pixels p_a^T aFb p_b = 0
    T = np.linalg.inv(rv.true_relative(wMa, wMb))  # aMb
    R, t = T[:3, :3], T[:3, 3]
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    K = camera_matrix(rv.camera())
    F_true = np.linalg.inv(K).T @ tx @ R @ np.linalg.inv(K)
    F = np.array(r["fundamental"])
    # the two agree up to scale and sign: compare on the epipoles of b
    _, _, Vt = np.linalg.svd(F)
    _, _, Vt_true = np.linalg.svd(F_true)
    e, e_true = Vt[-1], Vt_true[-1]
    angle = np.degrees(
        np.arccos(min(1.0, abs(e @ e_true) / np.linalg.norm(e) / np.linalg.norm(e_true)))
    )
    assert angle < 5.0, angle
