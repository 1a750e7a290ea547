import math

import numpy as np
import pytest

from omnitrack.evaluate import matching as M


def naive_polar_iou(a, b, n=400):
    """Rasterise both sectors on a fine (theta, r²) grid: equal cells in r² are equal areas."""
    rmax = max(a[3], b[3])
    th = (np.arange(n * 4) + 0.5) / (n * 4) * 2 * math.pi
    r = np.sqrt((np.arange(n) + 0.5) / n) * rmax
    T, R = np.meshgrid(th, r, indexing="ij")

    def inside(s):
        d = np.abs((T - s[0] + math.pi) % (2 * math.pi) - math.pi)
        return (d <= s[1] / 2) & (R >= s[2]) & (R <= s[3])

    ia, ib = inside(a), inside(b)
    return (ia & ib).sum() / max(1, (ia | ib).sum())


def test_polar_iou_matches_rasterised_reference(rng):
    a = np.c_[rng.uniform(0, 2 * math.pi, 25), rng.uniform(0.1, 1.5, 25), rng.uniform(0, 50, 25), np.zeros(25)]
    a[:, 3] = a[:, 2] + rng.uniform(10, 60, 25)
    b = a + np.c_[rng.normal(0, 0.3, 25), rng.normal(0, 0.2, 25), rng.normal(0, 8, 25), rng.normal(0, 8, 25)]
    b[:, 1] = np.abs(b[:, 1]) + 0.05
    b[:, 2] = np.abs(b[:, 2])
    b[:, 3] = np.maximum(b[:, 3], b[:, 2] + 5)
    b[:, 0] %= 2 * math.pi
    got = M.polar_iou(a, b).diagonal()
    ref = np.array([naive_polar_iou(x, y) for x, y in zip(a, b)])
    assert np.abs(got - ref).max() < 0.01
    assert (got > 0).sum() > 10  # the case is not trivially disjoint


def test_polar_iou_wraps_at_two_pi():
    # the same pair of sectors rotated so they straddle θ = 0 has the same IoU
    a = np.array([[1.0, 0.4, 10, 30]])
    b = np.array([[1.25, 0.4, 12, 30]])
    ref = M.polar_iou(a, b)[0, 0]
    for rot in (-1.1, -1.0, -1.2, 2 * math.pi - 1.05):
        a2, b2 = a.copy(), b.copy()
        a2[0, 0] = (a2[0, 0] + rot) % (2 * math.pi)
        b2[0, 0] = (b2[0, 0] + rot) % (2 * math.pi)
        assert M.polar_iou(a2, b2)[0, 0] == pytest.approx(ref, abs=1e-12)
    # hand value: angular overlap 0.15 of 0.4; radial ∩ [12, 30] ; areas ½·0.4·(30²−10²)=160, ½·0.4·(30²−12²)=151.2
    inter = 0.15 * 0.5 * (30 ** 2 - 12 ** 2)
    assert ref == pytest.approx(inter / (160 + 151.2 - inter))
    # near 0 and near 2π on opposite sides of the seam
    assert M.polar_iou([[0.05, 0.3, 10, 20]], [[2 * math.pi - 0.05, 0.3, 10, 20]])[0, 0] == pytest.approx(0.2 / 0.4)


def test_arc_overlap_two_pieces_and_full_circle():
    # A misses only [π − 0.1, π + 0.1]; B is centred at π with width 1 → overlap in two pieces of 0.4 each
    assert M.arc_overlap(0.0, 2 * math.pi - 0.2, math.pi, 1.0) == pytest.approx(0.8)
    assert M.arc_overlap(0.0, 2 * math.pi, 3.0, 0.7) == pytest.approx(0.7)
    assert M.arc_overlap(0.0, 0.2, math.pi, 0.2) == 0.0
    # symmetric
    assert M.arc_overlap(math.pi, 1.0, 0.0, 2 * math.pi - 0.2) == pytest.approx(0.8)


def test_polar_iou_properties(rng):
    a = np.c_[rng.uniform(0, 6.28, 8), rng.uniform(0.1, 1, 8), rng.uniform(0, 20, 8), rng.uniform(30, 60, 8)]
    iou = M.polar_iou(a, a)
    assert np.allclose(iou.diagonal(), 1.0)
    assert np.allclose(iou, iou.T)
    assert (iou >= 0).all() and (iou <= 1 + 1e-12).all()
    assert M.polar_iou(np.zeros((0, 4)), a).shape == (0, 8)
    # radially disjoint
    assert M.polar_iou([[1, 0.5, 10, 20]], [[1, 0.5, 20, 30]])[0, 0] == 0.0


def test_rotated_iou_against_cv2(rng):
    cv2 = pytest.importorskip("cv2")
    a = np.c_[rng.uniform(0, 100, (150, 2)), rng.uniform(5, 40, (150, 2)), rng.uniform(-90, 90, 150)]
    b = a + np.c_[rng.normal(0, 10, (150, 2)), rng.normal(0, 5, (150, 2)), rng.normal(0, 30, 150)]
    b[:, 2:4] = np.abs(b[:, 2:4]) + 1
    got = M.rotated_iou_elem(a, b)
    ref = []
    for x, y in zip(a, b):
        _, pts = cv2.rotatedRectangleIntersection(((x[0], x[1]), (x[2], x[3]), x[4]), ((y[0], y[1]), (y[2], y[3]), y[4]))
        inter = cv2.contourArea(cv2.convexHull(pts)) if pts is not None and len(pts) > 2 else 0.0
        ref.append(inter / (x[2] * x[3] + y[2] * y[3] - inter))
    assert np.abs(got - np.array(ref)).max() < 1e-4
    assert np.allclose(M.rotated_iou(a[:10], b[:10]).diagonal(), got[:10])


def test_rotated_iou_hand_cases():
    # a 10×20 box and itself rotated by 90° about the centre: the overlap is 10×10 → IoU 100 / 300
    assert M.rotated_iou([[0, 0, 10, 20, 30]], [[0, 0, 10, 20, -60]])[0, 0] == pytest.approx(1 / 3)
    # w/h swapped with angle + 90 is the same rectangle
    assert M.rotated_iou([[5, 5, 10, 20, 30]], [[5, 5, 20, 10, -60]])[0, 0] == pytest.approx(1.0)
    # unit squares offset by half a side
    assert M.rotated_iou([[0, 0, 2, 2, 0]], [[1, 0, 2, 2, 0]])[0, 0] == pytest.approx(2 / 6)
    assert M.rotated_iou([[0, 0, 2, 2, 0]], [[10, 0, 2, 2, 0]])[0, 0] == 0.0
    # a square rotated 45° inside a larger one: intersection = the smaller area
    assert M.rotated_iou([[0, 0, 10, 10, 0]], [[0, 0, 4, 4, 45]])[0, 0] == pytest.approx(16 / 100)


def test_aabb_and_centre():
    assert M.aabb_iou([[0, 0, 10, 10]], [[5, 0, 10, 10]])[0, 0] == pytest.approx(50 / 150)
    assert M.aabb_iou([[0, 0, 10, 10]], [[10, 0, 10, 10]])[0, 0] == 0.0
    s = M.centre_similarity([[0, 0]], [[0, 0], [25, 0], [100, 0]], d0=50)
    assert np.allclose(s, [[1.0, 0.5, 0.0]])
    with pytest.raises(ValueError):
        M.centre_similarity([[0, 0]], [[1, 1]], d0=0)


def test_pairwise_similarity_dispatch(rng):
    a = np.c_[rng.uniform(0, 6.28, 5), rng.uniform(0.1, 1, 5), rng.uniform(0, 20, 5), rng.uniform(30, 60, 5)]
    assert np.allclose(M.pairwise_similarity("polar", a, a[:3]), M.polar_iou(a, a[:3]))
    with pytest.raises(ValueError, match="unknown match kind"):
        M.pairwise_similarity("circle", a, a)


def test_matching_helpers():
    sim = np.array([[0.9, 0.6], [0.8, 0.1]])
    r, c = M.hungarian_match(sim, 0.5)
    assert sorted(zip(r.tolist(), c.tolist())) == [(0, 1), (1, 0)]  # total 1.4 beats 0.9 + nothing
    # greedy: column 0 first takes row 0 (0.9), then column 1 finds only row 1 (0.1 < 0.5) → unmatched
    assert M.greedy_match(sim, 0.5).tolist() == [0, -1]
    assert M.greedy_match(sim, 0.5, order=[1, 0]).tolist() == [1, 0]
    r, c = M.hungarian_match(np.array([[0.4]]), 0.5)
    assert len(r) == 0
