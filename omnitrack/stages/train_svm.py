"""``omnitrack train-svm`` → ``models/<name>/svm.npz`` + ``models/<name>/spec.json``."""

from __future__ import annotations

import logging
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..errors import InputDataError
from ..workspace import Manifest, digest_file, header, load_npz, read_json, write_json

log = logging.getLogger("omnitrack.train_svm")

STAGE = "train_svm"

CALIBRATION_IOU = 0.5  # sector IoU of a true detection (the evaluation's AP50 criterion)


def calibration_frames(seqs: list[dict], frame_step: int, n: int) -> tuple[list[list[int]], bool]:
    """Frames of the training sequences for the frame-level Platt fit: ``n`` in all, spread evenly over the
    sequences and over each one's annotated frames that extract-features and the mining did not use (they read
    every ``frame_step``-th frame from 0). Returns ``(frames per sequence, held_out)``; when no frame is left out
    (``frame_step`` 1) the used frames stand in and ``held_out`` is False."""
    from ..io.annotations import Annotations

    pools = []
    for s in seqs:
        idx = sorted(Annotations.load(s["annotations"]).by_frame())
        pools.append([i for i in idx if i % frame_step])
    held_out = any(pools)
    if not held_out:
        pools = [sorted(Annotations.load(s["annotations"]).by_frame()) for s in seqs]
    return _spread(pools, n), held_out


def _spread(pools: list[list[int]], n: int) -> list[list[int]]:
    """``n`` frames from per-sequence pools: round robin over the sequences for the count each gives, then that
    many spread evenly over the sequence's pool."""
    quota = [0] * len(pools)
    left = n
    while left > 0 and any(q < len(pl) for q, pl in zip(quota, pools)):
        for k, pl in enumerate(pools):
            if left > 0 and quota[k] < len(pl):
                quota[k] += 1
                left -= 1
    out = []
    for q, pl in zip(quota, pools):
        pick = np.unique(np.round(np.linspace(0, len(pl) - 1, q)).astype(int)) if q else np.zeros(0, int)
        out.append([pl[i] for i in pick])
    return out


def _require_frames(seqs: list[dict], doc: dict, what: str, off: str) -> None:
    """One line naming the training sequences whose frames are gone, for ``what`` (a stage that reads them) and the
    setting ``off`` that does without it."""
    missing = [s["name"] for s in seqs if not Path(s["source"]).exists()]
    if missing:
        raise InputDataError(f"{what} needs the training frames, but {', '.join(missing)} are gone from "
                             f"{doc['dataset']}; restore the dataset or set {off}")


def _scan_frames(model, doc: dict, dcfg, seqs: list[dict], picks: list[list[int]], min_visibility: float,
                 iou_min: float = CALIBRATION_IOU, boxreg=None):
    """Scan the picked frames of each training sequence with detect's scanner (config section ``dcfg``, threshold
    at its ``floor_prob`` so every post-NMS detection counts; no contour stage; the box regression ``boxreg``
    when given) and label the detections against the annotations. Yields ``(sequence index, camera, frame, boxes,
    decision values, labels, people, visibility, scanner)`` (the scanner holds the frame's integral histogram)."""
    import dataclasses

    from .. import camera as camera_mod
    from ..detect.model import Detector, build
    from ..detect.svm import label_detections
    from ..features.sampling import gray_of
    from ..io.annotations import Annotations
    from ..io.frames import open_source

    floor = float(getattr(dcfg, "floor_prob", 0.01))
    dcfg = dataclasses.replace(dcfg, threshold=floor)
    det = Detector(Path("."), model, doc, "", None, boxreg)
    for k, (s, frames) in enumerate(zip(seqs, picks)):
        if not frames:
            continue
        cam = camera_mod.load(s["camera"])
        scanner = build(det, cam, dcfg, contour=False)
        by_frame = Annotations.load(s["annotations"]).by_frame()
        want = set(frames)
        for fr in open_source(s["source"]).frames(stop=max(frames) + 1):
            if fr.index not in want:
                continue
            boxes, f, _ = scanner.detect(gray_of(fr.image, getattr(getattr(scanner, "ex", None), "spec", None)))
            fa = by_frame[fr.index]
            people = np.array([q.polar for q in fa.people], float).reshape(-1, 4)
            vis = np.array([q.visibility for q in fa.people], float)
            lab = label_detections(boxes, f, people, vis, iou_min=iou_min, min_visibility=min_visibility)
            yield k, cam, fr, boxes, np.asarray(f, float), lab, people, vis, scanner


def frame_platt(model, doc: dict, dcfg, seqs: list[dict], n_frames: int, min_visibility: float,
                iou_min: float = CALIBRATION_IOU) -> dict:
    """Refit ``model``'s Platt sigmoid (in place) on whole frames: scan ``n_frames`` held-out training frames
    (:func:`calibration_frames`) with detect's scanner (config section ``dcfg``, threshold at its ``floor_prob`` so
    every post-NMS detection counts), label the detections against the annotations (sector IoU ≥ ``iou_min``,
    people below ``min_visibility`` ignored) and fit (decision value, matched). Returns the record for spec.json:
    both fits and the frame-level operating point at p ≥ 0.5 under each."""
    import time

    from ..detect.svm import IGNORED, MATCHED, fit_platt_frames, operating_point

    t0 = time.perf_counter()
    _require_frames(seqs, doc, "the frame-level Platt fit", "train_svm.calibration_frames: 0")
    step = int(doc["params"].get("frame_step", 1))
    picks, held_out = calibration_frames(seqs, step, n_frames)
    floor = float(getattr(dcfg, "floor_prob", 0.01))
    fs, labs = [], []
    used = {s["name"]: frames for s, frames in zip(seqs, picks) if frames}
    n_people = 0
    for _, _, _, _, f, lab, _, vis, _ in _scan_frames(model, doc, dcfg, seqs, picks, min_visibility, iou_min):
        fs.append(f)
        labs.append(lab)
        n_people += int(np.sum(vis >= min_visibility))
    f = np.concatenate(fs) if fs else np.zeros(0)
    lab = np.concatenate(labs) if labs else np.zeros(0, np.int8)
    window = {"A": float(model.A), "B": float(model.B)}
    rec = {"source": "whole-frame post-NMS detections of " + ("held-out" if held_out else "feature (in-sample)")
                     + " training frames", "held_out": held_out, "frames": used,
           "n_frames": int(sum(len(v) for v in used.values())), "scan_floor_prob": floor, "iou_min": iou_min,
           "min_visibility": min_visibility, "n_detections": int(len(f)), "n_true": int(np.sum(lab == MATCHED)),
           "n_ignored": int(np.sum(lab == IGNORED)), "n_people": n_people, "platt_window": window,
           "at_0.5_window": operating_point(f, lab, window["A"], window["B"], n_people)}
    try:
        A, B = fit_platt_frames(f, lab)
    except InputDataError as exc:
        log.warning("keeping the window-sample Platt fit: %s", exc)
        rec.update(platt_frames=None, applied=False, reason=str(exc), seconds=time.perf_counter() - t0)
        return rec
    if not A < 0:
        log.warning("keeping the window-sample Platt fit: the frame fit has A = %g >= 0", A)
        rec.update(platt_frames={"A": A, "B": B}, applied=False, reason=f"frame fit A = {A} >= 0",
                   seconds=time.perf_counter() - t0)
        return rec
    model.A, model.B = A, B
    rec.update(platt_frames={"A": A, "B": B}, applied=True)
    rec["at_0.5_frames"] = operating_point(f, lab, A, B, n_people)
    rec["seconds"] = time.perf_counter() - t0
    log.info("frame-level Platt on %d detections of %d frames: precision at p>=0.5 %.3f -> %.3f",
             len(f), rec["n_frames"], rec["at_0.5_window"]["precision"], rec["at_0.5_frames"]["precision"])
    return rec


def fit_frames(seqs: list[dict], frame_step: int, n: int) -> list[list[int]]:
    """Frames of the training sequences for fitting the contour model: ``n`` in all, spread evenly over the
    sequences and over the annotated frames extract-features read (every ``frame_step``-th from 0), so they are
    disjoint from :func:`calibration_frames` whenever that has held-out frames."""
    from ..io.annotations import Annotations

    pools = []
    for s in seqs:
        idx = sorted(Annotations.load(s["annotations"]).by_frame())
        pools.append([i for i in idx if i % frame_step == 0])
    return _spread(pools, n)


def fit_contour(model, doc: dict, dcfg, seqs: list[dict], n_fit: int, n_cal: int, min_visibility: float,
                seed: int, n_random: int = 8, boxreg=None):
    """Learn the contour stage of a model (:mod:`omnitrack.detect.contour`): fragments and GMMs on ``n_fit``
    training frames (:func:`fit_frames`: the people there, the scan's false detections and ``n_random`` boxes per
    frame at random azimuths away from people), then the logistic combination with the SVM decision value on the
    post-NMS detections of ``n_cal`` held-out frames (:func:`calibration_frames`); with several training
    sequences the two sets are alternate sequences. Returns ``(ContourModel or
    None, record for spec.json)``; None with the reason when the frames do not support a fit or the combined
    posterior does not rank the held-out detections better than the SVM's."""
    import time

    from ..detect import contour as C
    from ..detect.svm import FALSE, IGNORED, MATCHED, operating_point
    from ..evaluate.matching import polar_iou
    from ..features.sampling import gray_of

    t0 = time.perf_counter()
    params = C.ContourParams()
    step = int(doc["params"].get("frame_step", 1))
    # with two or more training sequences the combination is fitted on sequences the fragments and GMMs never saw
    # (alternate ones), so its weights see the contour score as it is on new footage: fitted on other frames of
    # the same sequences, the combined posterior came out over-confident on new rooms (make demo: precision at
    # p >= 0.5 0.93 -> 0.82, MOTA 0.70 -> 0.52)
    split = len(seqs) >= 2
    fit_seqs = [i for i in range(len(seqs)) if not split or i % 2 == 0]
    cal_seqs = [i for i in range(len(seqs)) if not split or i % 2 == 1]
    fit_sub = fit_frames([seqs[i] for i in fit_seqs], step, n_fit)
    cal_sub, held_out = calibration_frames([seqs[i] for i in cal_seqs], step, n_cal)
    if not held_out and not split:
        return None, {"applied": False, "reason": "one training sequence and no held-out frames (frame_step 1)"}
    fit_picks = [[] for _ in seqs]
    cal_picks = [[] for _ in seqs]
    for i, fp in zip(fit_seqs, fit_sub):
        fit_picks[i] = fp
    for i, cp in zip(cal_seqs, cal_sub):
        cal_picks[i] = cp
    rng = np.random.default_rng(seed)
    items = {"fit": [], "cal": []}
    kind = [{**{i: "fit" for i in fp}, **{i: "cal" for i in cp}} for fp, cp in zip(fit_picks, cal_picks)]
    picks = [sorted(kd) for kd in kind]
    for k, cam, fr, boxes, f, lab, ppl, vis, _ in _scan_frames(model, doc, dcfg, seqs, picks, min_visibility,
                                                               boxreg=boxreg):
        items[kind[k][fr.index]].append({"gray": C._to_u8_gray(gray_of(fr.image)), "centre": cam.centre,
                                         "flip": getattr(cam, "mount", "ceiling") == "floor", "boxes": boxes,
                                         "f": f, "lab": lab, "ppl": ppl, "vis": vis})
    fit, cal = items["fit"], items["cal"]
    for it in fit:  # the person and background boxes of each fit frame
        pos = np.concatenate([it["ppl"][it["vis"] >= min_visibility], it["boxes"][it["lab"] == MATCHED]])
        neg = it["boxes"][it["lab"] == FALSE]
        if n_random and len(it["boxes"]):
            rb = it["boxes"][rng.integers(len(it["boxes"]), size=n_random)].copy()
            rb[:, 0] = rng.uniform(0, 2 * np.pi, n_random)
            if len(it["ppl"]):
                rb = rb[polar_iou(rb, it["ppl"]).max(axis=1) < 0.1]
            neg = np.concatenate([neg, rb])
        it["pos"], it["neg"] = pos.reshape(-1, 4), neg.reshape(-1, 4)
    exemplars = []
    for it in fit[: max(1, len(fit) // 2)]:  # fragments are drawn from the first half's well-visible people
        ef = C.edge_frame(it["gray"], params)
        exemplars += [C.box_points(ef, b, it["centre"], it["flip"]) for b, v in zip(it["ppl"], it["vis"])
                      if v >= 0.8]

    def matcher(key):
        def match(pts, starts):
            parts = [C.match_fragments(C.edge_frame(it["gray"], params), it[key], it["centre"], it["flip"], pts,
                                       starts, params) for it in fit if len(it[key])]
            return np.concatenate(parts) if parts else np.zeros((0, len(starts) - 1, 3))
        return match

    rec = {"fit_frames": int(len(fit)), "calibration_frames": int(len(cal)), "params": params.__dict__,
           "fit_sequences": [seqs[i]["name"] for i in fit_seqs if fit_picks[i]],
           "calibration_sequences": [seqs[i]["name"] for i in cal_seqs if cal_picks[i]]}
    try:
        cm = C.fit_contour_model(exemplars, matcher("pos"), matcher("neg"), params, seed=seed, log=log)
        fs, Fs, ys = [], [], []
        for it in cal:
            if not len(it["boxes"]):
                continue
            Fs.append(cm.features(C.edge_frame(it["gray"], params), it["boxes"], it["centre"], it["flip"]))
            fs.append(it["f"])
            ys.append(it["lab"])
        if Fs:
            cm.s_ref = float(np.median(np.concatenate([cm.llr(F) for F in Fs])))
        Ss = [cm.frame_llr(F) for F in Fs]
        f = np.concatenate(fs) if fs else np.zeros(0)
        S = np.concatenate(Ss) if Ss else np.zeros(0)
        lab = np.concatenate(ys) if ys else np.zeros(0, np.int8)
        k = lab != IGNORED
        cm.combine = C.fit_combination(f[k], S[k], lab[k] == MATCHED)
    except InputDataError as exc:
        log.warning("no contour stage: %s", exc)
        rec.update(applied=False, reason=str(exc), seconds=time.perf_counter() - t0)
        return None, rec
    n_people = int(sum(np.sum(it["vis"] >= min_visibility) for it in cal))
    from ..evaluate.detection import average_precision, pr_curve

    def ap(score):  # the held-out detections' AP (their own matching; people never detected count as misses)
        r, p, _ = pr_curve(score[k], lab[k] == MATCHED, np.zeros(int(k.sum()), bool), n_people)
        return average_precision(r, p)

    p_comb = cm.prob(f, S)
    ap_svm, ap_comb = ap(np.asarray(f, float)), ap(p_comb)
    cm.meta.update(combine_source="train-svm: held-out whole-frame detections")
    pos = lab == MATCHED
    rec.update(combine={"svm": float(cm.combine[0]), "contour": float(cm.combine[1]), "bias": float(cm.combine[2])},
               n_fragments=cm.n_fragments, n_candidates=cm.meta["n_candidates"],
               n_person_boxes=cm.meta["n_person_boxes"], n_background_boxes=cm.meta["n_background_boxes"],
               auc=cm.meta["auc"], n_detections=int(k.sum()), n_true=int(np.sum(pos)),
               heldout_ap_svm=ap_svm, heldout_ap_combined=ap_comb,
               at_0_5_svm=operating_point(f, lab, model.A, model.B, n_people),
               seconds=time.perf_counter() - t0)
    if not (cm.combine[1] > 0 and ap_comb >= ap_svm):
        reason = (f"the contour term does not help on held-out frames (weight {cm.combine[1]:.3g}, AP "
                  f"{ap_svm:.4f} -> {ap_comb:.4f})")
        log.info("no contour stage: %s", reason)
        rec.update(applied=False, reason=reason)
        return None, rec
    rec["applied"] = True
    log.info("contour stage: %d fragments, held-out detections' AP %.4f -> %.4f", cm.n_fragments, ap_svm, ap_comb)
    return cm, rec


def miner(spec_doc: dict, jobs: int = 1, blend: bool = False, groups: bool = False):
    """``mine(w, b, cap)`` over the training sequences recorded in the feature spec (person-free regions); ``jobs``
    sequences at a time in worker processes. ``blend``: ``w`` is a view-blended model's and the mined windows come
    back as blended features. ``groups``: ``mine`` returns ``(X, sequence index of each window)``."""
    from ..features.sampling import mine_sequence

    seqs = spec_doc["sequences"]
    _require_frames(seqs, spec_doc, "hard-negative mining", "train_svm.hard_negative_rounds: 0")

    def mine(w, b, cap):
        fs, Xs = [], []
        per = max(1, int(np.ceil(cap / len(seqs))) * 2)
        if jobs > 1 and len(seqs) > 1:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=min(jobs, len(seqs))) as ex:
                res = list(ex.map(mine_sequence, seqs, [spec_doc["descriptor"]] * len(seqs),
                                  [spec_doc["params"]] * len(seqs), [w] * len(seqs), [b] * len(seqs),
                                  [per] * len(seqs), [blend] * len(seqs)))
        else:
            res = [mine_sequence(s, spec_doc["descriptor"], spec_doc["params"], w, b, per, blend) for s in seqs]
        gs = []
        for i, (f, X) in enumerate(res):  # in sequence order whatever the workers' finishing order
            fs.append(f)
            Xs.append(X)
            gs.append(np.full(len(f), i, np.int64))
        f = np.concatenate(fs)
        X = np.concatenate(Xs)
        top = np.argsort(-f)[:cap]
        log.info("mined %d hard negatives (of %d candidates)", len(top), len(f))
        return (X[top], np.concatenate(gs)[top]) if groups else X[top]

    return mine


def fit_box_regression(model, doc: dict, dcfg, seqs: list[dict], n_frames: int, jitter: int,
                       min_visibility: float, seed: int):
    """Learn the box regression of a model (:mod:`omnitrack.detect.boxreg`) on ``n_frames`` training frames
    (:func:`fit_frames`): each person at least ``min_visibility`` visible perturbed ``jitter`` times, plus the
    scanner's own detections that overlap a person (sector IoU ≥ ``boxreg.MIN_IOU``), described on the frame's
    integral histogram. The penalty is chosen by held-out IoU over folds of whole sequences. Returns
    ``(regressor or None, record for spec.json)``."""
    import time

    from ..detect import boxreg as R
    from ..evaluate.matching import polar_iou

    t0 = time.perf_counter()
    _require_frames(seqs, doc, "the box regression", "train_svm.box_regression: false")
    step = int(doc["params"].get("frame_step", 1))
    picks = fit_frames(seqs, step, n_frames)
    rng = np.random.default_rng(seed)
    Xs, Bs, Gs, groups, flips = [], [], [], [], []
    n_det = 0
    for k, _, _, boxes, _, _, ppl, vis, scanner in _scan_frames(model, doc, dcfg, seqs, picks, min_visibility):
        P = ppl[vis >= min_visibility]
        if len(P) == 0:
            continue
        jb, jg = R.jitter_boxes(P, jitter, rng)
        if len(boxes):
            iou = polar_iou(boxes, P)
            ok = iou.max(axis=1) >= R.MIN_IOU
            jb = np.concatenate([jb, boxes[ok]])
            jg = np.concatenate([jg, P[iou.argmax(axis=1)[ok]]])
            n_det += int(ok.sum())
        if len(jb) == 0:
            continue
        Xs.append(scanner.ex.describe(scanner.ex._S, jb))
        Bs.append(jb)
        Gs.append(jg)
        groups.append(np.full(len(jb), k))
        flips.append(np.full(len(jb), bool(scanner.ex.flip_r)))
    if not Xs or sum(len(x) for x in Xs) < 10 * len(R.TARGETS):
        return None, {"applied": False, "reason": "too few annotated people in the training frames"}
    reg, rep = R.fit(np.concatenate(Xs), np.concatenate(Bs), np.concatenate(Gs), np.concatenate(groups),
                     spec_digest=doc["spec_digest"], flip_r=np.concatenate(flips))
    rep.update(applied=True, frames={s["name"]: f for s, f in zip(seqs, picks) if f}, jitter=int(jitter),
               n_detections=n_det, min_visibility=min_visibility, seconds=time.perf_counter() - t0)
    rep["frames_used"] = int(sum(len(f) for f in picks))
    if not rep["cv_mean_iou"][f"{rep['alpha']:g}"] > rep["uncorrected_mean_iou"]:
        rep.update(applied=False, reason=f"the correction does not raise the held-out mean IoU "
                                         f"({rep['uncorrected_mean_iou']:.4f} uncorrected)")
        log.info("no box regression: %s", rep["reason"])
        return None, rep
    log.info("box regression on %d boxes (%d of them detections) of %d frames: held-out mean IoU %.3f -> %.3f "
             "(ridge alpha %g)", rep["n_samples"], n_det, rep["frames_used"], rep["uncorrected_mean_iou"],
             rep["cv_mean_iou"][f"{rep['alpha']:g}"], rep["alpha"])
    return reg, rep


def run(ws, cfg, features: str | None = None, force: bool = False, progress: bool = True, jobs: int = 1) -> Path:
    from ..detect.svm import train

    sc = cfg.train_svm
    fname = features or cfg.extract_features.name or cfg.extract_features.descriptor
    fpath = ws.require(ws.features(fname), f"features {fname!r}",
                       f"run omnitrack extract-features DATASET{'' if features is None else ' --name ' + fname} first")
    spath = ws.require(ws.features_spec(fname), f"feature spec of {fname!r}", "re-run omnitrack extract-features")
    name = sc.name or fname
    mdir = ws.model_dir(name)
    out, mspec = mdir / "svm.npz", mdir / "spec.json"
    n_cal = int(sc.calibration_frames)
    # the frame-level Platt fit scans with detect's settings (its threshold, model and frame step aside)
    scan_cfg = {k: v for k, v in asdict(cfg.detect).items() if k not in ("threshold", "model", "frame_step")}
    key = Manifest.make_key({"features": digest_file(fpath), "spec": digest_file(spath)}, asdict(sc),
                            {"svm": 4, "calibration_frames": n_cal,
                             "detect": scan_cfg if n_cal > 0 or sc.box_regression else None})
    man = ws.manifest()
    if not force and man.is_current(STAGE, name, key, [out, mspec]):
        log.info("model %s up to date", name)
        return mdir
    spec_doc = read_json(spath, "omnitrack-feature-spec")
    meta, arr = load_npz(fpath, "omnitrack-features")
    X, y = arr["X"], arr["y"]
    if X.ndim != 2 or len(X) != len(y):
        raise InputDataError(f"{fpath}: X {X.shape} and y {y.shape} do not match; re-run extract-features")
    fs = spec_doc["descriptor"]
    blend = bool(sc.view_blend) and fs.get("descriptor") in ("ram-hog", "ram-haar", "ram-gradcode")
    v = None
    if blend:
        from ..detect.svm import blend_coordinate

        if "box" not in arr or len(arr["box"]) != len(y):
            raise InputDataError(f"{fpath}: no sample boxes for the view-blended model; re-run extract-features "
                                 f"or set train_svm.view_blend: false")
        v = blend_coordinate(arr["box"])
    groups = None
    if sc.cv_groups == "sequence":
        if "seq" not in arr or len(arr["seq"]) != len(y):
            raise InputDataError(f"{fpath}: no sample sequences for train_svm.cv_groups: sequence; re-run "
                                 f"extract-features or set train_svm.cv_groups: none")
        groups = np.asarray(arr["seq"], np.int64)
    mine = miner(spec_doc, jobs, blend, groups is not None) if sc.hard_negative_rounds > 0 else None
    model, report = train(X, y, c_grid=sc.c_grid, cv_folds=sc.cv_folds,
                          hard_negative_rounds=sc.hard_negative_rounds,
                          hard_negatives_per_round=sc.hard_negatives_per_round, platt_holdout=sc.platt_holdout,
                          seed=sc.seed, mine=mine, jobs=jobs, v=v, groups=groups)
    from .. import __version__

    model.meta = {"name": name, "descriptor": spec_doc["descriptor"]["descriptor"],
                  "spec_digest": spec_doc["spec_digest"], "dim": int(X.shape[1]),
                  **({"blend": model.meta["blend"]} if blend else {})}
    cascade = None
    if fs.get("descriptor") in ("ram-hog", "ram-gradcode"):
        from ..detect.scan import calibrate_cascade
        from ..features.descriptors import DescriptorSpec

        # a second rejection rule at detect time: a window whose stage-1 block rows score below what held-out
        # positives (the SVM never saw them) reach is dropped. It saves no scan time any more, but it is part of
        # the detector — without it B0's held-out demo-rig AP50 falls 0.795 → 0.686, since windows half on a
        # person then win NMS over the well-placed ones
        ho = report["holdout_mask"]
        yy = np.asarray(y)
        pos, neg = ho & (yy > 0), yy < 0
        if blend:
            from ..detect.svm import blend_features

            cascade = calibrate_cascade(model.w, model.b, DescriptorSpec.from_dict(fs),
                                        blend_features(X[pos], v[pos]), X_neg=blend_features(X[neg], v[neg]),
                                        templates=2)
        else:
            cascade = calibrate_cascade(model.w, model.b, DescriptorSpec.from_dict(fs), X[pos], X_neg=X[neg])
        model.meta["cascade"] = cascade
    doc = {**header("omnitrack-model-spec"), "name": name, "method": spec_doc["descriptor"]["descriptor"],
           "feature_spec": spec_doc["descriptor"], "spec_digest": spec_doc["spec_digest"], "dim": int(X.shape[1]),
           "features": fname, "params": spec_doc["params"], "dataset": spec_doc["dataset"],
           "C": report["C"], "cv_ap": report["cv_ap"], "holdout_ap": report["holdout_ap"],
           "rounds": report["rounds"], "platt": report["platt"], "platt_samples": report["platt"],
           "holdout": report["holdout"], "cascade": cascade,
           "train_svm": asdict(sc), "versions": {"omnitrack": __version__, "sklearn": _sk_version()}}
    bpath = mdir / "boxreg.npz"
    boxreg = None
    if sc.box_regression and fs.get("descriptor") in ("ram-hog", "ram-haar", "ram-gradcode"):
        mv = float(spec_doc["params"].get("min_visibility", 0.5))
        boxreg, doc["box_regression"] = fit_box_regression(model, doc, cfg.detect, spec_doc["sequences"],
                                                           int(sc.box_regression_frames), int(sc.box_jitter), mv,
                                                           sc.seed)
    if n_cal > 0:
        mv = float(spec_doc["params"].get("min_visibility", 0.5))
        # the posterior of the scan's own windows (no box regression): the tracker reads it at windows that were
        # never regressed, and detections of the training sequences' own people, regressed by a map fitted on
        # them, would calibrate it too liberally for new footage (make demo: test precision at p >= 0.5 0.873
        # against 0.927, MOTA 0.654 against 0.720)
        cal = frame_platt(model, doc, cfg.detect, spec_doc["sequences"], n_cal, mv)
        doc["platt_calibration"] = cal
        doc["platt"] = {"A": float(model.A), "B": float(model.B)}
        model.meta["platt_source"] = "train-svm: whole-frame detections" if cal["applied"] else \
            "train-svm: window samples"
    cpath = mdir / "contour.npz"
    contour = None
    if sc.contour and fs.get("descriptor") in ("ram-hog", "ram-haar", "ram-gradcode"):
        if n_cal <= 0:
            doc["contour"] = {"applied": False, "reason": "train_svm.calibration_frames is 0: no held-out frames"}
        else:
            mv = float(spec_doc["params"].get("min_visibility", 0.5))
            contour, doc["contour"] = fit_contour(model, doc, cfg.detect, spec_doc["sequences"],
                                                  int(sc.contour_frames), n_cal, mv, sc.seed, boxreg=boxreg)
    if contour is not None:
        contour.save(cpath)
        doc["contour"]["digest"] = digest_file(cpath)
    elif cpath.exists():
        cpath.unlink()  # a stale contour stage of an earlier training must not be read with the new SVM
    if boxreg is not None:
        boxreg.save(bpath)
        doc["box_regression"]["digest"] = digest_file(bpath)
    elif bpath.exists():
        bpath.unlink()  # likewise a stale box regression
    model.save(out)
    write_json(mspec, doc)
    man.record(STAGE, name, key, status="done", C=report["C"], cv_ap=report["cv_ap"])
    log.info("model %s: C=%g, CV AP %.4f, held-out AP %.4f", name, report["C"], report["cv_ap"],
             report["holdout_ap"])
    return mdir


def _sk_version() -> str:
    import sklearn

    return sklearn.__version__
