"""Two-stage (ByteTrack-style) association, the plane-mean estimate through the centre, and the appearance gate."""

import dataclasses
import math

import numpy as np
import pytest

from omnitrack.config.track import TrackConfig
from omnitrack.errors import ConfigError
from omnitrack.io.tables import DETECTION_DTYPE
from omnitrack.track.motion import PHI, U, ImageRadius
from omnitrack.track.particle_filter import ParticleFilter
from omnitrack.track.tracker import track_sequence

CENTRE = (500.0, 500.0)


def _dets(rows):
    """rows: (frame, theta, r_mid, prob) → a detections table of 40 × 80 px people."""
    out = []
    for f, th, r, p in rows:
        out.append((f, th % (2 * math.pi), 2 * math.asin(20.0 / r), r - 40.0, r + 40.0,
                    CENTRE[0] + r * math.cos(th), CENTRE[1] + r * math.sin(th), p, p))
    return np.array(out, dtype=DETECTION_DTYPE)


def _walker(frames, prob_of_frame, th0=1.0, om=0.01, r=250.0):
    return [(f, th0 + om * f, r, prob_of_frame(f)) for f in frames]


@pytest.mark.parametrize("tracker", ["polar-pf", "kalman-xy"])
def test_low_score_detections_continue_a_confirmed_track(tracker):
    # frames 0-9 high score, 10-29 low score (0.35), 30-39 high: one track throughout; without the second stage
    # (min_prob = birth_prob) the low frames are dropped and, after death_m + reid, a new id starts
    det = _dets(_walker(range(40), lambda f: 0.9 if f < 10 or f >= 30 else 0.35))
    cfg = TrackConfig(tracker=tracker, min_prob=0.3, birth_prob=0.5, reid_window=5)
    tr = track_sequence(det, cfg, CENTRE, frames=range(40), rng=np.random.default_rng(0))
    assert set(np.unique(tr["track_id"])) == {1}
    assert sorted(tr["frame"]) == list(range(40))
    # single stage, and no offline extension / merging (which would recover the frames: tests/track/test_offline.py)
    off = dataclasses.replace(cfg, min_prob=0.5, extend_tracks=False, merge_fragments=False)
    tr2 = track_sequence(det, off, CENTRE, frames=range(40), rng=np.random.default_rng(0))
    assert not set(range(10, 30)) <= set(tr2["frame"].tolist())  # single-stage: the low-score frames are lost
    assert len(np.unique(tr2["track_id"])) == 2


@pytest.mark.parametrize("tracker", ["polar-pf", "kalman-xy"])
def test_low_score_detections_never_start_a_track(tracker):
    det = _dets(_walker(range(30), lambda f: 0.45))
    cfg = TrackConfig(tracker=tracker, min_prob=0.3, birth_prob=0.5)
    tr = track_sequence(det, cfg, CENTRE, frames=range(30), rng=np.random.default_rng(0))
    assert len(tr) == 0
    tr = track_sequence(det, dataclasses.replace(cfg, birth_prob=0.4), CENTRE, frames=range(30),
                        rng=np.random.default_rng(0))
    assert set(np.unique(tr["track_id"])) == {1} and len(tr) == 30


def test_birth_prob_validated():
    with pytest.raises(ConfigError, match="birth_prob"):
        TrackConfig(birth_prob=1.5)


def test_estimate_is_the_plane_mean_through_the_centre():
    # a cloud straddling the centre: half the particles at (phi, 10 px), half at (phi + pi, 6 px) → the plane mean
    # is 2 px along phi (a circular mean of phi would be undefined and the mean radius 8 px)
    cfg = TrackConfig(n_particles=200, n_min=100)
    pf = ParticleFilter(0.5, 50.0, 30.0, 60.0, cfg, np.random.default_rng(0), ImageRadius())
    n = pf.n
    pf.state[PHI, : n // 2], pf.state[U, : n // 2] = 0.5, 10.0
    pf.state[PHI, n // 2:], pf.state[U, n // 2:] = 0.5 + math.pi, 6.0
    e = pf.estimate()
    assert e["r"] == pytest.approx(2.0, abs=1e-9)
    assert e["theta"] == pytest.approx(0.5, abs=1e-9)
    # across the seam the plane mean equals the naive Cartesian mean
    rng = np.random.default_rng(1)
    pf.state[PHI] = np.mod(rng.normal(0.0, 0.05, n), 2 * math.pi)
    pf.state[U] = rng.normal(200.0, 5.0, n)
    pf.weights = rng.random(n)
    pf.weights /= pf.weights.sum()
    e = pf.estimate()
    x = np.dot(pf.weights, pf.state[U] * np.cos(pf.state[PHI]))
    y = np.dot(pf.weights, pf.state[U] * np.sin(pf.state[PHI]))
    assert e["r"] == pytest.approx(math.hypot(x, y), rel=1e-12)
    assert e["theta"] == pytest.approx(math.atan2(y, x) % (2 * math.pi), abs=1e-12)
    assert e["theta"] < 0.2 or e["theta"] > 2 * math.pi - 0.2


def test_walk_under_the_camera_keeps_one_id():
    # a person walks straight through the centre (theta jumps by pi there): detections are missing for the 5 frames
    # closest to the centre; the polar PF coasts through (reflection at u < 0) and keeps the id
    rows = []
    for f in range(60):
        x = -240.0 + 8.0 * f  # px from the centre along a line 3 px off it
        r = math.hypot(x, 3.0)
        if r < 40.0:
            continue
        rows.append((f, math.atan2(3.0, x), r, 0.9))
    det = _dets(rows)
    cfg = TrackConfig()
    tr = track_sequence(det, cfg, CENTRE, frames=range(60), rng=np.random.default_rng(0))
    assert set(np.unique(tr["track_id"])) == {1}


class _Constant:
    """An appearance term that sees a person (P >= 0.9) everywhere, more so at some azimuths."""

    def __call__(self, frame, windows):
        return 0.95 + 0.04 * np.sin(40.0 * np.asarray(windows)[:, 0])


def test_appearance_seen_one_leaves_matched_updates_to_the_detections():
    det = _dets(_walker(range(20), lambda f: 0.9))
    cfg = TrackConfig(appearance_seen=1.0)
    a = track_sequence(det, cfg, CENTRE, frames=range(20), rng=np.random.default_rng(0), appearance=_Constant())
    b = track_sequence(det, cfg, CENTRE, frames=range(20), rng=np.random.default_rng(0))
    np.testing.assert_array_equal(a, b)  # P is never multiplied in while every frame has a detection
    c = track_sequence(det, dataclasses.replace(cfg, appearance_seen=0.5), CENTRE, frames=range(20),
                       rng=np.random.default_rng(0), appearance=_Constant())
    assert not np.array_equal(a["theta"], c["theta"])  # ... but it is below 1


@pytest.mark.parametrize("tracker", ["polar-pf", "kalman-xy"])
def test_tracks_whose_own_posterior_says_not_a_person_are_dropped(tracker):
    """A walker at 0.9 and a static clutter object whose detections alternate 0.55 / 0.35 (enough to be born and
    kept, mean running posterior below 0.5): min_track_prob 0.5 outputs the walker only; 0 outputs both."""
    walker = _walker(range(40), lambda f: 0.9)
    clutter = [(f, 4.0, 300.0, 0.55 if f % 2 == 0 else 0.35) for f in range(40)]
    det = _dets(walker + clutter)
    det = det[np.argsort(det["frame"], kind="stable")]
    base = TrackConfig(tracker=tracker, min_prob=0.3, birth_prob=0.5, birth_misses=2)
    both = track_sequence(det, dataclasses.replace(base, min_track_prob=0.0), CENTRE, frames=range(40),
                          rng=np.random.default_rng(0))
    assert len(np.unique(both["track_id"])) == 2
    means = {t: both["score"][both["track_id"] == t].mean() for t in np.unique(both["track_id"])}
    assert min(means.values()) < 0.5 < max(means.values())
    one = track_sequence(det, base, CENTRE, frames=range(40), rng=np.random.default_rng(0))
    keep = max(means, key=means.get)
    np.testing.assert_array_equal(one, both[both["track_id"] == keep])
    with pytest.raises(ConfigError, match="min_track_prob"):
        TrackConfig(min_track_prob=1.0)


def test_drop_weak_tracks_by_mean_score():
    from omnitrack.io.tables import TRACK_DTYPE
    from omnitrack.track.offline import drop_weak_tracks

    tab = np.zeros(6, dtype=TRACK_DTYPE)
    tab["track_id"] = [1, 1, 2, 2, 2, 3]
    tab["score"] = [0.2, 0.7, 0.6, 0.5, 0.4, 0.5]  # means 0.45, 0.5, 0.5
    assert drop_weak_tracks(tab, 0.5)["track_id"].tolist() == [2, 2, 2, 3]
    assert len(drop_weak_tracks(tab, 0.0)) == 6 and len(drop_weak_tracks(tab[:0], 0.5)) == 0
