"""AP50 table of the detectors on a held-out synthetic test split: every method on the same frames.

    python scripts/detection_figures.py --dataset DATA --workspace WS [--methods ram-hog,ram-haar,ram-gradcode,unwrap-hog]
        [--frame-step 2] [--angular-factors 0.8,1,1.25] [--refine-iou 0.5] [--out bench-results/detection.md]

Models come from WS/models/<method>/ (train them with extract-features --descriptor METHOD + train-svm). The test
sequences are those of DATA's dataset.yaml with split: test (or every annotated sequence when there is no split).
Groups: visible, thermal (including polarity-switched), thermal-switched alone, all. Matching: sector IoU ≥ 0.5,
ground truth with visibility < 0.5 ignored (omnitrack.detect.quality).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--workspace", required=True, type=Path)
    ap.add_argument("--methods", default="ram-hog,ram-haar,ram-gradcode,unwrap-hog")
    ap.add_argument("--frame-step", type=int, default=2)
    ap.add_argument("--split", default="test")
    ap.add_argument("--threshold", type=float, default=None,
                    help="detect.threshold for the AP runs (default: the config's); AP ranks every detection kept")
    ap.add_argument("--angular-factors", default=None,
                    help="angular-width factors of the RAM scan, comma-separated (default: the detect config)")
    ap.add_argument("--refine-iou", type=float, default=None, help="box refinement IoU (default: the detect config)")
    ap.add_argument("--out", type=Path, default=Path("bench-results/detection.md"))
    args = ap.parse_args(argv)

    from dataclasses import asdict

    from omnitrack import config
    from omnitrack.detect.quality import ap50
    from omnitrack.features.dataset import read_dataset
    from omnitrack.io.annotations import Annotations
    from omnitrack.io.tables import read_detections
    from omnitrack.stages.detect import detect_sequence
    from omnitrack.detect.scan import scan_settings
    from omnitrack.workspace import Workspace

    ws = Workspace(args.workspace)
    cfg = config.load(ws.config if ws.config.exists() else None)
    scan = scan_settings(cfg.detect)
    if args.angular_factors:
        scan["angular_factors"] = tuple(float(v) for v in args.angular_factors.split(","))
    if args.refine_iou is not None:
        scan["refine_iou"] = args.refine_iou
    seqs = [s for s in read_dataset(args.dataset, split=args.split) if s.annotations is not None]
    groups = {"visible": lambda m: m == "visible", "thermal": lambda m: m.startswith("thermal"),
              "thermal-switched": lambda m: m == "thermal-switched", "all": lambda m: True}
    table, fps = {}, {}
    tmp = Path(tempfile.mkdtemp(prefix="omnitrack-figs-"))
    for method in args.methods.split(","):
        mdir = ws.model_dir(method)
        if not (mdir / "svm.npz").exists():
            print(f"skip {method}: no model at {mdir}", file=sys.stderr)
            continue
        dcfg = asdict(cfg.detect) | {"method": method, "frame_step": args.frame_step, "model": str(mdir)}
        if args.threshold is not None:
            dcfg["threshold"] = args.threshold
        pairs_by_seq = {}
        nfr, sec = 0, 0.0
        for s in seqs:
            out_csv, out_meta = tmp / f"{method}-{s.name}.csv", tmp / f"{method}-{s.name}.json"
            t0 = time.perf_counter()
            res = detect_sequence(str(s.source), str(s.camera), str(mdir), dcfg, scan, str(out_csv),
                                  str(out_meta))
            sec += time.perf_counter() - t0
            nfr += res["frames"]
            ann = Annotations.load(s.annotations)
            det = read_detections(out_csv)
            frames = sorted(f.frame for f in ann.frames)[::args.frame_step]
            pairs_by_seq[s.name] = (s.modality or "visible", (ann, det, frames))
        fps[method] = nfr / sec if sec else float("nan")
        table[method] = {g: ap50([p for m, p in pairs_by_seq.values() if fn(m)]) for g, fn in groups.items()}
        print(method, json.dumps(table[method]), f"{fps[method]:.1f} fps (incl. decode)", file=sys.stderr)
    lines = [f"# Detection AP50 on {args.dataset} ({args.split} split, every {args.frame_step}th frame)", "",
             f"Command: `python scripts/detection_figures.py --dataset {args.dataset} --workspace {args.workspace} "
             f"--methods {args.methods} --frame-step {args.frame_step}"
             + (f" --threshold {args.threshold}" if args.threshold is not None else "")
             + (f" --angular-factors {args.angular_factors}" if args.angular_factors else "")
             + (f" --refine-iou {args.refine_iou}" if args.refine_iou is not None else "") + "`", "",
             f"Scan: {scan}", "",
             "| method | " + " | ".join(groups) + " | fps (whole stage) |",
             "|---|" + "---|" * (len(groups) + 1)]
    for m, row in table.items():
        lines.append(f"| {m} | " + " | ".join(f"{row[g]:.3f}" for g in groups) + f" | {fps[m]:.1f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
