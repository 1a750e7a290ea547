"""Detection speed: the RAM polar scan against the unwrap + OpenCV HOG baseline on the same 640×640 frames, in one
process, in the same run (frames decoded into memory first; decoding is not timed).

    NUMBA_NUM_THREADS=1 python scripts/bench_detect.py --dataset DATA --workspace WS [--frames 40]
        [--modalities visible,thermal] [--methods ram-hog,...] [--out bench-results/detect.md]

Visible and thermal frames are timed separately, each read as the detect stage reads it (``gray_of(frame, spec)``):
visible frames as 8-bit colour for a colour-gradient model (a model trained without colour gradients is run with
its spec's ``colour`` set when the config's ``features.colour_gradients`` is on, so the timing is the colour path's),
thermal frames as gray. The ratio column is to unwrap-hog on the same frames.

Models: WS/models/<method>/ for each method (the shipped default model for ram-hog when WS has none). Single
thread: numba kernels are serial; OpenCV is pinned to one thread (cv2.setNumThreads(1)).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--workspace", required=True, type=Path)
    ap.add_argument("--methods", default="ram-hog,ram-gradcode,ram-haar,unwrap-hog")
    ap.add_argument("--frames", type=int, default=40, help="frames per modality")
    ap.add_argument("--modalities", default="visible,thermal")
    ap.add_argument("--model", action="append", default=[], metavar="METHOD=DIR",
                    help="model folder of a method instead of WS/models/<method> (repeatable)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="passes over the frames per method; the table gives the fastest pass by CPU time (the "
                         "machine may be shared: the fastest pass is the one least disturbed)")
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

    def raw_frames(modality):
        """Up to --frames decoded frames (every 5th) of the sequences of one modality on the first camera."""
        out = []
        for s in seqs:
            if str(s.camera) != str(seqs[0].camera) or not str(s.modality or "").startswith(modality):
                continue
            for fr in open_source(s.source).frames(step=5):
                out.append(fr.image)
                if len(out) >= args.frames:
                    return out
        return out

    overrides = {}
    for item in args.model:
        m, sep, d = item.partition("=")
        if not sep or not d:
            ap.error(f"--model {item!r}: give METHOD=DIR, e.g. ram-hog=WS/models/ram-hog")
        overrides[m] = Path(d)
    rows = {}
    load0 = os.getloadavg()
    for modality in args.modalities.split(","):
        raw = raw_frames(modality)
        if not raw:
            print(f"skip {modality}: no {modality} sequence in {args.dataset}", file=sys.stderr)
            continue
        for method in args.methods.split(","):
            try:
                mdir = overrides.get(method) or resolve_model(ws, "", method)
            except Exception as exc:  # noqa: BLE001
                print(f"skip {method}: {exc}", file=sys.stderr)
                continue
            det = Detector.load(mdir)
            fs = det.spec_doc["feature_spec"]
            note = ""
            if (modality == "visible" and fs.get("descriptor") in ("ram-hog", "ram-gradcode") and not fs.get("colour")
                    and cfg.extract_features.colour_gradients):
                # a model trained before colour gradients: its extractor run as a colour model would be (the scan
                # does the same work whatever the weights; the cascade's rejection rate may differ)
                det.spec_doc["feature_spec"] = dict(fs, colour=True)
                note = " (colour spec forced)"
            scanner = build(det, cam, cfg.replace("detect", method=method).detect)
            frames = [gray_of(im, getattr(getattr(scanner, "ex", None), "spec", None)) for im in raw]  # as the detect stage reads them
            kind = "colour" if frames[0].ndim == 3 else "gray"
            scanner.detect(frames[0])  # JIT warm-up / OpenCV init
            # every BLAS now loaded (scipy's, which the scan kernel's matrix products call, loads with numba's
            # first np.dot) runs on one thread too
            threadpool_limits(1)
            best = None
            for _ in range(max(1, args.repeat)):
                tm: dict[str, float] = {}
                t0 = time.perf_counter()
                c0 = time.process_time()
                n_det = 0
                for g in frames:
                    b, _, _ = scanner.detect(g, tm)
                    n_det += len(b)
                el = time.perf_counter() - t0
                cpu = time.process_time() - c0
                if best is None or cpu < best[1]:
                    best = (el, cpu, tm, n_det)
            el, cpu, tm, n_det = best
            nwin = getattr(scanner, "n_windows", None)
            r = {"fps": len(frames) / el, "ms": 1000 * el / len(frames), "cpu_ms": 1000 * cpu / len(frames),
                 "split": {k: 1000 * v / len(frames) for k, v in tm.items()}, "windows": nwin,
                 "det_per_frame": n_det / len(frames), "n": len(frames), "input": kind + note}
            rows[(modality, method)] = r
            print(modality, method, r, file=sys.stderr)
    w, h = cam.image_size
    models = "".join(f" --model {m}={d}" for m, d in overrides.items())
    lines = [f"# Detection speed ({w}×{h}, up to {args.frames} frames per modality of {args.dataset}, one process, "
             f"one thread)", "",
             f"Command: `NUMBA_NUM_THREADS=1 python scripts/bench_detect.py --dataset {args.dataset} --workspace "
             f"{args.workspace} --frames {args.frames} --repeat {args.repeat}{models}` (each figure: the fastest of "
             f"{args.repeat} passes over the frames, by CPU time)", "",
             "Visible and thermal frames are benchmarked separately, each as the detect stage reads it "
             "(`gray_of(frame, spec)`: the 8-bit BGR frame for a colour-gradient ram-hog / ram-gradcode model, float32 "
             "gray otherwise, thermal frames always gray); the ratio is to unwrap-hog on the same frames. "
             "Wall-clock ms split per stage; CPU ms = process time per frame (the machine may be shared: CPU time is "
             "the figure that does not depend on other load). RAM: gradients (per colour channel on colour input) are "
             "computed inside the binning + integral pass (one figure); cell look-ups, block normalisation and SVM "
             "dot products are one fused kernel call per frame with the cascade; NMS includes the local width/shift "
             "and radial searches and the box regression with its rescoring (split in the second table); contour stage = edge map, distance transform and "
             "chamfer matching of the post-NMS detections (omnitrack.detect.contour; only for a model that has one).",
             "",
             "| frames | method | input | fps (wall) | ms/frame (wall) | CPU ms/frame | fps (CPU) | gradients+binning"
             "+integral | cell look-ups + SVM | remap | HOG+SVM (OpenCV) | NMS | contour stage | windows/frame "
             "| ratio vs unwrap-hog (CPU) |",
             "|---|" + "---|" * 14]
    for (mod, m), r in rows.items():
        s = r["split"]
        base = rows.get((mod, "unwrap-hog"), {}).get("cpu_ms")
        ratio = f"{base / r['cpu_ms']:.2f}×" if base else "—"

        def c(*keys):
            v = [s[k] for k in keys if k in s]
            return f"{sum(v):.2f}" if v else "—"
        lines.append(f"| {mod} ({r['n']}) | {m} | {r['input']} | {r['fps']:.1f} | {r['ms']:.1f} | {r['cpu_ms']:.1f} | "
                     f"{1000 / r['cpu_ms']:.1f} | {c('gradients', 'binning', 'integral')} | "
                     f"{c('lookups', 'svm', 'lookups+svm')} | {c('remap')} | {c('hog+svm')} | {c('nms')} | "
                     f"{c('contour')} | "
                     f"{r['windows'] or '—'} | {ratio} |")
    post = [(k, r) for k, r in rows.items() if "post.nms" in r["split"]]
    if post:
        lines += ["", "RAM post-processing (the NMS column above), wall ms per frame:", "",
                  "| frames | method | floor + polar NMS | width / shift search | radial search "
                  "| box regression + rescoring | threshold + suppression | detections/frame |", "|---|" + "---|" * 7]
        for (mod, m), r in post:
            s = r["split"]
            lines.append(f"| {mod} ({r['n']}) | {m} | {s['post.nms']:.2f} | {s.get('post.local', 0.0):.2f} | "
                         f"{s.get('post.radial', 0.0):.2f} | {s.get('post.boxreg', 0.0):.2f} | "
                         f"{s.get('post.suppress', 0.0):.2f} | "
                         f"{r['det_per_frame']:.1f} |")
    load1 = os.getloadavg()
    lines += ["", f"Load average (1, 5, 15 min) at start {load0[0]:.2f}, {load0[1]:.2f}, {load0[2]:.2f}; at end "
              f"{load1[0]:.2f}, {load1[1]:.2f}, {load1[2]:.2f} ({os.cpu_count()} cores)."]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    _ = np
    return 0


if __name__ == "__main__":
    sys.exit(main())
