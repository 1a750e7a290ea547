"""Benchmark: calibration time for 20 synthetic boards at 1024×768 (corners given, one core).

    python scripts/bench_calibrate.py [--out bench-results/calibrate.md] [--boards 20] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="bench-results/calibrate.md")
    ap.add_argument("--boards", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    from omnitrack.camera import MeiCamera
    from omnitrack.camera.calibrate import fit_mei, fit_scaramuzza, calibrate_corners, synthetic
    from omnitrack.config.calibrate import CalibrateConfig
    cfg = CalibrateConfig()
    HELDOUT_FOLDS = cfg.heldout_folds

    true = MeiCamera(xi=1.1, fx=280.0, fy=279.0, k1=0.05, k2=0.01, image_size=(1024, 768), centre=(515.3, 384.7),
                     annulus=(60, 370))
    a0, a1 = (float(v) for v in true.ray_angle(np.array([63.0, 367.0])))
    cs, _ = synthetic.board_views(true, a.boards, (9, 6), 30.0, 0.2, np.random.default_rng(a.seed),
                                  distance=(135.0, 324.0), angle_range=(a0, a1), max_tilt_deg=50)
    rows = []
    for name, fn in (("mei", lambda: fit_mei(cs, cfg, cfg.fit_skew)), ("scaramuzza", lambda: fit_scaramuzza(cs, cfg)),
                     ("auto (mei, mei+skew, scaramuzza + leave-one-view-out)", lambda: calibrate_corners(cs, cfg)[0]),
                     (f"auto, {HELDOUT_FOLDS}-fold held-out (the stage's setting)",
                      lambda: calibrate_corners(cs, cfg, heldout_folds=HELDOUT_FOLDS)[0])):
        t, c = time.perf_counter(), time.process_time()
        fit = fn()
        dt, dc = time.perf_counter() - t, time.process_time() - c
        mx, rms = synthetic.ray_error_deg(true, fit.camera)
        rows.append((name, dt, dc, fit.model, fit.rms, rms, mx))
        print(f"{name}: {dt:.2f} s wall, {dc:.2f} s CPU, rms {fit.rms:.4f} px, ray err rms {rms:.4f} deg, max {mx:.4f} deg", flush=True)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# calibrate benchmark: {a.boards} synthetic 9x6 boards, 1024x768, sigma 0.2 px, one BLAS thread", "",
             f"Load average at the start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (the CPU time is the "
             "one-core figure; the wall time grows with the machine's load).", "",
             "| fit | wall (s) | CPU (s) | model | RMS (px) | ray error RMS (deg) | ray error max (deg) |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {n} | {dt:.2f} | {dc:.2f} | {m} | {r:.4f} | {er:.4f} | {em:.4f} |"
              for n, dt, dc, m, r, er, em in rows]
    out.write_text("\n".join(lines) + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
