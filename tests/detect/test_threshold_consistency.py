"""Issue 5: the detections at posterior ≥ p do not depend on the threshold the scan ran with, and near-duplicate
boxes of one person (beside / inside a stronger box, low IoU because the angular widths differ) are suppressed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.detect.scan import RamDetector, nms, suppress_duplicates
from omnitrack.detect.svm import LinearModel
from omnitrack.features.descriptors import DescriptorSpec, RamExtractor
from omnitrack.features.lattice import PolarLattice

from .test_svm_scan import _Cam, _sizes

WIDTHS = (0.8, 0.9, 1.0, 1.1, 1.25)
SHIFTS = (-0.1, 0.0, 0.1)


@pytest.fixture(scope="module")
def scan_setup():
    cam = _Cam()
    lat = PolarLattice.build(cam.centre, cam.image_size, np.linspace(6.0, 46.0, 41), 240)
    spec = DescriptorSpec.make("ram-hog", cells_radial=8, cells_angular=4, ring_px=1, angle_px=1,
                               context_radial=0.1, context_angular=0.2)
    ex = RamExtractor(spec, cam, _sizes(14.0, 30.0), lattice=lat)
    rng = np.random.default_rng(7)
    w = rng.normal(size=spec.dim).astype(np.float32)
    # b = -2: the scan's raw windows all sit below posterior 0.5, only the local search lifts some above it
    model = LinearModel(w, -2.0, -1.0, 0.0)
    imgs = [rng.integers(0, 255, (96, 96)).astype(np.uint8) for _ in range(4)]
    return ex, model, imgs


def _det(ex, model, threshold, **kw):
    return RamDetector(ex, model, scale_steps=1, scale_step=1.2, radial_stride=0.25, angular_stride=0.25,
                       threshold=threshold, nms_iou=0.4, width_search=WIDTHS, shift_search=SHIFTS, **kw)


def test_detections_above_p_do_not_depend_on_the_scan_threshold(scan_setup):
    ex, model, imgs = scan_setup
    n_hi = 0
    for p in (0.3, 0.5, 0.8):
        at_p = _det(ex, model, p)
        for q in (0.02, 0.1):
            low = _det(ex, model, q)
            for img in imgs:
                b, f, pr = at_p.detect(img)
                lb, lf, lp = low.detect(img)
                m = lp >= p
                assert np.all(pr >= p)
                assert len(b) == int(m.sum())
                np.testing.assert_allclose(b, lb[m], atol=1e-12)
                np.testing.assert_allclose(f, lf[m], atol=1e-12)
                n_hi += len(b)
    assert n_hi > 0  # the property is not vacuous


def test_the_old_behaviour_floor_at_the_threshold_is_inconsistent(scan_setup):
    """With the floor at the threshold (the old behaviour) the local search never sees the candidates it would
    lift above p: the property above would fail — the test of it can fail."""
    ex, model, imgs = scan_setup
    old = _det(ex, model, 0.5, floor_prob=0.5)
    new = _det(ex, model, 0.5)
    n_old = sum(len(old.detect(g)[0]) for g in imgs)
    n_new = sum(len(new.detect(g)[0]) for g in imgs)
    assert n_new > n_old


def _boxes():
    A = [1.0, 0.40, 20.0, 50.0]  # the person
    return np.array([
        A,
        [1.12, 0.15, 22.0, 48.0],  # a narrow box inside A, centre inside: IoU < 0.4 but a duplicate
        [3.0, 0.40, 20.0, 50.0],  # another person
        [1.25, 0.20, 20.0, 50.0],  # beside A, centre outside A's sector, a quarter of it in A
        [0.05, 0.40, 20.0, 50.0],  # a person on the seam
        [2 * math.pi - 0.05, 0.12, 20.0, 50.0],  # a duplicate of it across θ = 0
    ])


def test_containment_suppresses_near_duplicates_nms_does_not():
    b = _boxes()
    s = np.array([0.9, 0.8, 0.7, 0.6, 0.85, 0.5])
    assert sorted(nms(b, s, 0.4)) == [0, 1, 2, 3, 4, 5]  # IoU alone keeps every one
    keep = suppress_duplicates(b, s, 0.4, 0.5)
    assert list(keep) == [0, 4, 2, 3]  # descending score; 1 (inside 0) and 5 (inside 4 across the seam) gone
    # centre outside the stronger sector: kept even when the overlap share is above the fraction
    assert 3 in suppress_duplicates(b, s, 0.4, 0.2)
    # suppression is by stronger boxes only: the narrow box stronger than the wide one keeps both (the wide
    # one's centre is not inside the narrow sector)
    s2 = s.copy()
    s2[1] = 0.95
    assert {0, 1} <= set(suppress_duplicates(b, s2, 0.4, 0.5).tolist())
    # contain_frac >= 1 turns the rule off
    assert sorted(suppress_duplicates(b, s, 0.4, 1.0)) == [0, 1, 2, 3, 4, 5]
    assert len(suppress_duplicates(np.zeros((0, 4)), np.zeros(0), 0.4, 0.5)) == 0


def test_suppression_without_containment_is_nms_and_commutes_with_a_score_cut():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = 40
        b = np.column_stack([rng.uniform(0, 2 * math.pi, n), rng.uniform(0.1, 0.6, n),
                             rng.uniform(10, 30, n), rng.uniform(35, 60, n)])
        s = rng.normal(size=n)
        np.testing.assert_array_equal(suppress_duplicates(b, s, 0.4, 1.0), nms(b, s, 0.4))
        keep = suppress_duplicates(b, s, 0.3, 0.5)
        cut = np.quantile(s, 0.5)
        hi = np.nonzero(s >= cut)[0]
        np.testing.assert_array_equal(keep[s[keep] >= cut], hi[suppress_duplicates(b[hi], s[hi], 0.3, 0.5)])


def test_bad_floor_or_containment_is_refused(scan_setup):
    from omnitrack.errors import ConfigError

    ex, model, _ = scan_setup
    with pytest.raises(ConfigError, match="floor_prob"):
        _det(ex, model, 0.5, floor_prob=0.0)
    with pytest.raises(ConfigError, match="contain_frac"):
        _det(ex, model, 0.5, contain_frac=-1.0)
