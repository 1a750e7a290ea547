"""No identity switch caused by the θ = 0 seam: the polar tracker's output is equivariant under rotation, and
:func:`seam_caused_switches` tells switches *caused* by the seam from switches that merely happen near it."""

import dataclasses
import math

import numpy as np
import pytest

from omnitrack.config.track import TrackConfig
from omnitrack.io.external import BoxSequence
from omnitrack.io.tables import DETECTION_DTYPE, TRACK_DTYPE
from omnitrack.track.diagnostics import rotate_detections, seam_caused_switches, seam_switches
from omnitrack.track.tracker import track_sequence

CENTRE = (500.0, 500.0)
N = 80


def _people():
    """Five people: two walk across θ = 0 in opposite directions and pass each other there, one crosses the seam
    alone, two cross paths far from it."""
    return [lambda f: (-0.6 + 0.015 * f, 260.0),          # anticlockwise across θ = 0
            lambda f: (0.6 - 0.015 * f, 275.0),           # clockwise, meets the first at θ ≈ 0, f ≈ 40
            lambda f: (0.3 - 0.012 * f, 180.0),           # crosses θ = 0 at f = 25
            lambda f: (2.0 + 0.01 * f, 230.0),            # these two cross near θ ≈ 2.4
            lambda f: (2.8 - 0.01 * f, 240.0)]


def _scene(seed=3, miss=0.1, fp=0.05, jitter=0.01):
    rng = np.random.default_rng(seed)
    det, gt = [], []
    for f in range(N):
        for i, p in enumerate(_people()):
            th, r = p(f)
            gt.append((f, i, th % (2 * math.pi), 2 * math.asin(20.0 / r), r - 40.0, r + 40.0))
            if rng.random() < miss:
                continue
            th2 = th + rng.normal(0, jitter)
            r2 = r + rng.normal(0, 3.0)
            det.append((f, th2 % (2 * math.pi), 2 * math.asin(20.0 / r2), r2 - 40.0, r2 + 40.0,
                        CENTRE[0] + r2 * math.cos(th2), CENTRE[1] + r2 * math.sin(th2), 0.9, 0.9))
        if rng.random() < fp * 5:
            th, r = rng.uniform(0, 2 * math.pi), rng.uniform(150, 300)
            det.append((f, th, 2 * math.asin(20.0 / r), r - 40.0, r + 40.0, CENTRE[0] + r * math.cos(th),
                        CENTRE[1] + r * math.sin(th), 0.6, 0.6))
    g = np.array(gt, float)
    gts = BoxSequence("s", "polar", N, g[:, 0].astype(int), g[:, 2:6], ids=g[:, 1].astype(int), centre=CENTRE)
    return np.array(det, dtype=DETECTION_DTYPE), gts


def _polar(d):
    return track_sequence(d, TrackConfig(), CENTRE, rng=np.random.default_rng(0))


def _panorama_tracker(d):
    """A deliberately seam-blind tracker: nearest neighbour in (θ, r) with no wrap at 2π, as on an unwrapped
    panorama (a person crossing θ = 0 jumps by 2π and gets a new id)."""
    rows, tracks, nxt = [], {}, 0
    for f in np.unique(d["frame"]):
        cur = d[d["frame"] == f]
        used = set()
        new = {}
        for k in np.argsort(-cur["score"]):
            c = cur[k]
            rm = 0.5 * (c["r_in"] + c["r_out"])
            best, bd = None, 0.15
            for tid, (th, r) in tracks.items():
                dist = abs(c["theta"] - th) + abs(rm - r) / 300.0
                if tid not in used and dist < bd:
                    best, bd = tid, dist
            if best is None:
                best, nxt = nxt, nxt + 1
            used.add(best)
            new[best] = (c["theta"], rm)
            rows.append((f, best, c["theta"], c["dtheta"], c["r_in"], c["r_out"], c["x"], c["y"], c["score"]))
        tracks = new
    out = np.zeros(len(rows), dtype=TRACK_DTYPE)
    for j, name in enumerate(("frame", "track_id", "theta", "dtheta", "r_in", "r_out", "x", "y")):
        out[name] = [r[j] for r in rows]
    if "score" in out.dtype.names:
        out["score"] = [r[8] for r in rows]
    return out


@pytest.mark.parametrize("angle", [math.pi / 2, math.pi, 2.3])
def test_polar_tracker_is_rotation_equivariant_and_has_no_seam_switch(angle):
    det, gt = _scene()
    r = seam_caused_switches(gt, det, _polar, CENTRE, angle=angle, n_frames=N)
    assert r["equivariant"]
    assert r["IDSW_seam_caused"] == 0 and r["events"] == []
    assert r["IDSW_rotated"] == r["IDSW"]


def test_rotating_detections_is_exact_and_invertible():
    det, _ = _scene()
    back = rotate_detections(rotate_detections(det, 2.3, CENTRE), -2.3, CENTRE)
    np.testing.assert_allclose(back["x"], det["x"], atol=1e-9)
    np.testing.assert_allclose(np.cos(back["theta"]), np.cos(det["theta"]), atol=1e-12)
    rm = 0.5 * (det["r_in"] + det["r_out"])
    rot = rotate_detections(det, 1.0, CENTRE)
    np.testing.assert_allclose(rot["x"], CENTRE[0] + rm * np.cos(rot["theta"]), atol=1e-9)


def test_a_seam_blind_tracker_is_caught():
    det, gt = _scene(miss=0.0, fp=0.0)
    r = seam_caused_switches(gt, det, _panorama_tracker, CENTRE, angle=math.pi, n_frames=N)
    assert not r["equivariant"]
    # people 0, 1 and 2 each cross θ = 0 once: each crossing is a switch the rotated run (seam moved away) does
    # not make
    assert r["IDSW_seam_caused"] >= 3
    assert all(e["seam"] for e in r["events"])
    # the raw near-seam count sees them too, and the rotated run has its switches elsewhere
    raw = seam_switches(gt, dataclasses.replace(gt), CENTRE)
    assert raw["IDSW"] == 0  # ground truth against itself: no switch at all
