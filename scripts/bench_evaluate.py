"""Benchmark `omnitrack evaluate`'s metrics: tracking (CLEAR + Identity + HOTA) and detection (AP, MR-FPPI) on
synthetic polar tracks — 10 000 frames × 10 people by default.

    python scripts/bench_evaluate.py [--frames 10000] [--people 10] [--out bench-results/evaluate.md]

Prints one markdown table row and appends it to --out (the header is written when the file is new).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from omnitrack.config.evaluate import EvaluateConfig
from omnitrack.evaluate import detection, tracking
from omnitrack.io.external import BoxSequence

HEADER = ("| date | frames | people | gt boxes | match | tracking s (CLEAR+ID+HOTA) | detection s (AP .5:.95 + LAMR)"
          " | HOTA | MOTA | IDF1 | AP50 | machine |\n|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---|\n")


def synth(frames: int, people: int, seed: int):
    rng = np.random.default_rng(seed)
    th0 = rng.uniform(0, 2 * math.pi, people)
    w = rng.normal(0, 0.01, people)
    r_in = rng.uniform(60, 200, people)
    f = np.repeat(np.arange(frames), people)
    p = np.tile(np.arange(people), frames)
    theta = (th0[p] + w[p] * f + 0.02 * np.sin(f / 50.0 + p)) % (2 * math.pi)
    gt_boxes = np.c_[theta, np.full(len(f), 0.25), r_in[p], r_in[p] + 80]
    gt = BoxSequence("bench", "polar", frames, f, gt_boxes, ids=p, centre=(512.0, 512.0))
    keep = rng.random(len(f)) < 0.95
    noise = rng.normal(0, [0.01, 0.01, 2.0, 2.0], (len(f), 4))
    tb = gt_boxes + noise
    tid = p.copy()
    swap = (f > frames // 2) & (p < 2)  # one id swap half way
    tid[swap] = 1 - p[swap]
    tid = tid + 100 * (f // 2000)  # ids restart every 2000 frames (IDSW/fragments)
    tr = BoxSequence("bench", "polar", frames, f[keep], tb[keep], ids=tid[keep], scores=np.ones(keep.sum()),
                     centre=(512.0, 512.0))
    nfp = frames // 3
    fp_f = rng.integers(0, frames, nfp)
    fp_b = np.c_[rng.uniform(0, 2 * math.pi, nfp), np.full(nfp, 0.25), rng.uniform(60, 200, nfp), np.zeros(nfp)]
    fp_b[:, 3] = fp_b[:, 2] + 80
    db = np.r_[tb[keep], fp_b]
    sc = np.r_[rng.normal(2, 1, keep.sum()), rng.normal(0, 1, nfp)]
    det = BoxSequence("bench", "polar", frames, np.r_[f[keep], fp_f], db, scores=sc, probs=1 / (1 + np.exp(-sc)),
                      centre=(512.0, 512.0))
    return gt, tr, det


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10000)
    ap.add_argument("--people", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="bench-results/evaluate.md")
    a = ap.parse_args(argv)
    cfg = EvaluateConfig()
    gt, tr, det = synth(a.frames, a.people, a.seed)
    t0 = time.perf_counter()
    m, _ = tracking.evaluate_tracking(gt, tr, "polar", min_visibility=cfg.min_visibility)
    t_trk = time.perf_counter() - t0
    t0 = time.perf_counter()
    dm = detection.match_detections(gt, det, "polar", cfg.ap_thresholds, cfg.iou_threshold,
                                    cfg.min_visibility, cfg.operating_threshold)
    d = detection.detection_metrics(dm, cfg.iou_threshold, cfg.fppi_min, cfg.fppi_max, cfg.fppi_points)
    t_det = time.perf_counter() - t0
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpu"
    row = (f"| {time.strftime('%Y-%m-%d')} | {a.frames} | {a.people} | {len(gt)} | polar | {t_trk:.2f} | "
           f"{t_det:.2f} | {m['HOTA']:.3f} | {m['MOTA']:.3f} | {m['IDF1']:.3f} | {d['AP50']:.3f} | {machine} |\n")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    new = not out.exists()
    with open(out, "a", encoding="utf-8") as fh:
        if new:
            fh.write(HEADER)
        fh.write(row)
    print(HEADER + row, end="")


if __name__ == "__main__":
    main()
