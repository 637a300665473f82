"""The study's results: the means over scenes, whether each target of the paper's claims is met,
and ``results.md``."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.experiments.study_settings import DT, MAX_STEPS, METHOD_LABELS, METHODS

__all__ = [
    "TARGET_RATIO_A",
    "TARGET_ROTATED_CHANGE",
    "TARGET_ROTATION_FACTOR",
    "evaluate_targets",
    "find_run",
    "write_results_markdown",
]

#: the study's targets: proposed path <= this times method (a)'s
TARGET_RATIO_A = 0.8
#: proposed path and rotation with rotated b and f within this fraction of the unrotated run
TARGET_ROTATED_CHANGE = 0.02
#: "rotate much more": a baseline's rotation with rotated b and f at least this times proposed's
TARGET_ROTATION_FACTOR = 2.0


def find_run(runs: list[dict], scene: str, method: str, rotated: bool) -> dict | None:
    """The record of ``runs`` of (scene, method, rotated), or None."""
    for r in runs:
        if r["scene"] == scene and r["method"] == method and r["rotated"] == rotated:
            return r
    return None


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def _means(runs: list[dict], scenes: list[str], method: str, rotated: bool) -> dict[str, float]:
    rs = [find_run(runs, s, method, rotated) for s in scenes]
    keys = (
        "path_length_m",
        "total_rotation_deg",
        "final_translation_error_m",
        "final_rotation_error_deg",
        "iterations",
    )
    return {k: _mean([r[k] for r in rs]) for k in keys}


def evaluate_targets(results: dict) -> dict:
    """The means over scenes and whether each target of the paper's claims is met.

    A run stopped early must not count as a short path, so each mean is taken over the scenes
    on which the runs it compares all converged:

    - ``path_vs_a``: mean proposed path <= 0.8 x method (a)'s, plain paths, over the scenes where
      every method converged on the plain path (``scenes_plain``);
    - ``path_vs_b``: mean proposed path < method (b)'s, same scenes;
    - ``rotated_invariance``: the proposed method's mean path and mean total rotation change by at
      most 2% when images b and f are rotated, over the scenes where it converged in both cases
      (``scenes_proposed``);
    - ``baselines_rotate_more``: with b and f rotated, each baseline's mean total rotation is at
      least 2x proposed's and larger than its own plain mean, over ``scenes_proposed``. Here a
      baseline's run that stopped (STALLED, FEATURES_LOST, MAX_STEPS) counts with the rotation it
      made until it stopped: the total rotation only grows along a run, so that is a lower bound
      (``means_rotated`` holds these means, over all runs of those scenes).
    """
    runs = results["runs"]
    methods = [m for m in METHODS if any(r["method"] == m for r in runs)]
    scenes = [s["scene"] for s in results["scenes"]]

    def ok(s: str, ms: Sequence[str], cases: Sequence[bool]) -> bool:
        rs = [find_run(runs, s, m, rot) for m in ms for rot in cases]
        return all(r is not None and r["converged"] for r in rs)

    s_plain = [s for s in scenes if ok(s, methods, (False,))]
    s_both = [s for s in scenes if ok(s, methods, (False, True))]
    s_prop = [s for s in scenes if ok(s, ["proposed"], (False, True))]
    out: dict[str, Any] = {
        "num_scenes": len(scenes),
        "scenes_plain": s_plain,
        "scenes_both": s_both,
        "scenes_proposed": s_prop,
        "converged": _converged_counts(runs, scenes, methods),
        "means_plain": {m: _means(runs, s_plain, m, False) for m in methods},
        "means_rotated": {
            m: {"plain": _means(runs, s_prop, m, False), "rotated": _means(runs, s_prop, m, True)}
            for m in methods
        },
        "targets": {},
    }
    if "proposed" not in methods:
        return out
    t = out["targets"]
    if s_plain:
        t.update(_path_targets(out["means_plain"], methods))
    if s_prop:
        t["rotated_invariance"] = _rotated_invariance(runs, s_prop)
        factors, met = _rotation_factors(out["means_rotated"], methods)
        if factors:
            t["baselines_rotate_more"] = {
                "text": (
                    f"with rotated b, f, (a) and (b) rotate >= {TARGET_ROTATION_FACTOR:g} x "
                    "proposed (and more than unrotated; stopped runs as lower bounds)"
                ),
                "factors": factors,
                "met": bool(met),
            }
    return out


def _converged_counts(
    runs: list[dict], scenes: list[str], methods: list[str]
) -> dict[str, dict[str, int]]:
    """``{method: {"plain": n, "rotated": n}}``: the scenes on which each method converged."""

    def count(m: str, rot: bool) -> int:
        return sum(
            1 for s in scenes if (r := find_run(runs, s, m, rot)) is not None and r["converged"]
        )

    return {m: {"plain": count(m, False), "rotated": count(m, True)} for m in methods}


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else float("nan")


def _change(a: float, b: float) -> float:
    return (a - b) / b if b > 0 else float("nan")


def _path_targets(means_plain: dict, methods: list[str]) -> dict[str, dict]:
    """``path_vs_a`` and ``path_vs_b`` of the plain paths' means (for the baselines run)."""
    t = {}
    proposed = means_plain["proposed"]["path_length_m"]
    if "interpolation" in methods:
        r = _ratio(proposed, means_plain["interpolation"]["path_length_m"])
        t["path_vs_a"] = {
            "text": f"mean proposed path <= {TARGET_RATIO_A} x (a)",
            "value": r,
            "met": bool(r <= TARGET_RATIO_A),
        }
    if "switching" in methods:
        r = _ratio(proposed, means_plain["switching"]["path_length_m"])
        t["path_vs_b"] = {"text": "mean proposed path < (b)", "value": r, "met": bool(r < 1.0)}
    return t


def _rotated_invariance(runs: list[dict], s_prop: list[str]) -> dict:
    """``rotated_invariance``: the proposed method's mean path and rotation with b and f rotated
    against plain, over the scenes ``s_prop``, and the worst scene's change."""
    a, b = _means(runs, s_prop, "proposed", False), _means(runs, s_prop, "proposed", True)
    dp = _change(b["path_length_m"], a["path_length_m"])
    dr = _change(b["total_rotation_deg"], a["total_rotation_deg"])
    per_scene = []
    for s in s_prop:
        ra, rb = find_run(runs, s, "proposed", False), find_run(runs, s, "proposed", True)
        per_scene.append(
            max(
                abs(_change(rb["path_length_m"], ra["path_length_m"])),
                abs(_change(rb["total_rotation_deg"], ra["total_rotation_deg"])),
            )
        )
    return {
        "text": f"proposed path and rotation with rotated b, f within {TARGET_ROTATED_CHANGE:.0%}",
        "path_change": dp,
        "rotation_change": dr,
        "path_change_m": b["path_length_m"] - a["path_length_m"],
        "rotation_change_deg": b["total_rotation_deg"] - a["total_rotation_deg"],
        "worst_scene_change": float(max(per_scene)),
        "met": bool(abs(dp) <= TARGET_ROTATED_CHANGE and abs(dr) <= TARGET_ROTATED_CHANGE),
    }


def _rotation_factors(means_rotated: dict, methods: list[str]) -> tuple[dict[str, float], bool]:
    """Each baseline's mean rotation with b and f rotated over the proposed method's, and
    whether every one is at least :data:`TARGET_ROTATION_FACTOR` and above its own plain mean."""
    factors = {}
    met = True
    proposed = means_rotated["proposed"]["rotated"]["total_rotation_deg"]
    for m in ("interpolation", "switching"):
        if m not in methods:
            continue
        rot_m = means_rotated[m]["rotated"]["total_rotation_deg"]
        f = _ratio(rot_m, proposed)
        factors[m] = f
        met = (
            met
            and f >= TARGET_ROTATION_FACTOR
            and rot_m > means_rotated[m]["plain"]["total_rotation_deg"]
        )
    return factors, met


def _fmt(x: Any, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}f}"


def write_results_markdown(results: dict, out_path: str | Path | None = None) -> str:
    """The results table as Markdown; written to ``out_path`` if given. ``results`` needs
    ``scenes`` and ``runs`` (and ``targets``, else computed)."""
    ev = results.get("targets") or evaluate_targets(results)
    runs = results["runs"]
    methods = [m for m in METHODS if any(r["method"] == m for r in runs)]
    lines = ["# Results of `vmserv reproduce`", ""]
    lines += _settings_lines(results.get("settings", {}), ev)
    lines += _runs_table(results["scenes"], runs, methods)
    lines += _means_tables(ev, methods)
    lines += _targets_table(ev["targets"])
    lines.append("")
    text = "\n".join(lines)
    if out_path is not None:
        Path(out_path).write_text(text, encoding="utf-8")
    return text


def _settings_lines(st: dict, ev: dict) -> list[str]:
    """The study's scenes, robot, step and controller in a sentence (none without settings)."""
    if not st:
        return []
    return [
        f"Scenes: {ev['num_scenes']} (the default and seeds {st.get('seeds')}); robot: "
        f"{st.get('robot', 'free-flying camera')}; dt = {st.get('dt', DT)} s; at most "
        f"{st.get('max_steps', MAX_STEPS)} steps a run; controller: "
        f"{st.get('controller', 'defaults')}.",
        "",
    ]


def _runs_table(scenes: list[dict], runs: list[dict], methods: list[str]) -> list[str]:
    """ "Every run": a row a scene, method and case."""
    lines = [
        "## Every run",
        "",
        "| scene | images | method | b, f rotated | status | final error (mm, deg) | "
        "path (m) | rotation (deg) | min visible points | iterations |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    n_images = {s["scene"]: s.get("num_images", "-") for s in scenes}
    for s in scenes:
        for m in methods:
            for rot in (False, True):
                r = find_run(runs, s["scene"], m, rot)
                if r is None:
                    continue
                err = (
                    f"{1000 * r['final_translation_error_m']:.1f}, "
                    f"{r['final_rotation_error_deg']:.2f}"
                    if "final_translation_error_m" in r
                    else "-"
                )
                lines.append(
                    f"| {s['scene']} | {n_images[s['scene']]} | {METHOD_LABELS[m]} | "
                    f"{'yes' if rot else 'no'} | {r['status']} | {err} | "
                    f"{_fmt(r['path_length_m'])} | {_fmt(r['total_rotation_deg'], 1)} | "
                    f"{r['min_visible_points']} | {r['iterations']} |"
                )
    return lines


def _means_tables(ev: dict, methods: list[str]) -> list[str]:
    """ "Means over scenes": the plain paths' means, then plain and rotated side by side."""
    lines = [
        "",
        "## Means over scenes",
        "",
        f"Plain paths, over the {len(ev['scenes_plain'])} scenes on which every method converged "
        f"({', '.join(ev['scenes_plain']) or 'none'}); converged: runs that converged out of "
        f"{ev['num_scenes']} scenes.",
        "",
        "| method | converged (plain, b and f rotated) | path (m) | rotation (deg) | "
        "final error (mm, deg) | iterations |",
        "|---|---|---|---|---|---|",
    ]
    for m in methods:
        mp = ev["means_plain"][m]
        c = ev["converged"][m]
        lines.append(
            f"| {METHOD_LABELS[m]} | {c['plain']}, {c['rotated']} | {_fmt(mp['path_length_m'])} | "
            f"{_fmt(mp['total_rotation_deg'], 1)} | "
            f"{_fmt(1000 * mp['final_translation_error_m'], 1)}, "
            f"{_fmt(mp['final_rotation_error_deg'], 2)} | {_fmt(mp['iterations'], 0)} |"
        )
    lines += [
        "",
        f"Plain and rotated, over the {len(ev['scenes_proposed'])} scenes on which the proposed "
        f"method converged in both cases ({', '.join(ev['scenes_proposed']) or 'none'}), every "
        "run included: a run that stopped counts with the path and rotation it made until it "
        "stopped (lower bounds, since both only grow along a run).",
        "",
        "| method | path (m) | path, b and f rotated | rotation (deg) | "
        "rotation, b and f rotated |",
        "|---|---|---|---|---|",
    ]
    for m in methods:
        mp, mr = ev["means_rotated"][m]["plain"], ev["means_rotated"][m]["rotated"]
        lines.append(
            f"| {METHOD_LABELS[m]} | {_fmt(mp['path_length_m'])} | {_fmt(mr['path_length_m'])} | "
            f"{_fmt(mp['total_rotation_deg'], 1)} | {_fmt(mr['total_rotation_deg'], 1)} |"
        )
    return lines


def _targets_table(t: dict) -> list[str]:
    """ "Targets": a row a target evaluated, what was measured and whether it is met."""
    lines = ["", "## Targets", ""]
    if not t:
        return [*lines, "No target can be evaluated (no scene on which the runs converged)."]
    lines += ["| target | measured | met |", "|---|---|---|"]

    def yes(x: dict) -> str:
        return "**met**" if x["met"] else "**not met**"

    for key, side in (("path_vs_a", "(a)"), ("path_vs_b", "(b)")):
        if key in t:
            lines.append(
                f"| {t[key]['text']} | proposed / {side} = {_fmt(t[key]['value'])} "
                f"| {yes(t[key])} |"
            )
    ri = t.get("rotated_invariance")
    if ri:
        lines.append(
            f"| {ri['text']} | path {100 * ri['path_change']:+.1f}% "
            f"({ri['path_change_m']:+.3f} m), rotation {100 * ri['rotation_change']:+.1f}% "
            f"({ri['rotation_change_deg']:+.2f} deg) "
            f"(worst scene {100 * ri['worst_scene_change']:.1f}%) | {yes(ri)} |"
        )
    if "baselines_rotate_more" in t:
        br = t["baselines_rotate_more"]
        fs = ", ".join(
            f"{'(a)' if k == 'interpolation' else '(b)'} {_fmt(v, 1)}x"
            for k, v in br["factors"].items()
        )
        lines.append(f"| {br['text']} | {fs} | {yes(br)} |")
    return lines
