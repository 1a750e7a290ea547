"""The speed-path kernels of the RAM scan (issue 5) against the kernels and naive references they replace:
``scan_rows_into`` (the whole scan in one call, survivors' cells in column runs) against ``scan_row`` row by row
and against per-window descriptors dotted with the weights; ``hog_scores`` (cells → blocks → dot product without a
descriptor matrix) against ``hog_windows(...) @ w + b`` and the naive per-pixel HOG."""

from __future__ import annotations

import numpy as np
import pytest

from omnitrack.kernels import ram as K
from tests.features.test_ram_kernels import (donut_image, hog_scan_setup, integral_of, lattice, naive_hog,
                                         naive_window_cells)


def _rows_setup(block_stride, flip_r, seed=3):
    S, lat, ncr, nca, block, clip, k, nbr, nba, blen, W, b = hog_scan_setup(seed, seed + 10, block_stride)
    # rows of different widths (fractional column edges, 13 and 7 of 48 bins), one reaching past the outer ring,
    # one starting inside the inner edge; angular steps 1 and 2 (so some columns start no window)
    rows = np.array([[2, 11, 13, 1], [0, 6, 7, 2], [5, 14, 20, 1], [-1, 5, 48, 2]], np.int64)
    starts, offsets, wins = [], [0], []
    for i0, i1, ncols, step in rows:
        st = np.arange(0, ncols, step, dtype=np.int64)
        starts.append(st)
        offsets.append(offsets[-1] + len(st))
        w = np.zeros((len(st), 7), np.int64)
        w[:, 0], w[:, 1], w[:, 2], w[:, 3], w[:, 4], w[:, 6] = i0, i1, st * lat.na, nca * lat.na, flip_r, ncols
        wins.append(w)
    return (S, rows, np.asarray(offsets, np.int64), np.concatenate(starts), np.concatenate(wins), ncr, nca, block,
            clip, W, b, nbr, nba, blen)


@pytest.mark.parametrize("flip_r", [0, 1])
@pytest.mark.parametrize("block_stride", [1, 2])
@pytest.mark.parametrize("cascade", [False, True])
def test_scan_rows_into_equals_row_by_row_scan_and_descriptors(flip_r, block_stride, cascade):
    S, rows, offsets, starts, win, ncr, nca, block, clip, W, b, nbr, nba, blen = _rows_setup(block_stride, flip_r)
    X = K.hog_windows(S, win, ncr, nca, block, block_stride, clip, 1e-3).astype(np.float64)
    Wf = W.reshape(-1).astype(np.float64)
    full = X @ Wf + b
    if cascade:
        stage1 = np.array([0, nbr - 1], np.int64)
        dims = (stage1[:, None] * nba * blen + np.arange(nba * blen)).ravel()
        part = X[:, dims] @ Wf[dims] + b
        # few survivors (their cells come in short runs, some wrapping); the threshold halfway between two
        # partial scores, so float rounding cannot decide a window
        q = np.sort(part)
        j = int(0.8 * len(q))
        j += int(np.argmax(np.diff(q[j:j + 4])))
        t1 = np.float32(0.5 * (q[j] + q[j + 1]))
    else:
        stage1, t1, part = np.zeros(0, np.int64), np.float32(-np.inf), None
    out = np.full(len(starts), np.nan, np.float32)
    K.scan_rows_into(S, rows, offsets, starts, ncr, nca, block, block_stride, clip, 1e-3, bool(flip_r), True,
                     np.ascontiguousarray(W[None]), np.zeros(len(rows), np.int64), b, stage1, t1, out)
    ref = np.full(len(starts), np.nan, np.float32)
    for r, (i0, i1, ncols, _) in enumerate(rows):
        o0, o1 = offsets[r], offsets[r + 1]
        K.scan_row(S, int(i0), int(i1), int(ncols), ncr, nca, block, block_stride, clip, 1e-3, bool(flip_r), True,
                   W, b, starts[o0:o1], ref[o0:o1], stage1, t1)
    assert not np.isnan(out).any()
    passed = np.isfinite(out)
    np.testing.assert_array_equal(passed, np.isfinite(ref))
    np.testing.assert_allclose(out[passed], ref[passed], rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(out[passed], full[passed], atol=2e-4)
    if cascade:
        assert 0 < passed.sum() < 0.5 * len(out)
        margin = np.abs(part - t1) > 1e-4
        np.testing.assert_array_equal(passed[margin], part[margin] >= t1)
    else:
        assert passed.all()


@pytest.mark.parametrize("block_stride", [1, 2])
def test_scan_rows_into_scores_each_row_with_its_own_weight_set(block_stride):
    """Per-row weight sets (a view-blended model's template at each row's viewing coordinate): each row's scores
    are its windows' descriptors dotted with that row's set, and a set used by no row changes nothing."""
    S, rows, offsets, starts, win, ncr, nca, block, clip, W, b, nbr, nba, blen = _rows_setup(block_stride, 0)
    rng = np.random.default_rng(4)
    Ws = np.ascontiguousarray(np.stack([W, rng.normal(size=W.shape).astype(np.float32),
                                        rng.normal(size=W.shape).astype(np.float32)]))
    row_w = np.array([2, 0, 1, 2], np.int64)
    out = np.full(len(starts), np.nan, np.float32)
    K.scan_rows_into(S, rows, offsets, starts, ncr, nca, block, block_stride, clip, 1e-3, False, True, Ws, row_w,
                     b, np.zeros(0, np.int64), np.float32(-np.inf), out)
    X = K.hog_windows(S, win, ncr, nca, block, block_stride, clip, 1e-3).astype(np.float64)
    for r in range(len(rows)):
        o0, o1 = offsets[r], offsets[r + 1]
        want = X[o0:o1] @ Ws[row_w[r]].reshape(-1).astype(np.float64) + b
        np.testing.assert_allclose(out[o0:o1], want, atol=2e-4)
    # the rows scored with set 0 match the single-set call
    one = np.full(len(starts), np.nan, np.float32)
    K.scan_rows_into(S, rows, offsets, starts, ncr, nca, block, block_stride, clip, 1e-3, False, True,
                     np.ascontiguousarray(W[None]), np.zeros(len(rows), np.int64), b, np.zeros(0, np.int64),
                     np.float32(-np.inf), one)
    np.testing.assert_array_equal(out[offsets[1]:offsets[2]], one[offsets[1]:offsets[2]])


def _random_windows(rng, lat, n, ncr, nca):
    """Windows of every kind the local search hands the kernel: 6 or 7 columns, flips, angles wrapping below 0 and
    past na, rings partly outside the lattice."""
    w = np.zeros((n, 7), np.int64)
    w[:, 0] = rng.integers(-2, lat.nr - ncr // 2, n)
    w[:, 1] = w[:, 0] + rng.integers(ncr // 2, ncr + 6, n)
    w[:, 3] = rng.integers(nca, lat.na, n)
    w[:, 2] = rng.integers(-lat.na, 2 * lat.na, n)
    w[:, 4] = rng.integers(0, 2, n)
    w[:, 5] = rng.integers(0, 2, n)
    w[:, 6] = rng.integers(1, 4, n)
    return w


@pytest.mark.parametrize("block_stride,clip", [(1, 0.2), (2, 1.0)])
def test_hog_scores_equal_descriptors_dot_weights(block_stride, clip):
    img = donut_image(seed=5)
    lat = lattice()
    S = integral_of(img, lat)
    ncr, nca, block = 8, 4, 2
    rng = np.random.default_rng(11)
    win = _random_windows(rng, lat, 60, ncr, nca)
    d = K.hog_dim(ncr, nca, 9, block, block_stride)
    w = rng.normal(size=d).astype(np.float32)
    b = 0.3
    want = K.hog_windows(S, win, ncr, nca, block, block_stride, clip, 1e-3).astype(np.float64) @ w + b
    got = K.hog_scores(S, win, ncr, nca, block, block_stride, clip, 1e-3, w, b)
    assert got.dtype == np.float64 and got.shape == (60,)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-5)
    # 6-column windows (no den) are the same as den = 1
    got6 = K.hog_scores(S, np.ascontiguousarray(win[:, :6]), ncr, nca, block, block_stride, clip, 1e-3, w, b)
    w1 = win.copy()
    w1[:, 6] = 1
    np.testing.assert_allclose(got6, K.hog_scores(S, w1, ncr, nca, block, block_stride, clip, 1e-3, w, b), rtol=0,
                               atol=0)
    assert len(K.hog_scores(S, np.zeros((0, 7), np.int64), ncr, nca, block, block_stride, clip, 1e-3, w, b)) == 0


def test_hog_scores_match_the_naive_per_pixel_hog():
    """Against the per-pixel reference (no integral histogram, no kernel): cells summed pixel by pixel, blocks
    L2-Hys normalised in numpy, dotted with the weights."""
    img = donut_image(seed=7)
    lat = lattice()
    S = integral_of(img, lat)
    ncr, nca = 4, 2
    rng = np.random.default_rng(12)
    w = rng.normal(size=K.hog_dim(ncr, nca, 9, 2, 1)).astype(np.float32)
    for win in ([1, 9, 3, 24, 0, 0], [2, 10, 40, 16, 1, 0], [0, 12, -8, 20, 0, 1]):
        win = np.array(win, np.int64)
        cells = naive_window_cells(img, lat.centre, lat.edges, lat.na, win, ncr, nca, 9)
        want = float(naive_hog(cells, 2, 1, 0.2) @ w.astype(np.float64) + 0.3)
        got = K.hog_scores(S, win[None], ncr, nca, 2, 1, 0.2, 1e-3, w, 0.3)[0]
        assert got == pytest.approx(want, abs=5e-4)


def test_detector_split_timings_add_up_and_searches_score_real_windows():
    """The detector's post-processing timings: ``nms`` is the sum of its parts; the fused rescoring of the local
    searches gives the descriptor route's scores of the same boxes."""
    from tests.detect.test_svm_scan import _hog_scan

    det, ex, img, w, spec = _hog_scan(width_search=(0.8, 1.0, 1.25), shift_search=(-0.1, 0.0, 0.1))
    tm: dict = {}
    boxes, f, p = det.detect(img, tm)
    parts = ("post.nms", "post.local", "post.radial", "post.boxreg", "post.suppress")
    assert all(k in tm for k in parts + ("nms", "lookups+svm"))
    assert sum(tm[k] for k in parts) == pytest.approx(tm["nms"], rel=1e-6, abs=1e-7)
    assert len(boxes)
    S = ex.integral(img)
    np.testing.assert_allclose(det._rescore(S, boxes), ex.describe(S, boxes) @ w + 0.3, atol=1e-4)
