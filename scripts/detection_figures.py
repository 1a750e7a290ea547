"""AP50 table of the detectors on a held-out synthetic test split: every method on the same frames.

    python scripts/detection_figures.py --dataset DATA --workspace WS [--methods ram-hog,ram-haar,ram-gradcode,unwrap-hog]
        [--frame-step 2] [--angular-factors 0.8,1,1.25] [--refine-iou 0.5] [--out bench-results/detection.md]
    python scripts/detection_figures.py --set demo=DEMO_DATA:DEMO_WS --set mixed=MIXED_DATA:MIXED_WS ...

``--set LABEL=DATA:WS`` (repeatable) scores several held-out sets in one report, each with the models of its own
workspace (trained on that dataset's train split), one table per set with its size (sequences, frames, people).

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
    ap.add_argument("--dataset", type=Path)
    ap.add_argument("--workspace", type=Path)
    ap.add_argument("--set", action="append", default=[], metavar="LABEL=DATA:WS",
                    help="a held-out set and the workspace of its models (repeatable; instead of --dataset/--workspace)")
    ap.add_argument("--methods", default="ram-hog,ram-haar,ram-gradcode,unwrap-hog")
    ap.add_argument("--frame-step", type=int, default=2)
    ap.add_argument("--split", default="test")
    ap.add_argument("--threshold", type=float, default=None,
                    help="detect.threshold for the AP runs (default: the config's); AP ranks every detection kept")
    ap.add_argument("--angular-factors", default=None,
                    help="angular-width factors of the RAM scan, comma-separated (default: the detect config)")
    ap.add_argument("--refine-iou", type=float, default=None, help="box refinement IoU (default: the detect config)")
    ap.add_argument("--clip-gt", action="store_true",
                    help="compare ground truth and detections clipped radially to each camera's annulus (people cut "
                         "by the rim: their annotations reach beyond the image)")
    ap.add_argument("--out", type=Path, default=Path("bench-results/detection.md"))
    args = ap.parse_args(argv)

    sets = []
    for item in args.set:
        label, _, rest = item.partition("=")
        data, _, wsp = rest.rpartition(":")
        if not (label and data and wsp):
            ap.error(f"--set {item!r}: give LABEL=DATA:WS")
        sets.append((label, Path(data), Path(wsp)))
    if args.dataset is not None or args.workspace is not None:
        if args.dataset is None or args.workspace is None:
            ap.error("--dataset and --workspace go together")
        sets.append((str(args.dataset), args.dataset, args.workspace))
    if not sets:
        ap.error("give --dataset and --workspace, or --set LABEL=DATA:WS")
    opts = (f" --frame-step {args.frame_step}" + (f" --threshold {args.threshold}" if args.threshold is not None else "")
            + (f" --angular-factors {args.angular_factors}" if args.angular_factors else "")
            + (f" --refine-iou {args.refine_iou}" if args.refine_iou is not None else "")
            + (" --clip-gt" if args.clip_gt else ""))
    where = " ".join(f"--set {lab}={d}:{w}" for lab, d, w in sets)
    lines = [f"# Detection AP50 on held-out {args.split} splits (every {args.frame_step}th frame)", "",
             f"Command: `python scripts/detection_figures.py {where} --methods {args.methods}{opts}`", "",
             "Matching: polar sector IoU >= 0.5, ground truth with visibility < 0.5 ignored "
             "(omnitrack.detect.quality); thermal = thermal incl. polarity-switched."
             + (" Boxes clipped radially to each camera's annulus." if args.clip_gt else ""), ""]
    for label, dataset, wsp in sets:
        lines += one_set(args, label, dataset, wsp)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def one_set(args, label, dataset, wsp):
    """The AP50 table of every method on one held-out set (markdown lines)."""
    from dataclasses import asdict

    from omnitrack import config
    from omnitrack.detect.quality import ap50
    from omnitrack.detect.scan import scan_settings
    from omnitrack.features.dataset import read_dataset
    from omnitrack.io.annotations import Annotations
    from omnitrack.io.tables import read_detections
    from omnitrack.stages.detect import detect_sequence
    from omnitrack.workspace import Workspace

    ws = Workspace(wsp)
    cfg = config.load(ws.config if ws.config.exists() else None)
    scan = scan_settings(cfg.detect)
    if args.angular_factors:
        scan["angular_factors"] = tuple(float(v) for v in args.angular_factors.split(","))
    if args.refine_iou is not None:
        scan["refine_iou"] = args.refine_iou
    seqs = [s for s in read_dataset(dataset, split=args.split) if s.annotations is not None]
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
            annulus = camera_annulus(s.camera) if args.clip_gt else None
            pairs_by_seq[s.name] = (s.modality or "visible", (ann, det, frames, annulus))
        fps[method] = nfr / sec if sec else float("nan")
        table[method] = {g: ap50([p for m, p in pairs_by_seq.values() if fn(m)]) for g, fn in groups.items()}
        print(method, json.dumps(table[method]), f"{fps[method]:.1f} fps (incl. decode)", file=sys.stderr)
    n_frames = sum(len(Annotations.load(s.annotations).frames[::args.frame_step]) for s in seqs)
    n_people = sum(sum(len(f.people) for f in Annotations.load(s.annotations).frames[::args.frame_step]) for s in seqs)
    sizes = sorted({tuple(read_camera_size(s.camera)) for s in seqs})
    mod = [s.modality or "visible" for s in seqs]
    mods = {"visible": mod.count("visible"), "thermal": sum(m.startswith("thermal") for m in mod),
            "thermal-switched": mod.count("thermal-switched")}
    out = [f"## {label} ({dataset}, {args.split} split)", "",
           f"{len(seqs)} sequences ({mods['visible']} visible, {mods['thermal']} thermal of which "
           f"{mods['thermal-switched']} polarity-switched), {n_frames} frames scored, {n_people} annotated people "
           f"(all visibilities), image sizes {', '.join(f'{w}x{h}' for w, h in sizes)}; models of `{wsp}`.", "",
           f"Scan: {scan}", "",
           "| method | " + " | ".join(groups) + " | fps (whole stage) |",
           "|---|" + "---|" * (len(groups) + 1)]
    for m, row in table.items():
        out.append(f"| {m} | " + " | ".join(f"{row[g]:.3f}" for g in groups) + f" | {fps[m]:.1f} |")
    return out + [""]


def camera_annulus(path):
    from omnitrack import camera as camera_mod

    return tuple(float(v) for v in camera_mod.load(path).annulus)


def read_camera_size(path):
    from omnitrack import camera as camera_mod

    return camera_mod.load(path).image_size


if __name__ == "__main__":
    sys.exit(main())
