"""Detection metrics: AP50, AP[.5:.95], precision / recall / F1 at an operating threshold, log-average miss rate
over FPPI 10⁻²…10⁰ and the per-frame people-count error.

- Matching (COCO style), per IoU threshold and per frame: detections in descending score take the unmatched
  ground truth of highest similarity ≥ the threshold, preferring "care" ground truth; a detection whose best
  match is an *ignore* ground truth (``ignore`` flag, or ``visibility < min_visibility``) is neither TP nor FP,
  and ignore ground truth never counts as a miss. Each ground truth is matched at most once.
- AP: all detections of all frames ranked by score; precision made monotone (the envelope
  ``p̂(r) = max_{r' ≥ r} p(r')``) and integrated over every recall step (all-point interpolation, VOC 2010+).
- Log-average miss rate (Dollár et al. 2012): miss rate ``1 − recall`` against false positives per image;
  sampled at FPPI ``10^linspace(-2, 0, 9)`` taking, for each reference, the last curve point whose FPPI does not
  exceed it (miss rate 1 if none), then the geometric mean (miss rates floored at 1e-10).
- Count error per frame: ``#(detections with prob ≥ operating threshold) − #(ground-truth people)`` (all
  people, ignore ones included: a count is about people present); MAE and mean signed error.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputDataError
from . import matching


@dataclass
class DetectionMatches:
    """Per-detection match outcomes of one or more sequences; what every detection metric is computed from."""

    thresholds: np.ndarray  # (K,) IoU thresholds
    scores: np.ndarray  # (D,) ranking score
    probs: np.ndarray  # (D,) probability for the operating threshold
    tp: np.ndarray  # (K, D) bool: detection is a true positive at threshold k
    ignored: np.ndarray  # (K, D) bool: matched an ignore ground truth at threshold k
    n_pos: int  # care ground truth
    n_frames: int
    count_error: np.ndarray  # (F,) per frame, at the operating threshold
    op_tp: int = 0  # at the operating threshold and the main IoU threshold
    op_fp: int = 0
    frame_of: np.ndarray = field(default_factory=lambda: np.zeros(0, int))


def _match_frame(sim: np.ndarray, ignore: np.ndarray, order: np.ndarray, thresholds: np.ndarray):
    """Greedy COCO matching in one frame for all thresholds at once. Returns tp, ignored (K, m) in input order."""
    K = len(thresholds)
    n, m = sim.shape
    tp = np.zeros((K, m), bool)
    ign = np.zeros((K, m), bool)
    if n == 0 or m == 0:
        return tp, ign
    taken = np.zeros((K, n), bool)
    thr = thresholds[:, None] - 1e-12
    care = ~ignore[None, :]
    kk = np.arange(K)
    for j in order:
        s = np.broadcast_to(sim[:, j][None, :], (K, n))
        ok = (s >= thr) & ~taken
        sc = np.where(ok & care, s, -np.inf)
        bi = np.argmax(sc, axis=1)
        has = np.isfinite(sc[kk, bi])
        si = np.where(ok & ~care, s, -np.inf)
        bj = np.argmax(si, axis=1)
        has_i = ~has & np.isfinite(si[kk, bj])
        tp[has, j] = True
        ign[has_i, j] = True
        taken[kk[has], bi[has]] = True
        taken[kk[has_i], bj[has_i]] = True
    return tp, ign


def match_detections(gt, det, kind: str, thresholds, iou_threshold: float = 0.5, min_visibility: float = 0.0,
                     operating_threshold: float = 0.5, centre=None, centre_distance: float = 50.0,
                     n_frames: int | None = None) -> DetectionMatches:
    """Match detections to ground truth (two :class:`~omnitrack.io.external.BoxSequence`) for every threshold."""
    if det.scores is None:
        raise InputDataError(f"{det.name}: detections have no scores; AP needs a ranking score")
    thresholds = np.asarray(sorted(set(float(t) for t in thresholds) | {float(iou_threshold)}), float)
    k_main = int(np.nonzero(np.isclose(thresholds, iou_threshold))[0][0])
    F = int(n_frames if n_frames is not None else max(gt.n_frames, det.n_frames))
    if len(det) and det.frame.max() >= F:
        raise InputDataError(f"{det.name}: detections reach frame {det.frame.max()} but the sequence has {F} frames")
    gb = gt.boxes_as(kind, centre)
    db = det.boxes_as(kind, centre)
    goff = np.searchsorted(gt.frame, np.arange(F + 1))
    doff = np.searchsorted(det.frame, np.arange(F + 1))
    ign_all = gt.ignore | (gt.visibility < min_visibility)
    K, D = len(thresholds), len(det)
    tp = np.zeros((K, D), bool)
    ignored = np.zeros((K, D), bool)
    count_err = np.zeros(F)
    op_tp = op_fp = 0
    probs = det.probs if det.probs is not None else det.scores
    for f in range(F):
        g0, g1, d0, d1 = goff[f], goff[f + 1], doff[f], doff[f + 1]
        ign = ign_all[g0:g1]
        sc = det.scores[d0:d1]
        pr = probs[d0:d1]
        count_err[f] = float(np.sum(pr >= operating_threshold)) - (g1 - g0)
        if d1 == d0:
            continue
        order = np.argsort(-sc, kind="stable")
        if g1 > g0:
            sim = matching.pairwise_similarity(kind, gb[g0:g1], db[d0:d1], centre_distance)
            t_, i_ = _match_frame(sim, ign, order, thresholds)
            tp[:, d0:d1] = t_
            ignored[:, d0:d1] = i_
            # operating point: match only the detections above the probability threshold
            sel = order[pr[order] >= operating_threshold]
            t2, i2 = _match_frame(sim, ign, sel, thresholds[k_main:k_main + 1])
            op_tp += int(t2[0].sum())
            op_fp += int(len(sel) - t2[0].sum() - i2[0].sum())
        else:
            op_fp += int(np.sum(pr >= operating_threshold))
    return DetectionMatches(thresholds, det.scores.copy(), np.asarray(probs, float).copy(), tp, ignored,
                            int(np.sum(~ign_all)), F, count_err, op_tp, op_fp, det.frame.copy())


def combine_matches(parts: list[DetectionMatches]) -> DetectionMatches:
    """Pool several sequences' matches (AP etc. over all their frames together)."""
    if not parts:
        raise ValueError("no sequences to combine")
    th = parts[0].thresholds
    for p in parts:
        if not np.array_equal(p.thresholds, th):
            raise ValueError("cannot combine detection matches made with different thresholds")
    return DetectionMatches(th, np.concatenate([p.scores for p in parts]), np.concatenate([p.probs for p in parts]),
                            np.concatenate([p.tp for p in parts], axis=1),
                            np.concatenate([p.ignored for p in parts], axis=1), sum(p.n_pos for p in parts),
                            sum(p.n_frames for p in parts), np.concatenate([p.count_error for p in parts]),
                            sum(p.op_tp for p in parts), sum(p.op_fp for p in parts))


def pr_curve(scores, tp, ignored, n_pos: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(recall, precision, cumulative FP) after each non-ignored detection, ranked by descending score."""
    order = np.argsort(-np.asarray(scores, float), kind="mergesort")
    keep = ~np.asarray(ignored, bool)[order]
    t = np.asarray(tp, bool)[order][keep]
    ctp = np.cumsum(t)
    cfp = np.cumsum(~t)
    recall = ctp / n_pos if n_pos > 0 else np.full(len(ctp), np.nan)
    precision = ctp / np.maximum(1, ctp + cfp)
    return recall, precision, cfp


def average_precision(recall, precision) -> float:
    """All-point interpolated AP: area under the monotone precision envelope."""
    r = np.concatenate([[0.0], np.asarray(recall, float)])
    p = np.concatenate([[0.0], np.asarray(precision, float)])
    if len(r) == 1 or np.isnan(r).any():
        return float("nan") if np.isnan(r).any() else 0.0
    env = np.maximum.accumulate(p[::-1])[::-1]
    return float(np.sum((r[1:] - r[:-1]) * env[1:]))


def log_average_miss_rate(fppi, miss_rate, fppi_min: float = 1e-2, fppi_max: float = 1.0, n_points: int = 9
                          ) -> float:
    """Dollár's log-average miss rate over ``n_points`` FPPI references log-spaced in [fppi_min, fppi_max]."""
    ref = np.logspace(np.log10(fppi_min), np.log10(fppi_max), n_points)
    xs = np.concatenate([[-np.inf], np.asarray(fppi, float)])
    ys = np.concatenate([[1.0], np.asarray(miss_rate, float)])
    idx = np.searchsorted(xs, ref, side="right") - 1  # last point with fppi <= ref (xs is non-decreasing)
    mr = ys[idx]
    return float(np.exp(np.mean(np.log(np.maximum(1e-10, mr)))))


def detection_metrics(m: DetectionMatches, iou_threshold: float = 0.5, fppi_min: float = 1e-2,
                      fppi_max: float = 1.0, fppi_points: int = 9, with_curves: bool = False) -> dict:
    """AP50, AP[.5:.95] (mean over the thresholds ≥ 0.5 in ``m``), P/R/F1 at the operating point, LAMR, counts."""
    aps = {}
    curves = {}
    for k, t in enumerate(m.thresholds):
        r, p, cfp = pr_curve(m.scores, m.tp[k], m.ignored[k], m.n_pos)
        aps[float(t)] = average_precision(r, p)
        if np.isclose(t, iou_threshold):
            curves = {"recall": r, "precision": p, "fppi": cfp / max(1, m.n_frames),
                      "miss_rate": 1.0 - r if m.n_pos else np.full(len(r), np.nan)}
    k_main = [t for t in aps if np.isclose(t, iou_threshold)][0]
    coco = [aps[t] for t in aps if t >= 0.5 - 1e-9]
    tp, fp = m.op_tp, m.op_fp
    prec = tp / (tp + fp) if tp + fp else float("nan")
    rec = tp / m.n_pos if m.n_pos else float("nan")
    f1 = 2 * prec * rec / (prec + rec) if (tp > 0) else 0.0
    lamr = (log_average_miss_rate(curves["fppi"], curves["miss_rate"], fppi_min, fppi_max, fppi_points)
            if m.n_pos else float("nan"))
    ap50 = aps.get(0.5, float("nan"))
    out = {"AP50": ap50, "AP": float(np.mean(coco)) if coco else float("nan"),
           f"AP@{k_main:g}": aps[k_main], "precision": prec, "recall": rec, "F1": f1, "LAMR": lamr,
           "count_MAE": float(np.mean(np.abs(m.count_error))) if len(m.count_error) else float("nan"),
           "count_bias": float(np.mean(m.count_error)) if len(m.count_error) else float("nan"),
           "n_gt": int(m.n_pos), "n_det": int(len(m.scores)), "n_frames": int(m.n_frames),
           "op_TP": int(tp), "op_FP": int(fp)}
    if k_main == 0.5:
        out.pop("AP@0.5")
    if with_curves:
        out["_curves"] = curves
    return out
