"""Multi-person tracking: seam, crossing, lifecycle, baseline, determinism, the stage, and real WEPDTOF geometry."""

import dataclasses
import json
import math

import numpy as np
import pytest

from omnitrack.config.track import TrackConfig
from omnitrack.errors import BatchError
from omnitrack.io.tables import DETECTION_DTYPE, read_tracks, write_detections
from omnitrack.track.tracker import track_sequence
from omnitrack.workspace import Workspace, header, read_json, write_json

CENTRE = (500.0, 500.0)


def make_dets(people, frames, gaps=(), rng=None, jitter=0.0):
    """people: list of callables f -> (theta, r_mid); gaps: set of (person, frame) without a detection."""
    rows = []
    gaps = set(gaps)
    for f in frames:
        for i, p in enumerate(people):
            pos = p(f)
            if pos is None or (i, f) in gaps:
                continue
            th, r = pos
            if rng is not None:
                th += rng.normal(0, jitter * 40 / r)
                r += rng.normal(0, jitter * 80)
            length = 80.0
            rows.append((f, th % (2 * math.pi), 2 * math.asin(20.0 / r), r - length / 2, r + length / 2,
                         CENTRE[0] + r * math.cos(th), CENTRE[1] + r * math.sin(th), 0.9, 0.9))
    return np.array(rows, dtype=DETECTION_DTYPE)


def ids_of_person(tr, person, frames, tol=30.0):
    """Track ids output near a true person (within tol px) over frames; and the frames it was covered."""
    ids, covered = [], 0
    for f in frames:
        pos = person(f)
        if pos is None:
            continue
        rows = tr[tr["frame"] == f]
        if not len(rows):
            continue
        th, r = pos
        rm = 0.5 * (rows["r_in"] + rows["r_out"])
        d = np.hypot(rm * np.cos(rows["theta"]) - r * math.cos(th), rm * np.sin(rows["theta"]) - r * math.sin(th))
        k = int(np.argmin(d))
        if d[k] < tol:
            ids.append(int(rows["track_id"][k]))
            covered += 1
    return set(ids), covered


TRACKERS = ["polar-pf", "kalman-xy"]


@pytest.mark.parametrize("tracker", TRACKERS)
def test_walk_across_theta_zero_keeps_one_id(tracker):
    # anticlockwise then clockwise across the seam, at constant angular speed (rotational motion)
    person = (lambda f: ((0.5 - 0.015 * f) % (2 * math.pi), 300.0))
    frames = range(80)
    det = make_dets([person], frames, rng=np.random.default_rng(1), jitter=0.02)
    assert det["theta"].min() < 0.1 and det["theta"].max() > 6.0  # really crosses θ = 0
    tr = track_sequence(det, TrackConfig(tracker=tracker), CENTRE, frames=frames)
    ids, covered = ids_of_person(tr, person, frames)
    assert ids == {1} and covered >= 78
    assert np.all((tr["theta"] >= 0) & (tr["theta"] < 2 * math.pi))


def test_crossing_people_keep_their_ids():
    # two people on nearly the same circle walking towards each other, meeting at θ = 0 (the seam)
    a = (lambda f: ((-0.6 + 0.02 * f) % (2 * math.pi), 300.0))
    b = (lambda f: ((0.6 - 0.02 * f) % (2 * math.pi), 330.0))
    frames = range(60)
    det = make_dets([a, b], frames, rng=np.random.default_rng(2), jitter=0.02)
    tr = track_sequence(det, TrackConfig(), CENTRE, frames=frames)
    ia, ca = ids_of_person(tr, a, frames, tol=15)
    ib, cb = ids_of_person(tr, b, frames, tol=15)
    assert len(ia) == 1 and len(ib) == 1 and ia != ib
    assert ca >= 50 and cb >= 50


def test_birth_needs_k_detections_and_false_positives_die():
    cfg = TrackConfig(birth_k=3, birth_misses=0)
    person = (lambda f: (1.0, 300.0) if f >= 10 else None)
    fp = (lambda f: (4.0, 250.0) if f in (3, 4) else None)  # two hits only
    frames = range(30)
    tr = track_sequence(make_dets([person, fp], frames), cfg, CENTRE, frames=frames)
    assert set(tr["track_id"]) == {1}
    assert tr["frame"].min() == 10  # tentative frames reported once confirmed (emit_tentative)
    no_ext = dataclasses.replace(cfg, emit_tentative=False, extend_tracks=False)
    tr2 = track_sequence(make_dets([person, fp], frames), no_ext, CENTRE, frames=frames)
    assert tr2["frame"].min() == 12


@pytest.mark.parametrize("tracker", TRACKERS)
def test_reidentification_within_window_and_new_id_after(tracker):
    person = (lambda f: ((1.0 + 0.01 * f) % (2 * math.pi), 300.0))
    frames = range(100)
    cfg = TrackConfig(tracker=tracker, death_m=3, reid_window=20, fill_max_gap=0)  # any gap filled
    short_gap = {(0, f) for f in range(30, 45)}      # 15 missed frames < death_m + reid_window
    tr = track_sequence(make_dets([person], frames, gaps=short_gap), cfg, CENTRE, frames=frames)
    ids, covered = ids_of_person(tr, person, frames)
    assert ids == {1}
    assert covered == 100  # the gap is filled (interpolated) once re-identified
    long_gap = {(0, f) for f in range(30, 60)}       # 30 > 23: a new track
    tr = track_sequence(make_dets([person], frames, gaps=long_gap), cfg, CENTRE, frames=frames)
    ids, covered = ids_of_person(tr, person, frames)
    assert ids == {1, 2} and covered == 70
    assert not np.any((tr["frame"] >= 30) & (tr["frame"] < 60))


@pytest.mark.parametrize("tracker", TRACKERS)
def test_long_gaps_keep_the_id_but_are_not_filled(tracker):
    # fill_max_gap: a gap of 15 missed frames keeps the track's id, but only gaps of at most 10 are interpolated
    person = (lambda f: ((1.0 + 0.01 * f) % (2 * math.pi), 300.0))
    frames = range(100)
    cfg = TrackConfig(tracker=tracker, death_m=3, reid_window=20, fill_max_gap=10)
    gaps = {(0, f) for f in range(30, 45)} | {(0, f) for f in range(70, 78)}  # 15 and 8 missed frames
    tr = track_sequence(make_dets([person], frames, gaps=gaps), cfg, CENTRE, frames=frames)
    ids, covered = ids_of_person(tr, person, frames)
    assert ids == {1}
    assert not np.any((tr["frame"] >= 30) & (tr["frame"] < 45))   # the long gap stays empty
    assert np.all(np.isin(np.arange(70, 78), tr["frame"]))          # the short one is filled
    assert covered == 100 - 15


def test_online_coasting_without_gap_filling():
    person = (lambda f: (1.0, 300.0) if f < 20 else None)
    frames = range(40)
    cfg = TrackConfig(fill_gaps=False, death_m=4)
    tr = track_sequence(make_dets([person], frames), cfg, CENTRE, frames=frames)
    assert tr["frame"].max() == 19 + 3  # predictions output while misses < death_m


def test_kalman_xy_straight_line_sanity():
    # a straight walk in x (not rotational): the baseline follows it with one id and small error
    def person(f):
        x, y = 200.0 + 6.0 * f, 300.0
        return math.atan2(y - CENTRE[1], x - CENTRE[0]) % (2 * math.pi), math.hypot(x - CENTRE[0], y - CENTRE[1])

    frames = range(60)
    tr = track_sequence(make_dets([person], frames), TrackConfig(tracker="kalman-xy"), CENTRE, frames=frames)
    ids, covered = ids_of_person(tr, person, frames, tol=10)
    assert ids == {1} and covered == 60


@pytest.mark.parametrize("tracker", TRACKERS)
def test_deterministic_with_seed(tracker):
    people = [(lambda f, k=k: ((0.8 * k + 0.01 * f) % (2 * math.pi), 200.0 + 40 * k)) for k in range(4)]
    frames = range(40)
    det = make_dets(people, frames, rng=np.random.default_rng(5), jitter=0.05)
    cfg = TrackConfig(tracker=tracker, seed=11)
    a = track_sequence(det, cfg, CENTRE, frames=frames)
    b = track_sequence(det, cfg, CENTRE, frames=frames)
    np.testing.assert_array_equal(a, b)
    if tracker == "polar-pf":
        c = track_sequence(det, dataclasses.replace(cfg, seed=12), CENTRE, frames=frames)
        assert len(c) == len(a) and not np.array_equal(a["theta"], c["theta"])


# --- the stage -----------------------------------------------------------------------------------------------------
def _workspace(tmp_path):
    ws = Workspace(tmp_path / "ws").ensure()
    ws.detections_dir.mkdir()
    person = (lambda f: ((0.3 - 0.02 * f) % (2 * math.pi), 300.0))
    for seq in ("a", "b"):
        write_detections(ws.detections(seq), make_dets([person], range(40)))
        write_json(ws.detections_meta(seq), {**header("omnitrack-detections-meta"), "centre": list(CENTRE),
                                             "n_frames": 40})
    return ws


def test_stage_writes_tracks_and_skips_when_current(tmp_path):
    from omnitrack.stages import track as stage

    ws = _workspace(tmp_path)
    res = stage.run(ws, TrackConfig(), detections_only=True, jobs=1)
    assert sorted(res["done"]) == ["a", "b"]
    tr = read_tracks(ws.tracks("a"))
    assert set(tr["track_id"]) == {1} and len(tr) == 40
    mot = ws.tracks_mot("a").read_text().splitlines()
    first = mot[0].split(",")
    assert len(mot) == 40 and first[0] == str(tr["frame"][0] + 1) and first[1] == "1"
    meta = read_json(ws.tracks_meta("a"), "omnitrack-tracks-meta")
    assert meta["tracker"] == "polar-pf" and meta["centre"] == list(CENTRE) and "config_digest" in meta
    again = stage.run(ws, TrackConfig(), detections_only=True)
    assert sorted(again["skipped"]) == ["a", "b"] and not again["done"]
    forced = stage.run(ws, TrackConfig(), detections_only=True, force=True, inputs=("a",))
    assert forced["done"] == ["a"]
    other = stage.run(ws, TrackConfig(), detections_only=True, tracker="kalman-xy")
    assert sorted(other["done"]) == ["a", "b"]  # a config change re-runs
    assert read_json(ws.tracks_meta("b"))["tracker"] == "kalman-xy"


def test_stage_failing_sequence_is_reported_and_others_complete(tmp_path):
    from omnitrack.stages import track as stage

    ws = _workspace(tmp_path)
    ws.detections("b").write_text("frame,theta\n1,2\n")  # malformed
    with pytest.raises(BatchError, match="1 of 2") as ei:
        stage.run(ws, TrackConfig(), detections_only=True, jobs=2)
    assert "b" in ei.value.failures and "header lacks" in ei.value.failures["b"]
    assert ws.tracks("a").exists() and not ws.tracks("b").exists()


def test_stage_without_camera_needs_detections_only(tmp_path):
    from omnitrack.errors import MissingArtefactError
    from omnitrack.stages import track as stage

    ws = _workspace(tmp_path)
    with pytest.raises(MissingArtefactError, match="--detections-only"):
        stage.run(ws, TrackConfig())


# --- real trajectories (WEPDTOF ground truth degraded by the seeded detector model) ---------------------------------
@pytest.mark.parametrize("seq", ["street_grocery", "large_office_2"])
def test_wepdtof_figures_floor(shared_data, seq):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
    import wepdtof_tracking

    path = shared_data / "tracking-gt" / "WEPDTOF" / f"{seq}.json.gz"
    r = wepdtof_tracking.run_sequence(path, TrackConfig(), seed=0)
    pf, kf = r["polar-pf"], r["kalman-xy"]
    assert pf["MOTA"] >= 0.9 and pf["IDF1"] >= 0.8 and pf["HOTA"] >= 0.7
    assert kf["MOTA"] >= 0.9  # the baseline is honest, not crippled
    assert json.dumps(r)  # JSON-able summary
