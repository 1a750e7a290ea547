"""Offline refinement of a finished tracks table (a batch stage sees the whole sequence).

The passes run by :class:`~omnitrack.track.tracker.PolarTracker` after the forward pass (:func:`refine`, in this
order; ``--tracker kalman-xy`` runs none of them, so it stays the plain online baseline):

* :func:`extend_tracks` — every track is extended *backwards* from its first frame (the frames it spent before its
  tentative start, which the birth test ``birth_k`` throws away when the detector scored the person low there) and
  *forwards* from its last one, by running a constant-velocity motion model (image-plane velocity of the box centre,
  estimated from the track's own first / last rows) away from the track and associating, frame by frame, the
  closest unclaimed detection with prob ≥ ``extend_min_prob`` inside the association gate (normalised distance in
  person sizes, as the tracker's cost, widening by ``gate_growth`` per missed frame); right after missed frames
  (whose gap is then interpolated) only a detection with prob ≥ ``extend_gap_prob`` is taken. It stops after
  ``extend_misses`` frames in a row without one; frames between two associated detections are interpolated, frames
  after the last one are not output. A detection already explained by another track's box in that frame (polar IoU
  ≥ 0.3) is claimed and never taken, so an extension cannot duplicate a person. So low-score detections recover
  the frames before confirmation without ever starting a track themselves. With ``seed_min_hits`` > 0 every
  high-score detection that no track explains afterwards (the forward birth test needs ``birth_k`` high scores
  nearly in a row, which a person scored intermittently never passes) seeds a tracklet grown both ways the same way;
  it is kept as a new track when it takes at least ``seed_min_hits`` detections with a mean prob ≥
  ``seed_mean_prob`` (an offline birth judged on the whole tracklet, not on its first frames).
* :func:`resolve_crossings` — undoes identity swaps where two tracks
  come close, by comparing the motion consistency of keeping and of swapping the identities across the interval.
* :func:`merge_fragments` — a track that ends and a track that starts shortly after (gap ≤ ``merge_gap`` frames,
  overlap ≤ ``merge_overlap``) are one identity when both the first track's forward prediction at the second's
  start and the second's backward prediction at the first's end fall within ``merge_gate`` person sizes (plus
  ``gate_growth`` per gap frame), or when one of them does, the other falls within ``merge_slack`` times that gate
  and the two fragments move the same way (their end velocities have a positive dot product: a person who turned
  during the gap, or whose new track's first rows gave a poor velocity); pairs are merged cheapest first, each
  track joining at most one predecessor and one successor; the gap is interpolated in polar coordinates. A person
  who appears far away, or moves against the first track's motion, is kept apart.
"""

from __future__ import annotations

import numpy as np

from ..geometry import from_polar, to_polar
from ..io.tables import TRACK_DTYPE
from .likelihood import person_size, polar_offsets

_CLAIM_IOU = 0.3


def _rows_by_track(tab) -> dict[int, np.ndarray]:
    out = {}
    if not len(tab):
        return out
    order = np.lexsort((tab["frame"], tab["track_id"]))
    t = tab[order]
    ids, start = np.unique(t["track_id"], return_index=True)
    for k, i in enumerate(ids):
        end = start[k + 1] if k + 1 < len(ids) else len(t)
        out[int(i)] = t[start[k]:end].copy()
    return out


def _boxes(rows) -> np.ndarray:
    return np.stack([rows["theta"], rows["dtheta"], rows["r_in"], rows["r_out"]], axis=1).reshape(-1, 4)


def _xy(boxes, centre) -> np.ndarray:
    return from_polar(boxes[:, 0], 0.5 * (boxes[:, 2] + boxes[:, 3]), centre).reshape(-1, 2)


def _velocity(xy: np.ndarray, frames: np.ndarray, n: int) -> np.ndarray:
    """Least-squares image-plane velocity (px / frame) of the first ``n`` rows (negative n: the last)."""
    sel = slice(0, n) if n > 0 else slice(n, None)
    p, f = xy[sel], frames[sel].astype(float)
    if len(f) < 2 or f.max() == f.min():
        return np.zeros(2)
    fc = f - f.mean()
    return (fc[:, None] * (p - p.mean(axis=0))).sum(axis=0) / (fc ** 2).sum()


def _norm_dist(pred_xy, pred_box, boxes, centre, min_size) -> np.ndarray:
    """Normalised distance (person sizes) of the boxes' centres from a predicted centre, in the boxes' radial frame."""
    th, r = to_polar(np.asarray(pred_xy, float).reshape(1, 2), centre)
    th, r = float(np.ravel(th)[0]), float(np.ravel(r)[0])
    rm = 0.5 * (boxes[:, 2] + boxes[:, 3])
    t, d = polar_offsets(th, r, boxes[:, 0], rm)
    pw, pl = person_size(pred_box[None], min_size)
    dw, dl = person_size(boxes, min_size)
    return np.hypot(t / (0.5 * (pw + dw)), d / (0.5 * (pl + dl)))


def _polar_iou(a, b) -> np.ndarray:
    from ..evaluate.matching import polar_iou

    return polar_iou(np.asarray(a, float).reshape(-1, 4), np.asarray(b, float).reshape(-1, 4))


def _interp(a, b, s):
    from .tracker import _interp_box

    return _interp_box(tuple(a), tuple(b), s)


def _make_rows(track_id, frames, boxes, scores, centre) -> np.ndarray:
    out = np.zeros(len(frames), dtype=TRACK_DTYPE)
    if not len(frames):
        return out
    b = np.asarray(boxes, float).reshape(-1, 4)
    out["frame"] = np.asarray(frames, np.int64)
    out["track_id"] = int(track_id)
    out["theta"], out["dtheta"], out["r_in"], out["r_out"] = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    xy = _xy(b, centre)
    out["x"], out["y"] = xy[:, 0], xy[:, 1]
    out["score"] = np.asarray(scores, float)
    return out


def _extend_one(rows, direction, det_by_frame, claimed, cfg, centre, frame_range) -> tuple[np.ndarray, int]:
    """New rows of one track extended in ``direction`` (−1 backwards, +1 forwards; in that time order) and the
    number of detections they took."""
    boxes = _boxes(rows)
    xy = _xy(boxes, centre)
    fr = rows["frame"]
    n = cfg.extend_velocity_rows
    if direction < 0:
        f0, box, p, v = int(fr[0]), boxes[0].copy(), xy[0].copy(), _velocity(xy, fr, n)
    else:
        f0, box, p, v = int(fr[-1]), boxes[-1].copy(), xy[-1].copy(), _velocity(xy, fr, -n)
    lo, hi = frame_range
    got_f, got_b, got_s = [], [], []
    hits, psum = 0, 0.0
    misses, last_f, last_box = 0, f0, box
    f = f0 + direction
    while lo <= f < hi and misses < cfg.extend_misses:
        k = abs(f - last_f)
        pred = p + v * (f - last_f)
        cand = det_by_frame.get(f)
        hit = None
        if cand is not None:
            cb, cp = cand
            # after missed frames the hit's gap gets interpolated: a weak detection there is too little evidence
            # that the person is still on the predicted path (off-path fills were most of the extension's FP)
            ok = cp >= (cfg.extend_min_prob if k <= 1 else max(cfg.extend_min_prob, cfg.extend_gap_prob))
            taken = claimed.get(f)
            if taken is not None and len(taken) and ok.any():
                ok &= _polar_iou(cb, np.asarray(taken)).max(axis=1) < _CLAIM_IOU
            if ok.any():
                d = _norm_dist(pred, last_box, cb, centre, cfg.min_size_px)
                gate = min(cfg.gate + cfg.gate_growth * (k - 1), cfg.gate_max)
                d = np.where(ok & (d <= gate), d, np.inf)
                j = int(np.argmin(d))
                if np.isfinite(d[j]):
                    hit = j
        if hit is None:
            misses += 1
        else:
            nb = cb[hit]
            # interpolate the missed frames between the last associated box and this one
            for m in range(1, k):
                got_f.append(last_f + direction * m)
                got_b.append(_interp(last_box, nb, m / k))
                got_s.append(float(cand[1][hit]))
            got_f.append(f)
            got_b.append(tuple(nb))
            got_s.append(float(cand[1][hit]))
            nxy = _xy(nb[None], centre)[0]
            a = cfg.extend_velocity_smoothing
            v = (1 - a) * v + a * (nxy - p) / (f - last_f)
            p, last_f, last_box, misses = nxy, f, nb.copy(), 0
            hits += 1
            psum += float(cand[1][hit])
        f += direction
    return (_make_rows(int(rows["track_id"][0]), got_f, got_b, got_s, centre) if got_f else rows[:0]), hits, psum


def extend_tracks(tab, detections, cfg, centre, n_frames: int | None = None) -> np.ndarray:
    """Extend every track backwards (and forwards with ``cfg.extend_forward``) through the unclaimed detections with
    prob ≥ ``cfg.extend_min_prob`` (module doc); returns the new table sorted by frame then id."""
    det = np.asarray(detections)
    if not len(tab) and (cfg.seed_min_hits <= 0 or not len(det)):
        return tab
    det_by_frame: dict[int, tuple] = {}
    if len(det):
        order = np.argsort(det["frame"], kind="stable")
        d = det[order]
        fs, st = np.unique(d["frame"], return_index=True)
        for k, f in enumerate(fs):
            e = st[k + 1] if k + 1 < len(fs) else len(d)
            dd = d[st[k]:e]
            det_by_frame[int(f)] = (_boxes(dd), np.asarray(dd["prob"], float))
    hi = int(n_frames) if n_frames else int(max(tab["frame"].max() if len(tab) else 0,
                                                 det["frame"].max() if len(det) else 0)) + 1
    claimed: dict[int, list] = {}
    for r in tab:
        claimed.setdefault(int(r["frame"]), []).append((r["theta"], r["dtheta"], r["r_in"], r["r_out"]))
    tracks = _rows_by_track(tab)
    # longest tracks first: the best-supported identities claim contested detections
    order = sorted(tracks, key=lambda i: -len(tracks[i]))
    out = dict(tracks)
    dirs = ((-1, 1) if cfg.extend_forward else (-1,)) if cfg.extend_tracks else ()
    def claim(rows):
        for r in rows:
            claimed.setdefault(int(r["frame"]), []).append((r["theta"], r["dtheta"], r["r_in"], r["r_out"]))

    for i in order:
        for direction in dirs:
            new, _, _ = _extend_one(out[i], direction, det_by_frame, claimed, cfg, centre, (0, hi))
            if len(new):
                claim(new)
                out[i] = np.concatenate([new, out[i]]) if direction < 0 else np.concatenate([out[i], new])
    if cfg.seed_min_hits > 0 and len(det):
        # offline births: every high-score detection no track explains seeds a tracklet, grown both ways through
        # the detections like an extension; kept when it gathers seed_min_hits detections in all
        next_id = int(max(out)) + 1 if out else 1
        cands = [(float(p), f, j) for f, (b, pr) in det_by_frame.items() for j, p in enumerate(pr)
                 if p >= cfg.birth_prob]
        for p, f, j in sorted(cands, key=lambda c: (-c[0], c[1], c[2])):
            b = det_by_frame[f][0][j]
            taken = claimed.get(f)
            if taken is not None and len(taken) and _polar_iou(b[None], np.asarray(taken)).max() >= _CLAIM_IOU:
                continue
            seed = _make_rows(next_id, [f], [tuple(b)], [p], centre)
            back, hb, pb = _extend_one(seed, -1, det_by_frame, claimed, cfg, centre, (0, hi))
            fwd, hf, pf = _extend_one(seed, 1, det_by_frame, claimed, cfg, centre, (0, hi))
            n_hits = 1 + hb + hf
            if n_hits < cfg.seed_min_hits or (p + pb + pf) / n_hits < cfg.seed_mean_prob:
                continue
            rows = np.concatenate([back[::-1], seed, fwd])
            claim(rows)
            out[next_id] = rows
            next_id += 1
    if not out:
        return tab
    allr = np.concatenate(list(out.values()))
    return allr[np.lexsort((allr["track_id"], allr["frame"]))]


def merge_fragments(tab, cfg, centre, identity=None) -> np.ndarray:
    """Join track fragments of one person (module doc); the later fragment takes the earlier one's id.

    With ``identity`` (the forward pass's :class:`~omnitrack.track.identity.DetectionSignatures`), the mean
    signatures of the ``cross_rows`` rows at the end of one fragment and the start of the other must be within
    ``merge_identity_max`` (Hellinger distance), and ``merge_identity`` × that distance ranks the candidates."""
    tracks = _rows_by_track(tab)
    if len(tracks) < 2:
        return tab
    info = {}
    n = cfg.extend_velocity_rows
    use_id = identity is not None and cfg.merge_identity > 0
    if use_id:
        from .identity import hellinger, mean_signature
    for i, rows in tracks.items():
        b = _boxes(rows)
        xy = _xy(b, centre)
        info[i] = dict(f0=int(rows["frame"][0]), f1=int(rows["frame"][-1]), b0=b[0], b1=b[-1], p0=xy[0], p1=xy[-1],
                       v0=_velocity(xy, rows["frame"], n), v1=_velocity(xy, rows["frame"], -n))
        if use_id:
            info[i]["s0"] = mean_signature(identity.rows(rows[:cfg.cross_rows]))
            info[i]["s1"] = mean_signature(identity.rows(rows[-cfg.cross_rows:]))
    pairs = []
    for a, ia in info.items():
        for b, ib in info.items():
            if a == b:
                continue
            gap = ib["f0"] - ia["f1"]
            if gap < 1 - cfg.merge_overlap or gap > cfg.merge_gap:
                continue
            if ib["f1"] <= ia["f1"] or ib["f0"] <= ia["f0"]:
                continue  # b must start and end after a
            g = max(gap, 1)
            gate = min(cfg.merge_gate + cfg.gate_growth * (g - 1), cfg.gate_max)
            fwd = _norm_dist(ia["p1"] + ia["v1"] * gap, ia["b1"], ib["b0"][None], centre, cfg.min_size_px)[0]
            bwd = _norm_dist(ib["p0"] - ib["v0"] * gap, ib["b0"], ia["b1"][None], centre, cfg.min_size_px)[0]
            near, far = min(fwd, bwd), max(fwd, bwd)
            if far <= gate or (near <= gate and far <= cfg.merge_slack * gate and float(ia["v1"] @ ib["v0"]) > 0):
                cost = far + 0.01 * g
                if use_id and ia["s1"].any() and ib["s0"].any():
                    d = float(hellinger(ia["s1"][None], ib["s0"][None])[0, 0])
                    if d > cfg.merge_identity_max:
                        continue  # someone else
                    cost += cfg.merge_identity * d
                pairs.append((cost, a, b))
    pairs.sort()
    succ, pred = {}, {}
    for _, a, b in pairs:
        if a in succ or b in pred:
            continue
        # no cycles; a chain's total span must not overlap itself in time (checked pairwise above)
        succ[a], pred[b] = b, a
    if not succ:
        return tab
    parts = []
    for i, rows in tracks.items():
        if i in pred:
            continue
        chain = [i]
        while chain[-1] in succ:
            chain.append(succ[chain[-1]])
        cur = tracks[chain[0]].copy()
        for nxt in chain[1:]:
            r = tracks[nxt].copy()
            r = r[r["frame"] > cur["frame"][-1]]  # an overlap keeps the earlier fragment's rows
            if not len(r):
                continue
            r["track_id"] = i
            gap = int(r["frame"][0] - cur["frame"][-1])
            if gap > 1 and (cfg.fill_max_gap <= 0 or gap - 1 <= cfg.fill_max_gap):
                a, b = _boxes(cur[-1:])[0], _boxes(r[:1])[0]
                fill = [_interp(a, b, m / gap) for m in range(1, gap)]
                sc = 0.5 * (float(cur["score"][-1]) + float(r["score"][0]))
                cur = np.concatenate([cur, _make_rows(i, [int(cur["frame"][-1]) + m for m in range(1, gap)], fill,
                                                      [sc] * (gap - 1), centre)])
            cur = np.concatenate([cur, r])
        parts.append(cur)
    allr = np.concatenate(parts)
    return allr[np.lexsort((allr["track_id"], allr["frame"]))]


def _fit_end(xy, frames, sel):
    """Least-squares line through the rows ``sel``: its position at the last row of ``sel`` and its velocity
    (px per frame, forward in time whatever the order of ``sel``)."""
    f = frames[sel].astype(float)
    p = xy[sel]
    if len(f) < 2:
        return p[-1], np.zeros(2)
    fc = f - f.mean()
    v = (fc[:, None] * (p - p.mean(axis=0))).sum(axis=0) / (fc ** 2).sum()
    return p.mean(axis=0) + v * (f[-1] - f.mean()), v


def resolve_crossings(tab, cfg, centre, identity=None) -> np.ndarray:
    """Undo identity swaps where two tracks come close (people crossing or passing each other).

    For every pair of tracks, each maximal run of common frames in which their boxes are closer than
    ``cross_close`` person sizes is an ambiguous interval [s, e]. The ``cross_rows`` rows of each track before s
    and after e give an end position and velocity on each side; the motion-consistency cost of keeping the
    identities (i before → i after, j → j) is compared with that of swapping them (i before → j after): the cost of
    a link is the normalised distance between the before side extrapolated to the first frame after e and the after
    side, plus the same backwards. When swapping is cheaper by ``cross_margin``, the rows of both tracks from the
    frame of closest approach on are exchanged.

    With ``identity`` (the :class:`~omnitrack.track.identity.DetectionSignatures` of the forward pass), the mean
    signatures of the same rows are compared too, and ``cross_identity`` × the sum of each side's Hellinger
    distances joins its motion cost: people who meet and turn back look like a crossing to the motion test alone,
    which would undo the forward pass's signature-informed choice. Close intervals longer than ``cross_max_len``
    (too long to extrapolate), up to ``cross_identity_max_len``, are then decided by the signatures alone (margin
    ``cross_identity_margin``)."""
    use_id = identity is not None and cfg.cross_identity > 0
    max_len = max(cfg.cross_max_len, cfg.cross_identity_max_len) if use_id else cfg.cross_max_len
    tracks = _rows_by_track(tab)
    if len(tracks) < 2:
        return tab
    k_rows = cfg.cross_rows
    ids = sorted(tracks)
    changed = True
    rounds = 0
    while changed and rounds < 3:
        changed, rounds = False, rounds + 1
        for ai, a in enumerate(ids):
            for b in ids[ai + 1:]:
                ra, rb = tracks[a], tracks[b]
                common, ia, ib = np.intersect1d(ra["frame"], rb["frame"], return_indices=True)
                if len(common) < 2 * k_rows + 1:
                    continue
                ba, bb = _boxes(ra[ia]), _boxes(rb[ib])
                xa, xb = _xy(ba, centre), _xy(bb, centre)
                wa, la = person_size(ba, cfg.min_size_px)
                wb, lb = person_size(bb, cfg.min_size_px)
                size = 0.5 * (np.hypot(wa, la) + np.hypot(wb, lb)) / np.sqrt(2.0)
                close = np.linalg.norm(xa - xb, axis=1) / size < cfg.cross_close
                if not close.any():
                    continue
                # runs of close frames (consecutive in the common-frame list)
                idx = np.flatnonzero(close)
                runs, st = [], idx[0]
                for u, w in zip(idx[:-1], idx[1:]):
                    if w != u + 1:
                        runs.append((st, u))
                        st = w
                runs.append((st, idx[-1]))
                for s, e in runs:
                    span = common[e] - common[s] + 1
                    if s < k_rows or e + k_rows >= len(common) or span > max_len:
                        continue
                    pre, post = np.arange(s - k_rows, s), np.arange(e + 1, e + 1 + k_rows)
                    app = _link_signatures(identity, ra[ia], rb[ib], pre, post) if use_id else None
                    if span > cfg.cross_max_len:  # too long for the motion test: the signatures alone
                        if app is None or not app[1] + cfg.cross_identity_margin < app[0]:
                            continue
                        keep, swap, margin = 1.0, 0.0, 0.0
                    else:
                        keep = swap = None
                        margin = cfg.cross_margin
                    fa, fb = common.astype(float), common.astype(float)
                    pa0, va0 = _fit_end(xa, fa, pre)
                    pb0, vb0 = _fit_end(xb, fb, pre)
                    pa1, va1 = _fit_end(xa[::-1], fa[::-1], (len(common) - 1 - post)[::-1])
                    pb1, vb1 = _fit_end(xb[::-1], fb[::-1], (len(common) - 1 - post)[::-1])
                    dt = float(common[e + 1] - common[s - 1])
                    sz = float(np.mean(size[pre]))

                    def link(p0, v0, p1, v1):
                        return (np.linalg.norm(p0 + v0 * dt - p1) + np.linalg.norm(p1 - v1 * dt - p0)) / sz

                    if keep is None:
                        keep = link(pa0, va0, pa1, va1) + link(pb0, vb0, pb1, vb1)
                        swap = link(pa0, va0, pb1, vb1) + link(pb0, vb0, pa1, va1)
                        if app is not None:
                            keep += cfg.cross_identity * app[0]
                            swap += cfg.cross_identity * app[1]
                    if swap + margin < keep:
                        m = int(common[s + int(np.argmin(np.linalg.norm(xa - xb, axis=1)[s:e + 1]))])
                        la_, lb_ = ra[ra["frame"] >= m].copy(), rb[rb["frame"] >= m].copy()
                        la_["track_id"], lb_["track_id"] = b, a
                        tracks[a] = np.concatenate([ra[ra["frame"] < m], lb_])
                        tracks[b] = np.concatenate([rb[rb["frame"] < m], la_])
                        changed = True
                        break  # the pair's frames changed: look at it again next round
    allr = np.concatenate(list(tracks.values()))
    return allr[np.lexsort((allr["track_id"], allr["frame"]))]


def _link_signatures(identity, rows_a, rows_b, pre, post):
    """(keep, swap) sums of Hellinger distances between the mean signatures of two tracks' rows before (``pre``)
    and after (``post``) a close interval: a before → a after plus b → b, and a → b plus b → a; None when a side has
    no signature."""
    from .identity import hellinger, mean_signature

    s = [mean_signature(identity.rows(r[idx])) for r, idx in ((rows_a, pre), (rows_a, post), (rows_b, pre),
                                                               (rows_b, post))]
    if any(not v.any() for v in s):
        return None
    d = hellinger(np.stack(s[::2]), np.stack(s[1::2]))  # rows: a, b before; columns: a, b after
    return float(d[0, 0] + d[1, 1]), float(d[0, 1] + d[1, 0])


def refine(tab, detections, cfg, centre, n_frames: int | None = None, identity=None) -> np.ndarray:
    """The offline passes enabled in ``cfg``: extension and offline births, crossing resolution, fragment
    merging."""
    if cfg.extend_tracks or cfg.seed_min_hits > 0:
        tab = extend_tracks(tab, detections, cfg, centre, n_frames)
    if cfg.resolve_crossings:  # after the extension, which gives tracks born at a crossing rows before it
        tab = resolve_crossings(tab, cfg, centre, identity)
    if cfg.merge_fragments:
        tab = merge_fragments(tab, cfg, centre, identity)
    return tab


def drop_weak_tracks(tab, min_mean: float) -> np.ndarray:
    """``tab`` without the tracks whose mean ``score`` over their rows is below ``min_mean`` (0 or less: all kept).
    A track's score is the running posterior of its detections, so below 0.5 its own evidence says it is more
    likely not a person: a stationary clutter object found frame after frame at a middling posterior."""
    tab = np.asarray(tab)
    if min_mean <= 0 or not len(tab):
        return tab
    ids, inv = np.unique(tab["track_id"], return_inverse=True)
    mean = np.bincount(inv, weights=tab["score"]) / np.bincount(inv)
    return tab[mean[inv] >= min_mean]


__all__ = ["drop_weak_tracks", "extend_tracks", "merge_fragments", "refine", "resolve_crossings"]
