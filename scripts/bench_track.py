"""Tracking speed: frames per second with 10 people and 200 particles each, one core, detections given (no decoding).

    python scripts/bench_track.py [--people 10] [--particles 200] [--frames 400] [--out bench-results/track.md]

Ten people walk around the camera centre on circles and radial zig-zags; the detections are their true polar boxes
with a little seeded jitter. Rows: polar-pf with a fixed particle count (exactly people × particles updates per
frame), polar-pf with the default adaptive count, and the kalman-xy baseline.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import platform
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def synthetic_detections(people: int, frames: int, seed: int = 0):
    from omnitrack.io.tables import DETECTION_DTYPE

    rng = np.random.default_rng(seed)
    centre = (640.0, 640.0)
    th0 = rng.uniform(0, 2 * math.pi, people)
    om = rng.uniform(-0.02, 0.02, people)
    r0 = rng.uniform(150, 500, people)
    rows = []
    for f in range(frames):
        for i in range(people):
            th = (th0[i] + om[i] * f) % (2 * math.pi)
            r = r0[i] + 60 * math.sin(0.01 * f + i)
            length = 0.25 * r + 40
            dth = 2 * math.asin(min(0.99, 25.0 / r))
            rows.append((f, th + rng.normal(0, 0.003), dth, r - length / 2 + rng.normal(0, 2), r + length / 2, 0, 0,
                         0.9, 0.9))
    t = np.array(rows, dtype=DETECTION_DTYPE)
    t["x"] = centre[0] + 0.5 * (t["r_in"] + t["r_out"]) * np.cos(t["theta"])
    t["y"] = centre[1] + 0.5 * (t["r_in"] + t["r_out"]) * np.sin(t["theta"])
    return t, centre


def bench(cfg, det, centre, frames, repeat: int = 3) -> tuple[float, int]:
    from omnitrack.track.tracker import track_sequence

    best = math.inf
    n_ids = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        tr = track_sequence(det, cfg, centre, frames=range(frames), rng=np.random.default_rng(cfg.seed))
        best = min(best, time.perf_counter() - t0)
        n_ids = len(np.unique(tr["track_id"]))
    return frames / best, n_ids


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--people", type=int, default=10)
    ap.add_argument("--particles", type=int, default=200)
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--out", type=Path, default=REPO / "bench-results" / "track.md")
    args = ap.parse_args(argv)
    from omnitrack.config.track import TrackConfig

    det, centre = synthetic_detections(args.people, args.frames)
    n = args.particles
    fixed = TrackConfig(n_particles=n, n_min=n, n_max=n, adapt_particles="off")
    rows = [("polar-pf, fixed N", fixed, n), ("polar-pf, adaptive N (defaults)", TrackConfig(), None),
            ("kalman-xy", dataclasses.replace(TrackConfig(), tracker="kalman-xy"), None)]
    lines = ["# Tracking speed", "",
             f"Command: `python scripts/bench_track.py --people {args.people} --particles {n} --frames {args.frames}`"
             f"  ", f"Machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
             f"one process (best of 3). Goal: ≥ 200 fps with 10 people × 200 particles.", "",
             "| tracker | people | particles / person | fps | particle updates / s | tracks |", "|---|---|---|---|---|---|"]
    for name, cfg, npart in rows:
        fps, ids = bench(cfg, det, centre, args.frames)
        upd = f"{fps * args.people * npart:,.0f}" if npart else "—"
        lines.append(f"| {name} | {args.people} | {npart or ('adaptive' if 'polar' in name else '—')} | {fps:.0f} | "
                     f"{upd} | {ids} |")
        print(lines[-1], flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
