"""Tracker diagnostics beyond the standard metrics: identity switches at the θ = 0 seam.

Image-plane trackers (and panorama-based ones) cut the circle at θ = 0 / 2π: a person walking across it jumps from
one side of the panorama to the other and often gets a new id. :func:`seam_switches` replays the CLEAR-MOT matching
of :func:`omnitrack.evaluate.tracking.clear_counts` (TrackEval's: keep the previous frame's pairing when its
similarity passes the threshold, Hungarian otherwise) and classifies every identity switch by where its ground-truth
person is: *at the seam* when, at the switch frame, the person is within ``max_angle_deg`` of θ = 0, or when the
person crossed θ = 0 since it was last matched (a track lost at the seam and re-acquired after it).
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import TWO_PI



def _seam_distance(theta) -> np.ndarray:
    """Angular distance (rad) of azimuths to θ = 0."""
    t = np.mod(np.asarray(theta, dtype=float), TWO_PI)
    return np.minimum(t, TWO_PI - t)


def seam_switches(gt, tr, centre, kind: str = "polar", max_angle_deg: float = 10.0, n_frames: int | None = None,
                  threshold: float = 0.5, min_visibility: float = 0.0) -> dict:
    """Identity switches of tracks ``tr`` against ground truth ``gt`` (both
    :class:`~omnitrack.io.external.BoxSequence`), split by the seam.

    Returns ``{"IDSW": all switches (equal to clear_counts' IDSW), "IDSW_seam": those at the seam, "events":
    [{"frame", "gt_id", "theta", "from_track", "to_track", "seam"}]}`` (ids as given in the inputs)."""
    from ..evaluate.tracking import clear_match, prepare

    if max_angle_deg < 0:
        raise ValueError(f"max_angle_deg = {max_angle_deg}; use an angle >= 0")
    d = prepare(gt, tr, kind, centre=centre, min_visibility=min_visibility, n_frames=n_frames, threshold=threshold)
    T = d.num_frames
    theta_all = gt.boxes_as("polar", centre)[:, 0] if len(gt) else np.zeros(0)
    keep_all = ~(gt.ignore | (gt.visibility < min_visibility))
    goff = np.searchsorted(gt.frame, np.arange(T + 1))
    toff = np.searchsorted(tr.frame, np.arange(T + 1))
    ug = np.unique(np.concatenate([gt.ids[goff[f]:goff[f + 1]][keep_all[goff[f]:goff[f + 1]]] for f in range(T)])) \
        if T and len(gt) else np.zeros(0, int)
    ut = np.unique(tr.ids) if len(tr) else np.zeros(0, int)
    if len(ut) != d.num_tr_ids:  # a track seen only on ignored ground truth was dropped: report contiguous indices
        ut = np.arange(d.num_tr_ids)
    G = d.num_gt_ids
    lim = math.radians(max_angle_deg)
    last_tr = np.full(G, np.nan)
    prev_tr = np.full(G, np.nan)
    last_theta = np.full(G, np.nan)   # the person's azimuth in the previous frame it was seen
    crossed = np.zeros(G, bool)       # crossed θ = 0 since its last match
    events = []
    for f in range(T):
        gi, ti, s = d.gt_ids[f], d.tr_ids[f], d.sims[f]
        sl = slice(goff[f], goff[f + 1])
        th = theta_all[sl][keep_all[sl]]
        if len(gi):
            prev = last_theta[gi]
            jump = np.abs(th - prev)
            crossed[gi] |= np.isfinite(prev) & (jump > math.pi)  # wrapped between consecutive sightings
            last_theta[gi] = th
        if len(gi) == 0 or len(ti) == 0:
            continue
        r, c = clear_match(gi, ti, s, prev_tr, threshold)
        mg, mt = gi[r], ti[c]
        prev_m = last_tr[mg]
        sw = ~np.isnan(prev_m) & (mt != prev_m)
        for k in np.nonzero(sw)[0]:
            g = int(mg[k])
            at = bool(_seam_distance(th[r[k]]) <= lim or crossed[g])
            events.append({"frame": int(f), "gt_id": int(ug[g]), "theta": float(th[r[k]]),
                           "from_track": int(ut[int(prev_m[k])]), "to_track": int(ut[int(mt[k])]), "seam": at})
        crossed[mg] = False
        last_tr[mg] = mt
        prev_tr[:] = np.nan
        prev_tr[mg] = mt
    return {"IDSW": len(events), "IDSW_seam": sum(e["seam"] for e in events), "events": events}


__all__ = ["seam_switches"]
