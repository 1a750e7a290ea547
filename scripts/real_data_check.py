"""Run a detector (default: the model shipped in the package) on the real frames in ../shared/data and score it.

    python scripts/real_data_check.py [--model DIR] [--threshold P] [--lunch2-gt FILE] [--out bench-results/real]

Frames and cameras (one camera per image, none fitted on the frame it is scored on):

- ``fisheye-people/exhibition.jpg`` (1015×1010, 89 annotated people, real ceiling fisheye) and
  ``fisheye-people/Lunch2_000001.jpg`` (CEPDOF Lunch2 frame 1, 2048², 12 people; scanned at half size, 1024²):
  an ``annulus`` camera from the image: centre = image centre, r_min = 0, r_max = the fisheye circle (found from
  the dark border). Its person-size rule (``AnnulusCamera.fit_person_size``) needs annotated boxes, so it is fitted
  on the **other** frame's annotations, as radii relative to r_max (fit on exhibition → test Lunch2 and vice versa):
  the frame under test never sees its own boxes. The exhibition annotations are in shared data; the Lunch2 frame-1
  boxes are the first entry of CEPDOF ``Lunch2.json`` (DAFTrack list format), given with ``--lunch2-gt`` or found
  in shared data; without them Lunch2 is skipped. A second protocol, ``halves``, is reported for every frame: a
  2-fold split of its own people by polar angle (size fitted on one half, scored on the other, both ways) — the
  scene-matched size an installer would fit from a few annotated frames of their own camera.
- ``pyomniunwarp-catadioptric/v0.2/example.jpg``: its own OCamCalib calibration (crop ``[:, 300:1600]``), ceiling
  mount at a guessed height (no ground truth: one person's legs; only the detection count is reported).

Scores: ``omnitrack.evaluate`` AP50 with polar-box IoU and with rotated-box IoU, and precision / recall / TP / FP at
the operating threshold (``evaluate.operating_threshold`` unless ``--threshold``). Overlays (green = detections at
the threshold, red = ground truth) go to ``OUT/<frame>.png``; a summary to ``OUT/summary.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
LUNCH2_GT_CANDIDATES = ("fisheye-people/Lunch2_000001.json", "fisheye-people/Lunch2.json.gz",
                        "tracking-gt/CEPDOF/Lunch2.json.gz",
                        "fisheye-tracking-gt-daftrack/ground_truth/CEPDOF/Lunch2.json.gz")


def fisheye_circle(gray: np.ndarray, centre) -> float:
    """Radius of the fisheye image circle: the largest radius whose ring is still mostly brighter than the dark
    border (median over angles of the last bright radius)."""
    h, w = gray.shape
    cx, cy = centre
    rmax = int(min(max(cx, w - 1 - cx), max(cy, h - 1 - cy)) * 1.05)
    th = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    rs = np.arange(rmax)
    xs = np.clip(np.round(cx + rs[None, :] * np.cos(th)[:, None]).astype(int), 0, w - 1)
    ys = np.clip(np.round(cy + rs[None, :] * np.sin(th)[:, None]).astype(int), 0, h - 1)
    v = gray[ys, xs].astype(float)
    thr = max(20.0, 0.25 * float(np.median(v[:, : rmax // 2])))
    last = np.array([np.nonzero(row > thr)[0].max() if np.any(row > thr) else 0 for row in v], float)
    return float(min(np.median(last), min(w, h) / 2.0 + 0.5 * abs(w - h) + 2))


def balanced_split(theta) -> float:
    """The start angle t0 of the half-plane ``[t0, t0 + π)`` that splits the boxes at angles ``theta`` most evenly
    (ties: the smallest candidate)."""
    th = np.asarray(theta, float) % (2 * np.pi)
    best, best_t = None, 0.0
    for t in np.sort(th):
        n = int(np.sum(((th - t + 1e-9) % (2 * np.pi)) < np.pi))
        d = abs(2 * n - len(th))
        if best is None or d < best:
            best, best_t = d, float(t - 1e-9)
    return best_t


def load_fisheye_frames(lunch2_gt: Path | None):
    """[(name, gray, colour, gt BoxSequence (rotated) or None, centre)], images and boxes at the scan scale."""
    import cv2

    from omnitrack.io.external import BoxSequence, read_cepdof_json, read_daftrack_json

    out = []
    d = SHARED / "fisheye-people"
    img = cv2.imread(str(d / "exhibition.jpg"))
    gt = read_cepdof_json(d / "exhibition_annotations_coco_rbbox.json")
    out.append(("exhibition", img, gt.boxes.copy()))
    gt_path = lunch2_gt
    if gt_path is None:
        for c in LUNCH2_GT_CANDIDATES:
            if (SHARED / c).exists():
                gt_path = SHARED / c
                break
    if gt_path is not None and (d / "Lunch2_000001.jpg").exists():
        img = cv2.imread(str(d / "Lunch2_000001.jpg"))
        seq = read_daftrack_json(gt_path, image_size=(img.shape[1], img.shape[0]))
        b = seq.boxes[seq.frame == 0].copy()
        s = 0.5  # 2048² → 1024²: the scan runs at the size of the synthetic training rigs
        img = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
        b[:, :4] *= s
        b[:, :2] += 0.5 * s - 0.5  # pixel-centre convention
        out.append(("Lunch2_000001", img, b))
    frames = []
    for name, img, rb in out:
        h, w = img.shape[:2]
        centre = ((w - 1) / 2.0, (h - 1) / 2.0)
        seq = BoxSequence(name, "rotated", 1, np.zeros(len(rb), int), rb, ids=np.arange(len(rb)), centre=centre,
                          image_size=(w, h))
        frames.append((name, img, seq, centre))
    return frames


def annulus_camera(img, centre, fit_boxes_rel, r_max):
    """An annulus camera of ``img`` whose person size is fitted on ``fit_boxes_rel`` (polar boxes with radii as
    fractions of their own frame's r_max), rescaled to this frame's r_max."""
    from omnitrack.camera.annulus import AnnulusCamera

    h, w = img.shape[:2]
    cam = AnnulusCamera(image_size=(w, h), centre=centre, annulus=(0.0, r_max), mount="ceiling")
    b = np.asarray(fit_boxes_rel, float).copy()
    b[:, 2:4] *= r_max
    return cam.fit_person_size(b[usable_for_size(b, r_max)])


def _rim_camera(img, height_m):
    """The annulus camera ``omnitrack calibrate --model annulus`` finds for one frame (via a temporary file)."""
    import tempfile

    import cv2

    from omnitrack.camera.calibrate import rim

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "frame.png"
        cv2.imwrite(str(path), img)
        return rim.annulus_camera(path, mount="ceiling", height_m=height_m)


def usable_for_size(polar, r_max, max_dtheta: float = 1.0, min_r_in: float = 0.05):
    """Boxes whose polar form describes a person's size: people over or next to the centre turn into wide rings
    (dtheta up to 2π, r_in ≈ 0) that would drag the radial size polynomials; they are kept for scoring only."""
    b = np.asarray(polar, float)
    return (b[:, 1] <= max_dtheta) & (b[:, 2] >= min_r_in * r_max)


def run_detector(det, cam, gray, threshold, dcfg_over=None):
    """Scan ``gray``: ``(boxes, scores, probs, seconds)``. The detections at the operating ``threshold`` come from a
    scan at that threshold (what ``omnitrack detect`` does: the scan may reject early against it); the ranking for
    AP from a second scan at a near-zero threshold. The returned set is the union: the operating scan's detections
    (marked by ``probs >= threshold``) plus the low scan's detections below the threshold."""
    from dataclasses import replace

    from omnitrack.config.detect import DetectConfig
    from omnitrack.detect.model import build

    dcfg = DetectConfig()
    if dcfg_over:
        dcfg = replace(dcfg, **dcfg_over)
    t0 = time.perf_counter()
    b_op, f_op, p_op = build(det, cam, replace(dcfg, threshold=threshold)).detect(gray, {})
    secs = time.perf_counter() - t0
    b_lo, f_lo, p_lo = build(det, cam, replace(dcfg, threshold=1e-4)).detect(gray, {})
    below = p_lo < threshold
    p_lo = np.minimum(p_lo, np.nextafter(threshold, 0.0))
    return (np.concatenate([b_op.reshape(-1, 4), b_lo[below].reshape(-1, 4)]),
            np.concatenate([f_op, f_lo[below]]), np.concatenate([p_op, p_lo[below]]), secs)


def score(gt, boxes, f, p, centre, threshold, keep_gt=None, keep_det=None):
    from omnitrack.evaluate.detection import detection_metrics, match_detections
    from omnitrack.io.external import BoxSequence

    det = BoxSequence("det", "polar", 1, np.zeros(len(boxes), int), boxes, scores=f, probs=p, centre=centre)
    if keep_det is not None:
        det = det.select(keep_det)
    g = gt if keep_gt is None else gt.select(keep_gt)
    res = {}
    for kind in ("polar", "rotated"):
        m = match_detections(g, det, kind, [0.5], operating_threshold=threshold, centre=centre, n_frames=1)
        res[kind] = detection_metrics(m)
    r = res["polar"]
    return {"n_gt": r["n_gt"], "AP50_polar": r["AP50"], "AP50_rotated": res["rotated"]["AP50"],
            "precision": r["precision"], "recall": r["recall"], "TP": r["op_TP"], "FP": r["op_FP"],
            "recall_rotated": res["rotated"]["recall"], "FP_rotated": res["rotated"]["op_FP"],
            "n_det_at_threshold": int(np.sum(np.asarray(p)[keep_det if keep_det is not None else slice(None)]
                                             >= threshold))}


def overlay(path, img, gt_polar, boxes, p, centre, threshold):
    import cv2

    from omnitrack.io.overlay import draw_polar_boxes

    vis = img.copy()
    draw_polar_boxes(vis, gt_polar, centre, colours=[(0, 0, 255)] * len(gt_polar), thickness=2)
    sel = np.asarray(p) >= threshold
    draw_polar_boxes(vis, np.asarray(boxes)[sel], centre, colours=[(0, 255, 0)] * int(sel.sum()), thickness=2)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), vis)


def check_fisheye(det, threshold, lunch2_gt=None, out: Path | None = None, verbose=True) -> dict:
    from omnitrack.features.sampling import gray_of

    frames = load_fisheye_frames(lunch2_gt)
    prepared = []
    for name, img, gt, centre in frames:
        g = gray_of(img)
        r_max = fisheye_circle(g, centre)
        pol = gt.boxes_as("polar")
        rel = pol.copy()
        rel[:, 2:4] /= r_max
        prepared.append((name, img, g, gt, centre, r_max, pol, rel))
    results = {}
    for i, (name, img, g, gt, centre, r_max, pol, rel) in enumerate(prepared):
        others = [q for j, q in enumerate(prepared) if j != i]
        protocols = {}
        if others:  # the brief's protocol: the person size from the other frame's annotations
            fit_rel = np.concatenate([q[7] for q in others])
            cam = annulus_camera(img, centre, fit_rel, r_max)
            boxes, f, p, secs = run_detector(det, cam, g, threshold)
            r = score(gt, boxes, f, p, centre, threshold)
            r.update(fit_on=",".join(q[0] for q in others), r_max=r_max, seconds=secs)
            protocols["cross"] = r
            if out is not None:
                overlay(out / f"{name}_cross.png", img, pol, boxes, p, centre, threshold)
        # 2-fold split of this frame's people by angle: size fitted on one half, scored on the other
        t0 = balanced_split(pol[:, 0])
        half = ((pol[:, 0] - t0) % (2 * np.pi)) < np.pi
        parts = []
        allb, allp = [], []
        for k, test in enumerate((half, ~half)):
            cam = annulus_camera(img, centre, rel[~test], r_max)
            boxes, f, p, secs = run_detector(det, cam, g, threshold)
            dth = ((boxes[:, 0] - t0) % (2 * np.pi)) < np.pi if len(boxes) else np.zeros(0, bool)
            keep_det = dth if k == 0 else ~dth
            parts.append(score(gt, boxes, f, p, centre, threshold, keep_gt=test, keep_det=keep_det))
            allb.append(boxes[keep_det]), allp.append(p[keep_det])
        r = {k: (sum(q[k] for q in parts) if k in ("n_gt", "TP", "FP", "n_det_at_threshold", "FP_rotated")
                 else float(np.mean([q[k] for q in parts]))) for k in parts[0]}
        r["recall"] = r["TP"] / max(1, r["n_gt"])
        r["precision"] = r["TP"] / max(1, r["TP"] + r["FP"])
        r.update(fit_on="other angular half", r_max=r_max)
        protocols["halves"] = r
        if out is not None:
            overlay(out / f"{name}_halves.png", img, pol, np.concatenate(allb), np.concatenate(allp), centre,
                    threshold)
        # a new user's first run: no annotations at all — our own rim detection (calibrate --model annulus) and the
        # generic equidistant-lens person-size prior (calibrate.annulus_fov_deg, calibrate.height_m)
        from omnitrack.config.calibrate import CalibrateConfig

        cc = CalibrateConfig()
        cam0, _ = _rim_camera(img, cc.height_m)
        cam = cam0.with_size_prior(cc.annulus_fov_deg, cc.height_m)
        boxes, f, p, secs = run_detector(det, cam, g, threshold)
        r = score(gt, boxes, f, p, centre, threshold)
        r.update(fit_on=f"none ({cam.size_fit['source']}; rim centre {np.round(cam.centre, 1).tolist()}, "
                        f"r_max {cam.annulus[1]:.0f})", r_max=float(cam.annulus[1]), seconds=secs)
        protocols["prior"] = r
        if out is not None:
            overlay(out / f"{name}_prior.png", img, pol, boxes, p, centre, threshold)
        results[name] = protocols
        if verbose:
            for proto, r in protocols.items():
                print(f"{name:14s} {proto:6s} n_gt {r['n_gt']:3d}  AP50 polar {r['AP50_polar']:.3f} rotated "
                      f"{r['AP50_rotated']:.3f}  @p>={threshold:g}: det {r['n_det_at_threshold']:3d} TP "
                      f"{r['TP']:3d} FP {r['FP']:3d} recall {r['recall']:.3f} precision {r['precision']:.3f}  "
                      f"(size fit on {r['fit_on']}, r_max {r['r_max']:.0f})", flush=True)
    return results


def check_pyomniunwarp(det, threshold, out: Path | None = None, height_m: float = 1.2, verbose=True) -> dict:
    import cv2

    from omnitrack.camera.scaramuzza import load_ocamcalib_txt
    from omnitrack.features.sampling import gray_of
    from omnitrack.io.overlay import draw_polar_boxes

    d = SHARED / "pyomniunwarp-catadioptric" / "v0.2"
    img = cv2.imread(str(d / "example.jpg"))[:, 300:1600].copy()
    cam = load_ocamcalib_txt(d / "calib_results.txt", mount="ceiling", height_m=height_m)
    boxes, f, p, secs = run_detector(det, cam, gray_of(img), threshold)
    sel = p >= threshold
    if out is not None:
        vis = img.copy()
        draw_polar_boxes(vis, boxes[sel], cam.centre, colours=[(0, 255, 0)] * int(sel.sum()), thickness=2)
        cv2.imwrite(str(out / "pyomniunwarp_v0.2.png"), vis)
    r = {"n_det_at_threshold": int(sel.sum()), "true_people": 1, "seconds": secs, "height_m_guess": height_m,
         "max_prob": float(p.max()) if len(p) else 0.0}
    if verbose:
        print(f"pyomniunwarp v0.2  det @p>={threshold:g}: {r['n_det_at_threshold']} (1 partly visible person; "
              f"no GT), max prob {r['max_prob']:.3f}", flush=True)
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, default=None, help="model folder (default: the shipped default model)")
    ap.add_argument("--threshold", type=float, default=None, help="operating posterior (default: evaluate.operating_threshold)")
    ap.add_argument("--lunch2-gt", type=Path, default=None, help="CEPDOF Lunch2 ground truth (DAFTrack list JSON)")
    ap.add_argument("--out", type=Path, default=REPO / "bench-results" / "real")
    args = ap.parse_args(argv)
    from omnitrack.config.evaluate import EvaluateConfig
    from omnitrack.detect.model import DEFAULT_MODEL_DIR, Detector

    if not SHARED.exists():
        print(f"{SHARED} not found: no real data to check", file=sys.stderr)
        return 2
    det = Detector.load(args.model or DEFAULT_MODEL_DIR)
    thr = EvaluateConfig().operating_threshold if args.threshold is None else args.threshold
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"model {det.path} ({det.spec_doc['feature_spec'].get('descriptor')}, digest {det.digest}), "
          f"threshold {thr}")
    summary = {"model": str(det.path), "model_digest": det.digest, "threshold": thr,
               "fisheye": check_fisheye(det, thr, args.lunch2_gt, args.out),
               "pyomniunwarp": check_pyomniunwarp(det, thr, args.out)}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    print(f"overlays and summary.json in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
