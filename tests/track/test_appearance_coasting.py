"""A track that misses its detection coasts on the appearance term (the SVM posterior, high on *any* person) only
where the frame's detections do not already explain it (``appearance_exclusion``): not onto a detected neighbour."""

from __future__ import annotations

import math

import numpy as np

from omnitrack.config.track import TrackConfig
from omnitrack.track.likelihood import person_size, polar_offsets
from omnitrack.track.tracker import CONFIRMED, PolarTracker

CENTRE = (400.0, 400.0)
R, DTH, LEN = 300.0, 0.3, 40.0
W = float(person_size([[0.0, DTH, R - LEN / 2, R + LEN / 2]])[0][0])  # person width, px (~90)


def _box(theta):
    return [theta % (2 * math.pi), DTH, R - LEN / 2, R + LEN / 2]


class _PersonPosterior:
    """A generic 'person' posterior: peaked (Gaussian, ``sigma`` person sizes) at every given person; records the
    frames it is asked about."""

    def __init__(self, people, sigma=0.5):
        self.people = people      # frame -> list of azimuths (all at radius R)
        self.sigma = sigma
        self.frames = []

    def __call__(self, frame, windows):
        self.frames.append(frame)
        w = np.asarray(windows, float)
        rm = 0.5 * (w[:, 2] + w[:, 3])
        p = np.zeros(len(w))
        for th in self.people(frame):
            t, d = polar_offsets(w[:, 0], rm, th, R)
            p = np.maximum(p, np.exp(-0.5 * (np.hypot(t / W, d / LEN) / self.sigma) ** 2))
        return p


def _offset(est, theta):
    t, d = polar_offsets(est["theta"], est["r"], theta, R)
    return math.hypot(t / W, d / LEN)  # person sizes


def _run_neighbour(exclusion: bool, rotate: float = 0.0, appearance: bool = True):
    """Person A stands at θa, person B 0.45 person widths beside it; both detected for 8 frames, then A's detection
    is missed for 4 frames while B's continues. The posterior sees only B (A is, say, occluded)."""
    tha = 1.0 + rotate
    thb = tha + 0.45 * W / R
    cfg = TrackConfig(seed=2, appearance_min=0.5, appearance_exclusion=exclusion)
    app = _PersonPosterior(lambda f: [thb])
    trk = PolarTracker(cfg, CENTRE, appearance=app if appearance else None, rng=np.random.default_rng(5))
    for f in range(12):
        boxes = [_box(thb)] if f >= 8 else [_box(tha), _box(thb)]
        trk.step(f, np.array(boxes), np.full(len(boxes), 0.9))
    (ta,) = [t for t in trk.tracks if t.misses == 4]
    assert ta.status == CONFIRMED and len(trk.tracks) == 2
    return ta.model.estimate(), tha, thb, app


def test_exclusion_keeps_a_coasting_track_off_a_detected_neighbour():
    est, tha, thb, app = _run_neighbour(exclusion=False)
    assert app.frames == [8, 9, 10, 11]                        # only the missing track is scored, in the gap
    # the failure mode: the generic posterior drags the coasting track onto its detected neighbour (a merge)
    assert _offset(est, thb) < _offset(est, tha)
    coast, _, _, _ = _run_neighbour(exclusion=True, appearance=False)
    assert _offset(est, thb) < 0.6 * _offset(coast, thb)
    # explained away by B's detection, the posterior leaves nothing above appearance_min: the track coasts on its
    # motion exactly as without an appearance term (same draws), and stays nearer A than B
    excl, _, _, _ = _run_neighbour(exclusion=True)
    assert all(abs(excl[k] - coast[k]) < 1e-12 for k in ("theta", "r", "spread_t", "spread_r"))
    assert _offset(excl, tha) < _offset(excl, thb)


def test_exclusion_is_rotation_equivariant():
    e0, tha, _, _ = _run_neighbour(exclusion=True)
    e1, thr, _, _ = _run_neighbour(exclusion=True, rotate=-1.0 - 0.02)  # A just below θ = 0, B across the seam
    assert abs(math.remainder(e1["theta"] - e0["theta"] - (thr - tha), 2 * math.pi)) < 1e-9
    assert abs(e1["r"] - e0["r"]) < 1e-9
