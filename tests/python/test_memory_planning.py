"""Locating queries and planning image paths (Sections II.B-C) on synthetic planar scenes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from memory_fixtures import FAST
from planar_views import (
    _DATA_DIR,
    down_pose,
    grid_poses,
    make_scene,
    point_in_view,
    project_plane,
    u_scene,
    write_dataset,
)

from vmserv import cli
from vmserv.memory.build import build_memory
from vmserv.memory.image_path import ImagePath
from vmserv.memory.matching import pair_seed
from vmserv.memory.planning import NoPathError, chain_point_ids, plan_path
from vmserv.memory.visual_memory import NotLocatedError, VisualMemory

N_M = 10
HOLE = (-0.5, 0.5, -0.4)  # the U's empty area: x0 < x < x1 and y > y0


@pytest.fixture(scope="module")
def u_memory(tmp_path_factory):
    scene = u_scene()
    poses = grid_poses((-0.95, 0.95), (-0.85, 0.85), 0.38, yaw_jitter=0.4, seed=4)
    root = tmp_path_factory.mktemp("u")
    write_dataset(scene, poses, root / "scene")
    build_memory(root / "scene", root / "mem", feature_settings=FAST)
    names = [f"{i:04d}.png" for i in range(len(poses))]
    mem = VisualMemory.open(root / "mem")
    yield scene, dict(zip(names, poses)), mem, root
    mem.close()


@pytest.fixture(scope="module")
def u_path(u_memory):
    scene, poses, mem, _ = u_memory
    w_init, w_des = down_pose(-0.8, 0.8, 0.8, 0.3), down_pose(0.8, 0.8, 0.8, -2.5)
    path = plan_path(mem, scene.render(w_init, seed=101), scene.render(w_des, seed=102))
    poses = dict(poses, initial=w_init, desired=w_des)
    return path, poses


def test_path_goes_around_the_empty_area_with_enough_shared_points(u_memory, u_path):
    path, poses = u_path
    assert path.names[0] == "initial" and path.names[-1] == "desired"
    assert path.num_images >= 4
    for i in range(path.num_images - 1):
        assert len(path.matching_set(i)) >= N_M, (i, path.names)
    centres = np.array([poses[n][:2, 3] for n in path.names])
    scene = u_memory[0]
    # Every view of the route looks mostly at texture, none mostly at the empty area ...
    assert min(scene.textured_fraction(poses[n]) for n in path.names) >= 0.3
    # ... and it crosses from one arm to the other only over the band that joins them.
    between = np.abs(centres[:, 0]) < HOLE[1]
    assert between.any() and np.all(centres[between, 1] < HOLE[2] + 0.15), centres
    assert abs(centres[0, 0] - centres[-1, 0]) > 1.5


def test_collineations_and_camera(u_path):
    path, poses = u_path
    assert path.camera == {"px": 600.0, "py": 600.0, "u0": 320.0, "v0": 240.0,
                           "width": 640, "height": 480}  # fmt: skip
    assert len(path.images) == path.num_images and path.images[0].shape == (480, 640)
    for i, G in enumerate(path.collineations):
        a, b = path.names[i], path.names[i + 1]
        ids = path.matching_set(i)
        uv_b = path.points[i + 1][np.isin(path.point_ids[i + 1], ids)]
        truth = project_plane(poses[a], point_in_view(poses[b], uv_b))  # where a sees them
        q = np.column_stack([uv_b, np.ones(len(uv_b))]) @ G.T  # p_i ~ iG_{i+1} p_{i+1}
        err = np.linalg.norm(q[:, :2] / q[:, 2:] - truth, axis=1)
        assert np.median(err) < 1.0 and err.max() < 3.5, (i, np.median(err), err.max())


def test_point_ids_chain_along_the_path(u_path):
    path, poses = u_path
    seen3 = 0
    for i in range(path.num_images - 2):
        common = np.intersect1d(np.intersect1d(path.point_ids[i], path.point_ids[i + 1]),
                                path.point_ids[i + 2])  # fmt: skip
        seen3 += len(common)
        for pid in common:
            world = []
            for j in (i, i + 1, i + 2):
                uv = path.points[j][path.point_ids[j] == pid]
                world.append(point_in_view(poses[path.names[j]], uv)[0])
            world = np.array(world)
            assert np.linalg.norm(world - world.mean(0), axis=1).max() < 0.006  # 6 mm, ~4.5 px
    assert seen3 >= 30
    # Unmatched points have ids of their own; ids are unique within an image.
    all_ids = np.concatenate(path.point_ids)
    assert len(np.unique(all_ids)) < len(all_ids)
    for ids in path.point_ids:
        assert len(np.unique(ids)) == len(ids)


def test_chain_point_ids_union_find():
    ids = chain_point_ids([3, 2, 3], [np.array([[0, 1], [2, 0]]), np.array([[1, 2]])])
    assert ids[0].tolist() == [0, 1, 2]
    assert ids[1].tolist() == [2, 0]
    assert ids[2][2] == 0 and len(set(ids[2].tolist()) & {0, 1, 2}) == 1


def test_chain_point_ids_are_the_connected_components_of_the_matches():
    # Independent truth: scipy's connected components of the graph of (image, point) nodes
    # joined by the matches; ids numbered in order of first appearance along the path.
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rng = np.random.default_rng(3)
    for _ in range(20):
        sizes = rng.integers(5, 40, size=rng.integers(2, 7)).tolist()
        offsets = np.cumsum([0] + sizes)
        matches, rows, cols = [], [], []
        for i in range(len(sizes) - 1):
            m = int(rng.integers(0, min(sizes[i], sizes[i + 1]) + 1))
            pairs = np.column_stack(  # one-to-one matches, as a verified pair gives
                [rng.permutation(sizes[i])[:m], rng.permutation(sizes[i + 1])[:m]]
            )
            matches.append(pairs)
            rows += (offsets[i] + pairs[:, 0]).tolist()
            cols += (offsets[i + 1] + pairs[:, 1]).tolist()
        n = int(offsets[-1])
        graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        first: dict[int, int] = {}
        expected = [first.setdefault(int(c), len(first)) for c in label]
        got = np.concatenate(chain_point_ids(sizes, matches))
        assert got.tolist() == expected


def test_plan_cli_writes_the_image_path(u_memory, tmp_path, capsys):
    scene, poses, mem, root = u_memory
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    cv2.imwrite(str(a), scene.render(down_pose(-0.8, 0.7, 0.8), seed=7))
    cv2.imwrite(str(b), scene.render(down_pose(-0.8, -0.6, 0.8, 1.0), seed=8))
    out = tmp_path / "path.npz"
    assert cli.main(["plan", str(root / "mem"), "--initial", str(a), "--desired", str(b),
                     "--out", str(out)]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "psi_0: a.png (initial)" in text and "|M_0| =" in text
    p = ImagePath.load(out)
    assert p.names[0] == "a.png" and p.names[-1] == "b.png"
    png = tmp_path / "graph.png"
    assert cli.main(["memory", "show", str(root / "mem"), "--out", str(png), "--path",
                     str(out)]) == 0  # fmt: skip
    assert png.stat().st_size > 10_000


def test_locate_verifies_the_candidates_that_can_win_at_every_size(u_memory):
    """Below the scale too, locate verifies only the candidates with at least half the best
    candidate's putative matches (counted here again, independently, by matching the query to
    each candidate); with ``putative_share=0`` (the planner's, below the scale) every candidate
    is verified, each as its own matches verify."""
    from planar_views import overlap

    from vmserv.memory.matching import match_descriptors, verify_matches
    from vmserv.memory.visual_memory import PUTATIVE_SHARE

    scene, poses, mem, _ = u_memory
    assert not mem.locates_at_scale
    wMq = down_pose(-0.3, -0.5, 0.8, 0.7)
    img = scene.render(wMq, seed=103)
    ruled, every = mem.locate(img), mem.locate(img, putative_share=0.0)
    s = mem.match_settings
    feats = mem.query_features(img)
    counts = {
        v.name: len(match_descriptors(feats.descriptors, mem.features(v.name).descriptors,
                                      s.ratio, s.mutual))
        for v in every.ranked[:16]
    }  # fmt: skip
    kept = {n for n, c in counts.items() if c >= PUTATIVE_SHARE * max(counts.values())}
    assert set(ruled.verified) <= kept < set(counts)  # the rule dropped some candidates here
    assert set(ruled.verified) < set(every.verified)
    for n in every.verified:  # each verified candidate is the verification of its matches
        pm = verify_matches(feats.points, mem.features(n).points,
                            match_descriptors(feats.descriptors, mem.features(n).descriptors,
                                              s.ratio, s.mutual),
                            s, pair_seed("query", n), fundamental=False)  # fmt: skip
        assert pm.num_matches == every.verified[n].num_matches
    # the best of either is a view that really sees the query (simulator truth)
    for loc in (ruled, every):
        assert overlap(None, wMq, poses[loc.best()]) >= 0.5, loc.best()
    with pytest.raises(ValueError, match="putative_share: expected a finite number"):
        mem.locate(img, putative_share=1.5)


def test_a_query_not_in_the_scene_is_not_located(u_memory):
    _, _, mem, _ = u_memory
    other = cv2.imread(str(_DATA_DIR / "text.png"), cv2.IMREAD_GRAYSCALE)
    other = cv2.resize(other, (640, 480))
    loc = mem.locate(other)
    assert loc.status == "not_located" and not loc.verified
    assert loc.ranked  # it did get votes: the robust check is what refuses it
    with pytest.raises(NotLocatedError, match="desired image 'desired' is not located"):
        plan_path(mem, u_memory[0].render(down_pose(-0.8, 0.8, 0.8)), other)


def test_no_path_between_two_islands_names_both_images(tmp_path):
    scene = make_scene([(-1.6, -0.3, -0.8, 0.3), (0.8, -0.3, 1.6, 0.3)])
    poses = [down_pose(x, 0.0, 0.8, 0.2 * i) for i, x in enumerate((-1.4, -1.0, 1.0, 1.4))]
    write_dataset(scene, poses, tmp_path / "scene")
    build_memory(tmp_path / "scene", tmp_path / "mem", feature_settings=FAST)
    with VisualMemory.open(tmp_path / "mem") as mem:
        assert mem.graph.number_of_edges() == 2
        a = scene.render(down_pose(-1.2, 0.05, 0.8), seed=1)
        b = scene.render(down_pose(1.2, -0.05, 0.8), seed=2)
        with pytest.raises(NoPathError, match=r"'left end'.*'right end'"):
            plan_path(mem, a, b, initial_name="left end", desired_name="right end")


def test_excluded_edges_are_not_taken_and_both_routers_agree(u_memory, u_path, monkeypatch):
    from vmserv.memory import visual_memory

    path, _ = u_path
    mem = u_memory[2]
    initial, desired = path.images[0], path.images[-1]
    a, b = path.names[1], path.names[2]  # the route's first base edge
    assert mem.graph.has_edge(a, b)
    new = plan_path(mem, initial, desired, excluded_edges=[(b, a)])
    pairs = {frozenset(p) for p in zip(new.names[:-1], new.names[1:])}
    assert frozenset((a, b)) not in pairs
    assert new.meta["excluded_edges"] == [sorted((a, b))]
    for p, q in zip(new.names[1:-2], new.names[2:-1]):  # base to base: edges of the graph
        assert mem.graph.has_edge(p, q), (p, q)
    # SciPy's router (memories above ROUTE_NETWORKX_UP_TO images) excludes the same edges
    monkeypatch.setattr(visual_memory, "ROUTE_NETWORKX_UP_TO", 0)
    mem._csr = None
    assert plan_path(mem, initial, desired, excluded_edges=[(a, b)]).names == new.names
    # the initial image's joins excluded (they are named by the query's name): no path is left
    cut = [("initial", n) for n in path.meta["links"]["initial"]] + [("initial", "desired")]
    with pytest.raises(NoPathError, match=rf"\({len(cut)} edges excluded\)"):
        plan_path(mem, initial, desired, excluded_edges=cut)
    mem._csr = None
