"""A small AP50 scorer for the detector's own checks (tests, figures, ``make model``): greedy matching per frame by
descending score at polar-sector IoU ≥ ``iou`` (wrap at 2π); ground truth less visible than ``min_visibility`` is
*ignore* (a detection on it is neither TP nor FP, and missing it is no miss). The AP itself is
``omnitrack.evaluate.detection``'s all-point interpolation, so the numbers agree with ``omnitrack evaluate``.

``annulus = (r_min, r_max)``: ground truth and detections are compared clipped radially to the camera's annulus (the
part of a person the image shows: annotations of people cut by the rim reach beyond the image)."""

from __future__ import annotations

import numpy as np

from ..evaluate.detection import average_precision, pr_curve
from ..evaluate.matching import polar_iou


def _clip(b, annulus):
    if annulus is None or len(b) == 0:
        return b
    b = b.copy()
    b[:, 2:4] = np.clip(b[:, 2:4], float(annulus[0]), float(annulus[1]))
    return b


def match(ann, det, iou: float = 0.5, min_visibility: float = 0.5, frames=None, annulus=None):
    """``(scores, tp, ignored, n_pos)`` of detections ``det`` (structured table with frame, theta, dtheta, r_in,
    r_out, score) against annotations ``ann`` over ``frames`` (default: the frames present in ``det``'s run — all
    annotated frames when ``frames`` is None)."""
    by = ann.by_frame()
    frames = sorted(by) if frames is None else list(frames)
    scores, tp, ign = [], [], []
    n_pos = 0
    dframe = det["frame"] if len(det) else np.zeros(0, int)
    for f in frames:
        people = by[f].people if f in by else []
        g = _clip(np.array([p.polar for p in people], float).reshape(-1, 4), annulus)
        gi = np.array([p.visibility < min_visibility for p in people], bool)
        n_pos += int((~gi).sum())
        d = det[dframe == f]
        if len(d) == 0:
            continue
        db = _clip(np.stack([d["theta"], d["dtheta"], d["r_in"], d["r_out"]], axis=1), annulus)
        ds = np.asarray(d["score"], float)
        order = np.argsort(-ds, kind="stable")
        sim = polar_iou(db, g) if len(g) else np.zeros((len(db), 0))
        used = np.zeros(len(g), bool)
        for i in order:
            best, bj = iou, -1
            # prefer unmatched care ground truth, then ignore ground truth
            for care in (True, False):
                for j in range(len(g)):
                    if used[j] or gi[j] == care or sim[i, j] < best:
                        continue
                    best, bj = sim[i, j], j
                if bj >= 0:
                    break
            scores.append(ds[i])
            if bj >= 0:
                used[bj] = True
                tp.append(not gi[bj])
                ign.append(bool(gi[bj]))
            else:
                tp.append(False)
                ign.append(False)
    return np.asarray(scores, float), np.asarray(tp, bool), np.asarray(ign, bool), n_pos


def ap50(pairs, iou: float = 0.5, min_visibility: float = 0.5) -> float:
    """AP over several (annotations, detections, frames[, annulus]) tuples pooled together."""
    S, T, I, N = [], [], [], 0
    for item in pairs:
        ann, det, frames = item[:3]
        s, t, i, n = match(ann, det, iou, min_visibility, frames, item[3] if len(item) > 3 else None)
        S.append(s)
        T.append(t)
        I.append(i)
        N += n
    if N == 0:
        return float("nan")
    r, p, _ = pr_curve(np.concatenate(S), np.concatenate(T), np.concatenate(I), N)
    return average_precision(r, p)
