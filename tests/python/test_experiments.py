"""The pieces of ``vmserv reproduce``: rotated path images, random scenes, the results table.

No full experiment runs here (``vmserv reproduce`` does that)."""

from __future__ import annotations

import numpy as np
import pytest

import vmserv
from vmserv.experiments.random_scenes import (
    random_scene,
    random_scene_spec,
    shared_textures,
    straight_route_min_coverage,
)
from vmserv.experiments.results import evaluate_targets, write_results_markdown
from vmserv.experiments.rotated_views import (
    pixel_rotation,
    rotate_path_image,
    rotated_indices,
    with_rotated_views,
)

ROUTE = ((0.3, 0.3), (0.7, 0.28), (1.1, 0.3), (1.5, 0.27), (1.85, 0.3))
HALF_TURN = np.diag([-1.0, -1.0, 1.0, 1.0])


def to_first(path, j, pts):
    return vmserv.transfer_points(vmserv.compose_chain(path.collineations[:j]), pts)


def to_last(path, j, pts):
    inverses = [np.linalg.inv(G) for G in path.collineations[j:]]
    return vmserv.transfer_points(vmserv.compose_chain(inverses[::-1]), pts)


def test_pixel_rotation_is_a_half_turn_about_the_principal_point():
    R = pixel_rotation({"u0": 320.0, "v0": 240.0})
    assert np.allclose(R @ [320.0, 240.0, 1.0], [320.0, 240.0, 1.0])
    assert np.allclose(R @ [0.0, 0.0, 1.0], [640.0, 480.0, 1.0])
    assert np.allclose(R @ R, np.eye(3))


@pytest.mark.parametrize("i", [0, 2, 4])
def test_rotate_path_image_is_exact(scene, gt_path_cache, i):
    path, views = gt_path_cache(ROUTE)
    rot = rotate_path_image(path, i)
    R = pixel_rotation(path.camera)
    # the turned image's points and ids
    assert np.array_equal(rot.point_ids[i], path.point_ids[i])
    assert np.allclose(rot.points[i], vmserv.transfer_points(R, path.points[i]))
    # every other image is untouched, and transfers through the path are unchanged
    for j in range(path.num_images):
        if j != i:
            assert np.array_equal(rot.points[j], path.points[j])
            assert np.array_equal(rot.images[j], path.images[j])
        for transfer in (to_first, to_last):
            before = transfer(path, j, path.points[j])
            after = transfer(rot, j, rot.points[j])
            if transfer is to_first and i == 0 or transfer is to_last and i == path.num_images - 1:
                before = vmserv.transfer_points(R, before)
            assert np.allclose(before, after, atol=1e-6), (i, j, transfer.__name__)
    # pixels: exact map about the principal point
    img, out = path.images[i], rot.images[i]
    u0, v0 = int(path.camera["u0"]), int(path.camera["v0"])
    assert np.array_equal(
        out[1:, 1:], img[2 * v0 - np.arange(1, 480)][:, 2 * u0 - np.arange(1, 640)]
    )
    # and it is the view of the camera turned by 180 degrees about its optical axis
    seen = scene.render(views[i] @ HALF_TURN)
    diff = np.abs(seen[8:-8, 8:-8].astype(int) - out[8:-8, 8:-8].astype(int))
    assert diff.mean() < 1.0
    # two half turns give the path back
    back = rotate_path_image(rot, i)
    assert np.allclose(back.points[i], path.points[i])
    assert all(np.allclose(a, b) for a, b in zip(back.collineations, path.collineations))
    assert np.array_equal(back.images[i][1:, 1:], path.images[i][1:, 1:])
    assert rot.meta["rotated_images"] == [i]


def test_rotated_views_are_b_and_f(gt_path_cache):
    assert rotated_indices(7) == [1, 5]
    assert rotated_indices(3) == [1]
    assert rotated_indices(2) == []
    path, _ = gt_path_cache(ROUTE)
    rot = with_rotated_views(path)
    assert rot.meta["rotated_images"] == [1, 3]
    assert rot.names[1].endswith("@rot180") and rot.names[3].endswith("@rot180")
    with pytest.raises(ValueError, match="outside"):
        rotate_path_image(path, 5)


def test_random_scenes_are_deterministic_and_differ():
    assert random_scene_spec(3) == random_scene_spec(3)
    specs = [random_scene_spec(s) for s in range(1, 7)]
    assert len({str(s["textures"]) for s in specs}) == len(specs)


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5, 6, 7, 8])
def test_random_scene_needs_a_detour(seed):
    scene = random_scene(seed)
    assert 6 <= len(scene.textures) <= 9
    assert len({t.image_path for t in scene.textures}) == len(scene.textures)
    assert shared_textures(scene) == []  # start and goal share no photograph
    assert straight_route_min_coverage(scene) == 0.0  # the straight route crosses empty ground
    for role in ("start", "goal"):
        assert scene.coverage(scene.demo[role]) > 0.3
    assert scene.acquisition["seed"] == seed


def test_default_scene_needs_a_detour(scene):
    assert shared_textures(scene) == []
    assert straight_route_min_coverage(scene) == 0.0


def fake_results(prop_path, a_path, b_path, prop_rot, rot_factor, status="CONVERGED"):
    runs = []
    for s, scale in (("default", 1.0), ("seed1", 1.1)):
        for m, length, rot in (
            ("proposed", prop_path, prop_rot),
            ("interpolation", a_path, 90.0),
            ("switching", b_path, 50.0),
        ):
            for rotated in (False, True):
                r = rot
                if rotated:
                    r = prop_rot * 1.01 if m == "proposed" else rot * rot_factor
                runs.append(
                    {
                        "scene": s, "method": m, "rotated": rotated,
                        "status": status if (s, m, rotated) == ("seed1", "switching", True)
                        else "CONVERGED",
                        "converged": status == "CONVERGED"
                        or (s, m, rotated) != ("seed1", "switching", True),
                        "path_length_m": length * scale, "total_rotation_deg": r * scale,
                        "final_translation_error_m": 0.002, "final_rotation_error_deg": 0.1,
                        "min_visible_points": 12, "iterations": 700,
                    }
                )  # fmt: skip
    return {
        "scenes": [{"scene": "default", "num_images": 7}, {"scene": "seed1", "num_images": 8}],
        "runs": runs,
    }


def test_table_states_targets_met():
    res = fake_results(2.1, 3.0, 2.4, 36.0, 6.0)
    ev = evaluate_targets(res)
    t = ev["targets"]
    assert ev["scenes_plain"] == ev["scenes_both"] == ["default", "seed1"]
    assert t["path_vs_a"]["met"] and t["path_vs_a"]["value"] == pytest.approx(0.7)
    assert t["path_vs_b"]["met"] and t["path_vs_b"]["value"] == pytest.approx(2.1 / 2.4)
    assert t["rotated_invariance"]["met"]
    assert t["rotated_invariance"]["rotation_change"] == pytest.approx(0.01)
    assert t["baselines_rotate_more"]["met"]
    md = write_results_markdown(res)
    assert "**not met**" not in md
    assert md.count("**met**") == 4
    assert "proposed / (a) = 0.70" in md
    assert "| default | 7 | proposed | no | CONVERGED | 2.0, 0.10 | 2.10 | 36.0 | 12 | 700 |" in md


def test_table_states_targets_not_met():
    # proposed longer than 0.8 x (a) and than (b); baselines barely rotate more
    res = fake_results(2.6, 3.0, 2.4, 36.0, 1.1)
    t = evaluate_targets(res)["targets"]
    assert not t["path_vs_a"]["met"]
    assert not t["path_vs_b"]["met"]
    assert t["rotated_invariance"]["met"]
    assert not t["baselines_rotate_more"]["met"]
    md = write_results_markdown(res)
    assert md.count("**not met**") == 3


def test_unconverged_scene_is_left_out_of_the_means():
    res = fake_results(2.1, 3.0, 2.4, 36.0, 6.0, status="MAX_STEPS")
    ev = evaluate_targets(res)
    assert ev["scenes_plain"] == ev["scenes_proposed"] == ["default", "seed1"]
    assert ev["scenes_both"] == ["default"]
    assert ev["converged"]["switching"] == {"plain": 2, "rotated": 1}
    md = write_results_markdown(res)
    assert "| seed1 | 8 | (b) switching IBVS | yes | MAX_STEPS |" in md
    assert "| (b) switching IBVS | 2, 1 |" in md


def test_reproduce_command_is_registered():
    from vmserv.cli import build_parser

    args = build_parser().parse_args(["reproduce", "--out", "x", "--seeds", "1", "2", "--quick"])
    assert args.seeds == [1, 2] and args.quick and args.out == "x"


def test_outputs_are_rewritten_from_results_json(tmp_path):
    import json

    from vmserv.experiments.reproduce import rewrite_outputs

    (tmp_path / "results.json").write_text(json.dumps(fake_results(2.6, 3.0, 2.4, 36.0, 6.0)))
    res = rewrite_outputs(tmp_path, figures=False)
    assert not res["targets"]["targets"]["path_vs_a"]["met"]
    md = (tmp_path / "results.md").read_text()
    assert "| mean proposed path <= 0.8 x (a) | proposed / (a) = 0.87 | **not met** |" in md
    with pytest.raises(FileNotFoundError, match="run vmserv reproduce first"):
        rewrite_outputs(tmp_path / "nothing")
