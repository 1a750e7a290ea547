import math
from pathlib import Path

import numpy as np
import pytest

from omnitrack.errors import InputDataError
from omnitrack.evaluate import tracking as T
from omnitrack.io.external import BoxSequence, read_mot

DATA = Path(__file__).parent / "data" / "mot"

# Golden values from the real TrackEval 1.3.0 (JonathonLuiten/TrackEval, PyPI `trackeval==1.3.0`), computed once in
# a throwaway venv on the fixtures in tests/evaluate/data/mot (made by make_mot_case.py, seed 2024):
#   python3 -m venv /tmp/te && /tmp/te/bin/pip install trackeval==1.3.0
#   /tmp/te/bin/python tests/evaluate/data/run_trackeval.py tests/evaluate/data/mot
# (MotChallenge2DBox, BENCHMARK MOT17, SPLIT train, DO_PREPROC on; metrics HOTA, CLEAR, Identity; the HOTA-family
# values are the means over α printed by TrackEval's summary). See tests/evaluate/data/README.md.
GOLDEN = {
    "walk3": {"HOTA": 0.521184672837702, "DetA": 0.8089572621436582, "AssA": 0.3360934350271621,
              "LocA": 0.8902602187788126, "DetRe": 0.8519298245614033, "DetPr": 0.875270367700072,
              "AssRe": 0.4439243095305976, "AssPr": 0.5985537716032043, "MOTA": 0.9, "MOTP": 0.8809555465438506,
              "TP": 142, "FN": 8, "FP": 4, "IDSW": 3, "Frag": 1, "MT": 3, "PT": 0, "ML": 0,
              "IDF1": 0.5540540540540541, "IDP": 0.5616438356164384, "IDR": 0.5466666666666666, "IDTP": 82},
    "pair2": {"HOTA": 0.688318002943548, "DetA": 0.7863461773834625, "AssA": 0.6028688836828731,
              "LocA": 0.8881307880989407, "DetRe": 0.8359649122807017, "DetPr": 0.8647912885662433,
              "AssRe": 0.6443800835180146, "AssPr": 0.8705696642538747, "MOTA": 0.85, "MOTP": 0.8856070154598709,
              "TP": 55, "FN": 5, "FP": 3, "IDSW": 1, "Frag": 2, "MT": 2, "PT": 0, "ML": 0,
              "IDF1": 0.7627118644067796, "IDP": 0.7758620689655172, "IDR": 0.75, "IDTP": 45},
    "COMBINED_SEQ": {"HOTA": 0.5743076255431415, "DetA": 0.8022730736977057, "AssA": 0.41141730891877715,
                     "LocA": 0.8896195368531578, "DetRe": 0.8473684210526314, "DetPr": 0.8722910216718267,
                     "AssRe": 0.5004991999409432, "AssPr": 0.6752662955497185, "MOTA": 0.8857142857142857,
                     "MOTP": 0.8822541799975618, "TP": 197, "FN": 13, "FP": 7, "IDSW": 4, "Frag": 3, "MT": 5,
                     "PT": 0, "ML": 0, "IDF1": 0.6135265700483091, "IDP": 0.6225490196078431,
                     "IDR": 0.6047619047619047, "IDTP": 127},
}


def _load(seq):
    gt = read_mot(DATA / "gt" / seq / "gt" / "gt.txt")
    tr = read_mot(DATA / "trackers" / f"{seq}.txt", n_frames=gt.n_frames)
    return gt, tr


def test_golden_trackeval_per_sequence_and_combined():
    parts = []
    for seq in ("walk3", "pair2"):
        gt, tr = _load(seq)
        m, counts = T.evaluate_tracking(gt, tr, "aabb")
        parts.append(counts)
        for k, v in GOLDEN[seq].items():
            assert m[k] == pytest.approx(v, abs=1e-9), (seq, k)
    m = T.tracking_metrics(T.combine_counts(parts))
    for k, v in GOLDEN["COMBINED_SEQ"].items():
        assert m[k] == pytest.approx(v, abs=1e-9), ("combined", k)


def polar_seq(rows, n_frames, name="s", scores=False, vis=None):
    """rows: (frame, id, theta, dtheta, r_in, r_out)."""
    a = np.asarray(rows, float).reshape(-1, 6)
    return BoxSequence(name, "polar", n_frames, a[:, 0].astype(int), a[:, 2:6], ids=a[:, 1].astype(int),
                       scores=np.ones(len(a)) if scores else None, visibility=vis, centre=(0.0, 0.0))


def test_track_crossing_theta_zero_has_no_idsw():
    # one person walking clockwise through θ = 0 (2π → 0) and one walking the other way; ids consistent
    n = 40
    rows_g, rows_t = [], []
    for f in range(n):
        a = (0.4 - 0.02 * f) % (2 * math.pi)
        b = (2 * math.pi - 0.4 + 0.02 * f) % (2 * math.pi)
        rows_g += [(f, 1, a, 0.3, 50, 100), (f, 2, b, 0.3, 120, 170)]
        rows_t += [(f, 7, (a + 0.01) % (2 * math.pi), 0.3, 52, 100), (f, 8, (b - 0.01) % (2 * math.pi), 0.3, 121, 170)]
    m, _ = T.evaluate_tracking(polar_seq(rows_g, n), polar_seq(rows_t, n, scores=True), "polar")
    assert m["IDSW"] == 0 and m["FN"] == 0 and m["FP"] == 0 and m["Frag"] == 0
    assert m["MOTA"] == 1.0 and m["IDF1"] == 1.0
    # the similarity is the same on the seam as anywhere else (wrap handled), so MOTP is one constant
    iou1 = T.matching.polar_iou([[1.0, 0.3, 50, 100]], [[1.01, 0.3, 52, 100]])[0, 0]
    iou2 = T.matching.polar_iou([[1.0, 0.3, 120, 170]], [[0.99, 0.3, 121, 170]])[0, 0]
    assert m["MOTP"] == pytest.approx((iou1 + iou2) / 2)
    # association is perfect wherever a match exists: AssA(α) = 1 for α ≤ max IoU, 0 above (no TPs)
    assert m["AssA"] == pytest.approx(np.mean(T.HOTA_ALPHAS <= max(iou1, iou2) + 1e-12))
    # MT: everyone tracked all the time
    assert m["MT"] == 2 and m["ML"] == 0


def two_people(n=10):
    rows = []
    for f in range(n):
        rows += [(f, 1, 1.0, 0.3, 50, 100), (f, 2, 3.0, 0.3, 50, 100)]
    return rows


def test_id_swap_hand_case():
    g = polar_seq(two_people(), 10)
    rows = []
    for f in range(10):
        ia, ib = (5, 6) if f < 5 else (6, 5)  # ids swap at frame 5
        rows += [(f, ia, 1.0, 0.3, 50, 100), (f, ib, 3.0, 0.3, 50, 100)]
    m, _ = T.evaluate_tracking(g, polar_seq(rows, 10, scores=True), "polar")
    assert m["IDSW"] == 2 and m["TP"] == 20 and m["FP"] == 0
    assert m["MOTA"] == pytest.approx((20 - 2) / 20)
    # each gt id spends 5 frames with each tracker id: best one-to-one id assignment keeps 10 of 20
    assert m["IDTP"] == 10 and m["IDF1"] == pytest.approx(0.5)
    # HOTA: DetA 1; every TP's id pair (5 frames together) has association Jaccard 5 / (10 + 10 − 5) = 1/3
    assert m["DetA"] == pytest.approx(1.0) and m["AssA"] == pytest.approx(1 / 3)
    assert m["HOTA"] == pytest.approx(math.sqrt(1 / 3))


def test_fragmentation_hand_case():
    # person 1's track is lost in frames 4-5 and resumes with the same id; person 2 is tracked throughout
    g = polar_seq(two_people(), 10)
    rows = [(f, 4, 1.0, 0.3, 50, 100) for f in range(10) if f not in (4, 5)]
    rows += [(f, 8, 3.0, 0.3, 50, 100) for f in range(10)]
    m, _ = T.evaluate_tracking(g, polar_seq(rows, 10, scores=True), "polar")
    assert m["Frag"] == 1 and m["IDSW"] == 0 and m["FN"] == 2 and m["TP"] == 18
    assert m["MT"] == 1 and m["PT"] == 1  # person 1 tracked 80 %: MT needs more than 80 %
    assert m["MOTA"] == pytest.approx(18 / 20) and m["IDF1"] == pytest.approx(18 / 19)
    # resuming under a new id is an IDSW and also a fragment
    rows2 = [(f, 4 if f < 4 else 9, 1.0, 0.3, 50, 100) for f in range(10) if f not in (4, 5)]
    rows2 += [(f, 8, 3.0, 0.3, 50, 100) for f in range(10)]
    m2, _ = T.evaluate_tracking(g, polar_seq(rows2, 10, scores=True), "polar")
    assert m2["IDSW"] == 1 and m2["Frag"] == 1


def test_fragment_over_frames_without_any_tracker_box_follows_trackeval():
    # TrackEval skips a frame with no tracker boxes without resetting "tracked in the previous frame", so a gap in
    # which the tracker outputs nothing at all is not a fragmentation (its clear.py); we reproduce that exactly.
    g = polar_seq([(f, 1, 1.0, 0.3, 50, 100) for f in range(10)], 10)
    t = polar_seq([(f, 4, 1.0, 0.3, 50, 100) for f in range(10) if f not in (4, 5)], 10, scores=True)
    m, _ = T.evaluate_tracking(g, t, "polar")
    assert m["Frag"] == 0 and m["FN"] == 2 and m["IDSW"] == 0


def test_clear_prefers_continuing_the_previous_match():
    # frame 0: tracker 5 on gt 1 (IoU 1). Frame 1: tracker 5 still overlaps gt 1 (IoU ~0.6) and tracker 6 fits
    # better (IoU 1); CLEAR keeps 5 (no IDSW); the unmatched 6 is an FP.
    g = polar_seq([(0, 1, 1.0, 0.4, 50, 100), (1, 1, 1.0, 0.4, 50, 100)], 2)
    t = polar_seq([(0, 5, 1.0, 0.4, 50, 100), (1, 5, 1.1, 0.4, 50, 100), (1, 6, 1.0, 0.4, 50, 100)], 2, scores=True)
    m, _ = T.evaluate_tracking(g, t, "polar")
    assert m["IDSW"] == 0 and m["FP"] == 1 and m["TP"] == 2


def test_low_visibility_gt_is_a_distractor():
    rows = two_people(5)
    vis = np.array([1.0, 0.1] * 5)  # person 2 barely visible throughout
    g = polar_seq(rows, 5, vis=vis)
    t = polar_seq([(f, 5 if p == 1 else 6, th, dt, ri, ro) for f, p, th, dt, ri, ro in rows], 5, scores=True)
    m, _ = T.evaluate_tracking(g, t, "polar", min_visibility=0.3)
    assert m["FP"] == 0 and m["FN"] == 0 and m["TP"] == 5 and m["MOTA"] == 1.0
    m0, _ = T.evaluate_tracking(g, t, "polar", min_visibility=0.0)
    assert m0["TP"] == 10


def test_empty_tracker_and_bad_input():
    g = polar_seq(two_people(4), 4)
    t = polar_seq(np.zeros((0, 6)), 4, scores=True)
    m, _ = T.evaluate_tracking(g, t, "polar")
    assert m["FN"] == 8 and m["MOTA"] == 0.0 and m["ML"] == 2 and m["HOTA"] == 0.0 and m["IDF1"] == 0.0
    dup = polar_seq([(0, 3, 1.0, 0.3, 50, 100), (0, 3, 2.0, 0.3, 50, 100)], 4, scores=True)
    with pytest.raises(InputDataError, match="id 3 appears twice in frame 0"):
        T.evaluate_tracking(g, dup, "polar")
    late = polar_seq([(9, 3, 1.0, 0.3, 50, 100)], 10, scores=True)
    with pytest.raises(InputDataError, match="frame 9"):
        T.evaluate_tracking(g, late, "polar", n_frames=4)
    noid = BoxSequence("d", "polar", 4, [0], [[1.0, 0.3, 50, 100]], scores=[1.0])
    with pytest.raises(InputDataError, match="no track ids"):
        T.evaluate_tracking(g, noid, "polar")


def test_centre_similarity_tracking():
    # points 10 px off with d0 = 50 px → similarity 0.8 ≥ 0.5: all matched
    g = polar_seq(two_people(6), 6)
    t = polar_seq([(f, 5 if p == 1 else 6, th + 10 / 75, dt, ri, ro) for f, p, th, dt, ri, ro in two_people(6)], 6,
                  scores=True)
    m, _ = T.evaluate_tracking(g, t, "centre", centre_distance=50.0)
    assert m["MOTA"] == 1.0 and m["MOTP"] == pytest.approx(1 - 2 * 75 * math.sin(10 / 150) / 50, rel=1e-6)
