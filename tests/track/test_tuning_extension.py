"""Offline extension after missed frames (track.extend_gap_prob): a weak detection that would end a run of misses,
and so have the gap interpolated up to it, is not taken; consecutive weak detections still are."""

import dataclasses
import math

import numpy as np

from omnitrack.config.track import TrackConfig
from omnitrack.io.tables import DETECTION_DTYPE, TRACK_DTYPE
from omnitrack.track.offline import extend_tracks

CENTRE = (500.0, 500.0)


def _box(th, r):
    return (th % (2 * math.pi), 2 * math.asin(20.0 / r), r - 40.0, r + 40.0)


def _dets(rows):
    out = [(f, *_box(th, r), CENTRE[0] + r * math.cos(th), CENTRE[1] + r * math.sin(th), p, p)
           for f, th, r, p in rows]
    return np.array(out, dtype=DETECTION_DTYPE).reshape(-1)


def _tracks(rows):
    out = [(f, i, *_box(th, r), CENTRE[0] + r * math.cos(th), CENTRE[1] + r * math.sin(th), 0.9)
           for f, i, th, r in rows]
    return np.array(out, dtype=TRACK_DTYPE).reshape(-1)


def _person(f):
    return 1.0 + 0.02 * f, 250.0


TRACK = _tracks([(f, 1, *_person(f), ) for f in range(10, 30)])
CFG = TrackConfig(extend_forward=False, extend_min_prob=0.2)


def test_weak_detection_after_misses_is_not_interpolated_to():
    # frames 7-9 without a detection, then weak (0.25) detections of the person in frames 0-6: the first one the
    # backward extension would reach ends three missed frames
    det = _dets([(f, *_person(f), 0.25) for f in range(7)])
    assert CFG.extend_gap_prob == 0.3  # the default
    out = extend_tracks(TRACK, det, CFG, CENTRE, n_frames=30)
    assert sorted(out["frame"].tolist()) == list(range(10, 30))
    # the old rule (every detection >= extend_min_prob) takes them and fills frames 7-9 by interpolation
    old = extend_tracks(TRACK, det, dataclasses.replace(CFG, extend_gap_prob=0.2), CENTRE, n_frames=30)
    assert sorted(old["frame"].tolist()) == list(range(30))


def test_strong_detection_after_misses_and_weak_consecutive_ones_are_taken():
    # weak detections right before the track (no miss) are taken; after a 3-frame gap only a confident one is
    rows = [(f, *_person(f), 0.25) for f in range(6, 10)]        # consecutive: taken
    rows += [(2, *_person(2), 0.6)]                              # after misses 3-5, prob 0.6 >= 0.3: taken
    rows += [(1, *_person(1), 0.25)]                             # consecutive to frame 2: taken
    out = extend_tracks(TRACK, _dets(rows), CFG, CENTRE, n_frames=30)
    got = sorted(out["frame"].tolist())
    assert got == list(range(1, 30))                             # 3-5 interpolated between 2 and 6
    mid = out[(out["frame"] >= 3) & (out["frame"] <= 5)]
    want = np.array([_person(f)[0] for f in mid["frame"]])
    assert np.max(np.abs(mid["theta"] - want)) < 1e-6


def test_gap_prob_applies_to_offline_births_too():
    # an offline birth (seed) grows through its detections like an extension: weak detections beyond a gap stay out
    rows = [(f, *_person(f), 0.9 if f % 2 == 0 else 0.4) for f in range(10, 22)]   # a seed tracklet, 12 hits
    rows += [(f, *_person(f), 0.25) for f in range(0, 7)]                          # weak, beyond a 3-frame gap
    cfg = TrackConfig(seed_min_hits=10, seed_mean_prob=0.45, extend_min_prob=0.2)
    out = extend_tracks(TRACK[:0], _dets(rows), cfg, CENTRE, n_frames=30)
    assert set(out["track_id"].tolist()) == {1}
    assert sorted(out["frame"].tolist()) == list(range(10, 22))
    out2 = extend_tracks(TRACK[:0], _dets(rows), dataclasses.replace(cfg, extend_gap_prob=0.2), CENTRE, n_frames=30)
    assert sorted(out2["frame"].tolist()) == list(range(0, 22))
