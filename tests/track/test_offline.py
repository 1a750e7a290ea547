"""Offline refinement (omnitrack.track.offline): backward / forward extension through low-score detections and
fragment merging."""

import dataclasses
import math

import numpy as np
import pytest

from omnitrack.config.track import TrackConfig
from omnitrack.errors import ConfigError
from omnitrack.io.tables import DETECTION_DTYPE, TRACK_DTYPE
from omnitrack.track.offline import extend_tracks, merge_fragments, resolve_crossings
from omnitrack.track.tracker import track_sequence

CENTRE = (500.0, 500.0)


def _box(th, r):
    return (th % (2 * math.pi), 2 * math.asin(20.0 / r), r - 40.0, r + 40.0)


def _dets(rows):
    """rows: (frame, theta, r_mid, prob) → a detections table of 40 × 80 px people."""
    out = []
    for f, th, r, p in rows:
        b = _box(th, r)
        out.append((f, *b, CENTRE[0] + r * math.cos(th), CENTRE[1] + r * math.sin(th), p, p))
    return np.array(out, dtype=DETECTION_DTYPE).reshape(-1)


def _tracks(rows):
    """rows: (frame, id, theta, r_mid) → a tracks table."""
    out = []
    for f, i, th, r in rows:
        out.append((f, i, *_box(th, r), CENTRE[0] + r * math.cos(th), CENTRE[1] + r * math.sin(th), 0.9))
    return np.array(out, dtype=TRACK_DTYPE).reshape(-1)


def _walker(frames, prob, th0=1.0, om=0.02, r=250.0):
    return [(f, th0 + om * f, r, prob(f)) for f in frames]


def test_low_score_start_is_recovered_from_frame_0_by_the_backward_pass():
    # frames 0-11 only low-score detections (0.25: below min_prob, so the forward pass never sees them, and never
    # a birth); from 12 on high score: the forward track starts at 12, the backward pass takes it to frame 0
    det = _dets(_walker(range(40), lambda f: 0.25 if f < 12 else 0.9))
    cfg = TrackConfig(min_prob=0.3, birth_prob=0.5)
    tr = track_sequence(det, cfg, CENTRE, frames=range(40), rng=np.random.default_rng(0))
    assert set(tr["track_id"]) == {1}
    assert sorted(tr["frame"].tolist()) == list(range(40))
    early = tr[tr["frame"] < 12]
    want = np.array([_box(1.0 + 0.02 * f, 250.0)[0] for f in early["frame"]])
    assert np.max(np.abs(early["theta"] - want)) < 1e-9  # the low-score detections themselves
    off = track_sequence(det, dataclasses.replace(cfg, extend_tracks=False), CENTRE, frames=range(40),
                         rng=np.random.default_rng(0))
    assert off["frame"].min() == 12


def test_low_score_detections_alone_still_never_start_a_track():
    det = _dets(_walker(range(30), lambda f: 0.25))
    assert len(track_sequence(det, TrackConfig(), CENTRE, frames=range(30), rng=np.random.default_rng(0))) == 0


def test_extension_follows_the_motion_and_skips_clutter_and_claimed_detections():
    # a track from frame 10 on; before it: its person (low score) plus clutter 3 person sizes off the path, and a
    # detection on the path in frame 5 that another track already explains (claimed)
    track = _tracks([(f, 1, 1.0 + 0.02 * f, 250.0) for f in range(10, 30)] + [(5, 2, 1.0 + 0.02 * 5, 250.0)])
    rows = [(f, 1.0 + 0.02 * f, 250.0, 0.25) for f in range(10) if f != 5]
    rows += [(f, 1.0 + 0.02 * f, 250.0 + 240.0, 0.9) for f in range(10)]  # clutter, radially 3 lengths away
    # extend_gap_prob = 0.2: the weak detection after the claimed frame 5 may end that one-frame gap (the default
    # 0.3 stops there: tests/track/test_tuning_extension.py)
    cfg = TrackConfig(extend_misses=3, extend_forward=False, extend_gap_prob=0.2)
    out = extend_tracks(track, _dets(rows), cfg, CENTRE, n_frames=30)
    one = out[out["track_id"] == 1]
    assert sorted(one["frame"].tolist()) == list(range(30))  # frame 5 interpolated, not taken from track 2
    assert np.allclose(0.5 * (one["r_in"] + one["r_out"]), 250.0)  # never pulled onto the clutter
    assert (out["track_id"] == 2).sum() == 1


def test_extension_stops_after_extend_misses():
    track = _tracks([(f, 1, 1.0 + 0.02 * f, 250.0) for f in range(20, 30)])
    rows = [(f, 1.0 + 0.02 * f, 250.0, 0.4) for f in range(0, 14)]  # frames 14-19 missing: a 6-frame hole
    for m, first in ((5, 20), (7, 0)):
        out = extend_tracks(track, _dets(rows), TrackConfig(extend_misses=m, extend_forward=False), CENTRE, 30)
        assert out["frame"].min() == first


def test_fragmented_track_is_merged_and_the_gap_filled():
    a = [(f, 1, 1.0 + 0.02 * f, 250.0) for f in range(0, 20)]
    b = [(f, 7, 1.0 + 0.02 * f, 250.0) for f in range(26, 50)]
    out = merge_fragments(_tracks(a + b), TrackConfig(fill_max_gap=0), CENTRE)  # any gap filled
    assert set(out["track_id"]) == {1}
    assert sorted(out["frame"].tolist()) == list(range(50))
    mid = out[(out["frame"] >= 20) & (out["frame"] < 26)]
    assert np.allclose(mid["theta"], 1.0 + 0.02 * mid["frame"], atol=1e-9)  # interpolated on the path


def test_merge_over_a_gap_longer_than_fill_max_gap_leaves_it_empty():
    a = [(f, 1, 1.0 + 0.02 * f, 250.0) for f in range(0, 20)]
    b = [(f, 7, 1.0 + 0.02 * f, 250.0) for f in range(26, 50)]  # 6 missing frames
    out = merge_fragments(_tracks(a + b), TrackConfig(fill_max_gap=5), CENTRE)
    assert set(out["track_id"]) == {1}                          # still one person
    assert sorted(out["frame"].tolist()) == list(range(20)) + list(range(26, 50))
    out = merge_fragments(_tracks(a + b), TrackConfig(fill_max_gap=6), CENTRE)
    assert sorted(out["frame"].tolist()) == list(range(50))


@pytest.mark.parametrize("case", ["far", "against_motion", "too_late"])
def test_no_merge_across_a_real_identity_change(case):
    a = [(f, 1, 1.0 + 0.02 * f, 250.0) for f in range(0, 20)]
    if case == "far":        # someone else appears half a turn away
        b = [(f, 2, 4.0 + 0.02 * f, 250.0) for f in range(24, 50)]
    elif case == "against_motion":  # starts near where A would be but walks the other way from A's last position
        b = [(f, 2, 1.38 + 0.2 - 0.02 * (f - 24), 250.0) for f in range(24, 50)]
    else:                    # on A's path, but after more than merge_gap frames
        b = [(f, 2, 1.0 + 0.02 * f, 250.0) for f in range(60, 80)]
    out = merge_fragments(_tracks(a + b), TrackConfig(merge_gap=30), CENTRE)
    assert set(out["track_id"]) == {1, 2}
    assert len(out) == len(a) + len(b)


@pytest.mark.parametrize("v_start,slack,merged", [(0.08, 1.0, False), (0.08, 2.0, True), (0.16, 2.0, False)])
def test_merge_slack_takes_a_fragment_whose_own_start_predicts_poorly(v_start, slack, merged):
    """B starts on A's path (A's forward prediction hits it) but its first rows move faster, so B's backward
    prediction misses A's end: by 1.44 gates at 0.08 rad / frame, 3.18 gates at 0.16. ``merge_slack`` 2 takes the
    first and not the second; 1 (both predictions within the gate) takes neither."""
    a = [(f, 1, 1.0 + 0.02 * f, 250.0) for f in range(0, 20)]
    b = [(f, 2, 1.5 + v_start * (f - 25) if f < 30 else 1.5 + 5 * v_start + 0.02 * (f - 29), 250.0)
         for f in range(25, 50)]
    out = merge_fragments(_tracks(a + b), TrackConfig(merge_slack=slack), CENTRE)
    assert set(out["track_id"]) == ({1} if merged else {1, 2})


def test_offline_config_is_validated():
    for kw in ({"extend_misses": 0}, {"merge_gap": 0}, {"merge_gate": 0.0}, {"extend_min_prob": 1.5},
               {"merge_overlap": -1}, {"merge_slack": 0.5}):
        with pytest.raises(ConfigError, match=next(iter(kw))):
            TrackConfig(**kw)


def test_intermittently_scored_person_gets_an_offline_birth_and_clutter_does_not():
    # a person scored high only every third frame (0.9) and low in between (0.35): the forward birth test (birth_k
    # high scores with at most birth_misses misses) never passes; the offline seed grows a whole-sequence track.
    # Clutter that flickers with the same pattern but low mean prob (one 0.6 among 0.2s) stays out.
    person = _walker(range(40), lambda f: 0.9 if f % 3 == 0 else 0.35)
    clutter = [(f, 4.0, 300.0, 0.6 if f == 10 else 0.2) for f in range(40)]
    det = _dets(person + clutter)
    cfg = TrackConfig()
    tr = track_sequence(det, cfg, CENTRE, frames=range(40), rng=np.random.default_rng(0))
    assert set(tr["track_id"]) == {1}
    assert sorted(tr["frame"].tolist()) == list(range(40))
    assert np.all(np.abs(tr["theta"] - (1.0 + 0.02 * tr["frame"])) < 1e-9)
    off = track_sequence(det, dataclasses.replace(cfg, seed_min_hits=0), CENTRE, frames=range(40),
                         rng=np.random.default_rng(0))
    assert len(off) == 0
    few = track_sequence(det[det["frame"] < 8], cfg, CENTRE, frames=range(8), rng=np.random.default_rng(0))
    assert len(few) == 0  # 8 detections < seed_min_hits: no birth


def test_resolve_crossings_undoes_a_swap_and_keeps_a_true_crossing():
    # two people crossing in angle at nearly the same radius; the tracks swap identity at the crossing (frame 20)
    fa = lambda f: (1.0 + 0.02 * f, 250.0)          # noqa: E731
    fb = lambda f: (1.8 - 0.02 * f, 262.0)          # noqa: E731
    def tab(swap):
        rows = []
        for f in range(40):
            a, b = fa(f), fb(f)
            if swap and f >= 20:
                a, b = b, a
            rows += [(f, 1, *a), (f, 2, *b)]
        return _tracks(rows)
    cfg = TrackConfig(resolve_crossings=True, cross_close=0.6)
    fixed = resolve_crossings(tab(True), cfg, CENTRE)
    one = fixed[fixed["track_id"] == 1]
    assert np.allclose(one["theta"], [fa(f)[0] for f in one["frame"]], atol=1e-9)
    kept = resolve_crossings(tab(False), cfg, CENTRE)
    assert np.array_equal(kept, tab(False)[np.lexsort((tab(False)["track_id"], tab(False)["frame"]))])
