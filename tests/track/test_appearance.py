"""The appearance observation (SVM Platt posterior at particle windows, from the polar integral histogram) and the
θ = 0 seam identity-switch counter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.config.track import TrackConfig
from omnitrack.detect.svm import LinearModel
from omnitrack.features.descriptors import DescriptorSpec, RamExtractor
from omnitrack.features.lattice import PolarLattice
from omnitrack.track.appearance import SequentialFrames, SvmAppearance

SIZE = 96
C = ((SIZE - 1) / 2, (SIZE - 1) / 2)
R_IN, R_OUT, DTH = 14.0, 40.0, 0.45  # the person's polar box


def person_frame(theta, seed=0, noise=4.0):
    """A gray frame with one radial 'person' (a bright bar with a darker head blob) at azimuth ``theta``."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:SIZE, 0:SIZE].astype(float)
    dx, dy = xx - C[0], yy - C[1]
    r = np.hypot(dx, dy)
    t = dx * -math.sin(theta) + dy * math.cos(theta)  # tangential offset from the person's axis
    along = dx * math.cos(theta) + dy * math.sin(theta)  # radial position along it
    body = np.exp(-0.5 * (t / 3.0) ** 2) * (along > R_IN + 4) * (along < R_OUT - 4)
    head = np.exp(-0.5 * ((t / 4.0) ** 2 + ((along - (R_IN + 3)) / 3.0) ** 2))
    img = 60.0 + 120.0 * body + 90.0 * head + 0.05 * r + noise * rng.standard_normal((SIZE, SIZE))
    return np.clip(img, 0, 255).astype(np.float32)


def extractor():
    lat = PolarLattice.build(C, (SIZE, SIZE), np.linspace(4.0, 46.0, 22), 64)
    spec = DescriptorSpec.make("ram-hog", cells_radial=6, cells_angular=3, ring_px=2, angle_px=4,
                               context_radial=0.1, context_angular=0.2)
    return RamExtractor(spec, cam=None, lattice=lat)


def box(theta):
    return [theta % (2 * math.pi), DTH, R_IN, R_OUT]


@pytest.fixture(scope="module")
def hand_model():
    """A linear model made by hand from ONE training frame (person at θ = 1): w = mean on-person descriptor minus
    mean off-person descriptor, threshold halfway, Platt slope −8 — then used on other frames and angles."""
    ex = extractor()
    S = ex.integral(person_frame(1.0, seed=11))
    on = ex.describe(S, np.array([box(1.0), box(1.02), box(0.98)]))
    off = ex.describe(S, np.array([box(1.0 + d) for d in (0.8, 1.6, 2.4, 3.2, 4.0, 4.8, -0.8)]))
    w = on.mean(0) - off.mean(0)
    w /= np.linalg.norm(w)
    b = -0.5 * float(on.mean(0) @ w + off.mean(0) @ w)
    return LinearModel(w.astype(np.float32), b, -8.0 / float(on.mean(0) @ w + b), 0.0)


@pytest.mark.parametrize("theta", [2.2, 4.0, 0.03, 2 * math.pi - 0.05])  # incl. windows straddling θ = 0
def test_window_on_the_person_scores_higher_than_off_it(hand_model, theta):
    frame = person_frame(theta, seed=3)
    app = SvmAppearance(extractor(), hand_model, [frame])
    on = app(0, np.array([box(theta)]))
    off = app(0, np.array([box(theta + d) for d in (0.5, -0.5, 1.5, math.pi)]))
    assert on[0] > 0.5 > off.max()
    assert np.all((0 <= off) & (on <= 1))
    # the posterior is the model's Platt probability of the SVM decision on the extractor's descriptor
    ex = extractor()
    f = ex.describe(ex.integral(frame), np.array([box(theta)])) @ hand_model.w + hand_model.b
    np.testing.assert_allclose(on, hand_model.prob(f), rtol=1e-6)


def test_particles_the_camera_cannot_image_score_zero_without_a_nan_cast(hand_model):
    import warnings

    theta = 2.2
    frame = person_frame(theta, seed=3)
    app = SvmAppearance(extractor(), hand_model, [frame])
    good = np.array([box(theta), box(theta + 1.5)])
    bad = np.array([[theta, 0.3, np.nan, np.nan], [np.nan, 0.3, 20.0, 40.0], [theta, np.nan, 20.0, 40.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # NaN → int64 is undefined; it must never be attempted
        p = app(0, np.concatenate([good[:1], bad, good[1:]]))
    np.testing.assert_array_equal(p[1:4], 0.0)
    np.testing.assert_allclose(p[[0, 4]], app(0, good), rtol=1e-12)


def test_batch_matches_single_calls_and_histogram_once_per_frame(hand_model):
    frames = [person_frame(1.0 + 0.05 * k, seed=k) for k in range(3)]
    app = SvmAppearance(extractor(), hand_model, frames)
    rng = np.random.default_rng(0)
    groups = [np.array([box(t) for t in rng.uniform(0, 2 * math.pi, n)]) for n in (5, 1, 7)]
    got = app.batch(1, groups)
    assert [len(g) for g in got] == [5, 1, 7] and app.n_frames == 1
    ex = extractor()
    S = ex.integral(frames[1]).copy()
    for g, p in zip(groups, got):  # naive reference: every window described on its own
        naive = [hand_model.prob(ex.describe(S, w[None]) @ hand_model.w + hand_model.b)[0] for w in g]
        np.testing.assert_allclose(p, naive, rtol=1e-5)
    # near-duplicate particle windows (same lattice window) are described once, and scored alike
    dup = np.array([box(1.0), box(1.0 + 1e-4), box(2.0), box(1.0)])
    before = app.n_described
    p = app(1, dup)
    assert p[0] == p[1] == p[3] != p[2] and app.n_described == before + 2
    app(1, groups[0])
    assert app.n_frames == 1  # the same frame: no second histogram
    app(2, groups[0])
    assert app.n_frames == 2
    assert app(3, groups[0]) is None and app.batch(7, groups) is None  # no such frame → no observation


def test_sequential_frames_read_forward_and_skip_gaps():
    from omnitrack.errors import InputDataError

    imgs = [(0, np.zeros((4, 4), np.uint8)), (2, np.full((4, 4), 2, np.uint8)), (3, np.full((4, 4), 3, np.uint8))]
    rd = SequentialFrames(iter(imgs), name="clip")
    assert rd(0).dtype == np.float32 and rd(1) is None and rd(2)[0, 0] == 2 and rd(2)[0, 0] == 2
    with pytest.raises(InputDataError, match="clip: frame 0 asked after frame 2"):
        rd(0)
    assert rd(3)[0, 0] == 3 and rd(9) is None


class _FakeAppearance:
    """A posterior peaked at a known trajectory; records its calls."""

    def __init__(self, truth):
        self.truth = truth
        self.calls = []

    def batch(self, frame, windows_list):
        self.calls.append((frame, [len(w) for w in windows_list]))
        th, r = self.truth(frame)
        out = []
        for w in windows_list:
            rm = 0.5 * (w[:, 2] + w[:, 3])
            d = np.hypot(rm * np.sin(w[:, 0] - th) / 8.0, (rm * np.cos(w[:, 0] - th) - r) / 20.0)
            out.append(0.02 + 0.96 * np.exp(-0.5 * (d / 0.3) ** 2))
        return out


def _dets(people, frames, gap=()):
    from omnitrack.io.tables import DETECTION_DTYPE

    rows = []
    for f in frames:
        for p in people:
            if f in gap:
                continue
            th, r = p(f)
            rows.append((f, th % (2 * math.pi), 0.3, r - 20, r + 20, 0, 0, 1.0, 0.9))
    return np.array(rows, dtype=DETECTION_DTYPE)


def test_tracker_scores_all_tracks_in_one_call_and_follows_appearance_through_a_gap():
    from omnitrack.track.tracker import PolarTracker

    # person A walks, then turns back during a 10-frame detection gap (the motion model cannot know); person B stands
    a = (lambda f: (0.6 + 0.03 * f if f < 20 else 0.6 + 0.03 * 20 - 0.03 * (f - 20), 300.0))
    b = (lambda f: (3.5, 250.0))
    gap = set(range(20, 30))
    det = _dets([a, b], range(30), gap=gap)
    # appearance_seen < 1: every track is scored up front each frame, in one batch call
    cfg = TrackConfig(seed=1, appearance_seen=0.01)
    errs = {}
    for use in (False, True):
        app = _FakeAppearance(a) if use else None
        trk = PolarTracker(cfg, (400.0, 400.0), appearance=app, rng=np.random.default_rng(3))
        for f in range(30):
            lo, hi = np.searchsorted(det["frame"], [f, f + 1])
            trk.step(f, np.stack([det["theta"], det["dtheta"], det["r_in"], det["r_out"]], 1)[lo:hi],
                     det["prob"][lo:hi])
        ta = min(trk.tracks, key=lambda t: abs(math.remainder(t.model.estimate()["theta"] - a(29)[0], 2 * math.pi)))
        errs[use] = abs(math.remainder(ta.model.estimate()["theta"] - a(29)[0], 2 * math.pi)) * 300.0  # px
        if use:
            assert len(app.calls) == 29  # every frame after the first (no track before frame 0's births)
            assert all(len(n) == 2 and min(n) >= cfg.n_min for _, n in app.calls)  # both tracks, one call
    assert errs[True] < 5.0 < errs[False]


def test_default_appearance_scores_only_missed_tracks_and_bridges_the_gap():
    from omnitrack.track.tracker import PolarTracker

    # as above, with the default appearance_seen = 1: no up-front batch; only the track that misses is scored, lazily
    a = (lambda f: (0.6 + 0.03 * f if f < 20 else 0.6 + 0.03 * 20 - 0.03 * (f - 20), 300.0))
    b = (lambda f: (3.5, 250.0))
    det = _dets([a, b], range(30), gap=set(range(20, 30)))
    cfg = TrackConfig(seed=1)
    assert cfg.appearance_seen == 1.0
    app = _FakeAppearance(a)
    scored = []
    trk = PolarTracker(cfg, (400.0, 400.0), appearance=_Recorder(app, scored), rng=np.random.default_rng(3))
    for f in range(30):
        lo, hi = np.searchsorted(det["frame"], [f, f + 1])
        trk.step(f, np.stack([det["theta"], det["dtheta"], det["r_in"], det["r_out"]], 1)[lo:hi], det["prob"][lo:hi])
    assert sorted({f for f, _ in scored}) == list(range(20, 30))  # only the gap frames (both people missed) ...
    assert len(scored) == 20  # ... once per track and frame
    ta = min(trk.tracks, key=lambda t: abs(math.remainder(t.model.estimate()["theta"] - a(29)[0], 2 * math.pi)))
    assert abs(math.remainder(ta.model.estimate()["theta"] - a(29)[0], 2 * math.pi)) * 300.0 < 5.0


class _Recorder:
    """Per-call appearance (no batch) delegating to a fake's batch; records (frame, n windows)."""

    def __init__(self, fake, log):
        self.fake, self.log = fake, log

    def __call__(self, frame, windows):
        self.log.append((frame, len(windows)))
        return self.fake.batch(frame, [windows])[0]


# --- the seam counter ----------------------------------------------------------------------------------------------
def _seq(rows, kind="polar", gt=True):
    from omnitrack.io.external import BoxSequence

    a = np.array(rows, float)
    return BoxSequence("s", "polar", int(a[:, 0].max()) + 1, a[:, 0], a[:, 2:6], ids=a[:, 1].astype(int),
                       scores=None if gt else np.ones(len(a)), centre=C)


def _walk(theta0, step, n, r=(20.0, 40.0), dth=0.3):
    return [((theta0 + step * f) % (2 * math.pi), dth, *r) for f in range(n)]


def _counts(gt, tr):
    from omnitrack.evaluate.tracking import clear_counts, prepare
    from omnitrack.track.diagnostics import seam_switches

    s = seam_switches(gt, tr, C, max_angle_deg=10.0)
    assert s["IDSW"] == clear_counts(prepare(gt, tr, "polar", centre=C))["IDSW"]
    return s


def test_seam_counter_counts_a_switch_at_theta_zero():
    path = _walk(2 * math.pi - 0.3, 0.05, 12)  # crosses θ = 0 between frames 5 and 6
    far = _walk(3.0, 0.0, 12, r=(20.0, 35.0))
    gt = _seq([(f, 1, *b) for f, b in enumerate(path)] + [(f, 2, *b) for f, b in enumerate(far)])
    # the tracker breaks person 1 at the seam (new id 7 from frame 6), person 2 is tracked throughout
    tr = _seq([(f, 5 if f < 6 else 7, *b) for f, b in enumerate(path)] + [(f, 9, *b) for f, b in enumerate(far)],
              gt=False)
    s = _counts(gt, tr)
    assert s["IDSW"] == 1 and s["IDSW_seam"] == 1
    e = s["events"][0]
    assert (e["frame"], e["gt_id"], e["from_track"], e["to_track"], e["seam"]) == (6, 1, 5, 7, True)


def test_seam_counter_ignores_switches_away_from_the_seam_and_catches_lost_at_the_seam():
    path = _walk(2.0, 0.05, 12)
    gt = _seq([(f, 1, *b) for f, b in enumerate(path)])
    tr = _seq([(f, 5 if f < 6 else 7, *b) for f, b in enumerate(path)], gt=False)
    s = _counts(gt, tr)
    assert s["IDSW"] == 1 and s["IDSW_seam"] == 0 and not s["events"][0]["seam"]
    # lost just before the seam, re-acquired well after it (θ ≈ 0.4, 23° away) under a new id: still a seam switch
    path = _walk(2 * math.pi - 0.3, 0.05, 16)
    gt = _seq([(f, 1, *b) for f, b in enumerate(path)])
    tr = _seq([(f, 5 if f < 4 else 7, *b) for f, b in enumerate(path) if f < 4 or f >= 14], gt=False)
    s = _counts(gt, tr)
    assert s["IDSW"] == 1 and s["IDSW_seam"] == 1 and s["events"][0]["theta"] > math.radians(20)
    # same id kept across the seam: no switch at all
    tr = _seq([(f, 5, *b) for f, b in enumerate(path)], gt=False)
    assert _counts(gt, tr)["IDSW"] == 0


# --- the stage: without --detections-only it re-reads the frames and scores the particles with the model -----------
def test_stage_uses_the_appearance_unless_detections_only(tmp_path):
    import cv2

    from omnitrack.detect.model import DEFAULT_MODEL_DIR
    from omnitrack.errors import BatchError
    from omnitrack.io.tables import write_detections
    from omnitrack.stages import track as stage
    from omnitrack.workspace import Workspace, header, read_json, write_json, write_yaml

    ws = Workspace(tmp_path / "ws").ensure()
    cam = tmp_path / "camera.yaml"
    write_yaml(cam, {**header("omnitrack-camera"), "model": "annulus", "image_size": [SIZE, SIZE],
                     "centre": list(C), "annulus": [4.0, 46.0], "mount": "ceiling", "params": {}})
    frames = tmp_path / "frames" / "clip"
    frames.mkdir(parents=True)
    person = (lambda f: (1.0 + 0.02 * f, 27.0))
    for f in range(12):
        cv2.imwrite(str(frames / f"{f:04d}.png"), person_frame(person(f)[0], seed=f).astype(np.uint8))
    ws.detections_dir.mkdir()
    write_detections(ws.detections("clip"), _dets([person], range(12)))
    side = {**header("omnitrack-detections-meta"), "centre": list(C), "n_frames": 12, "source": str(frames),
            "camera": str(cam), "model": str(DEFAULT_MODEL_DIR)}
    write_json(ws.detections_meta("clip"), side)
    cfg = TrackConfig(birth_k=2, appearance_seen=0.01)  # every frame scored up front
    stage.run(ws, cfg)
    meta = read_json(ws.tracks_meta("clip"), "omnitrack-tracks-meta")
    assert meta["observation"] == "detections+appearance"
    assert meta["appearance"]["histograms"] == 11 and meta["appearance"]["windows"] >= 11 * cfg.n_min
    stage.run(ws, cfg, detections_only=True)
    assert read_json(ws.tracks_meta("clip"))["observation"] == "detections"
    # frames gone: the sequence fails, naming the way out
    write_json(ws.detections_meta("clip"), {**side, "source": str(tmp_path / "nowhere")})
    with pytest.raises(BatchError, match="--detections-only"):
        stage.run(ws, cfg, force=True)
