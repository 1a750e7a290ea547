"""Tracking speed: frames per second with 10 people and 200 particles each, one core, detections given (no decoding).

    python scripts/bench_track.py [--people 10] [--particles 200] [--frames 400] [--out bench-results/track.md]

Ten people walk around the camera centre on circles and radial zig-zags; the detections are their true polar boxes
with a little seeded jitter. Rows: polar-pf with a fixed particle count (exactly people × particles updates per
frame), polar-pf with the default adaptive count, and the kalman-xy baseline; then polar-pf with the appearance term
(the shipped default ram-hog model's Platt posterior at every particle's window, read from each frame's polar integral
histogram) on 640×640 frames of a mei camera (the synthetic demo preset) showing the same people as bright radial
bars: the frames are rendered into memory first (no decoding), the histogram and the window scoring are timed.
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


def synthetic_detections(people: int, frames: int, seed: int = 0, centre=(640.0, 640.0), scale: float = 1.0):
    """People on circles / radial zig-zags about ``centre``; ``scale`` shrinks radii and sizes (1 = a 1280 px
    frame)."""
    from omnitrack.io.tables import DETECTION_DTYPE

    rng = np.random.default_rng(seed)
    centre = tuple(map(float, centre))
    th0 = rng.uniform(0, 2 * math.pi, people)
    om = rng.uniform(-0.02, 0.02, people)
    r0 = rng.uniform(150, 500, people) * scale
    rows = []
    for f in range(frames):
        for i in range(people):
            th = (th0[i] + om[i] * f) % (2 * math.pi)
            r = r0[i] + 60 * scale * math.sin(0.01 * f + i)
            length = 0.25 * r + 40 * scale
            dth = 2 * math.asin(min(0.99, 25.0 * scale / r))
            rows.append((f, th + rng.normal(0, 0.003), dth, r - length / 2 + rng.normal(0, 2 * scale),
                         r + length / 2, 0, 0, 0.9, 0.9))
    t = np.array(rows, dtype=DETECTION_DTYPE)
    t["x"] = centre[0] + 0.5 * (t["r_in"] + t["r_out"]) * np.cos(t["theta"])
    t["y"] = centre[1] + 0.5 * (t["r_in"] + t["r_out"]) * np.sin(t["theta"])
    return t, centre


def bench(cfg, det, centre, frames, repeat: int = 3, appearance=None) -> tuple[float, int]:
    """Best-of-``repeat`` frames per second; ``appearance()`` makes a fresh appearance term per run."""
    from omnitrack.track.tracker import track_sequence

    best = math.inf
    n_ids = 0
    for _ in range(repeat):
        app = appearance() if appearance is not None else None
        t0 = time.perf_counter()
        tr = track_sequence(det, cfg, centre, frames=range(frames), rng=np.random.default_rng(cfg.seed),
                            appearance=app)
        best = min(best, time.perf_counter() - t0)
        n_ids = len(np.unique(tr["track_id"]))
    return frames / best, n_ids


# the synthetic demo preset's camera (omnitrack synth --preset demo): 640×640 mei, ceiling mount
DEMO_CAMERA = {"format": "omnitrack-camera", "version": 1, "model": "mei", "image_size": [640, 640],
               "centre": [319.5, 319.5], "annulus": [24.576, 307.2], "mount": "ceiling", "height_m": 2.9,
               "params": {"xi": 0.85, "fx": 210.9805484219653, "fy": 210.9805484219653, "s": 0.0, "k1": 0.0,
                          "k2": 0.0, "p1": 0.0, "p2": 0.0}}


def render_people(det, frames: int, size: int, centre, seed: int = 0) -> list[np.ndarray]:
    """Gray frames (float32) showing each detection as a bright radial bar on a noisy background."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    dx, dy = xx - centre[0], yy - centre[1]
    out = []
    for f in range(frames):
        img = 70.0 + 6.0 * rng.standard_normal((size, size)).astype(np.float32)
        for d in det[det["frame"] == f]:
            c, s = math.cos(d["theta"]), math.sin(d["theta"])
            along = dx * c + dy * s
            t = -dx * s + dy * c
            half_w = 0.5 * 0.5 * (d["r_in"] + d["r_out"]) * math.sin(0.5 * d["dtheta"]) * 2
            m = (np.abs(t) < half_w) & (along > d["r_in"]) & (along < d["r_out"])
            img[m] = 170.0
        out.append(img)
    return out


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
    # --- with the appearance term ------------------------------------------------------------------------------
    from omnitrack import camera as camera_mod
    from omnitrack.detect.model import DEFAULT_MODEL_DIR, Detector
    from omnitrack.track.appearance import appearance_for_camera

    cam = camera_mod.from_dict(DEMO_CAMERA)
    size = int(cam.image_size[0])
    det_a, centre_a = synthetic_detections(args.people, args.frames, centre=cam.centre, scale=0.45)
    imgs = render_people(det_a, args.frames, size, centre_a)
    model = Detector.load(DEFAULT_MODEL_DIR)
    made = []

    def make():
        made.append(appearance_for_camera(model, cam, imgs))
        return made[-1]

    make()(0, np.array([[0.0, 0.2, 50.0, 100.0]]))  # JIT warm-up
    fps_d, _ = bench(fixed, det_a, centre_a, args.frames)
    fps_a, ids = bench(fixed, det_a, centre_a, args.frames, appearance=make)
    app = made[-1]
    ms_h = 1000 * app.seconds_histogram / max(app.n_frames, 1)
    ms_w = 1000 * app.seconds_windows / max(app.n_frames, 1)
    lines += ["", f"With the appearance term ({size}×{size} mei camera of the demo preset, shipped default ram-hog "
                  f"model {model.spec_doc['feature_spec']['cells_radial']}×"
                  f"{model.spec_doc['feature_spec']['cells_angular']} cells, {model.spec_doc['dim']} dims; frames in "
                  f"memory, no decoding):", "",
              "| tracker | people | particles / person | fps | histogram ms / frame | window scoring ms / frame "
              "| windows / frame | tracks |", "|---|---|---|---|---|---|---|---|",
              f"| polar-pf, fixed N, detections only (same frames) | {args.people} | {n} | {fps_d:.0f} | — | — | — | "
              f"— |",
              f"| polar-pf, fixed N, detections + appearance | {args.people} | {n} | {fps_a:.0f} | {ms_h:.2f} | "
              f"{ms_w:.2f} | {app.n_windows / max(app.n_frames, 1):.0f} | {ids} |"]
    print("\n".join(lines[-2:]), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
