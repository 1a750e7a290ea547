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


def reference_table(D: Path, lines: list[str]):
    from omnitrack.camera.calibrate import corners as C
    from omnitrack.config.calibrate import CalibrateConfig

    HELDOUT_FOLDS = CalibrateConfig().heldout_folds

    d = json.loads((D / "ocamcalib/reference/CalibData_ALL2.json").read_text())
    lines += ["## OCamCalib sub-pixel corners (CalibData_ALL2.json) — Euclidean RMS px", "",
              "| set | views | mei (s=0) | mei (skew free) | scaramuzza (degree by CV) | scaramuzza deg 4 | best | "
              "anchor one / each | one ok | each ok | LOVO held-out mei / mei+skew / scaramuzza | LOVO picks | "
              f"{HELDOUT_FOLDS}-fold held-out (the stage's auto) | auto picks |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for rec in d["calibrations"]:
        name = rec["calib_name"]
        cs = C.from_ocamcalib_record(rec)
        f = fits_for(cs, heldout=True, folds=HELDOUT_FOLDS)
        kf = f["_kfold"]
        best = min(f["mei"].rms, f["mei+skew"].rms, f["scaramuzza"].rms)
        ho = {k: f[k].heldout_rms for k in ("mei", "mei+skew", "scaramuzza")}
        pick = min(ho, key=ho.get)
        one, each = ANCHORS[name]
        each_ok = max(f["mei"].rms, f["scaramuzza"].rms) <= each + 5e-4
        lines.append(f"| {name} | {len(cs.views)} | {f['mei'].rms:.4f} (ξ {f['mei'].camera.xi:.3f}) | "
                     f"{f['mei+skew'].rms:.4f} | {f['scaramuzza'].rms:.4f} (N={f['scaramuzza'].extra['degree']}) | "
                     f"{f['_scaramuzza_deg4_rms']:.4f} | {best:.4f} | {one} / {each} | "
                     f"{'yes' if best <= one + 5e-4 else 'no'} | {'yes' if each_ok else 'no'} | "
                     f"{ho['mei']:.4f} / {ho['mei+skew']:.4f} / {ho['scaramuzza']:.4f} | {pick} | "
                     f"{kf['mei']:.4f} / {kf['mei+skew']:.4f} / {kf['scaramuzza']:.4f} | {f['_kfold_pick']} |")
        print(lines[-1], flush=True)
    lines.append("")


def detection_table(D: Path, lines: list[str]):
    from omnitrack.camera.calibrate import corners as C

    lines += ["## Own corner detection on the raw images", "",
              "| set | images | views found | detectors | mei RMS (ξ) | mei+skew RMS | scaramuzza RMS (N) | detect s | "
              "fit s |", "|---|---|---|---|---|---|---|---|---|"]
    for name, (rel, pat, sq) in SETS.items():
        files = C.list_images(D / rel)
        t = time.perf_counter()
        cs = C.detect_folder(files, pat, sq)
        td = time.perf_counter() - t
        meth = {}
        for v in cs.method.values():
            meth[v] = meth.get(v, 0) + 1
        if len(cs.views) >= 3:
            f = fits_for(cs)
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
    lines.append("")


def synthetic_table(lines: list[str]):
    from omnitrack.camera import MeiCamera
    from omnitrack.camera.calibrate import fit_mei, fit_scaramuzza, synthetic
    from omnitrack.config.calibrate import CalibrateConfig

    cfg = CalibrateConfig()

    true = MeiCamera(xi=1.1, fx=280.0, fy=279.0, k1=0.05, k2=0.01, image_size=(1024, 768), centre=(515.3, 384.7),
                     annulus=(60, 370))
    a0, a1 = (float(v) for v in true.ray_angle(np.array([63.0, 367.0])))
    lines += ["## Synthetic boards (true Mei camera, 9x6 boards spread over the annulus, σ = 0.2 px per coordinate)",
              "", "Protocols: 20 boards (the benchmark's), and 30 boards (the ray error is noise-limited: it falls "
              "roughly as 1/√boards). Every seed of each protocol is listed.", "",
              "| boards | seed | model | RMS px | noise floor px | ratio | ray err RMS deg (aligned) | max deg | "
              "RMS deg (raw frame) |", "|---|---|---|---|---|---|---|---|---|"]
    for n_boards, seed in [(20, s) for s in (0, 1, 2)] + [(30, s) for s in (0, 1, 2)]:
        cs, _ = synthetic.board_views(true, n_boards, (9, 6), 30.0, 0.2, np.random.default_rng(seed),
                                      distance=(135.0, 324.0), angle_range=(a0, a1), max_tilt_deg=50)
        for fn in (lambda c: fit_mei(c, cfg, False), lambda c: fit_scaramuzza(c, cfg)):
            f = fn(cs)
            m = f.solution.residuals.size
            floor = 0.2 * math.sqrt(2) * math.sqrt((m - f.solution.jac.shape[1]) / m)
            mx, rms = synthetic.ray_error_deg(true, f.camera)
            _, rraw = synthetic.ray_error_deg(true, f.camera, align=False)
            lines.append(f"| {n_boards} | {seed} | {f.model} | {f.rms:.4f} | {floor:.4f} | {f.rms / floor:.3f} | {rms:.4f} | "
                         f"{mx:.4f} | {rraw:.4f} |")
            print(lines[-1], flush=True)
    lines.append("")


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
             ("opencv-omnidir (18 frames)", D / "opencv-omnidir/images", None, "none known", "texture")]
    lines += ["## Mirror-rim mode", "",
              "Reference radius: the data author's own unwarping radius where one is published (pyomniunwarp); "
              "otherwise the steepest step of the median-over-angles radial profile about the reference centre (or "
              "the detected centre when none is known) — of the intensity, or of the texture energy for "
              "opencv-omnidir, whose bright shaded wall gives a stronger intensity gradient than the rim. "
              "Fit RMS: residual of the inlier edge points to the fitted circle.", "",
              "| frames | centre found | reference centre | centre err px | r_max | reference r | r err % | r_min | "
              "fit RMS px | rim inliers |",
              "|---|---|---|---|---|---|---|---|---|---|"]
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
        lines.append(f"| {name} | ({det['centre'][0]:.1f}, {det['centre'][1]:.1f}) | "
                     f"{'(%.1f, %.1f)' % c if c else '–'} ({why}) | {dc:.2f} | {det['r_max']:.1f} | {rr:.1f} "
                     f"({rwhy}) | {100 * (det['r_max'] - rr) / rr:+.2f} | {det['r_min']:.1f} | "
                     f"{det['rim_fit_rms_px']:.2f} | {det['rim_inlier_fraction']:.2f} |")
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
    rim_table(a.data, lines)
    if not a.skip_detection:
        detection_table(a.data, lines)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"written {a.out}")


if __name__ == "__main__":
    main()
