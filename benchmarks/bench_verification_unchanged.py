"""Today's pair verification against that of an earlier commit, on every pair of the default
scene's base: with the default settings the two must agree bit for bit (matches, G, RMS);
with ``refine=True`` the figures say how much the memory would change. Prints figures.

Run: ``nice -n 10 python benchmarks/bench_verification_unchanged.py --against 06acc52``
(``06acc52``: the last commit before the homography estimation moved to its own module; the
module of that commit is read with ``git show``).
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from vmserv.memory import matching
from vmserv.memory.features import FeatureSettings, extract_features

ROOT = Path(__file__).resolve().parents[1]


def _same(a, b) -> bool:
    if a.num_putative != b.num_putative or not np.array_equal(a.pairs, b.pairs):
        return False
    if (a.G is None) != (b.G is None):
        return False
    if a.G is not None and not np.array_equal(a.G, b.G):
        return False
    return a.rms_error_px == b.rms_error_px or (
        np.isnan(a.rms_error_px) and np.isnan(b.rms_error_px)
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--against", default="06acc52", help="the earlier commit")
    ap.add_argument("--work", default=None, help="folder of the base (acquired if missing)")
    args = ap.parse_args()
    work = Path(args.work or tempfile.mkdtemp(prefix="vmserv-bench-verification-"))
    data = work / "base"
    if not (data / "poses.json").exists():
        subprocess.run([sys.executable, "-m", "vmserv.cli", "scene", "acquire", "default",
                        "--out", str(data), "--quiet"], check=True)  # fmt: skip
    source = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{args.against}:python/vmserv/memory/matching.py"],
        check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    old_file = work / "earlier_matching.py"
    old_file.write_text(source)
    spec = importlib.util.spec_from_file_location("earlier_matching", old_file)
    old = importlib.util.module_from_spec(spec)
    sys.modules["earlier_matching"] = old
    spec.loader.exec_module(old)

    files = sorted((data / "images").iterdir())
    names = [f.name for f in files]
    feats = [
        extract_features(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE), FeatureSettings()) for f in files
    ]
    differ = edges_old = edges_refined = both = counts_changed = 0
    n = 0
    for i in range(len(files)):
        for j in range(i + 1, len(files)):
            seed = matching.pair_seed(names[i], names[j], 0)
            a = old.match_features(feats[i], feats[j], old.MatchSettings(), seed)
            b = matching.match_features(feats[i], feats[j], matching.MatchSettings(), seed)
            r = matching.match_features(
                feats[i], feats[j], matching.MatchSettings(refine=True), seed
            )
            n += 1
            differ += not _same(a, b)
            edges_old += a.is_edge(12)
            edges_refined += r.is_edge(12)
            if a.is_edge(12) and r.is_edge(12):
                both += 1
                counts_changed += a.num_matches != r.num_matches
    print(f"{n} pairs of the default scene's base ({len(files)} images), Harris + SIFT:")
    print(f"  default settings, today against {args.against}: {differ} pairs differ; "
          f"{edges_old} edges")  # fmt: skip
    print(f"  refine=True: {edges_refined} edges ({both} shared with the default's), the "
          f"verified-match count of {counts_changed} of them changed")  # fmt: skip


if __name__ == "__main__":
    main()
