import math

import numpy as np
import pytest

from omnitrack.evaluate import detection as D
from omnitrack.io.external import BoxSequence


def box(x, w=10.0):
    return [x, 0.0, w, 10.0]


def seqs(gt_rows, det_rows, n_frames, vis=None):
    """gt_rows: (frame, x); det_rows: (frame, x, score)."""
    g = BoxSequence("s", "aabb", n_frames, [r[0] for r in gt_rows], [box(r[1]) for r in gt_rows],
                    ids=np.arange(len(gt_rows)), visibility=vis)
    d = BoxSequence("s", "aabb", n_frames, [r[0] for r in det_rows], [box(r[1]) for r in det_rows],
                    scores=[r[2] for r in det_rows], probs=[r[2] for r in det_rows])
    return g, d


def test_ap_hand_case():
    # 2 frames, 3 gt. Ranked detections: 0.9 TP, 0.8 FP (no overlap), 0.7 TP, 0.6 duplicate of a matched gt → FP
    gt = [(0, 0), (0, 100), (1, 0)]
    det = [(0, 0, 0.9), (0, 50, 0.8), (1, 1, 0.7), (1, 2, 0.6)]
    g, d = seqs(gt, det, 2)
    m = D.match_detections(g, d, "aabb", [0.5], iou_threshold=0.5, operating_threshold=0.65)
    r, p, _ = D.pr_curve(m.scores, m.tp[0], m.ignored[0], m.n_pos)
    assert np.allclose(r, [1 / 3, 1 / 3, 2 / 3, 2 / 3])
    assert np.allclose(p, [1, 1 / 2, 2 / 3, 2 / 4])
    # envelope: [1, 2/3, 2/3, 1/2]; AP = 1/3·1 + 1/3·2/3 = 5/9
    res = D.detection_metrics(m, 0.5)
    assert res["AP50"] == pytest.approx(5 / 9)
    # operating point prob ≥ 0.65: 3 detections, 2 TP, 1 FP; recall 2/3
    assert res["precision"] == pytest.approx(2 / 3) and res["recall"] == pytest.approx(2 / 3)
    assert res["F1"] == pytest.approx(2 / 3)
    # counts at the operating point: frame 0: 2 dets vs 2 gt, frame 1: 1 det vs 1 gt
    assert res["count_MAE"] == 0.0 and res["count_bias"] == 0.0


def test_ap_strict_threshold_and_coco_mean():
    # one gt, one detection shifted by 2 px: IoU = 8·10 / (2·100 − 80) = 2/3 → TP at .5..0.65, FP above
    g, d = seqs([(0, 0)], [(0, 2, 0.9)], 1)
    th = [0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95]
    m = D.match_detections(g, d, "aabb", th)
    res = D.detection_metrics(m, 0.5)
    assert res["AP50"] == 1.0
    assert res["AP"] == pytest.approx(4 / 10)


def test_ignore_ground_truth_is_neither_tp_nor_fp():
    # gt 1 has visibility 0.1 (< 0.3): the detection on it is ignored, and missing it would not be an FN
    g, d = seqs([(0, 0), (0, 100)], [(0, 0, 0.9), (0, 100, 0.8)], 1, vis=[1.0, 0.1])
    m = D.match_detections(g, d, "aabb", [0.5], min_visibility=0.3)
    assert m.n_pos == 1
    assert m.tp[0].tolist() == [True, False] and m.ignored[0].tolist() == [False, True]
    res = D.detection_metrics(m)
    assert res["AP50"] == 1.0 and res["precision"] == 1.0 and res["op_FP"] == 0
    # without the visibility rule the second one is an ordinary TP
    m2 = D.match_detections(g, d, "aabb", [0.5], min_visibility=0.0)
    assert m2.n_pos == 2 and m2.tp[0].all()
    # a detection prefers a care gt over an ignore gt it overlaps more
    g3, d3 = seqs([(0, 0), (0, 3)], [(0, 2.5, 0.9)], 1, vis=[1.0, 0.0])
    m3 = D.match_detections(g3, d3, "aabb", [0.5], min_visibility=0.3)
    assert m3.tp[0].tolist() == [True]


def test_log_average_miss_rate_hand_case():
    # curve: FPPI 0.005 → MR 0.5, FPPI 0.05 → MR 0.2, FPPI 0.5 → MR 0.1
    fppi = np.array([0.005, 0.05, 0.5])
    mr = np.array([0.5, 0.2, 0.1])
    ref = np.logspace(-2, 0, 9)  # 0.01, 0.0178, 0.0316, 0.0562, 0.1, 0.178, 0.316, 0.562, 1
    sampled = [0.5, 0.5, 0.5, 0.2, 0.2, 0.2, 0.2, 0.1, 0.1]
    assert D.log_average_miss_rate(fppi, mr) == pytest.approx(math.exp(np.mean(np.log(sampled))))
    assert np.allclose(ref[[0, -1]], [0.01, 1.0])
    # references with no curve point at or below them (0.01, 0.0178 < 0.02) count as miss rate 1
    assert D.log_average_miss_rate([0.02], [0.0]) == pytest.approx(math.exp(np.log(1e-10) * 7 / 9))


def test_mr_fppi_from_matches():
    # 4 frames, 1 gt per frame; detections: 4 TPs at scores .9 .8 .7 .6 and 2 FPs at .85 and .5
    gt = [(f, 0) for f in range(4)]
    det = [(0, 0, 0.9), (1, 0, 0.8), (2, 0, 0.7), (3, 0, 0.6), (0, 200, 0.85), (1, 200, 0.5)]
    g, d = seqs(gt, det, 4)
    res = D.detection_metrics(D.match_detections(g, d, "aabb", [0.5]), 0.5, with_curves=True)
    c = res["_curves"]
    # ranked: TP(.9) FP(.85) TP TP TP FP(.5): fppi 0, .25, .25, .25, .25, .5; mr .75, .75, .5, .25, 0, 0
    assert np.allclose(c["fppi"], [0, 0.25, 0.25, 0.25, 0.25, 0.5])
    assert np.allclose(c["miss_rate"], [0.75, 0.75, 0.5, 0.25, 0.0, 0.0])
    # references 0.01 … 0.178 (6 points) see the first point (MR 0.75); 0.316, 0.562 and 1 see MR 0 (→ 1e-10)
    expect = math.exp((6 * math.log(0.75) + 3 * math.log(1e-10)) / 9)
    assert res["LAMR"] == pytest.approx(expect)


def test_count_error_and_edge_cases():
    g, d = seqs([(0, 0), (0, 50), (1, 0)], [(0, 0, 0.9), (1, 0, 0.9), (1, 60, 0.9), (1, 120, 0.2)], 3)
    res = D.detection_metrics(D.match_detections(g, d, "aabb", [0.5], operating_threshold=0.5))
    # frame 0: 1 − 2 = −1; frame 1: 2 − 1 = +1; frame 2: 0 − 0 = 0
    assert res["count_MAE"] == pytest.approx(2 / 3) and res["count_bias"] == pytest.approx(0.0)
    # no detections: AP 0, recall 0
    g, d = seqs([(0, 0)], [], 1)
    res = D.detection_metrics(D.match_detections(g, d, "aabb", [0.5]))
    assert res["AP50"] == 0.0 and res["recall"] == 0.0 and math.isnan(res["precision"])
    # no ground truth: AP undefined
    g, d = seqs([], [(0, 0, 0.9)], 1)
    res = D.detection_metrics(D.match_detections(g, d, "aabb", [0.5]))
    assert math.isnan(res["AP50"]) and res["op_FP"] == 1


def test_combine_matches_pools_sequences():
    g1, d1 = seqs([(0, 0)], [(0, 0, 0.9)], 1)
    g2, d2 = seqs([(0, 0)], [(0, 100, 0.95)], 1)
    m = D.combine_matches([D.match_detections(g1, d1, "aabb", [0.5]), D.match_detections(g2, d2, "aabb", [0.5])])
    res = D.detection_metrics(m)
    # ranked FP(.95), TP(.9): precision at recall 0.5 is 1/2 → AP = 0.5·0.5
    assert res["AP50"] == pytest.approx(0.25) and res["n_frames"] == 2
