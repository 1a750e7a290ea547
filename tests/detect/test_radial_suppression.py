"""Person-extent duplicate suppression along the radius and the gated radial / length local search."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.config.detect import DetectConfig
from omnitrack.detect.scan import suppress_duplicates
from omnitrack.errors import ConfigError
from omnitrack.evaluate.matching import polar_iou


def _person(theta, r_mid, h=60.0, w=0.4):
    return [theta, w, r_mid - h / 2, r_mid + h / 2]


def test_two_radially_shifted_boxes_on_one_person_collapse():
    a = _person(1.0, 100.0)
    b = _person(1.1, 100.0 + 0.28 * 60.0)  # nearer the rim and beside it: IoU < 0.4, half of it outside
    boxes = np.array([a, b])
    assert polar_iou(boxes[:1], boxes[1:])[0, 0] < 0.4
    sc = np.array([2.0, 1.0])
    assert list(suppress_duplicates(boxes, sc, 0.4, 0.7)) == [0, 1]  # IoU and containment keep both
    assert list(suppress_duplicates(boxes, sc, 0.4, 0.7, 0.3, np.full(2, 60.0))) == [0]
    # the stronger one survives whichever comes first
    assert list(suppress_duplicates(boxes, sc[::-1], 0.4, 0.7, 0.3, np.full(2, 60.0))) == [1]


def test_distinct_people_survive():
    L = np.full(2, 60.0)
    # side by side at the same radius: angular gap of one width
    side = np.array([_person(1.0, 100.0), _person(1.4, 100.0)])
    assert list(suppress_duplicates(side, np.array([2.0, 1.0]), 0.4, 0.7, 0.3, L)) == [0, 1]
    # one behind the other along the radius, more than 0.3 of a person's length apart
    behind = np.array([_person(1.0, 100.0), _person(1.02, 100.0 + 0.4 * 60.0)])
    assert polar_iou(behind[:1], behind[1:])[0, 0] < 0.4
    assert list(suppress_duplicates(behind, np.array([2.0, 1.0]), 0.4, 0.7, 0.3, L)) == [0, 1]
    # ... but the same pair is one person when the model says people are longer there
    assert list(suppress_duplicates(behind, np.array([2.0, 1.0]), 0.4, 0.7, 0.3, np.full(2, 100.0))) == [0]


def test_radial_rule_wraps_at_two_pi_and_defaults_to_box_lengths():
    boxes = np.array([_person(0.02, 100.0), _person(2 * math.pi - 0.08, 116.0)])
    sc = np.array([1.0, 3.0])
    assert list(suppress_duplicates(boxes, sc, 0.4, 0.7)) == [1, 0]
    assert polar_iou(boxes[:1], boxes[1:])[0, 0] < 0.4
    assert list(suppress_duplicates(boxes, sc, 0.4, 0.7, 0.3)) == [1]  # lengths: the boxes' own (0.3 × 60 px > 16 px)
    # the same pair half a turn apart is two people
    far = boxes.copy()
    far[1, 0] = math.pi
    assert list(suppress_duplicates(far, sc, 0.4, 0.7, 0.3)) == [1, 0]


def test_radial_rule_against_a_naive_reference():
    """Greedy suppression with the radial rule equals a direct loop over the stated conditions."""
    rng = np.random.default_rng(7)
    n = 40
    boxes = np.array([_person(t, r, h, w) for t, r, h, w in zip(rng.uniform(0, 2 * math.pi, n),
                                                                  rng.uniform(60, 200, n), rng.uniform(30, 80, n),
                                                                  rng.uniform(0.1, 0.6, n))])
    sc = rng.normal(size=n)
    L = rng.uniform(30, 80, n)
    got = suppress_duplicates(boxes, sc, 0.9, 2.0, 0.5, L)  # IoU and containment practically off
    keep = []
    for i in np.argsort(-sc, kind="stable"):
        dup = False
        for k in keep:
            d = abs((boxes[i, 0] - boxes[k, 0] + math.pi) % (2 * math.pi) - math.pi)
            dr = abs(0.5 * (boxes[i, 2] + boxes[i, 3]) - 0.5 * (boxes[k, 2] + boxes[k, 3]))
            iou = polar_iou(boxes[k:k + 1], boxes[i:i + 1])[0, 0]
            if iou > 0.9 or (d < 0.5 * min(boxes[i, 1], boxes[k, 1]) and dr < 0.5 * L[k]):
                dup = True
                break
        if not dup:
            keep.append(i)
    assert list(got) == keep and len(keep) < n


def _scan(**kw):
    from tests.detect.test_svm_scan import _hog_scan

    return _hog_scan(**kw)


def test_radial_search_gate_and_real_window_scores():
    det, ex, img, w, spec = _scan(radial_search=(-0.1, 0.0, 0.1), height_search=(0.9, 1.0, 1.1), radial_margin=0.0)
    S = ex.integral(img)
    boxes = det.boxes[::97][:8]
    f0 = (ex.describe(S, boxes) @ w + 0.3).astype(float)
    nb, nf = det.radial_local_search(S, boxes, f0)
    moved = np.any(nb != boxes, axis=1)
    assert moved.any() and np.all(nf >= f0 - 1e-9) and np.all(nf[moved] > f0[moved])
    np.testing.assert_allclose(ex.describe(S, nb) @ w + 0.3, nf, atol=1e-4)
    np.testing.assert_allclose(nb[:, :2], boxes[:, :2])  # angles untouched
    # the gate: a move is taken only when it gains more than the margin (|A| = 1 here)
    gain = nf - f0
    m = float(np.median(gain[moved]))
    det.radial_margin = m
    nb2, nf2 = det.radial_local_search(S, boxes, f0)
    took = np.any(nb2 != boxes, axis=1)
    np.testing.assert_array_equal(took, gain > m)
    np.testing.assert_allclose(nf2[~took], f0[~took])
    det.radial_margin = 1e9
    nb3, nf3 = det.radial_local_search(S, boxes, f0)
    np.testing.assert_array_equal(nb3, boxes)


def test_detect_survivors_do_not_depend_on_the_scan_threshold():
    """With the radial rule on, the detections at posterior ≥ 0.6 are the same whether the scan ran at 0.6 or 0.2."""
    lo, *_ = _scan(radial_dup_frac=0.5)
    hi, *_ = _scan(radial_dup_frac=0.5)
    lo.threshold, hi.threshold = 0.2, 0.6
    from omnitrack.detect.scan import logit_threshold

    lo.f_min = logit_threshold(0.2, lo.model.A, lo.model.B)
    hi.f_min = logit_threshold(0.6, hi.model.A, hi.model.B)
    img = _scan()[2]
    bl, fl, pl = lo.detect(img)
    bh, fh, ph = hi.detect(img)
    sel = pl >= 0.6
    assert len(bh) > 1
    np.testing.assert_allclose(bl[sel], bh)
    np.testing.assert_allclose(fl[sel], fh)


@pytest.mark.parametrize("field,value,msg", [("radial_dup_frac", -0.1, "radial_dup_frac"),
                                             ("height_search", (0.0, 1.0), "height_search"),
                                             ("radial_margin", -1.0, "radial_margin")])
def test_config_rejects_bad_radial_settings(field, value, msg):
    with pytest.raises(ConfigError, match=msg):
        DetectConfig(**{field: value})
