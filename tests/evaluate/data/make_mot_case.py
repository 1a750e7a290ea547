"""Regenerate the synthetic MOTChallenge-layout fixtures of tests/evaluate (deterministic, seed 2024).

    /work/venv/bin/python tests/evaluate/data/make_mot_case.py tests/evaluate/data/mot

Writes <out>/gt/<seq>/gt/gt.txt + seqinfo.ini, <out>/gt/seqmaps/MOT17-train.txt and <out>/trackers/<seq>.txt for
two sequences:
- walk3: 3 people, 50 frames, one tracker dropout (person 2, frames 20-27, resuming with a new id),
  an ID swap between people 1 and 3 from frame 30 on, a 4-frame false-positive track, box jitter;
- pair2: 2 people, 30 frames, one person's track lags (IoU < 0.5 for frames 10-12), one short fragment.
The golden numbers in test_trackeval_golden.py were computed on these files with TrackEval 1.3.0 (see README).
"""

import sys
from pathlib import Path

import numpy as np


def people_walk3(rng):
    T = 50
    rows_gt, rows_tr = [], []
    starts = np.array([[100., 200.], [400., 220.], [250., 500.]])
    vel = np.array([[6., 1.], [-3., 4.], [2., -5.]])
    size = np.array([[40., 100.], [45., 110.], [38., 95.]])
    for t in range(T):
        for p in range(3):
            x, y = starts[p] + vel[p] * t
            w, h = size[p]
            gid = p + 1
            rows_gt.append((t + 1, gid, x, y, w, h, 1, 1, 1.0))
            if p == 1 and 20 <= t <= 27:
                continue  # dropout
            tid = {1: 11, 2: 12, 3: 13}[gid]
            if p == 1 and t > 27:
                tid = 22  # resumes under a new id
            if t >= 30 and gid in (1, 3):
                tid = 13 if gid == 1 else 11  # id swap
            j = rng.normal(0, 2.0, 4)
            rows_tr.append((t + 1, tid, x + j[0], y + j[1], w + j[2], h + j[3], 0.9, -1, -1, -1))
        if 5 <= t < 9:
            rows_tr.append((t + 1, 99, 600 + 3 * t, 50., 40., 90., 0.4, -1, -1, -1))
    return T, rows_gt, rows_tr


def people_pair2(rng):
    T = 30
    rows_gt, rows_tr = [], []
    for t in range(T):
        for p in range(2):
            x, y = (50. + 5 * t, 60.) if p == 0 else (300., 80. + 4 * t)
            w, h = (30., 80.) if p == 0 else (35., 90.)
            rows_gt.append((t + 1, p + 1, x, y, w, h, 1, 1, 1.0))
            j = rng.normal(0, 1.5, 4)
            if p == 0 and 10 <= t <= 12:
                x += 22.0  # lag: IoU below 0.5
            tid = 5 if p == 0 else (6 if t < 18 else 7)
            if p == 1 and 18 <= t <= 19:
                continue
            rows_tr.append((t + 1, tid, x + j[0], y + j[1], w + j[2], h + j[3], 0.8, -1, -1, -1))
    return T, rows_gt, rows_tr


def main(out: Path):
    rng = np.random.default_rng(2024)
    seqs = {"walk3": people_walk3(rng), "pair2": people_pair2(rng)}
    (out / "gt" / "seqmaps").mkdir(parents=True, exist_ok=True)
    (out / "trackers").mkdir(parents=True, exist_ok=True)
    (out / "gt" / "seqmaps" / "MOT17-train.txt").write_text("name\n" + "".join(f"{s}\n" for s in seqs))
    for name, (T, g, tr) in seqs.items():
        d = out / "gt" / name
        (d / "gt").mkdir(parents=True, exist_ok=True)
        (d / "seqinfo.ini").write_text(f"[Sequence]\nname={name}\nframeRate=10\nseqLength={T}\n"
                                       f"imWidth=1000\nimHeight=800\nimExt=.jpg\n")
        (d / "gt" / "gt.txt").write_text("".join(
            f"{r[0]},{r[1]},{r[2]:.2f},{r[3]:.2f},{r[4]:.2f},{r[5]:.2f},{r[6]},{r[7]},{r[8]}\n" for r in g))
        (out / "trackers" / f"{name}.txt").write_text("".join(
            f"{r[0]},{r[1]},{r[2]:.2f},{r[3]:.2f},{r[4]:.2f},{r[5]:.2f},{r[6]},-1,-1,-1\n" for r in tr))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
