"""Pairwise model selection on whole memories: the planar default scene keeps exactly the edges of
the homography-only verification; the room's pairs and the cost of the extra model.

Prints figures; asserts nothing about time.
Run: ``python benchmarks/bench_pair_models.py [--work DIR]``.

For each scene, its image base (``vmserv scene acquire``) is built twice, with the default
verification (homography or fundamental matrix by GRIC) and with the homography alone; the two
edge sets and their match counts are compared, and the edges' models counted. On the room, the
structure of the chain of its base views is reconstructed and timed.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vmserv.memory.build import build_memory
from vmserv.memory.features import Features
from vmserv.memory.matching import MatchSettings, match_descriptors, verify_matches
from vmserv.memory.path_structure import reconstruct_path_structure
from vmserv.memory.planning import chain_point_ids
from vmserv.memory.store import MemoryStore
from vmserv.memory.two_view_geometry import fit_fundamental


def homography_only(a: Features, b: Features, settings: MatchSettings | None = None, seed=0):
    s = settings or MatchSettings()
    put = match_descriptors(a.descriptors, b.descriptors, s.ratio, s.mutual)
    return verify_matches(a.points, b.points, put, s, seed, fundamental=False)


def compare(scene: str, work: Path) -> None:
    data = work / scene / "base"
    if not (data / "poses.json").exists():
        subprocess.run([sys.executable, "-m", "vmserv.cli", "scene", "acquire", scene,
                        "--out", str(data), "--quiet"], check=True)  # fmt: skip
    times = {}
    for kind, match in (("gric", None), ("homography", homography_only)):
        mem = work / scene / f"mem_{kind}"
        t = time.perf_counter()
        kw = {} if match is None else {"_match": match}
        build_memory(data, mem, pairs="all", **kw)
        times[kind] = time.perf_counter() - t
    gric_mem, h_mem = work / scene / "mem_gric", work / scene / "mem_homography"
    with MemoryStore(gric_mem) as a, MemoryStore(h_mem) as b:
        ea, eb = a.edges(12), b.edges(12)
        models = [a.pair_model(*e)[0] for e in ea]
        n_pairs = a.num_pairs()
    same = ea == eb
    changed = sum(1 for e in ea if e in eb and ea[e] != eb[e])
    ratio = times["gric"] / times["homography"]
    print(f"{scene}: {n_pairs} pairs; edges {len(ea)} (GRIC) vs {len(eb)} (homography only); "
          f"identical edge sets and counts: {same} ({changed} counts differ, "
          f"{len(set(ea) ^ set(eb))} edges differ); models: {models.count('homography')} "
          f"homography, {models.count('fundamental')} fundamental; build {times['gric']:.1f} s "
          f"vs {times['homography']:.1f} s ({ratio:.2f}x)")  # fmt: skip
    if scene == "room":
        with MemoryStore(work / scene / "mem_gric") as st:
            names = st.image_names()
            feats = [Features(*st.features(n)) for n in names]
        ms = MatchSettings()
        matches = []
        for fa, fb in zip(feats[:-1], feats[1:]):
            put = match_descriptors(fa.descriptors, fb.descriptors, ms.ratio, ms.mutual)
            fit = fit_fundamental(fa.points[put[:, 0]], fb.points[put[:, 1]], ms.threshold_px)
            matches.append(put[fit.inliers])
        points = [f.points for f in feats]
        ids = chain_point_ids([len(p) for p in points], matches)
        t = time.perf_counter()
        S = reconstruct_path_structure(points, ids, matches, st_camera(work / scene / "mem_gric"))
        dt = time.perf_counter() - t
        print(f"room: structure of the {len(names)} base views in a chain: {S.status}, "
              f"{len(S.point_ids)} points, {dt:.2f} s, reprojection rms "
              f"{max(S.reprojection_rms_px):.2f} px at worst")  # fmt: skip


def st_camera(mem: Path) -> dict:
    with MemoryStore(mem) as st:
        return dict(st.get_meta("camera"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--work", default=None)
    ap.add_argument("--scenes", nargs="+", default=["default", "room"])
    args = ap.parse_args()
    work = Path(args.work or tempfile.mkdtemp(prefix="vmserv-bench-models-"))
    for scene in args.scenes:
        compare(scene, work)


if __name__ == "__main__":
    main()
