"""Every figure of issue #4's "Must show", printed as tables (markdown).

    python scripts/calibration_figures.py [--data ../shared/data] [--out bench-results/calibration.md]
    [--skip-detection]

Settings: the ``calibrate`` config section's defaults (``CalibrateConfig()``), except where a row says otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ANCHORS = {"VMRImage": (0.326, 0.347), "Fisheye1_": (0.379, 0.401), "Fisheye2_": (0.094, 0.116)}
SETS = {"VMRImage": ("ocamcalib/images/VMRImage", (6, 7), 30.0), "Fisheye1_": ("ocamcalib/images/Fisheye1_", (6, 8), 32.5),
        "Fisheye2_": ("ocamcalib/images/Fisheye2_748", (6, 8), 117.0),
        "mei-paracatadioptric": ("mei-paracatadioptric/images_png", (6, 8), 42.0),
        # 9x6 inner corners (the board of omni_calib_data_opencv_contrib.xml, 0.2-unit squares); 10x7 finds nothing
        "opencv-omnidir images": ("opencv-omnidir/images", (9, 6), 0.2)}


def fits_for(cs, heldout=False, folds=None):
    from omnitrack.camera.calibrate import bundle, fit_mei, fit_scaramuzza, scaramuzza_fit
    from omnitrack.config.calibrate import CalibrateConfig

    cfg = CalibrateConfig()
    out = {}
    t = time.perf_counter()
    out["mei"] = fit_mei(cs, cfg, False, heldout=heldout)
    out["mei+skew"] = fit_mei(cs, cfg, True, heldout=heldout)
    out["scaramuzza"] = fit_scaramuzza(cs, cfg, heldout=heldout)
    if heldout and folds:  # the stage's k-fold comparison (calibrate_corners(..., heldout_folds=folds))
        from omnitrack.camera.calibrate import calibrate_corners

        best, kf = calibrate_corners(cs, cfg, heldout_folds=folds)
        out["_kfold"] = {k: v.heldout_rms for k, v in kf.items()}
        out["_kfold_pick"] = next(k for k, v in kf.items() if v is best)
    data = bundle.Data.from_views(cs.views)
    m4, s4 = scaramuzza_fit.fit_degree(data, cs.image_size, 4, bundle.Robust.from_config(cfg))
    out["_scaramuzza_deg4_rms"] = s4.rms
    out["_time"] = time.perf_counter() - t
    return out


def cv2_omnidir_rms(cs) -> tuple[float, float]:
    """cv2.omnidir.calibrate (skew free, its default) on the same corners → (Euclidean RMS over all corners, ξ)."""
    import cv2

    obj = [v.object_points.reshape(-1, 1, 3).astype(np.float64) for v in cs.views]
    img = [v.image_points.reshape(-1, 1, 2).astype(np.float64) for v in cs.views]
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 300, 1e-10)
    _, K, xi, Dd, rv, tv, idx = cv2.omnidir.calibrate(obj, img, tuple(cs.image_size), None, None, None, 0, crit)
    xi = float(np.ravel(xi)[0])
    sq, n = 0.0, 0
    for j, i in enumerate(np.asarray(idx).ravel()):
        p, _ = cv2.omnidir.projectPoints(obj[i], rv[j], tv[j], K, xi, Dd)
        e = np.sum((p.reshape(-1, 2) - img[i].reshape(-1, 2)) ** 2, axis=1)
        sq, n = sq + float(e.sum()), n + len(e)
    if n != sum(len(v.image_points) for v in cs.views):
        raise RuntimeError("cv2.omnidir dropped views; the RMS would not be over all corners")
    return math.sqrt(sq / n), xi


def reference_table(D: Path, lines: list[str]):
    from omnitrack.camera.calibrate import corners as C
    from omnitrack.config.calibrate import CalibrateConfig

    HELDOUT_FOLDS = CalibrateConfig().heldout_folds

    d = json.loads((D / "ocamcalib/reference/CalibData_ALL2.json").read_text())
    lines += ["## OCamCalib sub-pixel corners (CalibData_ALL2.json) — Euclidean RMS px", "",
              "Every RMS is over ALL corners of the set (no corner is dropped from the reported figure; the robust "
              "pass set no corner aside on these sets: outliers column). cv2.omnidir: `cv2.omnidir.calibrate` "
              "(opencv-contrib, skew free — its default) run here on the same corners, Euclidean RMS at full "
              "precision. scaramuzza deg 4 is Urban's model (a1 = 0, degree 4).", "",
              "| set | views | outliers | cv2.omnidir here (ξ) | mei (s=0) | mei (skew free) | scaramuzza (degree by CV) | "
              "scaramuzza deg 4 | best | anchor one / each | one ok | each ok | "
              "LOVO held-out mei / mei+skew / scaramuzza | LOVO picks | "
              f"{HELDOUT_FOLDS}-fold held-out (the stage's auto) | auto picks |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for rec in d["calibrations"]:
        name = rec["calib_name"]
        cs = C.from_ocamcalib_record(rec)
        f = fits_for(cs, heldout=True, folds=HELDOUT_FOLDS)
        kf = f["_kfold"]
        best = min(f["mei"].rms, f["mei+skew"].rms, f["scaramuzza"].rms)
        ho = {k: f[k].heldout_rms for k in ("mei", "mei+skew", "scaramuzza")}
        pick = min(ho, key=ho.get)
        one, each = ANCHORS[name]
        ocv, ocv_xi = cv2_omnidir_rms(cs)
        n_out = sum(int((~f[k].solution.inliers).sum()) for k in ("mei", "mei+skew", "scaramuzza"))
        # at the precision (3 decimals)
        mei_ok = round(f["mei"].rms, 3) <= each
        each_ok = "yes" if mei_ok and round(f["scaramuzza"].rms, 3) <= each else \
            ("scaramuzza deg 4 only" if mei_ok and round(f["_scaramuzza_deg4_rms"], 3) <= each else "no")
        lines.append(f"| {name} | {len(cs.views)} | {n_out} | {ocv:.6f} ({ocv_xi:.3f}) | "
                     f"{f['mei'].rms:.6f} (ξ {f['mei'].camera.xi:.3f}) | "
                     f"{f['mei+skew'].rms:.6f} | {f['scaramuzza'].rms:.5f} (N={f['scaramuzza'].extra['degree']}) | "
                     f"{f['_scaramuzza_deg4_rms']:.5f} | {best:.6f} | {one} / {each} | "
                     f"{'yes' if round(best, 3) <= one else 'no'}{' (≤ cv2.omnidir here)' if best <= ocv + 1e-7 else ''} | "
                     f"{each_ok} | "
                     f"{ho['mei']:.4f} / {ho['mei+skew']:.4f} / {ho['scaramuzza']:.4f} | {pick} | "
                     f"{kf['mei']:.4f} / {kf['mei+skew']:.4f} / {kf['scaramuzza']:.4f} | {f['_kfold_pick']} |")
        print(lines[-1], flush=True)
    lines.append("")


def detection_table(D: Path, lines: list[str]):
    from omnitrack.camera.calibrate import corners as C

    lines += ["## Own corner detection on the raw images", "",
              "| set | images | views found | detectors | mei RMS (ξ) | mei+skew RMS | scaramuzza RMS (N) | detect s | "
              "fit s |", "|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for name, (rel, pat, sq) in SETS.items():
        files = C.list_images(D / rel)
        t = time.perf_counter()
        cs = C.detect_folder(files, pat, sq)
        td = time.perf_counter() - t
        if len(cs.views) >= 3:  # what `omnitrack calibrate` fits: the views the others contradict set aside
            from omnitrack.camera.calibrate import screen_views
            from omnitrack.config.calibrate import CalibrateConfig

            cs, _ = screen_views(cs, CalibrateConfig())
        meth = {}
        for v in cs.method.values():
            meth[v] = meth.get(v, 0) + 1
        if len(cs.views) >= 3:
            f = fits_for(cs)
            if name == "mei-paracatadioptric":
                notes += [f"{name}: " + r for r in xi_profile_rows(cs, f["mei"])]
            row = (f"{f['mei'].rms:.4f} ({f['mei'].camera.xi:.3f}) | {f['mei+skew'].rms:.4f} | "
                   f"{f['scaramuzza'].rms:.4f} ({f['scaramuzza'].extra['degree']}) | {td:.1f} | {f['_time']:.1f}")
        else:
            row = f"– | – | – | {td:.1f} | –"
        lines.append(f"| {name} | {len(files)} | {len(cs.views)} | {meth} | {row} |")
        print(lines[-1], flush=True)
    for fn in ("omni_calib_data_opencv_contrib.xml", "omni_calib_data_lai_repo.xml"):
        cs = C.from_opencv_points(D / "opencv-omnidir/points" / fn)
        f = fits_for(cs)
        lines.append(f"| opencv-omnidir {fn} (point file) | – | {len(cs.views)} | – | {f['mei'].rms:.4f} "
                     f"({f['mei'].camera.xi:.3f}) | {f['mei+skew'].rms:.4f} | {f['scaramuzza'].rms:.4f} ({f['scaramuzza'].extra['degree']}) "
                     f"| – | {f['_time']:.1f} |")
        print(lines[-1], flush=True)
    lines += [""] + notes + [""]


def ray_summary(lines: list[str], summary: dict):
    """The per-(boards, model) summary over seeds of the ray errors collected in ``summary``."""
    lines += ["", "| boards | model | seeds | ray err RMS deg: median | mean | max | seeds < 0.05° |",
              "|---|---|---|---|---|---|---|"]
    for (nb, model), v in summary.items():
        v = np.array(v)
        lines.append(f"| {nb} | {model} | {len(v)} | {np.median(v):.4f} | {v.mean():.4f} | {v.max():.4f} | "
                     f"{int((v < 0.05).sum())}/{len(v)} |")
    lines.append("")


def synthetic_table(lines: list[str]):
    from omnitrack.camera import MeiCamera
    from omnitrack.camera.calibrate import bundle, fit_mei, fit_scaramuzza, mei_fit, synthetic
    from omnitrack.config.calibrate import CalibrateConfig

    cfg = CalibrateConfig()

    true = MeiCamera(xi=1.1, fx=280.0, fy=279.0, k1=0.05, k2=0.01, image_size=(1024, 768), centre=(515.3, 384.7),
                     annulus=(60, 370))
    a0, a1 = (float(v) for v in true.ray_angle(np.array([63.0, 367.0])))
    lines += ["## Synthetic boards (true Mei camera, 9x6 boards spread over the annulus, σ = 0.2 px per coordinate)",
              "", "Boards cover radii 61–370 px of the 60–370 px annulus, so the ray error (every 4th annulus pixel, "
              "after the best global rotation — a central camera's frame is only defined up to one) is not an "
              "extrapolation. 'from truth': the same bundle adjustment started at the true intrinsics and poses "
              "reaches the same optimum (Δ RMS ≈ 0), so the ray error is the estimation noise of the ML estimate for "
              "that draw of boards and noise, not a convergence failure. 20 boards × 10 seeds (the benchmark's "
              "protocol), 30 boards × 3 seeds.", "",
              "| boards | seed | model | RMS px | noise floor px | ratio | ray err RMS deg (aligned) | max deg | "
              "RMS deg (raw frame) | Δ RMS from truth px |", "|---|---|---|---|---|---|---|---|---|---|"]
    summary: dict = {}
    for n_boards, seed, models in [(20, s, ("mei", "scaramuzza")) for s in range(10)] + \
            [(30, s, ("mei",)) for s in (0, 1, 2)]:
        cs, poses = synthetic.board_views(true, n_boards, (9, 6), 30.0, 0.2, np.random.default_rng(seed),
                                          distance=(135.0, 324.0), angle_range=(a0, a1), max_tilt_deg=50)
        for model in models:
            f = fit_mei(cs, cfg, False) if model == "mei" else fit_scaramuzza(cs, cfg)
            m = f.solution.residuals.size
            floor = 0.2 * math.sqrt(2) * math.sqrt((m - f.solution.jac.shape[1]) / m)
            mx, rms = synthetic.ray_error_deg(true, f.camera)
            _, rraw = synthetic.ray_error_deg(true, f.camera, align=False)
            dtruth = "–"
            if model == "mei":
                free = np.ones(mei_fit.N_INTR, bool)
                free[mei_fit.NAMES.index("s")] = False
                st = bundle.adjust(mei_fit.project, mei_fit.from_camera(true), poses, bundle.Data.from_views(cs.views),
                                   free, None)
                dtruth = f"{f.rms - st.rms:+.1e}"
            summary.setdefault((n_boards, model), []).append(rms)
            lines.append(f"| {n_boards} | {seed} | {f.model} | {f.rms:.4f} | {floor:.4f} | {f.rms / floor:.3f} | "
                         f"{rms:.4f} | {mx:.4f} | {rraw:.4f} | {dtruth} |")
            print(lines[-1], flush=True)
    ray_summary(lines, summary)


def synth_boards_table(lines: list[str], runs=((20, range(20)), (30, range(5)))):
    """The Must-show protocol itself: ``omnitrack synth --preset boards --boards N`` (1024 px, 9x6 boards: the
    config below), the rendered set's exact corners plus N(0, 0.2²) noise per coordinate, both models fitted, the
    ray error against the rendered set's true camera.yaml over the whole annulus. ``runs``: (N, seeds) pairs."""
    import subprocess
    import sys
    import tempfile

    from omnitrack.camera import load
    from omnitrack.camera.calibrate import bundle, fit_mei, fit_scaramuzza, mei_fit, synthetic
    from omnitrack.camera.calibrate.corners import CornerSet, View
    from omnitrack.config.calibrate import CalibrateConfig
    from omnitrack.synth import boards as B

    cfg = CalibrateConfig()
    lines += ["## Synthetic boards from `omnitrack synth --preset boards` (σ = 0.2 px per coordinate)", "",
              "Command per seed: `omnitrack --config C synth OUT --preset boards --boards N --seed S` with C = "
              "`synth: {size: 1024, board_pattern: [9, 6]}` (true camera: the hyperbolic preset, Mei ξ 0.85, annulus "
              "39–492 px, rays 12–100° from the axis). The renderer's protocol (omnitrack/synth/boards.py): board "
              f"centres stratified over the annulus, each board close enough to span {B.SPAN_DEG[0]:.0f}–"
              f"{B.SPAN_DEG[1]:.0f}° of the view with its longer side azimuthal (±{B.ORIENT_JITTER_DEG:.0f}°), "
              f"tilted up to {B.TILT_MAX_DEG:.0f}°, every {B.RIM_EVERY}th view near the rim (partly outside the "
              "image); such boards overlap the blind disc or the rim, so most views are partial (complete column). "
              "Corners: the exact projections in corners.json (views with ≥ 6 corners) plus noise seeded by "
              "S + 1000. "
              "Ray error: the angle between true and fitted rays at every 4th pixel of the WHOLE annulus, after the "
              "best global rotation, RMS (max in brackets); the corners column gives the radii the corners cover, so "
              "the ray error is not an extrapolation. 'mei from truth': plain least squares started at the true "
              "intrinsics and poses (s fixed) — the estimation floor of that draw of boards and noise. Noise floor "
              "of the RMS: 0.2 √2 √((m − p) / m) px for m residuals and p parameters.",
              "", "| boards | seed | views (complete) | corners (radii px) | mei RMS px (÷ noise floor) | "
              "mei ray RMS deg (max) | mei from truth ray RMS deg | scaramuzza RMS px (N) | "
              "scaramuzza ray RMS deg (max) |",
              "|---|---|---|---|---|---|---|---|---|"]
    summary: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        conf = Path(tmp) / "c.yaml"
        conf.write_text("synth:\n  size: 1024\n  board_pattern: [9, 6]\n")
        for n, seeds in runs:
            for seed in seeds:
                d = Path(tmp) / f"b{n}_{seed}"
                subprocess.run([sys.executable, "-m", "omnitrack", "-q", "--config", str(conf), "synth", str(d),
                                "--preset", "boards", "--boards", str(n), "--seed", str(seed)], check=True)
                true = load(d / "boards" / "camera.yaml")
                cj = json.loads((d / "boards" / "corners.json").read_text())
                bj = json.loads((d / "boards" / "boards.json").read_text())
                rng = np.random.default_rng(seed + 1000)
                views, poses = [], []
                for v, b in zip(cj["views"], bj["views"]):
                    if len(v["image_points"]) >= 6:
                        views.append(View(v["image"], np.array(v["image_points"]) + rng.normal(
                            scale=0.2, size=(len(v["image_points"]), 2)), np.array(v["object_points"], float)))
                        poses.append(np.concatenate([b["rvec"], b["tvec"]]))
                cs = CornerSet(tuple(cj["image_size"]), views)
                exact = np.concatenate([np.array(v["image_points"]) for v in cj["views"]
                                        if len(v["image_points"]) >= 6])
                rad = np.hypot(exact[:, 0] - true.centre[0], exact[:, 1] - true.centre[1])
                n_complete = sum(bool(v["complete"]) for v in cj["views"])
                row = [str(n), str(seed), f"{len(views)} ({n_complete})",
                       f"{len(exact)} ({rad.min():.0f}–{rad.max():.0f})"]
                for model in ("mei", "scaramuzza"):
                    f = fit_mei(cs, cfg, False) if model == "mei" else fit_scaramuzza(cs, cfg)
                    mx, rms = synthetic.ray_error_deg(true, f.camera)
                    summary.setdefault((n, model), []).append(rms)
                    if model == "mei":
                        m = 2 * int(f.solution.inliers.sum())
                        floor = 0.2 * math.sqrt(2) * math.sqrt((m - f.solution.jac.shape[1]) / m)
                        row += [f"{f.rms:.4f} ({f.rms / floor:.3f})", f"{rms:.4f} ({mx:.4f})"]
                        free = np.ones(mei_fit.N_INTR, bool)
                        free[mei_fit.NAMES.index("s")] = False
                        st = bundle.adjust(mei_fit.project, mei_fit.from_camera(true), np.array(poses),
                                           bundle.Data.from_views(views), free, None)
                        _, rt = synthetic.ray_error_deg(true, mei_fit.to_camera(st, cs.image_size))
                        summary.setdefault((n, "mei from truth"), []).append(rt)
                        row.append(f"{rt:.4f}")
                    else:
                        row += [f"{f.rms:.4f} ({f.extra['degree']})", f"{rms:.4f} ({mx:.4f})"]
                lines.append("| " + " | ".join(row) + " |")
                print(lines[-1], flush=True)
    ray_summary(lines, summary)


def xi_profile_rows(cs, fit) -> list[str]:
    """The same corners with ξ fixed at 1 (parabolic mirror): its RMS and how far its rays are from the free fit's
    over the radii the boards cover (ξ, f and k1 are coupled: nearly the same ray map for different ξ)."""
    from omnitrack.camera.calibrate import bundle, mei_fit
    from omnitrack.config.calibrate import CalibrateConfig

    data = bundle.Data.from_views(cs.views)
    free = np.ones(mei_fit.N_INTR, bool)
    free[[mei_fit.NAMES.index("xi"), mei_fit.NAMES.index("s")]] = False
    i0 = fit.solution.intr.copy()
    i0[0] = 1.0
    s1 = bundle.adjust(mei_fit.project, i0, fit.solution.poses, data, free,
                       bundle.Robust.from_config(CalibrateConfig()))
    cam1 = mei_fit.to_camera(s1, cs.image_size)
    c = fit.camera.centre
    ro = np.hypot(data.obs[:, 0] - c[0], data.obs[:, 1] - c[1])
    w, h = cs.image_size
    px = np.stack(np.meshgrid(np.arange(0, w, 4), np.arange(0, h, 4)), -1).reshape(-1, 2).astype(float)
    r = np.hypot(px[:, 0] - c[0], px[:, 1] - c[1])
    px = px[(r >= ro.min()) & (r <= ro.max())]
    a, b = fit.camera.unproject(px), cam1.unproject(px)
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    a, b = a[ok], b[ok]
    U, _, Vt = np.linalg.svd(b.T @ a)
    b = b @ (U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt)
    ang = np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))
    n = len(data.obs)
    # likelihood-ratio statistic of ξ = 1 (Gaussian corner noise, σ² per coordinate from the free fit)
    lr = n * (s1.rms ** 2 - fit.rms ** 2) / (fit.rms ** 2 / 2.0)
    p = fit.param_values
    return [f"ξ analysis: free fit ξ {p[0]:.3f} ± {fit.param_std[0]:.3f} (formal), f {p[1]:.1f}, k1 {p[5]:+.3f}, "
            f"RMS {fit.rms:.4f} px; ξ fixed at 1: f {s1.intr[1]:.1f}, k1 {s1.intr[5]:+.3f}, RMS {s1.rms:.4f} px "
            f"(+{100 * (s1.rms / fit.rms - 1):.2f} %); ray difference between the two over the board radii "
            f"{ro.min():.0f}–{ro.max():.0f} px: RMS {math.sqrt(np.mean(ang ** 2)):.3f}°, max {ang.max():.3f}°; "
            f"likelihood-ratio statistic of ξ = 1: {lr:.1f} (χ²₁ 95 % = 3.84, 99 % = 6.63)."]


def rim_table(D: Path, lines: list[str]):
    from omnitrack.camera.calibrate import rim

    # (name, frames, reference centre or None, why, reference radius: a number from the data's author or the
    # profile kind measured about the reference centre)
    cases = [("VMRImage (10 frames)", D / "ocamcalib/images/VMRImage", (515.39, 382.28), "OCamCalib ALL2 centre",
              "intensity"),
             ("mei-paracatadioptric (10 frames)", D / "mei-paracatadioptric/images_png", (641.923, 518.569),
              "Mei toolbox initial estimate (1-based → 0-based)", "intensity"),
             ("pyomniunwarp v0.2", D / "pyomniunwarp-catadioptric/v0.2/example.jpg", (674.318875 + 300, 545.872616),
              "calib_results.txt centre + crop offset 300", (600.0, "author ROI max radius, calib_results.txt")),
             ("pyomniunwarp v0.1", D / "pyomniunwarp-catadioptric/v0.1/example.jpg",
              (608.819613 + 310, 489.624522 + 80), "scara.yaml centre + crop offset (310, 80)",
              (540.0, "author Rmax of panoramic_rectify(cropped, 540, 200) in the package example")),
             ("pyomniunwarp v0.1 (Mei centre)", D / "pyomniunwarp-catadioptric/v0.1/example.jpg",
              (616.8343 + 310, 518.7617 + 80), "mei.yaml centre + crop offset (310, 80); 30 px from scara.yaml's",
              (540.0, "as above")),
             ("opencv-omnidir (18 frames)", D / "opencv-omnidir/images", None, "none known", "texture")]
    lines += ["## Mirror-rim mode", "",
              "Reference radius: the data author's own unwarping radius where one is published (pyomniunwarp); "
              "otherwise the steepest step of the median-over-angles radial profile about the reference centre (or "
              "the detected centre when none is known) — of the intensity, or of the texture energy for "
              "opencv-omnidir, whose bright shaded wall gives a stronger intensity gradient than the rim. "
              "Fit RMS: residual of the inlier edge points to the fitted circle.", "",
              "Blind-disc centre: the centre of the separately fitted circle of the camera's own reflection (the blind "
              "disc), which lies on the mirror axis — an independent check of the rim centre.", "",
              "Scene extent: where the tangential texture of the mirrored scene ends (the rim is searched from just "
              "inside it outwards; on pyomniunwarp v0.1 the mirror's outer zone reflects the black housing, so the "
              "rim lies ~10 % beyond it).", "",
              "Rule: how the rim was chosen — 'blank outside' (the outermost consistent circle whose outside is plain "
              "out to the frame's edge: black housing or background), 'scene' (a housing, bevel or textured surround "
              "shows outside the mirror: the innermost consistent circle beyond the scene), 'texture' (no textured "
              "scene).", "",
              "| frames | centre found | reference centre | centre err px | blind-disc centre (dist to rim centre) | "
              "scene extent | rule | r_max | reference r | r err % | r_min | fit RMS px | rim inliers | centre ≤ 5 px | "
              "r ≤ 2 % |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, p, c, why, ref in cases:
        img = rim.mean_frame(p)
        det = rim.detect_rim(img)
        refc = c or det["centre"]
        hmax = math.hypot(*img.shape) / 2
        if isinstance(ref, str):
            rr = rim.profile_radius(img, refc, 0.7 * det["r_max"], min(1.3 * det["r_max"], hmax), kind=ref)
            rwhy = f"{ref} profile"
        else:
            rr, rwhy = ref
        dc = math.hypot(det["centre"][0] - refc[0], det["centre"][1] - refc[1]) if c else float("nan")
        bd = det.get("disc_centre")
        bds = "–" if bd is None else (f"({bd[0]:.1f}, {bd[1]:.1f}) "
                                      f"({math.hypot(bd[0] - det['centre'][0], bd[1] - det['centre'][1]):.1f})")
        rerr = 100 * (det['r_max'] - rr) / rr
        lines.append(f"| {name} | ({det['centre'][0]:.1f}, {det['centre'][1]:.1f}) | "
                     f"{'(%.1f, %.1f)' % c if c else '–'} ({why}) | {dc:.2f} | {bds} | {det['scene_radius']:.1f} | "
                     f"{det.get('rim_rule', '')} | "
                     f"{det['r_max']:.1f} | {rr:.1f} "
                     f"({rwhy}) | {rerr:+.2f} | {det['r_min']:.1f} | "
                     f"{det['rim_fit_rms_px']:.2f} | {det['rim_inlier_fraction']:.2f} | "
                     f"{'–' if not c else ('yes' if dc <= 5 else 'no')} | {'yes' if abs(rerr) <= 2 else 'no'} |")
        print(lines[-1], flush=True)
    lines.append("")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    ap.add_argument("--out", type=Path, default=Path("bench-results/calibration.md"))
    ap.add_argument("--skip-detection", action="store_true")
    a = ap.parse_args(argv)
    lines = ["# omnitrack calibrate — issue #4 figures", ""]
    reference_table(a.data, lines)
    synthetic_table(lines)
    synth_boards_table(lines)
    rim_table(a.data, lines)
    if not a.skip_detection:
        detection_table(a.data, lines)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"written {a.out}")


if __name__ == "__main__":
    main()
