"""WEPDTOF check: real human trajectories in real overhead-fisheye geometry, tracked from degraded ground truth.

For each sequence of ``<data>/tracking-gt/WEPDTOF/*.json.gz`` (DAFTrack's reformatting of the WEPDTOF ground truth,
no images): estimate the fisheye centre from the radially oriented boxes (the image size is not in the files),
degrade the ground truth with a seeded detector model (10 % missed, 5 % false positives, centre jitter 5 % of the box
size), track with ``polar-pf`` and ``kalman-xy`` in detections-only mode, and score with ``omnitrack.evaluate``
(polar-box IoU ≥ 0.5, TrackEval definitions). Writes a markdown table.

    python scripts/wepdtof_tracking.py --out bench-results/wepdtof-tracking.md [--seq street_grocery ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import zlib
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data"


def load_sequence(path: Path):
    from omnitrack.io.external import read_daftrack_json

    gt = read_daftrack_json(path)
    # a few WEPDTOF frames repeat a person id (call_center): keep the first box of each (frame, id)
    key = gt.frame * (int(gt.ids.max()) + 1) + gt.ids
    _, first = np.unique(key, return_index=True)
    if len(first) != len(gt):
        m = np.zeros(len(gt), bool)
        m[first] = True
        gt = gt.select(m)
    return gt


def run_sequence(path: Path, cfg, seed: int = 0, trackers=("polar-pf", "kalman-xy")) -> dict:
    """Metrics per tracker for one sequence (a pure function of the file, the config and the seed)."""
    from omnitrack.evaluate.tracking import evaluate_tracking
    from omnitrack.io.external import BoxSequence, from_tracks_table
    from omnitrack.track.simulate import degrade_ground_truth, estimate_centre
    from omnitrack.track.tracker import track_sequence

    gt = load_sequence(path)
    centre = estimate_centre(gt.boxes)
    rng = np.random.default_rng([seed, zlib.crc32(gt.name.encode())])
    det = degrade_ground_truth(gt.frame, gt.boxes, centre, rng)
    gt_polar = BoxSequence(gt.name, "polar", gt.n_frames, gt.frame, gt.boxes_as("polar", centre), ids=gt.ids,
                           centre=centre)
    frames = range(int(gt.frame.min()), int(gt.frame.max()) + 1)
    out = {"sequence": gt.name, "frames": len(frames), "gt_ids": int(len(np.unique(gt.ids))),
           "centre": centre, "detections": int(len(det))}
    for name in trackers:
        c = dataclasses.replace(cfg, tracker=name)
        t0 = time.perf_counter()
        tr = track_sequence(det, c, centre, frames=frames, rng=np.random.default_rng(c.seed))
        dt = time.perf_counter() - t0
        m, _ = evaluate_tracking(gt_polar, from_tracks_table(gt.name, tr, gt.n_frames, centre), "polar",
                                 centre=centre, n_frames=gt.n_frames)
        out[name] = {"MOTA": m["MOTA"], "FP": m["FP"], "FN": m["FN"], "MOTP": m.get("MOTP"), "IDF1": m["IDF1"], "HOTA": m["HOTA"], "IDSW": m["IDSW"],
                     "tracks": int(len(np.unique(tr["track_id"]))) if len(tr) else 0, "fps": len(frames) / dt}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="shared data folder (has tracking-gt/)")
    ap.add_argument("--seq", nargs="*", default=None, help="sequence names (default: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=REPO / "bench-results" / "wepdtof-tracking.md")
    args = ap.parse_args(argv)
    from omnitrack.config.track import TrackConfig

    folder = args.data / "tracking-gt" / "WEPDTOF"
    files = sorted(folder.glob("*.json.gz"))
    if args.seq:
        files = [f for f in files if f.name.split(".")[0] in set(args.seq)]
    if not files:
        print(f"no WEPDTOF files under {folder}", file=sys.stderr)
        return 1
    cfg = TrackConfig()
    rows = []
    for f in files:
        r = run_sequence(f, cfg, seed=args.seed)
        rows.append(r)
        p, k = r["polar-pf"], r["kalman-xy"]
        print(f"{r['sequence']:20s} polar MOTA {p['MOTA']:.3f} IDF1 {p['IDF1']:.3f} HOTA {p['HOTA']:.3f} "
              f"IDSW {p['IDSW']:.0f} | kalman MOTA {k['MOTA']:.3f} IDF1 {k['IDF1']:.3f} HOTA {k['HOTA']:.3f} "
              f"IDSW {k['IDSW']:.0f}", flush=True)
    lines = ["# WEPDTOF tracking from degraded ground truth", "",
             f"Command: `python scripts/wepdtof_tracking.py --seed {args.seed}`  ",
             "Detector model: 10 % missed, 5 % false positives, centre jitter 5 % of the box size (seeded). "
             "Matching: polar-box IoU ≥ 0.5 about the estimated centre; metrics from `omnitrack.evaluate`.", "",
             "| sequence | frames | ids | centre (est.) | PF MOTA | PF IDF1 | PF HOTA | PF IDSW | KF MOTA | KF IDF1 "
             "| KF HOTA | KF IDSW |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        p, k = r["polar-pf"], r["kalman-xy"]
        lines.append(f"| {r['sequence']} | {r['frames']} | {r['gt_ids']} | ({r['centre'][0]:.0f}, "
                     f"{r['centre'][1]:.0f}) | {p['MOTA']:.3f} | {p['IDF1']:.3f} | {p['HOTA']:.3f} | {p['IDSW']:.0f} "
                     f"| {k['MOTA']:.3f} | {k['IDF1']:.3f} | {k['HOTA']:.3f} | {k['IDSW']:.0f} |")
    mean = {t: {m: float(np.mean([r[t][m] for r in rows])) for m in ("MOTA", "IDF1", "HOTA", "IDSW")}
            for t in ("polar-pf", "kalman-xy")}
    p, k = mean["polar-pf"], mean["kalman-xy"]
    lines.append(f"| **mean** | | | | **{p['MOTA']:.3f}** | **{p['IDF1']:.3f}** | **{p['HOTA']:.3f}** | "
                 f"{p['IDSW']:.1f} | **{k['MOTA']:.3f}** | **{k['IDF1']:.3f}** | **{k['HOTA']:.3f}** | "
                 f"{k['IDSW']:.1f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines[-1:]))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
