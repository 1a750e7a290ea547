"""The view-blended linear model (issue 5): two templates, a person seen from above and one seen from the side,
blended by each box's aspect. Checked against the plain model on blended features (what training fits), through
every scoring route (whole-scan kernel, local-search rescoring, descriptor route, the tracker's appearance term),
and through save / load."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.detect.svm import (BLEND_ASPECT_SIDE, BLEND_ASPECT_TOP, BLEND_META, LinearModel, blend_coordinate,
                                  blend_features)


def _box(aspect, r_mid=100.0, length=20.0):
    """A person polar box of the given aspect (arc width at mid-radius over radial length)."""
    return [0.3, aspect * length / r_mid, r_mid - 0.5 * length, r_mid + 0.5 * length]


def test_blend_coordinate_follows_the_log_aspect_and_clips():
    v = blend_coordinate([_box(2.0), _box(BLEND_ASPECT_TOP), _box(math.sqrt(BLEND_ASPECT_TOP * BLEND_ASPECT_SIDE)),
                          _box(BLEND_ASPECT_SIDE), _box(0.1)])
    np.testing.assert_allclose(v, [0.0, 0.0, 0.5, 1.0, 1.0], atol=1e-12)
    # the same aspect anywhere on the image (radius, angle, size) gives the same coordinate
    b = np.array([_box(0.5, r_mid=40.0, length=8.0), _box(0.5, r_mid=300.0, length=90.0)])
    b[1, 0] = 6.0
    assert blend_coordinate(b)[0] == pytest.approx(blend_coordinate(b)[1], abs=1e-12)
    # degenerate boxes (zero length, zero width) stay in [0, 1]
    v = blend_coordinate([[0.0, 0.0, 50.0, 60.0], [0.0, 0.2, 50.0, 50.0]])
    assert np.all((v >= 0) & (v <= 1)) and np.all(np.isfinite(v))


def test_blended_decision_equals_a_plain_model_on_blended_features(tmp_path):
    rng = np.random.default_rng(0)
    d = 12
    X = rng.normal(size=(30, d)).astype(np.float32)
    boxes = np.array([_box(a) for a in rng.uniform(0.15, 1.5, 30)])
    w = rng.normal(size=2 * d).astype(np.float32)
    m = LinearModel(w, 0.4, -1.5, 0.2, {"blend": dict(BLEND_META)})
    assert m.blended and m.dim == d
    want = blend_features(X, blend_coordinate(boxes)) @ w + 0.4
    np.testing.assert_allclose(m.decision(X, boxes), want, rtol=1e-5, atol=1e-5)
    # the template at v is the blend of the two; v = 0 / 1 are the templates themselves
    np.testing.assert_array_equal(m.weights_at(0.0), w[:d])
    np.testing.assert_array_equal(m.weights_at(1.0), w[d:])
    np.testing.assert_allclose(m.weights_at(np.array([0.25]))[0], 0.75 * w[:d] + 0.25 * w[d:], rtol=1e-6)
    with pytest.raises(ValueError, match="boxes"):
        m.decision(X)
    # save / load keeps the blend
    m2 = LinearModel.load(m.save(tmp_path / "svm.npz"))
    assert m2.blended and m2.dim == d
    np.testing.assert_allclose(m2.decision(X, boxes), m.decision(X, boxes), rtol=1e-6)
    # a plain model ignores the boxes
    p = LinearModel(w[:d], 0.4, -1.0, 0.0)
    assert not p.blended and p.dim == d
    np.testing.assert_allclose(p.decision(X, boxes), X @ w[:d] + 0.4, rtol=1e-6)


def test_blended_scan_rescoring_and_tracker_term_match_the_descriptor_route():
    """The scanner's per-row templates, the local searches' rescoring and the tracker's posterior all equal the
    blended decision on the windows' descriptors."""
    from omnitrack.track.appearance import SvmAppearance
    from tests.detect.test_svm_scan import _hog_scan

    det0, ex, img, w, spec = _hog_scan()
    rng = np.random.default_rng(3)
    w2 = np.concatenate([w, rng.normal(size=spec.dim).astype(np.float32)])
    from omnitrack.detect.scan import RamDetector

    det = RamDetector(ex, LinearModel(w2, 0.3, -1.0, 0.0, {"blend": dict(BLEND_META)}), scale_steps=1,
                      scale_step=1.2, radial_stride=0.25, angular_stride=0.25, threshold=0.5, nms_iou=0.4)
    v = blend_coordinate(det.boxes)
    assert v.min() < v.max()  # the scan spans more than one viewing coordinate
    S = ex.integral(img)
    X = ex.describe_windows(S, det.windows)
    want = det.model.decision(X, det.boxes)
    f = det.scores(img)
    assert np.all(np.isfinite(f))  # this model carries no cascade
    np.testing.assert_allclose(f, want, atol=3e-4)
    # a plain scan with the top template alone differs (the blend is not a no-op)
    assert np.max(np.abs(f - (X @ w + 0.3))) > 1e-2
    cand = det.boxes[::7]
    np.testing.assert_allclose(det._rescore(S, cand), det.model.decision(ex.describe(S, cand), cand), atol=3e-4)
    app = SvmAppearance(ex, det.model, [img])
    np.testing.assert_allclose(app.posterior(0, cand), det.model.prob(det.model.decision(ex.describe(S, cand), cand)),
                               atol=1e-5)


def test_training_a_blended_model_learns_a_view_dependent_person():
    """People look different from above (feature 0 up) and from the side (feature 1 up); the negatives are the
    same everywhere. A plain linear model has to average the two looks; the blended one keeps both."""
    from sklearn.metrics import average_precision_score

    from omnitrack.detect.svm import train

    rng = np.random.default_rng(5)
    n, d = 1600, 8
    v = rng.uniform(size=n)
    y = np.where(rng.uniform(size=n) < 0.4, 1, -1)
    X = rng.normal(size=(n, d))
    look = np.where(v < 0.5, 0, 1)
    X[y > 0, look[y > 0]] += 2.0
    X[y > 0, 1 - look[y > 0]] -= 1.5  # the other look's feature is low on a person: one template fits badly
    X = X.astype(np.float32)
    kw = dict(c_grid=(0.1, 1.0), cv_folds=3, hard_negative_rounds=0, hard_negatives_per_round=0, platt_holdout=0.2,
              seed=0)
    plain, _ = train(X, y, **kw)
    blend, rep = train(X, y, v=v, **kw)
    assert blend.blended and not plain.blended and len(blend.w) == 2 * d
    assert rep["holdout"]["n_pos"] > 0
    Xt = rng.normal(size=(n, d))
    vt = rng.uniform(size=n)
    yt = np.where(rng.uniform(size=n) < 0.4, 1, -1)
    lt = np.where(vt < 0.5, 0, 1)
    Xt[yt > 0, lt[yt > 0]] += 2.0
    Xt[yt > 0, 1 - lt[yt > 0]] -= 1.5
    boxes = np.array([_box(BLEND_ASPECT_TOP * (BLEND_ASPECT_SIDE / BLEND_ASPECT_TOP) ** t) for t in vt])
    np.testing.assert_allclose(blend_coordinate(boxes), vt, atol=1e-9)
    ap_plain = average_precision_score(yt > 0, plain.decision(Xt))
    ap_blend = average_precision_score(yt > 0, blend.decision(Xt, boxes))
    assert ap_blend > ap_plain + 0.05, (ap_plain, ap_blend)
    # the top template weighs feature 0 above feature 1, the side template the reverse
    w_top, w_side = blend.templates()
    assert w_top[0] > w_top[1] and w_side[1] > w_side[0]
