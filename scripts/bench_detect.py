"""Detection speed: the RAM polar scan against the unwrap + OpenCV HOG baseline on the same 640×640 frames, in one
process, in the same run (frames decoded into memory first; decoding is not timed).

    python scripts/bench_detect.py --dataset DATA --workspace WS [--frames 40] [--out bench-results/detect.md]

Models: WS/models/<method>/ for each method (the shipped default model for ram-hog when WS has none). Single
thread: numba kernels are serial; OpenCV is pinned to one thread (cv2.setNumThreads(1)).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--workspace", required=True, type=Path)
    ap.add_argument("--methods", default="ram-hog,ram-gradcode,ram-haar,unwrap-hog")
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--out", type=Path, default=Path("bench-results/detect.md"))
    args = ap.parse_args(argv)

    import cv2
    import numpy as np

    cv2.setNumThreads(1)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)  # numpy's BLAS (the haar path's matrix product) on one thread too
    from omnitrack import camera as camera_mod
    from omnitrack import config
    from omnitrack.detect.model import Detector, build, resolve_model
    from omnitrack.features.dataset import read_dataset
    from omnitrack.features.sampling import gray_of
    from omnitrack.io.frames import open_source
    from omnitrack.workspace import Workspace

    ws = Workspace(args.workspace)
    cfg = config.load(None)
    seqs = [s for s in read_dataset(args.dataset, split=None)]
    cam = camera_mod.load(seqs[0].camera)
    frames = []
    for s in seqs:
        if str(s.camera) != str(seqs[0].camera):
            continue
        for fr in open_source(s.source).frames(step=5):
            frames.append(gray_of(fr.image))
            if len(frames) >= args.frames:
                break
        if len(frames) >= args.frames:
            break
    rows = {}
    for method in args.methods.split(","):
        try:
            mdir = resolve_model(ws, "", method)
        except Exception as exc:  # noqa: BLE001
            print(f"skip {method}: {exc}", file=sys.stderr)
            continue
        det = Detector.load(mdir)
        scanner = build(det, cam, cfg.replace("detect", method=method).detect)
        scanner.detect(frames[0])  # JIT warm-up / OpenCV init
        tm: dict[str, float] = {}
        t0 = time.perf_counter()
        c0 = time.process_time()
        n_det = 0
        for g in frames:
            b, _, _ = scanner.detect(g, tm)
            n_det += len(b)
        el = time.perf_counter() - t0
        cpu = time.process_time() - c0
        nwin = getattr(scanner, "n_windows", None)
        rows[method] = {"fps": len(frames) / el, "ms": 1000 * el / len(frames), "cpu_ms": 1000 * cpu / len(frames),
                        "split": {k: 1000 * v / len(frames) for k, v in tm.items()}, "windows": nwin,
                        "det_per_frame": n_det / len(frames)}
        print(method, rows[method], file=sys.stderr)
    w, h = cam.image_size
    lines = [f"# Detection speed ({w}×{h}, {len(frames)} frames of {args.dataset}, one process, one thread)", "",
             f"Command: `python scripts/bench_detect.py --dataset {args.dataset} --workspace {args.workspace} "
             f"--frames {args.frames}`", "",
             "Wall-clock ms split per stage; CPU ms = process time per frame (the machine may be shared: CPU time is "
             "the figure that does not depend on other load). RAM: gradients are computed inside the binning pass; "
             "cell look-ups, block normalisation and SVM dot products are one fused loop with the cascade; "
             "NMS includes the local width/shift search.", "",
             "| method | fps (wall) | ms/frame (wall) | CPU ms/frame | fps (CPU) | gradients+binning | integral "
             "| cell look-ups + SVM | remap | HOG+SVM (OpenCV) | NMS | windows/frame | ratio vs unwrap-hog (CPU) |",
             "|---|" + "---|" * 12]
    base = rows.get("unwrap-hog", {}).get("cpu_ms")
    for m, r in rows.items():
        s = r["split"]
        ratio = f"{base / r['cpu_ms']:.2f}×" if base else "—"

        def c(*keys):
            v = [s[k] for k in keys if k in s]
            return f"{sum(v):.2f}" if v else "—"
        lines.append(f"| {m} | {r['fps']:.1f} | {r['ms']:.1f} | {r['cpu_ms']:.1f} | {1000 / r['cpu_ms']:.1f} | "
                     f"{c('gradients', 'binning')} | {c('integral')} | {c('lookups', 'svm', 'lookups+svm')} | "
                     f"{c('remap')} | {c('hog+svm')} | {c('nms')} | {r['windows'] or '—'} | {ratio} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    _ = np
    return 0


if __name__ == "__main__":
    sys.exit(main())
