"""Draw the figures of docs/nonplanar.md and print their figures: the model GRIC chooses for a
non-planar and a planar pair, and the local 3D structure along the room's base views against
the simulator's truth.

    python examples/make_nonplanar_figures.py [--out docs/nonplanar]

The truth (the base views' poses, the depth of the surface seen at a pixel by ray casting) comes
from the tests' truth module (tests/python/room_views.py); the method never reads it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "python"))

import room_views as rv  # noqa: E402

from vmserv.geometry.poses import invert_pose, look_down_pose  # noqa: E402
from vmserv.memory.features import extract_features  # noqa: E402
from vmserv.memory.matching import MatchSettings, match_descriptors, verify_matches  # noqa: E402
from vmserv.memory.path_structure import reconstruct_path_structure  # noqa: E402
from vmserv.memory.planning import chain_point_ids  # noqa: E402
from vmserv.memory.two_view_geometry import fit_fundamental, select_model  # noqa: E402
from vmserv.sim.scene import Scene  # noqa: E402


def _pair_panel(ax, image, fa, fb, title_what: str) -> str:
    """Image a with its matches: homography inliers green, the fundamental matrix's other
    inliers (off the plane) red; returns a line for the console."""
    ms = MatchSettings()
    put = match_descriptors(fa.descriptors, fb.descriptors, ms.ratio, ms.mutual)
    h = verify_matches(fa.points, fb.points, put, ms, 1, fundamental=False)
    chosen = verify_matches(fa.points, fb.points, put, ms, 1)
    pa, pb = fa.points[put[:, 0]], fb.points[put[:, 1]]
    fit = fit_fundamental(pa, pb, ms.threshold_px, seed=1)
    key = put[:, 0] * 100000 + put[:, 1]
    h_in = np.isin(key, h.pairs[:, 0] * 100000 + h.pairs[:, 1])
    choice = select_model(pa, pb, h.G, h_in, fit, ms.threshold_px)
    off = fit.inliers & ~h_in
    ax.imshow(image, cmap="gray", vmin=0, vmax=255)
    ax.scatter(*pa[h_in].T, s=9, c="tab:green", label=f"homography inliers ({h_in.sum()})")
    ax.scatter(*pa[off].T, s=9, c="tab:red", label=f"only the fundamental's ({off.sum()})")
    ax.set_axis_off()
    ax.legend(loc="lower left", fontsize=6, framealpha=0.8)
    ax.set_title(
        f"{title_what}: {chosen.model}\nGRIC H {choice.gric_homography:.0f}, "
        f"F {choice.gric_fundamental:.0f}",
        fontsize=8,
    )
    return (
        f"{title_what}: {len(put)} putative, H {h_in.sum()}, F {fit.inliers.sum()} "
        f"(off-plane {off.sum()}), GRIC H {choice.gric_homography:.1f} F "
        f"{choice.gric_fundamental:.1f} -> {chosen.model} ({chosen.num_matches} matches)"
    )


def pair_models_figure(out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    b = rv.base_poses()
    room = rv.room()
    planar = Scene.load("default")
    pa_pose, pb_pose = look_down_pose(0.5, 0.3, 0.8), look_down_pose(0.62, 0.38, 0.8, yaw=0.2)
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 3.9))
    lines = [
        _pair_panel(axes[0], room.render(b[0]), rv.features(b[0]), rv.features(b[1]),
                    "room, base views 0-1"),
        _pair_panel(axes[1], planar.render(pa_pose), extract_features(planar.render(pa_pose)),
                    extract_features(planar.render(pb_pose)), "default (planar) scene"),
    ]  # fmt: skip
    fig.tight_layout()
    fig.subplots_adjust(top=0.86)
    fig.savefig(out / "pair_models.png", dpi=100)
    plt.close(fig)
    print("\n".join(lines))


def structure_figure(out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    wMc = list(rv.base_poses())
    feats = [rv.features(M) for M in wMc]
    matches = [rv.epipolar_matches(a, c) for a, c in zip(feats[:-1], feats[1:])]
    points = [f.points for f in feats]
    ids = chain_point_ids([len(p) for p in points], matches)
    S = reconstruct_path_structure(points, ids, matches, rv.camera())
    print(f"structure: {S.status}; {len(S.point_ids)} points")
    true_iM0 = [invert_pose(M) @ wMc[0] for M in wMc]
    print("edge  rotation (deg)  translation direction (deg)  reprojection rms (px)")
    worst = [0.0, 0.0]
    for i in range(len(wMc) - 1):
        est = S.poses[i + 1] @ invert_pose(S.poses[i])
        dr, dt = rv.pose_errors_deg(est, true_iM0[i + 1] @ invert_pose(true_iM0[i]))
        worst = [max(worst[0], dr), max(worst[1], dt)]
        print(f"{i:4d}  {dr:14.3f}  {dt:27.3f}  {S.reprojection_rms_px[i]:21.2f}")
    est_z, true_z, owner = [], [], []
    for i in range(len(wMc)):
        z, zt = S.depths[i], rv.true_depths(wMc[i], points[i])
        ok = np.isfinite(z) & np.isfinite(zt)
        est_z.append(z[ok])
        true_z.append(zt[ok])
        owner.append(np.full(ok.sum(), i))
    est_z, true_z, owner = map(np.concatenate, (est_z, true_z, owner))
    scale = float(np.median(true_z / est_z))
    err = np.abs(scale * est_z / true_z - 1.0)
    print(
        f"worst edge: rotation {worst[0]:.3f} deg, translation direction {worst[1]:.3f} deg; "
        f"depths after one scale ({scale:.4f} m a path unit): median error "
        f"{100 * np.median(err):.2f} %, 95th percentile {100 * np.percentile(err, 95):.2f} %, "
        f"{100 * np.mean(err <= 0.02):.1f} % within 2 % ({len(err)} point depths)"
    )

    fig = plt.figure(figsize=(10.5, 4.4))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    # the points in the world (frame 0 by its true pose, the path's scale by the fitted one)
    X0 = S.points_frame0 * scale
    Xw = X0 @ wMc[0][:3, :3].T + wMc[0][:3, 3]
    for t in rv.room().textures:
        c = np.vstack([t.corners, t.corners[:1]])
        ax.plot(c[:, 0], c[:, 1], c[:, 2], color="0.55", lw=0.7)
    ax.scatter(*Xw.T, s=1.5, c="tab:blue", label="reconstructed points")
    for k, M in enumerate(S.poses):
        c_est = wMc[0] @ np.append(-M[:3, :3].T @ M[:3, 3] * scale, 1.0)
        ax.scatter(*wMc[k][:3, 3], marker="o", s=28, facecolors="none", edgecolors="tab:green")
        ax.scatter(*c_est[:3], marker="x", s=20, c="tab:orange")
    ax.scatter([], [], marker="o", facecolors="none", edgecolors="tab:green", label="true cameras")
    ax.scatter([], [], marker="x", c="tab:orange", label="reconstructed cameras")
    ax.set_box_aspect((2.2, 1.7, 1.0))
    ax.view_init(elev=22, azim=-75)
    ax.set_xlabel("x (m)", fontsize=7)
    ax.set_ylabel("y (m)", fontsize=7)
    ax.set_zlabel("z (m)", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.legend(loc="upper left", fontsize=6)
    ax.set_title("the room's 12 base views: points and cameras", fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    sc = ax2.scatter(true_z, scale * est_z, s=3, c=owner, cmap="viridis")
    lim = np.array([true_z.min(), true_z.max()])
    ax2.plot(lim, lim, color="k", lw=0.8)
    ax2.fill_between(lim, 0.98 * lim, 1.02 * lim, color="0.8", label="2 %")
    ax2.set_xlabel("true depth (m)", fontsize=8)
    ax2.set_ylabel("reconstructed depth, one scale (m)", fontsize=8)
    ax2.set_title(
        f"{len(err)} depths: median error {100 * np.median(err):.2f} %, "
        f"{100 * np.mean(err <= 0.02):.1f} % within 2 %",
        fontsize=8,
    )
    ax2.legend(loc="upper left", fontsize=7)
    fig.colorbar(sc, ax=ax2, label="path image", shrink=0.8)
    fig.tight_layout()
    fig.savefig(out / "structure_vs_truth.png", dpi=100)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "nonplanar")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    pair_models_figure(args.out)
    structure_figure(args.out)
    print(f"wrote {args.out / 'pair_models.png'} and {args.out / 'structure_vs_truth.png'}")


if __name__ == "__main__":
    main()
