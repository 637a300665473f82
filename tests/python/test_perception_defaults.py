"""What a user gets by default: a new memory's scale-invariant points (a resumed one keeps its
own), and locating by one rule at every size (a fundamental matrix fitted only beside the images
whose edges are not planar); on the small shared memory of the default scene, against its own
unmodified locating and the simulator's poses."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from memory_fixtures import FAST
from planar_views import default_scene, down_pose

from vmserv.memory import visual_memory as vm
from vmserv.memory.build import DEFAULT_FEATURE_SETTINGS, build_memory
from vmserv.memory.store import MemoryStore
from vmserv.memory.visual_memory import VisualMemory


@pytest.fixture
def spied(monkeypatch):
    """Every verification locate runs: (putative matches, fundamental fitted?, base points)."""
    calls = []
    real = vm.verify_matches

    def spy(pa, pb, pairs, settings, seed=0, *, fundamental=True, camera=None):
        calls.append((len(pairs), fundamental, pb))
        return real(pa, pb, pairs, settings, seed, fundamental=fundamental, camera=camera)

    monkeypatch.setattr(vm, "verify_matches", spy)
    return calls


def test_locate_fits_a_fundamental_matrix_only_beside_a_non_planar_edge(
    small_memory, tmp_path, spied
):
    """A planar memory verifies every candidate by a homography alone; marked with one
    fundamental edge, it fits F for the candidates of that edge only, and locates the same."""
    query = default_scene().render(down_pose(-0.3, 0.0, 0.8, 0.4))
    with VisualMemory.open(small_memory) as mem:
        assert mem.planar and mem.fundamental_images == set()
        before = mem.locate(query)
    assert before.located and spied and not any(f for _, f, _ in spied)
    other = shutil.copytree(small_memory, tmp_path / "mem")
    with MemoryStore(other, create=True) as s, s.transaction() as c:
        c.execute("UPDATE pairs SET model = 'fundamental' WHERE rowid = (SELECT MIN(rowid) "
                  "FROM pairs WHERE G IS NOT NULL AND num_matches >= 12)")  # fmt: skip
    spied.clear()
    with VisualMemory.open(other) as mem:
        marked = mem.fundamental_images
        assert len(marked) == 2 and not mem.planar
        after = mem.locate(query)
        points = {n: mem.features(n).points for n in mem.store.image_names()}
    assert after.best() == before.best()
    assert any(f for _, f, _ in spied)
    for _, fitted, pb in spied:  # each candidate's flag is its image's mark
        (name,) = [n for n, p in points.items() if p.shape == pb.shape and np.all(p == pb)]
        assert fitted == (name in marked), name


def test_a_new_memory_has_scale_invariant_points_and_a_resumed_one_keeps_its_own(
    small_base, tmp_path
):
    """No settings given: a new store gets DoG/SIFT points; a store built with Harris points
    resumes with them (no error, nothing recomputed)."""
    new = tmp_path / "new"
    build_memory(small_base, new)
    with MemoryStore(new) as s:
        assert s.get_meta("feature_settings") == DEFAULT_FEATURE_SETTINGS.to_dict()
        assert s.get_meta("feature_settings")["detector"] == "dog"
    old = tmp_path / "old"
    build_memory(small_base, old, feature_settings=FAST)
    with MemoryStore(old) as s:
        before = {n: s.features(n)[0].copy() for n in s.image_names()}
    rep = build_memory(small_base, old)
    assert rep.new_images == 0
    with MemoryStore(old) as s:
        assert s.get_meta("feature_settings") == FAST.to_dict()
        for n, p in before.items():
            np.testing.assert_array_equal(s.features(n)[0], p)
