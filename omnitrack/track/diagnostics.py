"""Tracker diagnostics beyond the standard metrics: identity switches at the θ = 0 seam.

Image-plane trackers (and panorama-based ones) cut the circle at θ = 0 / 2π: a person walking across it jumps from
one side of the panorama to the other and often gets a new id. :func:`seam_switches` replays the CLEAR-MOT matching
of :func:`omnitrack.evaluate.tracking.clear_counts` (TrackEval's: keep the previous frame's pairing when its
similarity passes the threshold, Hungarian otherwise) and classifies every identity switch by where its ground-truth
person is: *at the seam* when, at the switch frame, the person is within ``max_angle_deg`` of θ = 0, or when the
person crossed θ = 0 since it was last matched (a track lost at the seam and re-acquired after it).

A switch *at* the seam is not necessarily *caused* by it: two people crossing paths near θ = 0 swap ids for the
same reason they would anywhere. :func:`seam_caused_switches` separates the two by moving the seam: it tracks the
same detections rotated by an angle (so the physical θ = 0 region no longer lies on the tracker's cut), rotates the
ground truth alike, and counts the seam switches of the original run that the rotated run does not make (same frame,
same person). A tracker whose output is equivariant under rotation (the polar particle filter's is, to rounding)
has none by construction; the function also reports whether the two runs' tracks agree up to the rotation.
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


def rotate_detections(det: np.ndarray, angle: float, centre) -> np.ndarray:
    """A detections / tracks table (DESIGN §4 columns ``theta, r_in, r_out, x, y``) rotated by ``angle`` about
    ``centre``: θ + angle (wrapped), the box centre x, y moved with it."""
    out = det.copy()
    out["theta"] = np.mod(det["theta"] + angle, TWO_PI)
    cx, cy = float(centre[0]), float(centre[1])
    c, s_ = math.cos(angle), math.sin(angle)
    dx, dy = det["x"] - cx, det["y"] - cy
    out["x"] = cx + c * dx - s_ * dy
    out["y"] = cy + s_ * dx + c * dy
    return out


def rotate_boxes(seq, angle: float, centre):
    """A :class:`~omnitrack.io.external.BoxSequence` rotated by ``angle`` about ``centre`` (polar boxes)."""
    from dataclasses import replace

    b = seq.boxes_as("polar", centre).copy() if len(seq) else np.zeros((0, 4))
    b[:, 0] = np.mod(b[:, 0] + angle, TWO_PI)
    return replace(seq, kind="polar", boxes=b, centre=tuple(centre))


def seam_caused_switches(gt, detections: np.ndarray, track, centre, angle: float = math.pi,
                         max_angle_deg: float = 10.0, n_frames: int | None = None, min_visibility: float = 0.0,
                         threshold: float = 0.5) -> dict:
    """Identity switches caused by the seam (see the module docstring). ``track(detections) → tracks table`` runs
    the tracker under test (detections only: the input is rotated exactly); ``gt`` a BoxSequence of the same
    sequence. Returns ``{"IDSW", "IDSW_seam", "IDSW_seam_caused", "IDSW_rotated", "equivariant", "events"}`` where
    ``events`` are the seam-caused switches and ``equivariant`` says the rotated run's tracks are the original
    ones rotated (same rows, same ids, azimuths within 1e-6 rad)."""
    from ..io.external import from_tracks_table

    n = n_frames if n_frames is not None else gt.n_frames
    tr0 = track(detections)
    tr1 = track(rotate_detections(detections, angle, centre))
    s0 = seam_switches(gt, from_tracks_table("a", tr0, n, centre), centre, max_angle_deg=max_angle_deg,
                       n_frames=n, threshold=threshold, min_visibility=min_visibility)
    s1 = seam_switches(rotate_boxes(gt, angle, centre), from_tracks_table("b", tr1, n, centre), centre,
                       max_angle_deg=max_angle_deg, n_frames=n, threshold=threshold, min_visibility=min_visibility)
    rotated = {(e["frame"], e["gt_id"]) for e in s1["events"]}
    caused = [e for e in s0["events"] if e["seam"] and (e["frame"], e["gt_id"]) not in rotated]
    eq = len(tr0) == len(tr1) and bool(np.array_equal(tr0["track_id"], tr1["track_id"])) and (
        len(tr0) == 0 or float(np.max(np.abs(np.mod(tr1["theta"] - tr0["theta"] - angle + math.pi, TWO_PI)
                                              - math.pi))) < 1e-6)
    return {"IDSW": s0["IDSW"], "IDSW_seam": s0["IDSW_seam"], "IDSW_seam_caused": len(caused),
            "IDSW_rotated": s1["IDSW"], "equivariant": eq, "events": caused}


__all__ = ["seam_switches", "seam_caused_switches", "rotate_detections", "rotate_boxes"]
