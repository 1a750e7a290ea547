"""Contour-stage kernels: omnitrack's exact Euclidean distance transform (numba, with the nearest edge pixel of every
pixel) against OpenCV's in the same process, and the oriented chamfer matcher's throughput.

    NUMBA_NUM_THREADS=1 python scripts/bench_chamfer.py [--out bench-results/chamfer.md] [--repeat 15]

Peers: ``cv2.distanceTransform(DIST_L2, DIST_MASK_PRECISE)`` (exact, distances only) and
``cv2.distanceTransformWithLabels(DIST_L2, 5, DIST_LABEL_PIXEL)`` (the 5×5 chamfer approximation, with the nearest
edge pixel's label: what oriented chamfer matching needs). Edge maps: Canny of rendered clutter scenes (lines and
ellipses) and random dot maps, at 640×640 and 1280×960. Each figure is the fastest of ``--repeat`` calls (the machine
may be shared). OpenCV is pinned to one thread.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def _scene(w, h, n, seed):
    import cv2
    import numpy as np

    rng = np.random.default_rng(seed)
    img = np.full((h, w), 70, np.uint8)
    for _ in range(n):
        if rng.random() < 0.5:
            p = rng.integers(0, (w, h), size=(2, 2))
            cv2.line(img, tuple(map(int, p[0])), tuple(map(int, p[1])), int(rng.integers(0, 255)), 2)
        else:
            c = tuple(map(int, rng.integers(0, (w, h))))
            ax = tuple(map(int, rng.integers(5, 40, 2)))
            cv2.ellipse(img, c, ax, float(rng.uniform(0, 180)), 0, 360, int(rng.integers(0, 255)), -1)
    return cv2.Canny(img, 50, 120)


def _best(fn, repeat):
    fn()
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return 1000 * best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("bench-results/chamfer.md"))
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args(argv)

    import cv2
    import numpy as np

    cv2.setNumThreads(1)
    from omnitrack.detect import contour as C
    from omnitrack.kernels import chamfer as KC

    rng = np.random.default_rng(0)
    maps = []
    for w, h in ((640, 640), (1280, 960)):
        maps.append((f"{w}×{h} clutter scene (Canny)", _scene(w, h, 60 * w // 640, 1)))
        for dens in (0.01, 0.05):
            maps.append((f"{w}×{h} random dots {dens:.0%}", ((rng.random((h, w)) < dens) * 255).astype(np.uint8)))
    lines = ["# Contour-stage kernels (one thread)", "",
             f"Command: `NUMBA_NUM_THREADS=1 python scripts/bench_chamfer.py --repeat {args.repeat}` (fastest of "
             f"{args.repeat} calls each)", "",
             "| edge map | edge pixels | omnitrack edt (exact + nearest) ms | cv2 PRECISE (exact, no labels) ms | "
             "ratio | cv2 5×5 + labels ms | ratio | max |error| vs cv2 PRECISE px |",
             "|---|---|---|---|---|---|---|---|"]
    for name, e in maps:
        inv = (e == 0).astype(np.uint8)
        t_ours = _best(lambda: KC.edt(e), args.repeat)
        t_cv = _best(lambda: cv2.distanceTransform(inv, cv2.DIST_L2, cv2.DIST_MASK_PRECISE), args.repeat)
        t_lab = _best(lambda: cv2.distanceTransformWithLabels(inv, cv2.DIST_L2, 5,
                                                              labelType=cv2.DIST_LABEL_PIXEL), args.repeat)
        err = float(np.abs(KC.edt(e)[0] - cv2.distanceTransform(inv, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)).max())
        lines.append(f"| {name} | {int((e > 0).sum())} | {t_ours:.2f} | {t_cv:.2f} | {t_cv / t_ours:.2f}× | "
                     f"{t_lab:.2f} | {t_lab / t_ours:.2f}× | {err:.2g} |")
        print(lines[-1], file=sys.stderr)
    # the matcher: 50 boxes × 30 fragments of 24 points, 5 × 5 offsets, on the 640² clutter scene
    e = maps[0][1]
    ef = C.edge_frame_of(e, cv2.Sobel(e, cv2.CV_16S, 1, 0), cv2.Sobel(e, cv2.CV_16S, 0, 1))
    nb_, nk, npt = 50, 30, 24
    boxes = np.stack([rng.uniform(0, 2 * np.pi, nb_), np.full(nb_, 0.5), rng.uniform(60, 120, nb_),
                      np.zeros(nb_)], axis=1)
    boxes[:, 3] = boxes[:, 2] + 60
    pts = np.stack([rng.random(nk * npt), rng.random(nk * npt), rng.uniform(0, np.pi, nk * npt)], axis=1)
    starts = np.arange(0, nk * npt + 1, npt, dtype=np.int64)
    params = C.ContourParams()
    t_m = _best(lambda: C.match_fragments(ef, boxes, (320.0, 320.0), False, pts, starts, params), args.repeat)
    n_eval = nb_ * nk * npt * len(params.offsets()) ** 2
    lines += ["", f"Oriented chamfer matching: {nb_} boxes × {nk} fragments × {npt} points × "
                  f"{len(params.offsets())}² offsets = {n_eval:,} point look-ups in {t_m:.2f} ms "
                  f"({1e6 * t_m / n_eval:.1f} ns each)."]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
