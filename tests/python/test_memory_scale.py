"""Memories at scale, on small bases: compact descriptors, the vocabulary-tree index saved in the
store, locating several queries, routing a large graph, the large generated floor."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest
from planar_views import overlap

from vmserv import cli
from vmserv.geometry.poses import look_down_pose, pose_from_vector
from vmserv.memory.build import build_memory
from vmserv.memory.features import FeatureSettings, descriptor_kinds, extract_features
from vmserv.memory.image_index import INDEX_NAME, VocabularyTreeIndex, train_vocabulary
from vmserv.memory.matching import match_features
from vmserv.memory.retrieval import RetrievalIndex
from vmserv.memory.store import MemoryStore, decode_descriptors, encode_descriptors
from vmserv.memory.visual_memory import VisualMemory
from vmserv.sim.acquisition import acquire


@pytest.fixture(scope="module")
def default_base(scene, tmp_path_factory):
    """``vmserv scene acquire default``: 77 views."""
    out = tmp_path_factory.mktemp("default") / "base"
    acquire(scene, out, progress=False)
    return out


@pytest.fixture(scope="module")
def compact(default_base, tmp_path_factory):
    """The default scene's memory with uint8 descriptors and a saved vocabulary tree (pairs: a
    short shortlist, the graph is not what is tested here). Its build takes 10-30 s: the tests
    that use it are marked slow."""
    mem = tmp_path_factory.mktemp("compact") / "mem"
    build_memory(default_base, mem, descriptor_codec="uint8", index="vocabulary",
                 pairs="shortlist", shortlist_k=2)  # fmt: skip
    return mem


@pytest.fixture(scope="module")
def queries(scene, default_base):
    """15 random views of the default scene not in the base, and their best base image (the
    one that sees most of the query, from the ground-truth poses)."""
    poses = {k: pose_from_vector(v) for k, v in
             json.loads((default_base / "poses.json").read_text()).items()}  # fmt: skip
    names = sorted(poses)
    x0, y0, x1, y1 = scene.bounds()
    rng = np.random.default_rng(3)
    out = []
    while len(out) < 15:
        xy, h, yaw = rng.uniform((x0, y0), (x1, y1)), rng.uniform(0.7, 0.9), rng.uniform(-3, 3)
        wMq = look_down_pose(xy[0], xy[1], h, yaw, tuple(rng.uniform(-0.1, 0.1, 2)))
        if scene.coverage(wMq) >= 0.5:
            ov = [overlap(None, wMq, poses[n]) for n in names]
            out.append((scene.render(wMq), names[int(np.argmax(ov))]))
    return out


def test_uint8_descriptors_of_every_kind_decode_within_half_a_step(default_base):
    img = (default_base / "images" / "0010.png").read_bytes()
    import cv2

    grey = cv2.imdecode(np.frombuffer(img, np.uint8), cv2.IMREAD_GRAYSCALE)
    for kind in descriptor_kinds():
        d = extract_features(grey, FeatureSettings(descriptor=kind, max_points=200)).descriptors
        blob, params = encode_descriptors(d, "uint8")
        back = decode_descriptors(blob, params, "uint8", d.shape[1])
        step = (d.max(1) - d.min(1)) / 255.0
        assert back.dtype == np.float32 and back.shape == d.shape, kind
        assert np.all(np.abs(back - d) <= step[:, None] / 2 + 1e-6), kind
        # the nearest neighbour of each descriptor among the others is kept for nearly all
        nn = lambda x: np.argsort(((x[:, None] - x[None]) ** 2).sum(-1), 1)[:, 1]  # noqa: E731
        assert np.mean(nn(back) == nn(d)) >= 0.97, kind


@pytest.mark.slow
def test_compact_descriptors_keep_top1_and_match_counts(compact, queries):
    """uint8 against float32 descriptors of the same base images (float32 recomputed from the
    memory's copies: what the build described), on the same queries: top-1 after re-ranking with
    FLANN votes (the retrieval of small memories) and through the saved vocabulary tree, and the
    verified match counts of each query with its best base image."""
    with VisualMemory.open(compact) as mem:
        assert mem.store.codecs() == {"uint8": 77}
        vocabulary = mem.index
        assert isinstance(vocabulary, VocabularyTreeIndex)
        names, d8, owners = mem.store.all_descriptors()
        full = {n: extract_features(mem.image(n), mem.feature_settings) for n in names}
        for n in names[::7]:  # float32 points, to within their precision
            np.testing.assert_allclose(mem.features(n).points, full[n].points, atol=1e-4)
        d32 = np.concatenate([full[n].descriptors for n in names])
        indexes = {
            "uint8": RetrievalIndex(names, d8, owners),
            "float32": RetrievalIndex(names, d32, owners),
            "vocabulary": vocabulary,
        }
        hits = dict.fromkeys(indexes, 0)
        ratios = []
        for img, best in queries:
            q = mem.query_features(img)
            for kind, index in indexes.items():
                mem._index = index
                loc = mem.locate(q)
                hits[kind] += loc.located and loc.best() == best
            a = match_features(q, full[best], mem.match_settings, seed=1).num_matches
            b = match_features(q, mem.features(best), mem.match_settings, seed=1).num_matches
            ratios.append(b / max(a, 1))
    # 40 such queries measured: 38 for each of the three
    assert hits["uint8"] >= hits["float32"] - 1 and hits["vocabulary"] >= hits["float32"] - 1, hits
    assert hits["float32"] >= 13, hits
    assert np.median(ratios) >= 0.98 and min(ratios) >= 0.9, ratios


@pytest.mark.slow
def test_the_saved_index_loads_and_ranks_the_base_images_themselves(compact):
    with MemoryStore(compact) as s:
        fp, data = s.get_index(INDEX_NAME)
        assert fp == s.images_fingerprint()
        sizes = s.size_bytes()
    index = VocabularyTreeIndex.from_bytes(data)
    again = VocabularyTreeIndex.from_bytes(index.to_bytes())
    assert index.names == again.names and index.num_words == again.num_words
    with VisualMemory.open(compact) as mem:
        for n in mem.names[::10]:  # a base image's own descriptors rank it first
            assert index.rank(mem.features(n).descriptors, top=3)[0].name == n
            assert index.rank_image(index.names.index(n), top=1)[0].name == n
    per_image = (sizes["descriptors"] + sizes["points"]) / 77
    assert per_image <= 80_000
    with pytest.raises(ValueError, match="not a saved index"):
        VocabularyTreeIndex.from_bytes(b"nonsense")
    # read in place: the arrays are the saved ones; a cut or compressed archive is refused
    np.testing.assert_array_equal(again.levels[-1], index.levels[-1])
    assert not again.levels[-1].flags.writeable
    with pytest.raises(ValueError, match="not a saved index"):
        VocabularyTreeIndex.from_bytes(data[: len(data) // 2])
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, format=np.array(2), names=np.array(["a"]))
    with pytest.raises(ValueError, match="not a stored .npy array"):
        VocabularyTreeIndex.from_bytes(buf.getvalue())


@pytest.mark.slow
def test_a_stale_index_falls_back_to_flann(compact, tmp_path, caplog):
    import shutil

    mem = tmp_path / "mem"
    shutil.copytree(compact, mem)
    with MemoryStore(mem, create=True) as s, s.transaction() as c:
        c.execute("UPDATE retrieval_index SET fingerprint = 'other'")
    with VisualMemory.open(mem) as m:
        assert isinstance(m.index, RetrievalIndex)
    assert "stale" in caplog.text


def test_vocabulary_training_is_seeded_and_checks_its_input():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3000, 16)).astype(np.float32)
    a = train_vocabulary(x, branching=4, depth=3, seed=1)
    b = train_vocabulary(x, branching=4, depth=3, seed=1)
    assert [lv.shape for lv in a] == [(1, 4, 16), (4, 4, 16), (16, 4, 16)]
    for p, q in zip(a, b):
        np.testing.assert_array_equal(p, q)
    assert len(train_vocabulary(x[:64], branching=4, depth=5)) == 2  # >= 4 samples a word
    with pytest.raises(ValueError, match="at least 4 sample descriptors"):
        train_vocabulary(x[:3], branching=4)
    with pytest.raises(ValueError, match="not all finite"):
        train_vocabulary(np.full((10, 2), np.nan, np.float32), branching=2)
    index = VocabularyTreeIndex.build([("a", x[:100]), ("b", x[100:200])], sample=x)
    with pytest.raises(ValueError, match=r"expected \(n, 16\) descriptors"):
        index.rank(np.zeros((3, 8), np.float32))
    assert index.rank(np.zeros((0, 16), np.float32)) == []


@pytest.mark.slow
def test_locate_several_queries_prints_one_json_object_each(compact, default_base, capsys):
    files = [str(default_base / "images" / f"00{i}.png") for i in (10, 33, 60)]
    assert cli.main(["memory", "locate", str(compact), *files, "--json"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 3
    for f, line in zip(files, lines):
        r = json.loads(line)
        assert r["image"] == f and r["status"] == "located"
        assert r["best"] == f.rsplit("/", 1)[1]  # a base image finds itself
        assert isinstance(r["time_ms"], float) and 0 < r["time_ms"] < 60_000


@pytest.mark.slow
def test_the_large_graph_route_is_networkx_route(compact):
    """SciPy's Dijkstra (above 1000 images) and networkx's give routes of the same weight."""
    rng = np.random.default_rng(4)
    with VisualMemory.open(compact) as mem:
        g = nx.Graph()
        g.add_nodes_from(mem.names)
        for a in mem.names:  # a random sparse graph over the names
            for b in rng.choice(mem.names, 3, replace=False):
                if a != b:
                    g.add_edge(a, b, weight=1.0 / int(rng.integers(12, 400)), matches=0)
        for a, b in g.edges:
            g.edges[a, b]["matches"] = round(1.0 / g.edges[a, b]["weight"])
        mem._graph = g
        joins = [("q0", mem.names[5], 40), ("q1", mem.names[70], 30), ("q1", mem.names[2], 20)]
        r1, w1 = mem.shortest_route("q0", "q1", joins)
        r2, w2 = mem._csgraph_route("q0", "q1", joins)
        assert r1[0] == r2[0] == "q0" and r1[-1] == r2[-1] == "q1"
        assert w1 == pytest.approx(w2, rel=1e-12)
        h = g.copy()
        for a, b, m in joins:
            h.add_edge(a, b, weight=1.0 / m)
        assert nx.path_weight(h, r2, weight="weight") == pytest.approx(w1, rel=1e-12)
        with pytest.raises(nx.NetworkXNoPath):
            mem._csgraph_route("q0", "lonely", joins)


def test_the_large_floor_has_no_repeated_tile():
    from vmserv.sim.large_floor import large_floor_scene, large_floor_views, tile_texture

    assert large_floor_views(15.9) == 101 * 101
    scene = large_floor_scene(2.5, tile_m=1.0)
    assert len(scene.textures) == 9
    assert scene.bounds() == pytest.approx((0.0, 0.0, 2.5, 2.5))
    a, b = tile_texture(200, 1), tile_texture(200, 2)
    assert a.shape == (200, 200) and not np.array_equal(a, b)
    np.testing.assert_array_equal(a, tile_texture(200, 1))
    with pytest.raises(ValueError, match="side_m must be a positive number"):
        large_floor_scene(-1.0)
    with pytest.raises(ValueError, match="size_px must be an integer >= 16"):
        tile_texture(4, 0)


@pytest.mark.slow
def test_plan_reports_its_time(compact, default_base, tmp_path, capsys):
    from vmserv.memory.image_path import ImagePath

    a, b = (str(default_base / "images" / f"00{i}.png") for i in (12, 40))
    argv = ["plan", str(compact), "--initial", a, "--desired", b, "--out", str(tmp_path / "p")]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "planned in " in out and " ms (locate " in out and "route " in out
    t = ImagePath.load(next(tmp_path.glob("p*"))).meta["time_ms"]
    assert set(t) == {"locate_initial", "locate_desired", "route", "total"}
    assert 0 < t["route"] < t["total"] and t["locate_initial"] < t["total"]


def _opencv_matches(da, db, ratio=0.8):
    """Mutual nearest neighbours passing the ratio test, by OpenCV's brute-force matcher."""
    import cv2

    if len(da) == 0 or len(db) == 0:
        return set()
    bf = cv2.BFMatcher(cv2.NORM_L2)
    out = set()
    back = {m.queryIdx: m.trainIdx for m in bf.match(db, da)}
    for m in bf.knnMatch(da, db, k=2):
        best = m[0]
        if len(m) == 2 and not best.distance < ratio * m[1].distance:
            continue
        if back.get(best.trainIdx) == best.queryIdx:
            out.add((best.queryIdx, best.trainIdx))
    return out


def test_node_matching_is_brute_force_matching_within_each_node():
    """Against OpenCV's brute-force matcher run node by node (a lone candidate passes)."""
    from vmserv.memory.matching import match_descriptors, match_descriptors_by_node

    rng = np.random.default_rng(5)
    da = rng.normal(size=(300, 32)).astype(np.float32)
    db = np.concatenate([da[:200] + 0.05 * rng.normal(size=(200, 32)), rng.normal(size=(150, 32))])
    db = db.astype(np.float32)
    # one node: exactly the brute-force matches
    one = match_descriptors_by_node(da, np.zeros(300), db, np.zeros(350))
    np.testing.assert_array_equal(one, match_descriptors(da, db))
    assert len(one) >= 150
    # five nodes: the union of the matches of each node's descriptors among themselves
    na, nb = rng.integers(0, 5, 300), rng.integers(0, 5, 350)
    got = match_descriptors_by_node(da, na, db, nb)
    want = set()
    for n in range(5):
        ia, ib = np.flatnonzero(na == n), np.flatnonzero(nb == n)
        want |= {(ia[i], ib[j]) for i, j in _opencv_matches(da[ia], db[ib])}
    assert {tuple(p) for p in got} == want
    assert np.all(na[got[:, 0]] == nb[got[:, 1]]) and np.all(np.diff(got[:, 0]) > 0)
    assert match_descriptors_by_node(da, na, db[:0], nb[:0]).shape == (0, 2)
    with pytest.raises(ValueError, match="one node a descriptor"):
        match_descriptors_by_node(da, na[:5], db, nb)


@pytest.mark.slow
def test_the_direct_index_holds_each_image_s_words_and_upgrades_a_format_1_index(compact):
    """The saved index keeps the words of every image's stored descriptors (the tree's descent
    of them); an index saved without them (format 1) loads, locates by brute-force matching, and
    is upgraded by a build to the same index with them."""
    import io

    with MemoryStore(compact) as s:
        data = s.get_index(INDEX_NAME)[1]
    index = VocabularyTreeIndex.from_bytes(data)
    assert index.has_direct_index
    with VisualMemory.open(compact) as mem:
        for n in mem.names[::9]:
            i = index.names.index(n)
            np.testing.assert_array_equal(
                index.image_words(i), index.words(mem.features(n).descriptors)
            )
        assert np.all(index.nodes(index.image_words(0), 1) < index.branching)
    # the same index written as format 1 (no direct index)
    z = np.load(io.BytesIO(data))
    c = index._counts  # format 1 kept the word counts image by image
    buf = io.BytesIO()
    levels = {k: z[k] for k in z.files if k.startswith("level")}
    np.savez(buf, format=np.array(1), names=z["names"], indptr=c.indptr, indices=c.indices,
             counts=c.data.astype(np.uint16), **levels)  # fmt: skip
    old = VocabularyTreeIndex.from_bytes(buf.getvalue())
    assert not old.has_direct_index
    with pytest.raises(ValueError, match="no direct index"):
        old.image_words(0)
    with MemoryStore(compact) as s:
        upgraded = old.with_direct_index(s.iter_descriptors())
    assert upgraded.to_bytes() == index.to_bytes()
    with pytest.raises(ValueError, match="not those of the index"):
        with MemoryStore(compact) as s:
            old.with_direct_index(list(s.iter_descriptors())[1:])


@pytest.mark.slow
def test_locating_at_scale_finds_the_image_that_brute_force_matching_finds(compact, queries):
    """Locating through the direct index (putative matches within the words' parent nodes, only
    the candidates with half the best one's putative matches verified, a planar memory verified
    by homographies) against brute-force matching and verification of all 16 candidates: the
    same best image, a subset of its verified images, most of their verified matches."""
    from vmserv.memory.matching import homography_overlap, match_features

    with VisualMemory.open(compact) as mem:
        assert mem.locates_at_scale and mem.planar
        kept, same_best, subset = [], 0, 0
        for img, _ in queries:
            q = mem.query_features(img)
            loc = mem.locate(q)
            brute = {}
            for v in loc.ranked[:16]:
                pm = match_features(q, mem.features(v.name), mem.match_settings, seed=1)
                if pm.is_edge(mem.match_settings.min_matches):
                    brute[v.name] = pm
            ov = {n: homography_overlap(pm.G, 640, 480) for n, pm in brute.items()}
            same_best += loc.located and loc.best() == max(ov, key=lambda n: (ov[n], n))
            subset += set(loc.verified) <= set(brute)
            kept += [loc.verified[n].num_matches / brute[n].num_matches for n in loc.verified]
    assert same_best >= len(queries) - 1 and subset == len(queries)
    assert np.median(kept) >= 0.6


@pytest.mark.slow
def test_locating_at_scale_describes_a_query_image_at_its_strongest_points(compact, queries):
    """A query image located at scale is described at the SCALE_QUERY_POINTS strongest points
    (strongest first) of a DoG pyramid from octave SCALE_QUERY_FIRST_OCTAVE, or from octave 0
    when that one holds fewer, not from the image doubled as the memory's own images are; a
    memory with a fundamental-matrix edge is not planar."""
    from vmserv.memory.features import extract_features
    from vmserv.memory.visual_memory import SCALE_QUERY_FIRST_OCTAVE, SCALE_QUERY_POINTS

    with VisualMemory.open(compact) as mem:
        fs = mem.feature_settings
        assert fs.detector.kind == "dog" and mem.locates_at_scale
        assert SCALE_QUERY_FIRST_OCTAVE == 1

        def at(octave: int, image: np.ndarray, n: int = SCALE_QUERY_POINTS):
            detector = fs.detector.replace(first_octave=octave)
            return extract_features(image, fs.replace(max_points=n, detector=detector))

        # the queries of this scene's bare floor: some hold the points asked for in the image
        # halved's octaves, others fewer (then described from the image itself)
        by_kind = {}
        for q, _ in queries:
            by_kind.setdefault(len(at(1, q)) == SCALE_QUERY_POINTS, q)
        assert set(by_kind) == {True, False}
        rich = by_kind[True]
        np.testing.assert_array_equal(mem.locate(rich).features.points, at(1, rich).points)
        img = by_kind[False]
        full = mem.query_features(img)
        assert len(full.points) > SCALE_QUERY_POINTS
        quick = at(0, img)
        loc = mem.locate(img)
        np.testing.assert_array_equal(loc.features.points, quick.points)
        assert not np.array_equal(quick.points, full.points[:SCALE_QUERY_POINTS])
        assert loc.located
        fewer = mem.locate(img, query_points=120)
        coarse120 = at(1, img, 120)
        expected = coarse120 if len(coarse120) == 120 else at(0, img, 120)
        np.testing.assert_array_equal(fewer.features.points, expected.points)
        with pytest.raises(ValueError, match="query_points"):
            mem.locate(img, query_points=0)
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        other = shutil.copytree(compact, f"{tmp}/mem")
        with MemoryStore(other, create=True) as s, s.transaction() as c:
            c.execute("UPDATE pairs SET model = 'fundamental' WHERE rowid = (SELECT MIN(rowid) "
                      "FROM pairs WHERE G IS NOT NULL AND num_matches >= 12)")  # fmt: skip
        with VisualMemory.open(other) as mem:
            assert not mem.planar


@pytest.mark.slow
def test_a_damaged_direct_index_is_reported_not_used(compact, tmp_path):
    """Offsets of the direct index that do not fit the word counts: the memory says it is
    damaged (StoreError naming the index), it does not locate with wrong words."""
    import io
    import shutil

    from vmserv.memory.store import StoreError

    mem = tmp_path / "mem"
    shutil.copytree(compact, mem)
    with MemoryStore(mem, create=True) as s:
        fp, data = s.get_index(INDEX_NAME)
        z = dict(np.load(io.BytesIO(data)))
        z["direct_offsets"] = z["direct_offsets"].copy()
        z["direct_offsets"][1:] -= 1  # one word fewer for every image
        buf = io.BytesIO()
        np.savez(buf, **z)
        with s.transaction():
            s.put_index(INDEX_NAME, fp, buf.getvalue())
    with VisualMemory.open(mem) as m, pytest.raises(StoreError, match="damaged.*direct index"):
        m.locate(np.zeros((480, 640), np.uint8))


def _damage_index(compact, folder, **changes):
    """A copy of ``compact`` whose saved index has the arrays ``changes`` replaced (a valid npz
    otherwise): name -> function of the stored array."""
    import io
    import shutil

    mem = folder / "mem"
    shutil.copytree(compact, mem)
    with MemoryStore(mem, create=True) as s:
        fp, data = s.get_index(INDEX_NAME)
        z = dict(np.load(io.BytesIO(data)))
        for name, change in changes.items():
            z[name] = change(z[name])
        buf = io.BytesIO()
        np.savez(buf, **z)
        with s.transaction():
            s.put_index(INDEX_NAME, fp, buf.getvalue())
    return mem


def _swap_pointers(p: np.ndarray) -> np.ndarray:
    p = p.copy()
    i, j = 1, int(np.argmax(p > p[1]))  # first and last still 0 and the entries: they decrease
    p[i], p[j] = p[j], p[i]
    return p


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"direct_words": lambda w: np.full_like(w, 65535)}, "direct index"),
        ({"direct_words": lambda w: w[::-1].copy()}, "the direct index of image"),
        ({"word_images": lambda w: np.full_like(w, 2**30)}, "counts name image 1073741824"),
        ({"word_counts": lambda c: np.zeros_like(c)}, "the word counts are not all positive"),
        ({"word_indptr": _swap_pointers}, "the word counts' pointers decrease"),
        ({"level1": lambda lv: np.full_like(lv, np.nan)}, "level 1 holds non-finite centres"),
        ({"names": lambda n: n[::-1].copy()}, "its 77 image names are not the store's 77"),
    ],
    ids=["direct_words 65535", "direct_words reversed", "word_images 2^30", "zero counts",
         "pointers swapped", "NaN centres", "names reversed"],
)  # fmt: skip
@pytest.mark.slow
def test_a_damaged_index_array_is_reported_as_damaged(
    compact, default_base, tmp_path, capsys, changes, message
):
    """Arrays of a saved index rewritten within a valid npz (all words 65535 made every query
    "not located"; image 2^30 allocated 1e9 elements for 33 s): one line, status 2."""
    mem = _damage_index(compact, tmp_path, **changes)
    query = str(default_base / "images" / "0000.png")
    assert cli.main(["memory", "locate", str(mem), query]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1, err
    assert f"memory store {mem} is damaged: vocabulary index: " in err and message in err, err
    assert cli.main(["memory", "locate", str(compact), query]) == 0  # the intact store finds it
    assert "0000.png: located, best 0000.png" in capsys.readouterr().out


@pytest.mark.slow
def test_damaged_uint8_descriptor_parameters_are_reported(compact, default_base, tmp_path, capsys):
    """The uint8 codec's (offset, step) rows of an image: a step of 0 (a descriptor row decoded
    to its offset alone) and one NaN offset, through ``memory locate``: status 2, named."""
    import shutil
    import sqlite3

    query = str(default_base / "images" / "0000.png")
    for k, (column, value, message) in enumerate(
        [(1, 0.0, "its descriptor parameters hold a step <= 0"),
         (0, np.nan, "its descriptor parameters: non-finite values")]
    ):  # fmt: skip
        mem = shutil.copytree(compact, tmp_path / f"mem{k}")
        with sqlite3.connect(mem / "memory.sqlite") as c:
            (blob,) = c.execute(
                "SELECT descriptor_params FROM images WHERE name = '0000.png'"
            ).fetchone()
            params = np.frombuffer(blob, "<f4").reshape(-1, 2).copy()
            params[3, column] = value
            c.execute(
                "UPDATE images SET descriptor_params = ? WHERE name = '0000.png'",
                (params.tobytes(),),
            )
        c.close()
        assert cli.main(["memory", "locate", str(mem), query]) == 2
        out, err = capsys.readouterr()
        errors = [line for line in err.splitlines() if " error: " in line]
        assert out == "" and len(errors) == 1 and "Traceback" not in err, err
        assert f"memory store {mem} is damaged: image '0000.png': {message}" in errors[0], err


@pytest.mark.slow
def test_locate_reports_each_query_and_fails_when_one_cannot_be_read(
    compact, default_base, tmp_path, capsys
):
    good = [str(default_base / "images" / f"00{i}.png") for i in (10, 33)]
    missing, garbage = str(tmp_path / "missing.png"), tmp_path / "garbage.png"
    garbage.write_bytes(b"not an image")
    argv = ["memory", "locate", str(compact), good[0], missing, good[1], str(garbage), "--json"]
    assert cli.main(argv) == 2
    out, err = capsys.readouterr()
    rows = [json.loads(line) for line in out.strip().splitlines()]
    assert [r["image"] for r in rows] == [good[0], missing, good[1], str(garbage)]
    assert [r["status"] for r in rows] == ["located", "error", "located", "error"]
    assert rows[0]["best"] == "0010.png" and rows[2]["best"] == "0033.png"
    assert "file not found" in rows[1]["error"] and "cannot read" in rows[3]["error"]
    assert err.strip().splitlines()[-1] == (
        f"vmserv memory locate: error: 2 of 4 queries could not be located: {missing}: image: "
        f"file not found: {missing}"
    )
    assert "Traceback" not in err
    assert cli.main(["memory", "locate", str(compact), good[0], missing]) == 2  # text output too
    out, _ = capsys.readouterr()
    assert out.startswith(f"{good[0]}: located, best 0010.png")
    assert f"{missing}: error: image: file not found: {missing}" in out
