"""Perception beyond the base's viewpoint: retrieval against altitude and tilt, homography
accuracy on real photographs, build and locate time. Prints figures; asserts only that the
``locate`` section's top-1 does not drop.

Run (about 30 minutes on a shared 2-core machine; ``--sections`` picks some):
``nice -n 10 python benchmarks/bench_perception.py --json docs/perception/bench_perception.json
--plot docs/perception/retrieval_altitude_tilt.png``

1. **Retrieval** on the default scene (``vmserv scene acquire default``: 77 views at 0.8 m):
   a memory with today's features (Harris + SIFT) and one with DoG/SIFT points
   (``--detector dog``). Queries: random views over the textured area (coverage >= 0.5), yaw in
   [-pi, pi], at 0.5x to 2x the base's altitude (no tilt), or at the base's altitude tilted by
   0 to 30 degrees about a random horizontal axis. A top-1 counts when it really overlaps the
   query, judged from the simulator's poses only: the ground footprints of the two views share
   at least half of the smaller one (max of the two overlap fractions >= 0.5).
2. **Build and locate time** of the two kinds, interleaved on the same 40 base images (CPU
   time of the process; the minimum of two builds each; locate: each query in both memories in
   turn, medians), and their ratio.
3. **Homographies of real photographs**: graf1 -> graf3 of OpenCV's sample data (Debian's
   opencv-doc, with its ground-truth homography H1to3p.xml), and synthetic perspective views of
   real photographs (graf1 and three photographs of the default scene, warped by known random
   homographies, noise sigma 2 grey levels). Mean corner transfer error (the four corners of
   image a mapped into b, estimated against true), verified matches, time; over 5 seeds.
   Baseline: OpenCV's SIFT + RANSAC (all SIFT points, ratio 0.75, findHomography RANSAC 3 px).
4. **Estimators** on synthetic matches with a known truth (``estimators``), and on the real pair
   over 30 seeds (``seeds``): how often each lands near the truth.
5. **Locate time on the generated planar floor** (``locate``; 1 681 or 10 201 views, built with
   the defaults unless ``--detector``): today's rule against the query described from the image
   doubled and against F beside H for every candidate, the rules in turn on each query; asserts
   that today's top-1 is no lower than the full-pyramid query's; ``locate_scales``: the same
   floor's views at 0.5x, 2x and 30 degrees located from the query's octave 1, 0 and -1.
6. **The half-the-best rule below the scale** (``share``): the default scene's memory, queries
   at 0.5x, 1x, 2x and 30 degrees, every candidate verified against the rule.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "python"))
import planar_views as pv  # noqa: E402

from vmserv.geometry.poses import look_down_pose, pose_from_vector  # noqa: E402
from vmserv.memory.build import build_memory  # noqa: E402
from vmserv.memory.features import FeatureSettings, extract_features  # noqa: E402
from vmserv.memory.matching import MatchSettings, match_descriptors, verify_matches  # noqa: E402
from vmserv.memory.visual_memory import VisualMemory  # noqa: E402
from vmserv.sim.scene import Scene  # noqa: E402

OPENCV_DATA = Path("/usr/share/doc/opencv-doc/examples/data")
BASE_HEIGHT = 0.8
ALTITUDE_RATIOS = (0.5, 0.6, 0.75, 1.0, 1.33, 1.6, 2.0)
TILTS_DEG = (0.0, 10.0, 20.0, 30.0)
KINDS = {
    "harris": FeatureSettings(),  # the previous default (the paper's)
    "dog": FeatureSettings(detector="dog"),  # today's default for a new memory
}


def footprint_overlap(wMq: np.ndarray, wMb: np.ndarray) -> float:
    """Shared ground footprint over the smaller footprint (simulator truth)."""
    return max(pv.overlap(None, wMq, wMb), pv.overlap(None, wMb, wMq))


def random_queries(scene: Scene, rng, n: int, height: float, tilt_deg: float) -> list:
    x0, y0, x1, y1 = scene.bounds()
    out = []
    while len(out) < n:
        phi = rng.uniform(0, 2 * np.pi)
        t = np.radians(tilt_deg)
        wMq = look_down_pose(
            rng.uniform(x0, x1),
            rng.uniform(y0, y1),
            height,
            rng.uniform(-np.pi, np.pi),
            (t * np.cos(phi), t * np.sin(phi)),
        )
        if scene.coverage(wMq) >= 0.5:
            out.append(wMq)
    return out


def retrieval(work: Path, n_queries: int) -> dict:
    data = work / "base"
    if not (data / "poses.json").exists():
        subprocess.run([sys.executable, "-m", "vmserv.cli", "scene", "acquire", "default",
                        "--out", str(data), "--quiet"], check=True)  # fmt: skip
    poses = {
        n: pose_from_vector(v) for n, v in json.loads((data / "poses.json").read_text()).items()
    }
    names = sorted(poses)
    scene = Scene.default()
    rng = np.random.default_rng(13)
    conditions = [("altitude", r, random_queries(scene, rng, n_queries, r * BASE_HEIGHT, 0.0))
                  for r in ALTITUDE_RATIOS]  # fmt: skip
    conditions += [("tilt", t, random_queries(scene, rng, n_queries, BASE_HEIGHT, t))
                   for t in TILTS_DEG]  # fmt: skip
    images = {(c, v): [scene.render(q) for q in qs] for c, v, qs in conditions}
    result: dict = {"queries_per_condition": n_queries, "kinds": {}}
    for kind, fs in KINDS.items():
        mem_dir = work / f"mem_{kind}"
        t = time.perf_counter()
        rep = build_memory(data, mem_dir, feature_settings=fs)
        build_s = time.perf_counter() - t
        t = time.perf_counter()
        for name in names[:20]:
            extract_features(cv2.imread(str(data / "images" / name), cv2.IMREAD_GRAYSCALE), fs)
        feat_ms = (time.perf_counter() - t) / 20 * 1e3
        rows = []
        locate_times = []
        with VisualMemory.open(mem_dir) as mem:
            for c, v, qs in conditions:
                hits = located = 0
                for wMq, img in zip(qs, images[(c, v)]):
                    t = time.perf_counter()
                    loc = mem.locate(img)
                    locate_times.append(time.perf_counter() - t)
                    located += loc.located
                    if loc.located:
                        hits += footprint_overlap(wMq, poses[loc.best()]) >= 0.5
                rows.append({"condition": c, "value": v, "located": located / len(qs),
                             "top1": hits / len(qs)})  # fmt: skip
                print(f"  {kind:6s} {c:8s} {v:5.2f}: located {100 * located / len(qs):5.1f}%, "
                      f"top-1 overlapping {100 * hits / len(qs):5.1f}%", flush=True)  # fmt: skip
        result["kinds"][kind] = {
            "rows": rows,
            "images": rep.num_images,
            "pairs": rep.candidate_pairs,
            "edges": rep.num_edges,
            "build_s": build_s,
            "build_ms_per_image": build_s / rep.num_images * 1e3,
            "features_ms_per_image": feat_ms,
            "locate_ms_median": float(np.median(locate_times) * 1e3),
        }
    return result


def timing(work: Path, n_images: int, repeats: int, n_queries: int) -> dict:
    """Build and locate time of the two kinds, interleaved (harris, dog, harris, dog, ...) on
    the same images. CPU time of this process (``time.process_time``, all its threads) is the
    figure compared: on a machine shared with other jobs the wall time of one run varies by 2x
    from minute to minute, its CPU time by a few percent. Builds: the minimum of the repeats;
    locate: each query located in both memories in turn, medians."""
    import shutil

    data = work / "base"
    sub = work / f"timing_base_{n_images}"
    if not sub.exists():
        (sub / "images").mkdir(parents=True)
        shutil.copy(data / "camera.json", sub / "camera.json")
        for name in sorted(p.name for p in (data / "images").iterdir())[:n_images]:
            shutil.copy(data / "images" / name, sub / "images" / name)
    builds: dict = {k: [] for k in KINDS}
    walls: dict = {k: [] for k in KINDS}
    for r in range(repeats):
        for kind, fs in KINDS.items():
            out = work / f"timing_mem_{kind}_{r}"
            shutil.rmtree(out, ignore_errors=True)
            t, w = time.process_time(), time.perf_counter()
            rep = build_memory(sub, out, feature_settings=fs)
            builds[kind].append(time.process_time() - t)
            walls[kind].append(time.perf_counter() - w)
    scene = Scene.default()
    poses = random_queries(scene, np.random.default_rng(17), n_queries, BASE_HEIGHT, 0.0)
    queries = [scene.render(q) for q in poses]
    mems = {k: VisualMemory.open(work / f"timing_mem_{k}_0") for k in KINDS}
    locate: dict = {k: [] for k in KINDS}
    try:
        for mem in mems.values():
            mem.index  # noqa: B018 - the index is built on first use, outside the timing
        for img in queries:
            for kind, mem in mems.items():
                t = time.process_time()
                mem.locate(img)
                locate[kind].append(time.process_time() - t)
    finally:
        for mem in mems.values():
            mem.close()
    out: dict = {"images": n_images, "pairs": rep.candidate_pairs, "clock": "process CPU time",
                 "kinds": {}}  # fmt: skip
    for kind in KINDS:
        out["kinds"][kind] = {
            "build_cpu_s_min": min(builds[kind]),
            "build_wall_s_min": min(walls[kind]),
            "build_cpu_ms_per_image": min(builds[kind]) / n_images * 1e3,
            "locate_cpu_ms_median": float(np.median(locate[kind]) * 1e3),
        }
    k = out["kinds"]
    out["build_ratio"] = k["dog"]["build_cpu_s_min"] / k["harris"]["build_cpu_s_min"]
    out["locate_ratio"] = k["dog"]["locate_cpu_ms_median"] / k["harris"]["locate_cpu_ms_median"]
    for kind, v in k.items():
        print(f"  {kind:6s}: build {v['build_cpu_s_min']:.1f} s CPU ({v['build_wall_s_min']:.1f} s "
              f"wall) for {n_images} images and {rep.candidate_pairs} pairs "
              f"({v['build_cpu_ms_per_image']:.0f} ms an image), locate "
              f"{v['locate_cpu_ms_median']:.0f} ms CPU (median of {n_queries})")  # fmt: skip
    print(
        f"  dog / harris (CPU): build {out['build_ratio']:.2f}x, locate {out['locate_ratio']:.2f}x"
    )
    return out


# --------------------------------------------------------------------------- real photographs


def _transform(H: np.ndarray, p: np.ndarray) -> np.ndarray:
    q = np.c_[p, np.ones(len(p))] @ H.T
    return q[:, :2] / q[:, 2:]


def corner_error(aGb: np.ndarray | None, bHa_true: np.ndarray, shape_a) -> float:
    """Mean distance in b between a's four corners mapped by inv(aGb) and by the truth."""
    if aGb is None:
        return float("nan")
    h, w = shape_a
    c = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)
    return float(
        np.mean(np.linalg.norm(_transform(np.linalg.inv(aGb), c) - _transform(bHa_true, c), axis=1))
    )


def real_pairs(rng) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """(name, image a, image b, bHa with p_b ~ bHa p_a)."""
    pairs = []
    graf1 = cv2.imread(str(OPENCV_DATA / "graf1.png"), cv2.IMREAD_GRAYSCALE)
    if graf1 is not None:
        graf3 = cv2.imread(str(OPENCV_DATA / "graf3.png"), cv2.IMREAD_GRAYSCALE)
        fs = cv2.FileStorage(str(OPENCV_DATA / "H1to3p.xml"), cv2.FILE_STORAGE_READ)
        pairs.append(("graf1->graf3 (real)", graf1, graf3, fs.getNode("H13").mat()))
        fs.release()
    else:
        print(f"  (graf pair skipped: {OPENCV_DATA} absent; apt-get install opencv-doc)")
    photos = ROOT / "python" / "vmserv" / "data" / "scenes" / "default" / "photos"
    sources = ([("graf1", graf1)] if graf1 is not None else []) + [
        (n, cv2.imread(str(photos / f"{n}.png"), cv2.IMREAD_GRAYSCALE))
        for n in ("astronaut", "brick", "coins")
    ]
    for name, img in sources:
        h, w = img.shape
        c = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float32)
        # A perspective view: corners moved by up to 22% of the size, then a scale of 0.7-1.3.
        d = rng.uniform(-0.22, 0.22, (4, 2)) * [w, h]
        s = rng.uniform(0.7, 1.3)
        H = np.diag([s, s, 1.0]) @ cv2.getPerspectiveTransform(c, (c + d).astype(np.float32))
        out_w, out_h = int(w * s), int(h * s)
        b = cv2.warpPerspective(img, H, (out_w, out_h), flags=cv2.INTER_LINEAR, borderValue=128)
        b = np.clip(b + rng.normal(0, 2.0, b.shape), 0, 255).astype(np.uint8)
        pairs.append((f"{name} warped (synthetic)", img, b, H))
    return pairs


def opencv_baseline(a, b, seed):
    cv2.setRNGSeed(seed)
    sift = cv2.SIFT_create()
    t = time.perf_counter()
    ka, da = sift.detectAndCompute(a, None)
    kb, db = sift.detectAndCompute(b, None)
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2)
    good = [m[0] for m in knn if len(m) == 2 and m[0].distance < 0.75 * m[1].distance]
    pa = np.float32([ka[g.queryIdx].pt for g in good])
    pb = np.float32([kb[g.trainIdx].pt for g in good])
    H, mask = cv2.findHomography(pb, pa, cv2.RANSAC, 3.0)  # aGb
    return H, int(mask.sum()) if mask is not None else 0, time.perf_counter() - t


def pair_methods() -> dict:
    dog = FeatureSettings(detector="dog", max_points=4000)
    return {
        "memory today: Harris 500 + SIFT, MSAC": (FeatureSettings(), MatchSettings()),
        "Harris 2000 + SIFT, MSAC refined": (
            FeatureSettings(max_points=2000),
            MatchSettings(refine=True),
        ),
        "DoG 4000, MSAC": (dog, MatchSettings()),
        "DoG 4000, MSAC refined": (dog, MatchSettings(refine=True)),
        "DoG 4000, MAGSAC++": (dog, MatchSettings(estimator="magsac")),
        "DoG 4000, MAGSAC++ refined": (dog, MatchSettings(estimator="magsac", refine=True)),
        "DoG 500, MSAC refined": (FeatureSettings(detector="dog"), MatchSettings(refine=True)),
    }


def _cv_features(det, binary: bool):
    def f(img):
        k, d = det.detectAndCompute(img, None)
        p = np.array([kk.pt for kk in k], np.float64).reshape(-1, 2)
        d = np.unpackbits(d, axis=1).astype(np.float32) if binary else d.astype(np.float32)
        return p, d

    return f


def homographies(seeds: int) -> dict:
    rng = np.random.default_rng(5)
    pairs = real_pairs(rng)
    out: dict = {"pairs": [p[0] for p in pairs], "methods": {}}
    methods = pair_methods()
    others = {
        "AKAZE, MSAC refined": _cv_features(cv2.AKAZE_create(), True),
        "ORB 4000, MSAC refined": _cv_features(cv2.ORB_create(nfeatures=4000), True),
    }
    for pname, a, b, bHa in pairs:
        print(f"  {pname}: {a.shape[1]}x{a.shape[0]} -> {b.shape[1]}x{b.shape[0]}", flush=True)
        res = {}
        errs, inl, tm = [], [], []
        for seed in range(seeds):
            H, n, dt = opencv_baseline(a, b, seed)
            errs.append(corner_error(H, bHa, a.shape))
            inl.append(n)
            tm.append(dt)
        res["OpenCV SIFT + RANSAC (baseline)"] = (errs, inl, tm)
        feats = {}
        for mname, (fs, ms) in methods.items():
            key = repr(fs)
            if key not in feats:  # each method is charged its features' time, computed once
                t = time.perf_counter()
                feats[key] = (extract_features(a, fs), extract_features(b, fs))
                feats[key] += (time.perf_counter() - t,)
            fa, fb, t_extract = feats[key]
            t = time.perf_counter()
            putative = match_descriptors(fa.descriptors, fb.descriptors, ms.ratio, ms.mutual)
            t_feat = time.perf_counter() - t + t_extract
            errs, inl, tm = [], [], []
            for seed in range(seeds):
                t = time.perf_counter()
                pm = verify_matches(fa.points, fb.points, putative, ms, seed)
                tm.append(time.perf_counter() - t + t_feat)
                errs.append(corner_error(pm.G, bHa, a.shape))
                inl.append(pm.num_matches)
            res[mname] = (errs, inl, tm)
        for mname, f in others.items():
            t = time.perf_counter()
            (pa, da), (pb, db) = f(a), f(b)
            putative = match_descriptors(da, db, 0.8, True)
            t_feat = time.perf_counter() - t
            errs, inl, tm = [], [], []
            for seed in range(seeds):
                t = time.perf_counter()
                pm = verify_matches(pa, pb, putative, MatchSettings(refine=True), seed)
                tm.append(time.perf_counter() - t + t_feat)
                errs.append(corner_error(pm.G, bHa, a.shape))
                inl.append(pm.num_matches)
            res[mname] = (errs, inl, tm)
        for mname, (errs, inl, tm) in res.items():
            e = np.array(errs)
            row = out["methods"].setdefault(mname, {})
            row[pname] = {
                "corner_error_px_mean": float(np.nanmean(e)) if np.any(np.isfinite(e)) else None,
                "corner_error_px_max": float(np.nanmax(e)) if np.any(np.isfinite(e)) else None,
                "failures": int(np.sum(~np.isfinite(e))),
                "inliers_median": float(np.median(inl)),
                "time_ms_median": float(np.median(tm) * 1e3),
            }
            mean = row[pname]["corner_error_px_mean"] or float("nan")
            worst = row[pname]["corner_error_px_max"] or float("nan")
            print(f"    {mname:40s} corner {mean:7.2f} px (max {worst:6.2f}, "
                  f"{row[pname]['failures']} failed) | {np.median(inl):5.0f} inliers | "
                  f"{np.median(tm) * 1e3:6.0f} ms", flush=True)  # fmt: skip
    return out


def estimator_time(seeds: int) -> dict:
    """Verification alone (no features): the two estimators, plain and refined, on matched
    points with known truth: 400 matches of a random plane homography, 0.5 px noise, 40%
    outliers."""
    rng = np.random.default_rng(3)
    out = {}
    for est in ("msac", "magsac"):
        for refine in (False, True):
            errs, times, inl = [], [], []
            for seed in range(seeds * 4):
                pb = rng.uniform(0, [640, 480], (400, 2))
                c = np.array([[0, 0], [640, 0], [640, 480], [0, 480]], np.float32)
                G = cv2.getPerspectiveTransform(
                    c, (c + rng.uniform(-90, 90, (4, 2))).astype(np.float32)
                )
                pa = _transform(G, pb) + rng.normal(0, 0.5, (400, 2))
                bad = rng.random(400) < 0.4
                pa[bad] = rng.uniform(0, [640, 480], (bad.sum(), 2))
                idx = np.arange(400)
                ms = MatchSettings(estimator=est, refine=refine)
                t = time.perf_counter()
                pm = verify_matches(pa, pb, np.c_[idx, idx], ms, seed)
                times.append(time.perf_counter() - t)
                errs.append(corner_error(pm.G, np.linalg.inv(G), (480, 640)))
                found = np.zeros(400, bool)
                found[pm.pairs[:, 0]] = True
                inl.append((np.sum(found & ~bad), np.sum(found & bad)))
            name = f"{est}{' refined' if refine else ''}"
            out[name] = {
                "corner_error_px_mean": float(np.nanmean(errs)),
                "true_inliers_kept_median": float(np.median([i[0] for i in inl])),
                "outliers_kept_median": float(np.median([i[1] for i in inl])),
                "time_ms_median": float(np.median(times) * 1e3),
            }
            print(f"  {name:16s} corner {out[name]['corner_error_px_mean']:.3f} px | "
                  f"true inliers kept {out[name]['true_inliers_kept_median']:.0f} of ~240, "
                  f"outliers kept {out[name]['outliers_kept_median']:.0f} | "
                  f"{out[name]['time_ms_median']:.2f} ms", flush=True)  # fmt: skip
    return out


def real_pair_seeds(seeds: int) -> dict:
    """graf1 -> graf3 (DoG, 4000 points) over many seeds: how often each estimator, plain and
    refined, lands near the truth; MAGSAC++ alone at several thresholds; the MSAC cost of the
    refined models that land near the truth and of those that do not."""
    from vmserv.memory.homography_estimation import HomographySettings, _msac_cost
    from vmserv.memory.homography_estimation import estimate_homography as estimate

    a = cv2.imread(str(OPENCV_DATA / "graf1.png"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(str(OPENCV_DATA / "graf3.png"), cv2.IMREAD_GRAYSCALE)
    if a is None:
        print(f"  skipped: {OPENCV_DATA} absent (apt-get install opencv-doc)")
        return {}
    fs = cv2.FileStorage(str(OPENCV_DATA / "H1to3p.xml"), cv2.FILE_STORAGE_READ)
    bHa = fs.getNode("H13").mat()
    feats = FeatureSettings(detector="dog", max_points=4000)
    fa, fb = extract_features(a, feats), extract_features(b, feats)
    putative = match_descriptors(fa.descriptors, fb.descriptors, 0.8, True)
    pa, pb = fa.points[putative[:, 0]], fb.points[putative[:, 1]]
    out: dict = {"seeds": seeds, "putative": len(putative), "runs": {}}
    costs: dict = {"near": [], "off": []}

    def record(name, fits):
        e = np.array([corner_error(f.G if f is not None else None, bHa, a.shape) for f in fits])
        out["runs"][name] = {"near_truth": int(np.sum(e <= 2.0)), "off": int(np.sum(e > 2.0)),
                             "failed": int(np.sum(~np.isfinite(e))),
                             "corner_error_px_mean": float(np.nanmean(e))}  # fmt: skip
        r = out["runs"][name]
        print(f"  {name:34s} within 2 px of the truth {r['near_truth']:3d}, further "
              f"{r['off']:3d}, failed {r['failed']:3d} of {seeds}; mean corner error "
              f"{r['corner_error_px_mean']:.2f} px", flush=True)  # fmt: skip

    for est in ("msac", "magsac"):
        for refine in (False, True):
            s = HomographySettings(estimator=est, refine=refine)
            fits = [estimate(pa, pb, s, seed) for seed in range(seeds)]
            record(f"{est}{' refined' if refine else ''}", fits)
            if not refine:
                for f in fits:
                    if f is not None:
                        c = _msac_cost(f.G, pb, pa, 2.5)
                        near = corner_error(f.G, bHa, a.shape) <= 2.0
                        costs["near" if near else "off"].append(c)
    for k in (1.5, 2.0, 3.0):
        s = HomographySettings(estimator="magsac", threshold_px=2.5 * k)
        record(
            f"magsac, threshold {2.5 * k:g} px",
            [estimate(pa, pb, s, seed) for seed in range(seeds)],
        )
    out["msac_cost_near_truth_median"] = float(np.median(costs["near"])) if costs["near"] else None
    out["msac_cost_off_median"] = float(np.median(costs["off"])) if costs["off"] else None
    near, off = out["msac_cost_near_truth_median"], out["msac_cost_off_median"]
    print(f"  MSAC cost (t = 2.5 px) of the plain models: near the truth {near}, off {off}")
    return out


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    labels = {"harris": "Harris + SIFT (today's default)", "dog": "DoG/SIFT (--detector dog)"}
    for kind, r in result["kinds"].items():
        for ax, cond in zip(axes, ("altitude", "tilt")):
            rows = [x for x in r["rows"] if x["condition"] == cond]
            ax.plot([x["value"] for x in rows], [100 * x["top1"] for x in rows], "o-",
                    label=labels.get(kind, kind))  # fmt: skip
    axes[0].set_xscale("log", base=2)
    axes[0].set_xticks(ALTITUDE_RATIOS, [f"{r:g}x" for r in ALTITUDE_RATIOS])
    axes[0].set_xlabel("query altitude / base altitude (0.8 m)")
    axes[1].set_xlabel("camera tilt (degrees), at the base's altitude")
    axes[0].set_ylabel("top-1 overlapping the query (%)")
    for ax in axes:
        ax.axhline(95, color="grey", lw=0.8, ls="--")
        ax.set_ylim(0, 102)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower center")
    n = result["queries_per_condition"]
    fig.suptitle(f"Retrieval on the default scene ({n} random queries a point)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


# --- model selection: fundamental-matrix edges by scene -------------------------------------


def _previous_selection(commit: str):
    """``select_model`` of the code at ``commit`` (read with ``git show``): the selection before
    its degeneracy checks, to count its fundamental edges beside today's."""
    import types

    src = subprocess.run(["git", "-C", str(ROOT), "show",
                          f"{commit}:python/vmserv/memory/two_view_geometry.py"],
                         check=True, capture_output=True, text=True).stdout  # fmt: skip
    mod = types.ModuleType("previous_two_view_geometry")
    sys.modules[mod.__name__] = mod
    exec(compile(src, "previous_two_view_geometry.py", "exec"), mod.__dict__)

    def select(pa, pb, G, h_inliers, fit, threshold_px, K=None):
        choice = mod.select_model(pa, pb, G, h_inliers, fit, threshold_px)
        choice.fundamental_inliers = fit.inliers  # all of them, as that code kept
        return choice

    return select


class _MatchingWith:
    """Runs a build's tasks in order, its pair tasks matching with ``match``."""

    def __init__(self, match):
        self.match = match

    def map_unordered(self, fn, items):
        from vmserv.memory.build import match_pairs_task

        for item in items:
            yield fn(*item, match=self.match) if fn is match_pairs_task else fn(*item)


def pair_models(work: Path, scenes: list[str], against: str) -> dict:
    """Each scene's base built with today's defaults (all pairs up to 150 images, else the
    shortlist); every candidate pair is verified with today's selection and with the one of
    ``against``; the edges that chose a fundamental matrix counted for both."""
    from vmserv.memory import matching as m
    from vmserv.memory.store import MemoryStore

    previous = _previous_selection(against)
    today = m.select_model
    counts = {"previous": [0, 0]}

    def both(a, b, settings=None, seed=0, camera=None, **kw):
        pm = m.match_features(a, b, settings, seed, camera=camera, **kw)
        m.select_model = previous
        try:
            old = m.match_features(a, b, settings, seed, **kw)
        finally:
            m.select_model = today
        edge = old.is_edge((settings or m.MatchSettings()).min_matches)
        counts["previous"][0] += edge
        counts["previous"][1] += edge and old.model == "fundamental"
        return pm

    out = {}
    for scene in scenes:
        data = work / f"models_{scene}" / "base"
        if not (data / "poses.json").exists():
            subprocess.run([sys.executable, "-m", "vmserv.cli", "scene", "acquire", scene,
                            "--out", str(data), "--quiet"], check=True)  # fmt: skip
        mem = work / f"models_{scene}" / "memory"
        counts["previous"] = [0, 0]
        build_memory(data, mem, runner=_MatchingWith(both))
        with MemoryStore(mem) as st:
            edges = st.edges(12)
            n_f = st.num_fundamental_edges(12)
        prev_edges, prev_f = counts["previous"]
        out[scene] = {"edges": len(edges), "fundamental": n_f, "previous_edges": prev_edges,
                      "previous_fundamental": prev_f}  # fmt: skip
        print(
            f"  {scene}: {n_f} of {len(edges)} edges fundamental (previous selection: "
            f"{prev_f} of {prev_edges})",
            flush=True,
        )
    return out


# --- locate time on a planar floor by memory size --------------------------------------------


#: The rules of the ``locate`` section: today's; the query described from the pyramid's octave 0
#: (``SCALE_QUERY_FIRST_OCTAVE = 0``); from the image doubled, as before the octave-0
#: description (``-1``); and the rule before that for a memory with one fundamental edge
#: anywhere (F beside H for every candidate, the query from the image doubled).
LOCATE_RULES = ("today", "octave_0", "full_pyramid", "f_everywhere")
_RULE_OCTAVE = {"octave_0": 0, "full_pyramid": -1, "f_everywhere": -1}


def locate_floor(work: Path, side_m: float, n_queries: int, detector: str | None) -> dict:
    """The generated floor (``vmserv.sim.large_floor``) of side ``side_m`` acquired and built
    with the defaults (or ``detector``); held-out queries at the base's altitude, random
    positions and yaws; locate time (wall and process CPU, medians) with each rule of
    :data:`LOCATE_RULES`, the rules in turn on each query (the order rotating, so that the
    machine's load falls on all alike), and top-1 (footprint overlap >= 0.5, simulator truth).
    Asserts that today's rule locates as many queries right as the full-pyramid query did."""
    from vmserv.memory import visual_memory as vm
    from vmserv.sim.acquisition import acquire, load_poses
    from vmserv.sim.large_floor import large_floor_acquisition, large_floor_scene

    scene = large_floor_scene(side_m)
    data = work / f"floor{side_m:g}" / "base"
    if not (data / "poses.json").exists():
        acquire(scene, data, large_floor_acquisition(), overwrite=True, progress=False)
    mem_dir = work / f"floor{side_m:g}" / f"memory_{detector or 'default'}"
    fs = None if detector is None else FeatureSettings(detector=detector)
    t = time.perf_counter()
    build_memory(data, mem_dir, feature_settings=fs)
    build_s = time.perf_counter() - t
    poses = load_poses(data / "poses.json")
    rng = np.random.default_rng(5)
    queries = random_queries(scene, rng, n_queries, BASE_HEIGHT, 0.0)
    images = [scene.render(q) for q in queries]
    res = {"side_m": side_m, "build_s": build_s, "rules": {}}
    first_octave = vm.SCALE_QUERY_FIRST_OCTAVE
    with VisualMemory.open(mem_dir) as mem:
        res["images"] = len(mem.store.image_names())
        res["fundamental_edges"] = mem.store.num_fundamental_edges(12)
        res["edges"] = len(mem.store.edges(12))
        res["detector"] = mem.feature_settings.detector.kind
        res["locates_at_scale"] = mem.locates_at_scale
        mem.locate(images[0])  # warm the index and the caches
        fundamental = mem.fundamental_images
        everything = set(mem.store.image_names())
        runs = {r: {"wall": [], "cpu": [], "best": [], "verified": [], "hits": 0}
                for r in LOCATE_RULES}  # fmt: skip
        try:
            for i, (wMq, img) in enumerate(zip(queries, images)):
                turn = i % len(LOCATE_RULES)
                order = LOCATE_RULES[turn:] + LOCATE_RULES[:turn]
                for rule in order:
                    vm.SCALE_QUERY_FIRST_OCTAVE = _RULE_OCTAVE.get(rule, first_octave)
                    mem._fundamental_images = everything if rule == "f_everywhere" else fundamental
                    t, c = time.perf_counter(), time.process_time()
                    loc = mem.locate(img)
                    r = runs[rule]
                    r["wall"].append(time.perf_counter() - t)
                    r["cpu"].append(time.process_time() - c)
                    r["verified"].append(len(loc.verified))
                    best = loc.best() if loc.located else None
                    r["best"].append(best)
                    r["hits"] += best is not None and footprint_overlap(wMq, poses[best]) >= 0.5
        finally:
            vm.SCALE_QUERY_FIRST_OCTAVE = first_octave
            mem._fundamental_images = fundamental
    for rule, r in runs.items():
        out = res["rules"][rule] = {
            "wall_ms": float(np.median(r["wall"]) * 1e3),
            "cpu_ms": float(np.median(r["cpu"]) * 1e3),
            "verified_median": float(np.median(r["verified"])),
            "top1": r["hits"] / len(queries),
            "best": r["best"],
        }
        print(f"  floor {side_m} m, {res['images']} images ({res['detector']}, "
              f"{res['fundamental_edges']} F edges of {res['edges']}), rule {rule}: locate "
              f"median {out['wall_ms']:.0f} ms wall, {out['cpu_ms']:.0f} ms CPU, "
              f"{out['verified_median']:.0f} verified, top-1 {100 * out['top1']:.0f}%")  # fmt: skip
    same = sum(a == b for a, b in zip(runs["today"]["best"], runs["full_pyramid"]["best"]))
    res["same_best_as_full_pyramid"] = same
    print(f"  today's best image is the full-pyramid query's for {same} of {len(queries)} queries")
    assert runs["today"]["hits"] >= runs["full_pyramid"]["hits"], "top-1 dropped"
    return res


def locate_floor_scales(work: Path, side_m: float, n_queries: int) -> dict:
    """The default-built floor of :func:`locate_floor` (built there first): views at 0.5x and 2x
    the base's altitude and at 30 degrees of tilt, located with the query's pyramid from octave
    1 (today's), 0 and -1 (the image doubled): located, the best image overlapping the view
    (simulator truth), and the CPU time (median)."""
    from vmserv.memory import visual_memory as vm
    from vmserv.sim.acquisition import load_poses
    from vmserv.sim.large_floor import large_floor_scene

    scene = large_floor_scene(side_m)
    poses = load_poses(work / f"floor{side_m:g}" / "base" / "poses.json")
    rng = np.random.default_rng(11)
    first_octave, out = vm.SCALE_QUERY_FIRST_OCTAVE, {}
    with VisualMemory.open(work / f"floor{side_m:g}" / "memory_default") as mem:
        try:
            for name, h, tilt in (("0.5x", 0.5 * BASE_HEIGHT, 0.0), ("2x", 2 * BASE_HEIGHT, 0.0),
                                  ("30deg", BASE_HEIGHT, 30.0)):  # fmt: skip
                queries = random_queries(scene, rng, n_queries, h, tilt)
                images = [scene.render(q) for q in queries]
                for octave in (first_octave, 0, -1):
                    vm.SCALE_QUERY_FIRST_OCTAVE = octave
                    located = overlapping = 0
                    cpu = []
                    for wMq, img in zip(queries, images):
                        c = time.process_time()
                        loc = mem.locate(img)
                        cpu.append(time.process_time() - c)
                        located += loc.located
                        overlapping += loc.located and footprint_overlap(wMq, poses[loc.best()]) > 0
                    r = {"located": located, "overlapping": overlapping, "queries": n_queries,
                         "cpu_ms": float(np.median(cpu) * 1e3)}  # fmt: skip
                    out[f"{name} octave {octave}"] = r
                    print(f"  {name}, query from octave {octave}: located {located}/{n_queries}, "
                          f"the best image overlapping {overlapping}, CPU median "
                          f"{r['cpu_ms']:.0f} ms", flush=True)  # fmt: skip
        finally:
            vm.SCALE_QUERY_FIRST_OCTAVE = first_octave
    return out


def putative_share(n_queries: int) -> dict:
    """The half-the-best rule below the scale: the default scene's default memory (the demo's,
    cached), held-out queries at 0.5x, 1x and 2x the base's altitude and at 30 degrees of tilt,
    each located with ``putative_share`` 0 (every candidate verified) and 0.5 (the rule): top-1
    (footprint overlap >= 0.5, simulator truth), verified candidates (median), same best."""
    from vmserv.experiments.demo import prepare_memory
    from vmserv.sim.acquisition import load_poses

    scene = Scene.default()
    base, mem_dir, _ = prepare_memory(scene, progress=False)
    poses = load_poses(base / "poses.json")
    rng = np.random.default_rng(7)
    out = {}
    with VisualMemory.open(mem_dir) as mem:
        for ratio, tilt in ((1.0, 0.0), (0.5, 0.0), (2.0, 0.0), (1.0, 30.0)):
            queries = random_queries(scene, rng, n_queries, BASE_HEIGHT * ratio, tilt)
            images = [scene.render(q) for q in queries]
            row = {}
            for share in (0.0, 0.5):
                best, verified, hits = [], [], 0
                for wMq, img in zip(queries, images):
                    loc = mem.locate(img, putative_share=share)
                    b = loc.best() if loc.located else None
                    best.append(b)
                    verified.append(len(loc.verified))
                    hits += b is not None and footprint_overlap(wMq, poses[b]) >= 0.5
                row[str(share)] = {"top1": hits / len(queries), "best": best,
                                   "verified_median": float(np.median(verified))}  # fmt: skip
            same = sum(a == b for a, b in zip(row["0.0"]["best"], row["0.5"]["best"]))
            out[f"{ratio}x, tilt {tilt:g}"] = dict(row, same_best=same)
            print(f"  {ratio}x, tilt {tilt:g}: top-1 {row['0.0']['top1']:.0%} / "
                  f"{row['0.5']['top1']:.0%}, verified {row['0.0']['verified_median']:.0f} / "
                  f"{row['0.5']['verified_median']:.0f} (every candidate / the rule), same best "
                  f"{same} of {len(queries)}")  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--queries", type=int, default=30, help="queries a condition")
    ap.add_argument("--seeds", type=int, default=5, help="seeds a homography pair")
    ap.add_argument("--sections", default="retrieval,timing,homographies,estimators,seeds")
    ap.add_argument("--timing-images", type=int, default=40, help="base images of the timing")
    ap.add_argument("--timing-repeats", type=int, default=2, help="builds of each kind")
    ap.add_argument("--work", default=None, help="work folder (base and memories)")
    ap.add_argument("--scenes", default="default,room,corner", help="scenes of 'models'")
    ap.add_argument("--against", default="cd37d9c", help="commit of the previous selection")
    ap.add_argument("--floor-sides", default="6.9", help="floor sides (m) of 'locate' "
                    "(6.9: 1 681 views, 15.45: 10 201)")  # fmt: skip
    ap.add_argument("--detector", default=None, help="detector of the 'locate' memories")
    ap.add_argument("--json", default=None, help="write the figures as JSON")
    ap.add_argument("--plot", default=None, help="write the retrieval plot (PNG)")
    args = ap.parse_args()
    work = Path(args.work or tempfile.mkdtemp(prefix="vmserv-bench-perception-"))
    sections = args.sections.split(",")
    out: dict = {}
    if "estimators" in sections:
        print("estimators (verification only, synthetic matches):")
        out["estimators"] = estimator_time(args.seeds)
    if "homographies" in sections:
        print("homographies of real photographs:")
        out["homographies"] = homographies(args.seeds)
    if "seeds" in sections:
        print("graf1 -> graf3 over many seeds:")
        out["seeds"] = real_pair_seeds(30)
    if "retrieval" in sections:
        print("retrieval on the default scene:")
        out["retrieval"] = retrieval(work, args.queries)
        r = out["retrieval"]["kinds"]
        for kind, k in r.items():
            print(f"  {kind}: build {k['build_s']:.1f} s ({k['build_ms_per_image']:.0f} ms an "
                  f"image, features {k['features_ms_per_image']:.0f} ms), {k['edges']} edges, "
                  f"locate {k['locate_ms_median']:.0f} ms (median)")  # fmt: skip
        if "harris" in r and "dog" in r:
            build = r["dog"]["build_s"] / r["harris"]["build_s"]
            locate = r["dog"]["locate_ms_median"] / r["harris"]["locate_ms_median"]
            print(f"  ratios dog / harris: build {build:.2f}x, locate {locate:.2f}x")
        if args.plot:
            plot(out["retrieval"], Path(args.plot))
    if "models" in sections:
        print("fundamental-matrix edges by scene (today's selection and the previous one):")
        out["models"] = pair_models(work, args.scenes.split(","), args.against)
    if "locate" in sections:
        print("locate time on the generated planar floor:")
        out["locate"] = [locate_floor(work, side, args.queries, args.detector)
                         for side in (float(x) for x in args.floor_sides.split(","))]  # fmt: skip
    if "locate_scales" in sections:
        print("locate at other altitudes and tilt on the generated planar floor:")
        out["locate_scales"] = locate_floor_scales(work, 6.9, args.queries)
    if "share" in sections:
        print("the half-the-best rule on the default scene's memory:")
        out["share"] = putative_share(args.queries)
    if "timing" in sections:
        print("build and locate time (interleaved):")
        if not (work / "base" / "poses.json").exists():
            subprocess.run([sys.executable, "-m", "vmserv.cli", "scene", "acquire", "default",
                            "--out", str(work / "base"), "--quiet"], check=True)  # fmt: skip
        out["timing"] = timing(work, args.timing_images, args.timing_repeats, args.queries)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
