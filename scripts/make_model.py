"""``make model``: rebuild the default detector shipped in omnitrack/data/default_model/ (svm.npz, spec.json).

    python scripts/make_model.py [--work build/default-model] [--sequences 16] [--frames 18] [--seed 11]
                                 [--no-copy] [--no-demo-check] [--no-real-check]

Steps, all through the CLI so the recipe is exactly what a user would run:
1. ``omnitrack synth`` the varied ``mixed`` preset, train and test splits (different seeds, people and layouts):
   hyperbolic / parabolic / fisheye rigs with overhead fisheye weighted up, ceiling 2.3–4.2 m and floor mounts,
   640 and 1024 px, 2–16 people, visible, thermal and polarity-switched thermal, with real-camera degradations
   (lighting gradients, low-res thermal, thermal halo, JPEG blocks);
2. ``omnitrack extract-features`` (ram-hog) and ``omnitrack train-svm`` (C by CV, hard-negative mining over whole
   person-free regions of the training frames, Platt on held-out scores) — train split only;
3. held-out check: ``omnitrack detect`` on the test split with the new model (scan threshold 0.02). The Platt
   sigmoid is refitted on the whole-frame detections of every other test sequence of each modality (train-svm's
   fit sees the sample prior of the feature set, not the window prior of a full scan, and over-states the
   posterior); the others are scored with omnitrack.evaluate (polar IoU ≥ 0.5): AP50, and precision / recall /
   detections per frame at the detect threshold and a sweep of thresholds;
4. flood check (unless ``--no-demo-check``): the demo preset's test split (a different rig set-up and seed), the
   detections per frame at the threshold vs the true count;
5. real-data check (unless ``--no-real-check``, and when ../shared/data exists): scripts/real_data_check.py's
   fisheye frames;
6. copy ``models/ram-hog/{svm.npz, spec.json}`` (and ``boxreg.npz`` / ``contour.npz`` when the model has them)
   into the package. The spec records the dataset path; the shipped
   copy keeps it as provenance (detect never reads it).
The seed fixes every draw (synth seed; the features and SVM stages use their config seeds).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEST = REPO / "omnitrack" / "data" / "default_model"
SCAN_THRESHOLD = 0.02  # the held-out scans keep everything above this posterior, so the Platt refit sees the tail


def synth_stamp(args) -> str:
    """What the training set depends on: the recipe and the renderer's source (omnitrack/synth, kernels/render.py),
    so a changed renderer or preset re-renders instead of reusing an old build/ folder."""
    import hashlib

    h = hashlib.sha256(f"mixed {args.sequences} {args.frames} {args.seed}".encode())
    for f in sorted((REPO / "omnitrack" / "synth").glob("*.py")) + [REPO / "omnitrack" / "kernels" / "render.py"]:
        h.update(f.read_bytes())
    return h.hexdigest()


def sh(*args, env=None):
    print("+ omnitrack", " ".join(str(a) for a in args), flush=True)
    subprocess.run([sys.executable, "-m", "omnitrack", *map(str, args)], check=True, env=env)


def _test_sequences(data: Path, split: str = "test", part: str = "all") -> list[dict]:
    """The split's sequences; ``part`` = "calibration" (the even positions within each modality), "scoring" (the
    odd ones) or "all". Alternating within each modality puts visible and thermal sequences in both halves (the
    ``mixed`` preset alternates modalities by index, so plain even / odd positions fitted the posterior on
    visible sequences only and scored thermal ones only)."""
    from omnitrack.workspace import read_yaml

    seqs = [s for s in read_yaml(data / "dataset.yaml", "omnitrack-dataset")["sequences"] if s.get("split") == split]
    if part == "all":
        return seqs
    seen: dict[str, int] = {}
    out = []
    for s in seqs:
        i = seen.get(str(s.get("modality")), 0)
        seen[str(s.get("modality"))] = i + 1
        if (i % 2 == 0) == (part == "calibration"):
            out.append(s)
    return out


def _load_pair(data: Path, ws: Path, s: dict, platt=None):
    from omnitrack.detect.svm import platt_prob
    from omnitrack.io.external import from_detections_table, read_omnitrack_annotations
    from omnitrack.io.tables import read_detections

    gt = read_omnitrack_annotations(data / s["annotations"])
    det = from_detections_table(s["name"], read_detections(ws / "detections" / f"{s['name']}.csv"), gt.n_frames,
                                gt.centre)
    if platt is not None:
        det.probs = platt_prob(det.scores, *platt)
    return gt, det


def recalibrate(data: Path, ws: Path, model: Path, min_visibility: float = 0.5) -> dict:
    """Refit the model's Platt sigmoid on whole-frame detections (the scan's post-NMS output, scanned at a low
    threshold) of the calibration half of the held-out test split: label = matched to a person (polar IoU ≥ 0.5),
    detections matching only low-visibility people left out. The SVM weights stay; svm.npz and spec.json get
    the new (A, B). Whole frames are what detect sees, so the posterior's 0.5 means what it says there."""
    from omnitrack.detect.svm import LinearModel, fit_platt
    from omnitrack.evaluate.detection import match_detections

    fs, ys = [], []
    for s in _test_sequences(data, part="calibration"):
        gt, det = _load_pair(data, ws, s)
        m = match_detections(gt, det, "polar", [0.5], min_visibility=min_visibility, n_frames=gt.n_frames)
        k = int(np.nonzero(np.isclose(m.thresholds, 0.5))[0][0])
        keep = ~m.ignored[k]
        fs.append(det.scores[keep])
        ys.append(m.tp[k][keep])
    f, y = np.concatenate(fs), np.concatenate(ys)
    A, B = fit_platt(f, y)
    lm = LinearModel.load(model / "svm.npz")
    old = (lm.A, lm.B)
    lm.A, lm.B = A, B
    lm.meta = {**lm.meta, "platt_source": "make_model: whole-frame detections of held-out synthetic frames"}
    lm.save(model / "svm.npz")
    spec = json.loads((model / "spec.json").read_text())
    spec["platt_train_svm"] = spec.get("platt")
    spec["platt"] = {"A": A, "B": B}
    spec["platt_calibration"] = {"source": "whole-frame post-NMS detections, held-out test split (every other "
                                           "sequence of each modality)",
                                 "n_detections": int(len(f)), "n_true": int(y.sum()),
                                 "sequences": [s["name"] for s in _test_sequences(data, part="calibration")]}
    from omnitrack.workspace import write_json

    write_json(model / "spec.json", spec)
    return {"A": A, "B": B, "old": list(old), "n": int(len(f)), "n_true": int(y.sum())}


def score_split(data: Path, ws: Path, split: str = "test", part: str = "all", platt=None,
                thresholds=(0.5, 0.7, 0.8, 0.9, 0.95)) -> dict:
    """AP50 (polar IoU) and operating-point figures of ``ws/detections/*.csv`` against ``data``'s annotations
    (probabilities recomputed with ``platt`` = (A, B) when given), at the detect threshold and at ``thresholds``."""
    from omnitrack.config.evaluate import EvaluateConfig
    from omnitrack.evaluate.detection import combine_matches, detection_metrics, match_detections

    thr = EvaluateConfig().operating_threshold
    pairs = [(s, *_load_pair(data, ws, s, platt)) for s in _test_sequences(data, split, part)]

    def at(t):
        parts, per_seq = [], {}
        for s, gt, det in pairs:
            m = match_detections(gt, det, "polar", [0.5], min_visibility=0.5, operating_threshold=t,
                                 n_frames=gt.n_frames)
            parts.append(m)
            r = detection_metrics(m)
            per_seq[s["name"]] = {"AP50": r["AP50"], "precision": r["precision"], "recall": r["recall"],
                                  "det_per_frame": float(np.sum(det.probs >= t)) / max(1, gt.n_frames),
                                  "gt_per_frame": len(gt) / max(1, gt.n_frames)}
        m = combine_matches(parts)
        r = detection_metrics(m)
        return {"threshold": t, "AP50": r["AP50"], "precision": r["precision"], "recall": r["recall"],
                "n_frames": r["n_frames"], "det_per_frame": float(np.sum(m.probs >= t)) / max(1, r["n_frames"]),
                "gt_per_frame_mean": float(np.mean([v["gt_per_frame"] for v in per_seq.values()])),
                "sequences": per_seq}

    out = at(thr)
    out["sweep"] = {str(t): {k: v for k, v in at(t).items() if k != "sequences"} for t in thresholds}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=REPO / "build" / "default-model")
    ap.add_argument("--sequences", type=int, default=16, help="sequences per split (each its own rig, room and people)")
    ap.add_argument("--frames", type=int, default=18)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-copy", action="store_true", help="train only; leave the shipped model alone")
    ap.add_argument("--no-demo-check", action="store_true")
    ap.add_argument("--no-real-check", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    ws = args.work
    ws.mkdir(parents=True, exist_ok=True)
    (ws / "config.yaml").write_text(
        f"synth:\n  preset: mixed\n  sequences: {args.sequences}\n  frames: {args.frames}\n  seed: {args.seed}\n"
        f"  write_video: false\n"
        f"extract_features:\n  descriptor: ram-hog\n  frame_step: 3\n  negatives_per_frame: 30\n"
        f"train_svm:\n  c_grid: [0.01, 0.1, 1.0]\n  cv_folds: 3\n"
        f"detect:\n  threshold: {SCAN_THRESHOLD}\n")
    env = dict(os.environ)
    data = ws / "data"
    stamp = synth_stamp(args)
    stamp_file = ws / "synth.stamp"
    if not (data / "dataset.yaml").exists() or not stamp_file.exists() or stamp_file.read_text() != stamp:
        if data.exists():  # rendered by another renderer version or recipe: render again
            shutil.rmtree(data)
        sh("-w", ws, "synth", data, "--preset", "mixed", "--jobs", args.jobs, env=env)
        stamp_file.write_text(stamp)
    sh("-w", ws, "extract-features", data, "--descriptor", "ram-hog", "--jobs", args.jobs, env=env)
    sh("-w", ws, "train-svm", "--features", "ram-hog", env=env)
    model = ws / "models" / "ram-hog"
    spec = json.loads((model / "spec.json").read_text())
    report = {"feature_spec": spec.get("feature_spec"), "C": spec.get("C"), "cv_ap": spec.get("cv_ap"),
              "holdout_ap_train_svm": spec.get("holdout_ap"), "platt": spec.get("platt")}
    sh("-w", ws, "detect", data, "--split", "test", "--model", model, "--jobs", args.jobs, env=env)
    report["platt_recalibration"] = recalibrate(data, ws, model)
    platt = (report["platt_recalibration"]["A"], report["platt_recalibration"]["B"])
    report["heldout_test_split"] = score_split(data, ws, part="scoring", platt=platt)
    if not args.no_demo_check:
        dws = ws / "demo-check"
        dws.mkdir(exist_ok=True)
        (dws / "config.yaml").write_text(f"synth:\n  preset: demo\n  seed: 7\n  write_video: false\n"
                                         f"detect:\n  threshold: {SCAN_THRESHOLD}\n")
        ddata = dws / "data"
        if not (ddata / "dataset.yaml").exists():
            sh("-w", dws, "synth", ddata, "--preset", "demo", "--jobs", args.jobs, env=env)
        sh("-w", dws, "detect", ddata, "--split", "test", "--model", model, "--jobs", args.jobs, "--force", env=env)
        report["demo_test_split"] = score_split(ddata, dws, platt=platt)
    shared = REPO.parent / "shared" / "data"
    if not args.no_real_check and shared.exists():
        sys.path.insert(0, str(REPO / "scripts"))
        import real_data_check as rdc
        from omnitrack.config.evaluate import EvaluateConfig
        from omnitrack.detect.model import Detector

        report["real_fisheye"] = rdc.check_fisheye(Detector.load(model), EvaluateConfig().operating_threshold, verbose=False)
    report["seconds"] = time.perf_counter() - t0
    (ws / "make_model_report.json").write_text(json.dumps(report, indent=1, default=float))
    fs = report["feature_spec"] or {}
    print(f"descriptor {fs.get('descriptor')} {fs.get('cells_radial')}x{fs.get('cells_angular')} "
          f"(spec digest {spec.get('spec_digest')}, dim {spec.get('dim')}), C {report['C']}, "
          f"CV AP {report['cv_ap']:.3f}, train-svm hold-out AP {report['holdout_ap_train_svm']:.3f}")
    for key in ("heldout_test_split", "demo_test_split"):
        if key in report:
            r = report[key]
            print(f"{key}: AP50 {r['AP50']:.3f} ({r['n_frames']} frames, {r['gt_per_frame_mean']:.2f} people/frame)")
            for t, q in r["sweep"].items():
                print(f"    p >= {t}: precision {q['precision']:.3f} recall {q['recall']:.3f}, "
                      f"{q['det_per_frame']:.2f} detections/frame")
    for name, prot in (report.get("real_fisheye") or {}).items():
        for proto, r in prot.items():
            print(f"real {name} ({proto}): AP50 polar {r['AP50_polar']:.3f} rotated {r['AP50_rotated']:.3f}, recall "
              f"{r['recall']:.3f}, TP {r['TP']} FP {r['FP']} (size fit on {r['fit_on']})")
    if not args.no_copy:
        DEST.mkdir(parents=True, exist_ok=True)
        files = [f for f in ("svm.npz", "spec.json", "boxreg.npz", "contour.npz") if (model / f).exists()]
        for f in ("boxreg.npz", "contour.npz"):
            if f not in files and (DEST / f).exists():
                (DEST / f).unlink()  # a stage the new model does not have must not be read with it
        for f in files:
            shutil.copy2(model / f, DEST / f)
            os.chmod(DEST / f, 0o644)  # the workspace writes owner-only temp files; package data is world-readable
        print(f"default model written to {DEST} ({', '.join(files)}: "
              f"{sum((DEST / f).stat().st_size for f in files)} bytes)")
    print(f"make model: {report['seconds']:.0f} s; report in {ws / 'make_model_report.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
