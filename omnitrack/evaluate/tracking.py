"""Tracking metrics: CLEAR MOT, Identity (IDF1) and HOTA, with TrackEval's definitions.

Written from the definitions in Bernardin & Stiefelhagen 2008 (CLEAR MOT), Ristani et al. 2016 (IDF1) and
Luiten et al. 2021 (HOTA), following the choices of the TrackEval reference implementation so the numbers agree:

- CLEAR: per frame, a Hungarian assignment on ``1000·[tracker id continues this gt id's match of the previous
  frame] + similarity``, with pairs below the 0.5 similarity threshold barred. An ID switch is a matched gt whose
  tracker id differs from the one it last had (any number of frames back). MOTP is the mean similarity of matches.
  MT/PT/ML: tracked for > 80 % / ≥ 20 % / < 20 % of the gt's frames. Frag: number of times a gt track resumes
  being tracked after an interruption.
- Identity: a global one-to-one gt ↔ tracker id assignment maximising the number of frames where the pair overlaps
  at similarity ≥ 0.5 (IDTP); IDFN / IDFP are the rest.
- HOTA: per frame, Hungarian on ``global alignment(gt id, tracker id) × similarity``; for each α in 0.05 … 0.95
  the matches with similarity ≥ α count. DetA = TP / (TP + FN + FP), AssA = mean over TPs of the association
  Jaccard of its id pair, HOTA = √(DetA·AssA), LocA = mean similarity of TPs; the reported values are the means
  over the 19 α.

Ignore handling is TrackEval's distractor preprocessing: in each frame tracker boxes matched (Hungarian,
similarity ≥ 0.5) to "ignore" ground truth are removed, then the ignore ground truth is removed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputDataError
from . import matching

HOTA_ALPHAS = np.arange(0.05, 0.99, 0.05)
CLEAR_THRESHOLD = 0.5
_EPS = np.finfo(float).eps


@dataclass
class TrackingData:
    """Per-frame contiguous ids and similarity matrices, after preprocessing."""

    gt_ids: list[np.ndarray]
    tr_ids: list[np.ndarray]
    sims: list[np.ndarray]
    num_gt_ids: int
    num_tr_ids: int
    num_gt_dets: int
    num_tr_dets: int

    @property
    def num_frames(self) -> int:
        return len(self.gt_ids)


def _per_frame_similarity(gt_boxes, gt_off, tr_boxes, tr_off, kind: str, centre_distance: float):
    """All per-frame similarity matrices, computed in one vectorised call over every same-frame pair."""
    n_frames = len(gt_off) - 1
    ng = np.diff(gt_off)
    nt = np.diff(tr_off)
    npairs = ng * nt
    total = int(npairs.sum())
    sims: list[np.ndarray] = []
    if total == 0:
        return [np.zeros((int(ng[f]), int(nt[f]))) for f in range(n_frames)]
    # pair p belongs to frame fp; its local index q in [0, ng*nt) splits into (row, col)
    fp = np.repeat(np.arange(n_frames), npairs)
    start = np.repeat(np.cumsum(npairs) - npairs, npairs)
    q = np.arange(total) - start
    ntp = nt[fp]
    row = gt_off[fp] + q // ntp
    col = tr_off[fp] + q % ntp
    flat = matching.pair_similarity(kind, gt_boxes[row], tr_boxes[col], centre_distance)
    pos = np.cumsum(npairs) - npairs
    for f in range(n_frames):
        sims.append(flat[pos[f]:pos[f] + npairs[f]].reshape(int(ng[f]), int(nt[f])))
    return sims


def prepare(gt, tr, kind: str, centre=None, centre_distance: float = 50.0, min_visibility: float = 0.0,
            n_frames: int | None = None, threshold: float = CLEAR_THRESHOLD) -> TrackingData:
    """Build :class:`TrackingData` from ground-truth and tracker :class:`~omnitrack.io.external.BoxSequence`.

    ``kind`` is the similarity ("polar" | "rotated" | "aabb" | "centre"); boxes are converted with ``centre``.
    GT with ``ignore`` set or ``visibility < min_visibility`` are distractors (see module doc).
    """
    if gt.ids is None:
        raise InputDataError(f"{gt.name}: ground truth has no person ids; tracking metrics need them")
    if tr.ids is None:
        raise InputDataError(f"{tr.name}: predictions have no track ids; tracking metrics need tracks")
    T = int(n_frames if n_frames is not None else max(gt.n_frames, tr.n_frames))
    if len(tr) and tr.frame.max() >= T:
        raise InputDataError(f"{tr.name}: tracks reach frame {tr.frame.max()} but the sequence has {T} frames")
    if len(gt) and gt.frame.max() >= T:
        raise InputDataError(f"{gt.name}: ground truth reaches frame {gt.frame.max()} beyond {T} frames")
    for seq, what in ((gt, "ground-truth person"), (tr, "track")):
        if len(seq):
            key = seq.frame * (int(seq.ids.max()) - int(seq.ids.min()) + 1) + (seq.ids - seq.ids.min())
            u, cnt = np.unique(key, return_counts=True)
            if (cnt > 1).any():
                k = np.nonzero(key == u[np.argmax(cnt > 1)])[0][0]
                raise InputDataError(f"{seq.name}: {what} id {seq.ids[k]} appears twice in frame {seq.frame[k]}; "
                                     f"ids must be unique per frame")
    gb = gt.boxes_as(kind, centre)
    tb = tr.boxes_as(kind, centre)
    goff = np.searchsorted(gt.frame, np.arange(T + 1))
    toff = np.searchsorted(tr.frame, np.arange(T + 1))
    sims = _per_frame_similarity(gb, goff, tb, toff, kind, centre_distance)
    ign_all = gt.ignore | (gt.visibility < min_visibility)

    # contiguous ids (over the kept boxes only, as TrackEval relabels after preprocessing)
    g_ids_raw, t_ids_raw, sims_out = [], [], []
    for f in range(T):
        gi = gt.ids[goff[f]:goff[f + 1]]
        ti = tr.ids[toff[f]:toff[f + 1]]
        s = sims[f]
        ign = ign_all[goff[f]:goff[f + 1]]
        if ign.any():
            if len(ti):
                r, c = matching.hungarian_match(s, threshold)
                drop = c[ign[r]]
                if len(drop):
                    keep_t = np.ones(len(ti), bool)
                    keep_t[drop] = False
                    ti = ti[keep_t]
                    s = s[:, keep_t]
            gi = gi[~ign]
            s = s[~ign]
        g_ids_raw.append(gi)
        t_ids_raw.append(ti)
        sims_out.append(s)
    ug = np.unique(np.concatenate(g_ids_raw)) if T else np.zeros(0, int)
    ut = np.unique(np.concatenate(t_ids_raw)) if T else np.zeros(0, int)
    g_ids = [np.searchsorted(ug, x) for x in g_ids_raw]
    t_ids = [np.searchsorted(ut, x) for x in t_ids_raw]
    return TrackingData(g_ids, t_ids, sims_out, len(ug), len(ut), int(sum(map(len, g_ids))),
                        int(sum(map(len, t_ids))))


# ----------------------------------------------------------------------------------------------------------------
# CLEAR MOT
# ----------------------------------------------------------------------------------------------------------------
CLEAR_COUNTS = ("CLR_TP", "CLR_FN", "CLR_FP", "IDSW", "MT", "PT", "ML", "Frag", "CLR_Frames", "MOTP_sum")


def clear_match(gi, ti, s, prev_tr, threshold: float):
    """One frame of TrackEval's CLEAR matching: Hungarian on similarity, with a bonus that keeps the previous
    frame's pairs, pairs below ``threshold`` forbidden. Returns the matched ``(rows, cols)`` into ``gi`` / ``ti``."""
    from scipy.optimize import linear_sum_assignment

    score = 1000.0 * (ti[None, :] == prev_tr[gi][:, None]) + s
    score[s < threshold - _EPS] = 0.0
    r, c = linear_sum_assignment(-score)
    ok = score[r, c] > _EPS
    return r[ok], c[ok]


def clear_counts(d: TrackingData, threshold: float = CLEAR_THRESHOLD) -> dict[str, float]:
    res = {k: 0.0 for k in CLEAR_COUNTS}
    res["CLR_Frames"] = d.num_frames
    if d.num_tr_dets == 0:
        res["CLR_FN"] = d.num_gt_dets
        res["ML"] = d.num_gt_ids
        return res
    if d.num_gt_dets == 0:
        res["CLR_FP"] = d.num_tr_dets
        return res
    G = d.num_gt_ids
    gt_count = np.zeros(G)
    matched_count = np.zeros(G)
    frag_count = np.zeros(G)
    last_tr = np.full(G, np.nan)  # last tracker id matched to each gt id (any frame back)
    prev_tr = np.full(G, np.nan)  # tracker id matched in the previous frame only
    tp = fn = fp = idsw = 0
    motp = 0.0
    for gi, ti, s in zip(d.gt_ids, d.tr_ids, d.sims):
        if len(gi) == 0:
            fp += len(ti)
            # TrackEval keeps prev_tr across a frame without gt (it `continue`s before resetting it)
            continue
        if len(ti) == 0:
            fn += len(gi)
            gt_count[gi] += 1
            continue
        r, c = clear_match(gi, ti, s, prev_tr, threshold)
        mg, mt = gi[r], ti[c]
        prev_m = last_tr[mg]
        idsw += int(np.sum(~np.isnan(prev_m) & (mt != prev_m)))
        gt_count[gi] += 1
        matched_count[mg] += 1
        was_untracked = np.isnan(prev_tr)
        last_tr[mg] = mt
        prev_tr[:] = np.nan
        prev_tr[mg] = mt
        frag_count += was_untracked & ~np.isnan(prev_tr)
        tp += len(mg)
        fn += len(gi) - len(mg)
        fp += len(ti) - len(mg)
        if len(mg):
            motp += float(np.sum(s[r, c]))
    seen = gt_count > 0
    ratio = matched_count[seen] / gt_count[seen]
    mt_ = int(np.sum(ratio > 0.8))
    pt_ = int(np.sum(ratio >= 0.2)) - mt_
    res.update(CLR_TP=tp, CLR_FN=fn, CLR_FP=fp, IDSW=idsw, MT=mt_, PT=pt_, ML=G - mt_ - pt_,
               Frag=int(np.sum(frag_count[frag_count > 0] - 1)), MOTP_sum=motp)
    return res


def clear_final(c: dict[str, float]) -> dict[str, float]:
    tp, fn, fp, idsw = c["CLR_TP"], c["CLR_FN"], c["CLR_FP"], c["IDSW"]
    n_ids = c["MT"] + c["PT"] + c["ML"]
    return {
        "MOTA": (tp - fp - idsw) / max(1.0, tp + fn),
        "MOTP": c["MOTP_sum"] / max(1.0, tp),
        "MODA": (tp - fp) / max(1.0, tp + fn),
        "CLR_Re": tp / max(1.0, tp + fn),
        "CLR_Pr": tp / max(1.0, tp + fp),
        "CLR_F1": tp / max(1.0, tp + 0.5 * fn + 0.5 * fp),
        "sMOTA": (c["MOTP_sum"] - fp - idsw) / max(1.0, tp + fn),
        "MTR": c["MT"] / max(1.0, n_ids), "PTR": c["PT"] / max(1.0, n_ids), "MLR": c["ML"] / max(1.0, n_ids),
        "FP_per_frame": fp / max(1.0, c["CLR_Frames"]),
        "TP": int(tp), "FN": int(fn), "FP": int(fp), "IDSW": int(idsw), "Frag": int(c["Frag"]),
        "MT": int(c["MT"]), "PT": int(c["PT"]), "ML": int(c["ML"]),
    }


# ----------------------------------------------------------------------------------------------------------------
# Identity
# ----------------------------------------------------------------------------------------------------------------
def identity_counts(d: TrackingData, threshold: float = CLEAR_THRESHOLD) -> dict[str, float]:
    from scipy.optimize import linear_sum_assignment

    if d.num_tr_dets == 0:
        return {"IDTP": 0, "IDFN": d.num_gt_dets, "IDFP": 0}
    if d.num_gt_dets == 0:
        return {"IDTP": 0, "IDFN": 0, "IDFP": d.num_tr_dets}
    pm = np.zeros((d.num_gt_ids, d.num_tr_ids))
    for gi, ti, s in zip(d.gt_ids, d.tr_ids, d.sims):
        r, c = np.nonzero(s >= threshold)
        np.add.at(pm, (gi[r], ti[c]), 1)
    # minimising IDFN + IDFP over one-to-one id assignments = maximising the matched overlap counts
    r, c = linear_sum_assignment(-pm)
    idtp = int(round(pm[r, c].sum()))
    return {"IDTP": idtp, "IDFN": d.num_gt_dets - idtp, "IDFP": d.num_tr_dets - idtp}


def identity_final(c: dict[str, float]) -> dict[str, float]:
    tp, fn, fp = c["IDTP"], c["IDFN"], c["IDFP"]
    return {"IDF1": tp / max(1.0, tp + 0.5 * fp + 0.5 * fn), "IDR": tp / max(1.0, tp + fn),
            "IDP": tp / max(1.0, tp + fp), "IDTP": int(tp), "IDFN": int(fn), "IDFP": int(fp)}


# ----------------------------------------------------------------------------------------------------------------
# HOTA
# ----------------------------------------------------------------------------------------------------------------
def hota_counts(d: TrackingData) -> dict[str, np.ndarray]:
    """Per-α arrays: HOTA_TP, HOTA_FN, HOTA_FP, AssA, AssRe, AssPr, LocA (LocA already normalised)."""
    from scipy.optimize import linear_sum_assignment

    A = len(HOTA_ALPHAS)
    z = np.zeros(A)
    if d.num_tr_dets == 0 or d.num_gt_dets == 0:
        return {"HOTA_TP": z.copy(), "HOTA_FN": z + d.num_gt_dets, "HOTA_FP": z + d.num_tr_dets,
                "AssA": z.copy(), "AssRe": z.copy(), "AssPr": z.copy(), "LocA": np.ones(A)}
    G, T = d.num_gt_ids, d.num_tr_ids
    pot = np.zeros((G, T))
    gcount = np.zeros((G, 1))
    tcount = np.zeros((1, T))
    for gi, ti, s in zip(d.gt_ids, d.tr_ids, d.sims):
        denom = s.sum(0)[None, :] + s.sum(1)[:, None] - s
        sim_iou = np.zeros_like(s)
        mask = denom > _EPS
        sim_iou[mask] = s[mask] / denom[mask]
        pot[gi[:, None], ti[None, :]] += sim_iou
        gcount[gi] += 1
        tcount[0, ti] += 1
    align = pot / (gcount + tcount - pot)
    mg, mt, ms = [], [], []
    n_gt_total = 0
    n_tr_total = 0
    for gi, ti, s in zip(d.gt_ids, d.tr_ids, d.sims):
        n_gt_total += len(gi)
        n_tr_total += len(ti)
        if len(gi) == 0 or len(ti) == 0:
            continue
        score = align[gi[:, None], ti[None, :]] * s
        r, c = linear_sum_assignment(-score)
        mg.append(gi[r])
        mt.append(ti[c])
        ms.append(s[r, c])
    mg = np.concatenate(mg) if mg else np.zeros(0, int)
    mt = np.concatenate(mt) if mt else np.zeros(0, int)
    ms = np.concatenate(ms) if ms else np.zeros(0)
    res = {k: np.zeros(A) for k in ("HOTA_TP", "HOTA_FN", "HOTA_FP", "AssA", "AssRe", "AssPr", "LocA")}
    for a, alpha in enumerate(HOTA_ALPHAS):
        ok = ms >= alpha - _EPS
        ntp = int(ok.sum())
        res["HOTA_TP"][a] = ntp
        res["HOTA_FN"][a] = n_gt_total - ntp
        res["HOTA_FP"][a] = n_tr_total - ntp
        res["LocA"][a] = max(1e-10, float(ms[ok].sum())) / max(1e-10, ntp)
        mc = np.zeros((G, T))
        np.add.at(mc, (mg[ok], mt[ok]), 1)
        den = max(1, ntp)
        res["AssA"][a] = np.sum(mc * (mc / np.maximum(1, gcount + tcount - mc))) / den
        res["AssRe"][a] = np.sum(mc * (mc / np.maximum(1, gcount))) / den
        res["AssPr"][a] = np.sum(mc * (mc / np.maximum(1, tcount))) / den
    return res


def hota_combine(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Combine per-sequence HOTA counts as TrackEval does (sums; association and LocA weighted by TP)."""
    out = {k: sum(p[k] for p in parts) for k in ("HOTA_TP", "HOTA_FN", "HOTA_FP")}
    w = out["HOTA_TP"]
    for k in ("AssA", "AssRe", "AssPr"):
        out[k] = sum(p[k] * p["HOTA_TP"] for p in parts) / np.maximum(1.0, w)
    out["LocA"] = np.maximum(1e-10, sum(p["LocA"] * p["HOTA_TP"] for p in parts)) / np.maximum(1e-10, w)
    return out


def hota_final(c: dict[str, np.ndarray]) -> dict[str, float]:
    tp, fn, fp = c["HOTA_TP"], c["HOTA_FN"], c["HOTA_FP"]
    det_re = tp / np.maximum(1, tp + fn)
    det_pr = tp / np.maximum(1, tp + fp)
    det_a = tp / np.maximum(1, tp + fn + fp)
    hota = np.sqrt(det_a * c["AssA"])
    return {"HOTA": float(hota.mean()), "DetA": float(det_a.mean()), "AssA": float(c["AssA"].mean()),
            "DetRe": float(det_re.mean()), "DetPr": float(det_pr.mean()), "AssRe": float(c["AssRe"].mean()),
            "AssPr": float(c["AssPr"].mean()), "LocA": float(c["LocA"].mean()), "HOTA(0)": float(hota[0]),
            "LocA(0)": float(c["LocA"][0])}


# ----------------------------------------------------------------------------------------------------------------
# All together
# ----------------------------------------------------------------------------------------------------------------
def tracking_counts(d: TrackingData, threshold: float = CLEAR_THRESHOLD) -> dict:
    """The summable raw counts of every tracking metric for one sequence (``threshold``: CLEAR and Identity)."""
    return {"clear": clear_counts(d, threshold), "identity": identity_counts(d, threshold), "hota": hota_counts(d)}


def combine_counts(parts: list[dict]) -> dict:
    """Sum per-sequence :func:`tracking_counts` (TrackEval's combine_sequences)."""
    if not parts:
        raise ValueError("no sequences to combine")
    return {"clear": {k: sum(p["clear"][k] for p in parts) for k in CLEAR_COUNTS},
            "identity": {k: sum(p["identity"][k] for p in parts) for k in ("IDTP", "IDFN", "IDFP")},
            "hota": hota_combine([p["hota"] for p in parts])}


def tracking_metrics(counts: dict) -> dict[str, float]:
    """Final metrics from (possibly combined) counts: HOTA family, CLEAR family, Identity family in one dict."""
    out: dict[str, float] = {}
    out.update(hota_final(counts["hota"]))
    out.update(clear_final(counts["clear"]))
    out.update(identity_final(counts["identity"]))
    return out


def evaluate_tracking(gt, tr, kind: str, centre=None, centre_distance: float = 50.0, min_visibility: float = 0.0,
                      n_frames: int | None = None, threshold: float = CLEAR_THRESHOLD
                      ) -> tuple[dict[str, float], dict]:
    """Tracking metrics of one sequence; returns ``(metrics, counts)`` (counts combine across sequences).

    ``threshold`` is the CLEAR / Identity / distractor-removal similarity threshold (TrackEval: 0.5).
    """
    d = prepare(gt, tr, kind, centre=centre, centre_distance=centre_distance, min_visibility=min_visibility,
                n_frames=n_frames, threshold=threshold)
    counts = tracking_counts(d, threshold)
    return tracking_metrics(counts), counts
