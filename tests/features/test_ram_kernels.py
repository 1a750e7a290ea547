"""RAM kernels against naive references (plain loops over the pixels inside each sector) on named edge cases, and
the invariances the descriptors promise (90° rotation, polarity, contrast)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.features.descriptors import DescriptorSpec, RamExtractor
from omnitrack.features.lattice import PolarLattice, quadrant_angle_bin
from omnitrack.kernels import ram as K

TWO_PI = 2 * math.pi


# ------------------------------------------------------------------------------------------------ naive references
def naive_gradients(img):
    f = np.asarray(img, float)
    gx = np.zeros_like(f)
    gy = np.zeros_like(f)
    h, w = f.shape
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            gx[y, x] = f[y, x + 1] - f[y, x - 1]
            gy[y, x] = f[y + 1, x] - f[y - 1, x]
    return gx, gy


def naive_cell(img, centre, edges, na, r_lo_idx, r_hi_idx, a_lo, a_hi, k, jr=None):
    """Orientation histogram of the pixels inside one sector: rings [r_lo_idx, r_hi_idx) (clamped to the lattice),
    angle bins [a_lo, a_hi) (integers, may wrap or exceed na). Plain loop over every pixel of the image."""
    gx, gy = naive_gradients(img)
    nr = len(edges) - 1
    i0, i1 = max(0, min(r_lo_idx, nr)), max(0, min(r_hi_idx, nr))
    hist = np.zeros(k)
    if i1 <= i0:
        return hist
    r_lo, r_hi = edges[i0], edges[i1]
    d = TWO_PI / na
    h, w = img.shape
    for y in range(h):
        for x in range(w):
            dx, dy = x - centre[0], y - centre[1]
            r = math.hypot(dx, dy)
            if not (r_lo <= r < r_hi):
                continue
            th = math.atan2(dy, dx) % TWO_PI
            b = int(math.floor(th / d))
            # is angle bin b among a_lo .. a_hi-1 (mod na), counting multiplicity for windows longer than 2π?
            mult = sum(1 for a in range(a_lo, a_hi) if a % na == b)
            if not mult:
                continue
            if gx[y, x] == 0 and gy[y, x] == 0:
                continue
            c, s = (dx / r, dy / r) if r > 0 else (1.0, 0.0)
            g_r = gx[y, x] * c + gy[y, x] * s
            g_t = gy[y, x] * c - gx[y, x] * s
            mag = math.hypot(g_r, g_t)
            beta = math.atan2(g_t, g_r) % math.pi
            pos = beta / (math.pi / k) - 0.5
            b0 = math.floor(pos)
            f = pos - b0
            hist[b0 % k] += mult * mag * (1 - f)
            hist[(b0 + 1) % k] += mult * mag * f
    return hist


def naive_window_cells(img, centre, edges, na, win, ncr, nca, k):
    i0, i1, a0, naw, fr, fa = (int(v) for v in win)
    cells = np.zeros((ncr, nca, k))
    for u in range(ncr):
        r0 = i0 + int(math.floor(u * (i1 - i0) / ncr + 0.5))
        r1 = i0 + int(math.floor((u + 1) * (i1 - i0) / ncr + 0.5))
        for v in range(nca):
            c0 = a0 + int(math.floor(v * naw / nca + 0.5))
            c1 = a0 + int(math.floor((v + 1) * naw / nca + 0.5))
            hist = naive_cell(img, centre, edges, na, r0, r1, c0, c1, k)
            uu = ncr - 1 - u if fr else u
            vv = nca - 1 - v if fa else v
            cells[uu, vv] = hist[::-1] if fr != fa else hist
    return cells


def naive_hog(cells, block, stride, clip, eps=1e-3):
    ncr, nca, k = cells.shape
    out = []
    for br in range(0, ncr - block + 1, stride):
        for ba in range(0, nca - block + 1, stride):
            v = cells[br:br + block, ba:ba + block].reshape(-1).copy()
            v = v / math.sqrt(np.sum(v * v) + eps * eps)
            if clip < 1:
                v = np.minimum(v, clip)
                v = v / math.sqrt(np.sum(v * v) + eps * eps)
            out.append(v)
    return np.concatenate(out)


# ------------------------------------------------------------------------------------------------------ fixtures
def donut_image(size=48, centre=(23.3, 23.7), seed=0, dtype=np.uint8):
    """Radial blobs (people-like ellipses along rays) in a textured donut, plus noise."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    img = 60 + 20 * np.sin(xx / 3.0) * np.cos(yy / 5.0)
    for th, r in ((0.05, 14.0), (2.0, 10.0), (4.0, 17.0), (TWO_PI - 0.1, 8.0)):
        cx, cy = centre[0] + r * math.cos(th), centre[1] + r * math.sin(th)
        u = (xx - cx) * math.cos(th) + (yy - cy) * math.sin(th)
        v = -(xx - cx) * math.sin(th) + (yy - cy) * math.cos(th)
        img += 120 * ((u / 5.0) ** 2 + (v / 2.0) ** 2 < 1)
    img += rng.normal(0, 6, img.shape)
    return np.clip(img, 0, 255).astype(dtype)


def lattice(size=48, centre=(23.3, 23.7), r0=2.0, r1=26.0, nr=12, na=48):
    return PolarLattice.build(centre, (size, size), np.linspace(r0, r1, nr + 1), na)


def integral_of(img, lat, k=9):
    gx, gy = K.gradients(img)
    ones = np.ones(len(lat.pix), np.float32)
    H = K.bin_orientations(gx, gy, lat.pix, lat.pbin, lat.cosp, lat.sinp, ones, ones, lat.nbins, k)
    return K.integral(H, lat.nr, lat.na)


# --------------------------------------------------------------------------------------------------------- tests
def test_gradients_match_naive_and_take_uint8():
    img = donut_image()
    gx, gy = K.gradients(img)
    ngx, ngy = naive_gradients(img)
    np.testing.assert_array_equal(gx, ngx)
    np.testing.assert_array_equal(gy, ngy)
    # uint8 input: differences are signed, no wrap-around at 0/255
    img2 = np.zeros((5, 5), np.uint8)
    img2[:, 3:] = 255
    gx2, _ = K.gradients(img2)
    assert gx2[2, 2] == 255 and gx2[2, 3] == 255 and gx2[2, 1] == 0


def test_lookup_table_puts_each_pixel_in_its_sector():
    lat = lattice()
    w = lat.image_size[0]
    y, x = np.divmod(lat.pix, w)
    dx, dy = x - lat.centre[0], y - lat.centre[1]
    r = np.hypot(dx, dy)
    ring, abin = np.divmod(lat.pbin, lat.na)
    assert np.all((lat.edges[ring] <= r) & (r < lat.edges[ring + 1]))
    th = np.mod(np.arctan2(dy, dx), TWO_PI)
    assert np.all(abin == np.floor(th / lat.dtheta).astype(int))
    # pixels outside the annulus are in no bin
    assert len(lat.pix) == int(np.sum((r >= 2.0) & (r < 26.0)))


def test_integral_matches_direct_sums():
    img = donut_image()
    lat = lattice()
    gx, gy = K.gradients(img)
    ones = np.ones(len(lat.pix), np.float32)
    H = K.bin_orientations(gx, gy, lat.pix, lat.pbin, lat.cosp, lat.sinp, ones, ones, lat.nbins, 9)
    S = K.integral(H, lat.nr, lat.na)
    Hg = H.reshape(lat.nr, lat.na, 9)
    for (i, a) in [(0, 0), (3, 7), (12, 48), (5, 48), (12, 1)]:
        np.testing.assert_allclose(S[i, a], Hg[:i, :a].sum(axis=(0, 1)), rtol=1e-12, atol=1e-9)


EDGE_CASES = {
    # name: (image kwargs, lattice kwargs, window (i0, i1, a0, naw, flip_r, flip_a))
    "plain": ({}, {}, (3, 11, 10, 8, 0, 0)),
    "theta_wrap": ({}, {}, (2, 10, 44, 8, 0, 0)),
    "negative_start_wraps": ({}, {}, (2, 10, -5, 8, 0, 0)),
    "start_beyond_2pi": ({}, {}, (2, 10, 50, 8, 0, 0)),
    "mirror_centre": ({"centre": (24.0, 24.0)}, {"centre": (24.0, 24.0), "r0": 0.0}, (0, 8, 20, 16, 0, 0)),
    "image_borders": ({"centre": (10.2, 38.6)}, {"centre": (10.2, 38.6), "r1": 40.0, "nr": 10}, (4, 10, 12, 20, 0, 0)),
    "crosses_annulus_outer": ({}, {}, (6, 16, 5, 8, 0, 0)),
    "crosses_annulus_inner": ({}, {}, (-3, 5, 30, 8, 0, 0)),
    "whole_circle": ({}, {}, (4, 8, 0, 48, 0, 0)),
    "flip_radial": ({}, {}, (3, 11, 10, 8, 1, 0)),
    "flip_angular": ({}, {}, (3, 11, 46, 8, 0, 1)),
    "flip_both": ({}, {}, (3, 11, 10, 8, 1, 1)),
}


@pytest.mark.parametrize("case", sorted(EDGE_CASES))
def test_cells_and_hog_match_naive(case):
    ikw, lkw, win = EDGE_CASES[case]
    img = donut_image(**ikw)
    lat = lattice(**lkw)
    S = integral_of(img, lat)
    ncr, nca = 4, 4
    got = K.cell_sums(S, np.array([win], np.int64), ncr, nca, True)[0]
    want = naive_window_cells(img, lat.centre, lat.edges, lat.na, win, ncr, nca, 9)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-4)  # float32 radial unit vectors
    hog = K.hog_windows(S, np.array([win], np.int64), ncr, nca, 2, 1, 0.2, 1e-3)[0]
    np.testing.assert_allclose(hog, naive_hog(want, 2, 1, 0.2), atol=1e-5)
    if case == "crosses_annulus_outer":
        assert np.all(got[-1] == 0)  # rings beyond the lattice are empty
    if case == "mirror_centre":
        assert got.sum() > 0


def test_uint8_and_float_input_agree():
    img = donut_image()
    lat = lattice()
    np.testing.assert_allclose(integral_of(img, lat), integral_of(img.astype(np.float32), lat), rtol=1e-12)


def test_haar_matches_naive_cell_means():
    img = donut_image()
    lat = lattice()
    H = K.bin_values(img, lat.pix, lat.pbin, lat.nbins)
    S = K.integral(H, lat.nr, lat.na)
    win = np.array([[2, 10, 44, 8, 0, 0]], np.int64)
    ncr, nca = 4, 4
    cells = K.cell_sums(S, win, ncr, nca, False)[0]
    # naive cell means
    w = lat.image_size[0]
    means = np.zeros((ncr, nca))
    for u in range(ncr):
        for v in range(nca):
            r0, r1 = 2 + 2 * u, 4 + 2 * u
            bins = [(44 + 2 * v + j) % 48 for j in range(2)]
            vals = [img[p // w, p % w] for p, q in zip(lat.pix, lat.pbin)
                    if r0 <= q // 48 < r1 and q % 48 in bins]
            means[u, v] = np.mean(vals)
    np.testing.assert_allclose(cells[..., 0] / cells[..., 1], means, rtol=1e-12)
    got = K.haar_windows(S, win, ncr, nca, 0.2, 1e-3)[0]
    m = means - cells[..., 0].sum() / cells[..., 1].sum()
    feats = []
    for u in range(ncr - 1):
        for v in range(nca - 1):
            a, b, c, d = m[u, v], m[u, v + 1], m[u + 1, v], m[u + 1, v + 1]
            feats += [abs(c + d - a - b), abs(b + d - a - c), abs(a - b - c + d)]
    q = [[m[2 * i:2 * i + 2, 2 * j:2 * j + 2].sum() for j in range(2)] for i in range(2)]
    feats += [abs(q[1][0] + q[1][1] - q[0][0] - q[0][1]), abs(q[0][1] + q[1][1] - q[0][0] - q[1][0]),
              abs(q[0][0] - q[0][1] - q[1][0] + q[1][1])]
    feats += list(np.abs(m).ravel())
    np.testing.assert_allclose(got, naive_hog(np.array(feats).reshape(1, 1, -1), 1, 1, 0.2), atol=2e-6)


def test_quadrant_angle_bins_are_exactly_rotation_equivariant():
    rng = np.random.default_rng(1)
    dx, dy = rng.normal(size=(2, 1000))
    dx[:4], dy[:4] = [1, 0, -1, 0], [0, 1, 0, -1]  # exactly on the axes
    b = quadrant_angle_bin(dx, dy, 64)
    b90 = quadrant_angle_bin(-dy, dx, 64)  # rotated by +90°
    np.testing.assert_array_equal(b90, (b + 16) % 64)


@pytest.mark.parametrize("descriptor", ["ram-hog", "ram-gradcode", "ram-haar"])
@pytest.mark.parametrize("smooth,dtype,atol", [(0.0, np.uint8, 1e-6), (1.2, np.float32, 1e-4)])
def test_rotating_the_frame_by_90_degrees_shifts_the_descriptor_by_90_degrees(descriptor, smooth, dtype, atol):
    """Exact without pre-smoothing; with it, the isotropic Gaussian swaps its row and column passes on the rotated
    frame, so only float rounding differs."""
    size = 64
    c = ((size - 1) / 2, (size - 1) / 2)
    img = donut_image(size=size, centre=c, seed=3).astype(dtype)
    lat = PolarLattice.build(c, (size, size), np.linspace(3.0, 31.0, 15), 64)
    spec = DescriptorSpec.make(descriptor, cells_radial=4, cells_angular=2, ring_px=1, angle_px=1,
                               context_radial=0.0, context_angular=0.0, smooth=smooth)
    ex = RamExtractor(spec, cam=None, lattice=lat)
    # np.rot90(k=-1) turns the array clockwise on screen: in omnitrack's θ = atan2(y − cy, x − cx) this moves
    # every pixel from θ to θ + 90°
    rot = np.ascontiguousarray(np.rot90(img, k=-1))
    yy, xx = 40, 20
    th = math.atan2(yy - c[1], xx - c[0])
    assert rot[xx, size - 1 - yy] == img[yy, xx]  # (x, y) → (H−1−y, x)
    wins = np.array([[2, 12, a0, 10, 0, 0] for a0 in (0, 7, 20, 60)], np.int64)
    d0 = ex.describe_windows(ex.integral(img), wins)
    wins90 = wins.copy()
    wins90[:, 2] += 16
    d1 = ex.describe_windows(ex.integral(rot), wins90)
    np.testing.assert_allclose(d1, d0, atol=atol)
    assert np.abs(d0).sum() > 0 and th  # non-trivial


@pytest.mark.parametrize("descriptor", ["ram-hog", "ram-gradcode", "ram-haar"])
def test_descriptors_ignore_polarity_and_contrast(descriptor):
    img = donut_image().astype(np.float32)
    lat = lattice()
    spec = DescriptorSpec.make(descriptor, cells_radial=4, cells_angular=4, ring_px=1, angle_px=1,
                               context_radial=0.0, context_angular=0.0)
    ex = RamExtractor(spec, cam=None, lattice=lat)
    wins = np.array([[2, 10, 44, 8, 0, 0], [3, 11, 10, 8, 0, 1]], np.int64)
    d = ex.describe_windows(ex.integral(img), wins)
    d_inv = ex.describe_windows(ex.integral(255.0 - img), wins)
    d_con = ex.describe_windows(ex.integral(0.4 * img + 30.0), wins)
    np.testing.assert_allclose(d_inv, d, atol=1e-6)
    np.testing.assert_allclose(d_con, d, atol=2e-3)


def test_polar_nms_matches_naive_greedy_with_wrap():
    from omnitrack.evaluate.matching import polar_iou

    rng = np.random.default_rng(7)
    n = 60
    boxes = np.stack([rng.uniform(0, TWO_PI, n), rng.uniform(0.1, 0.5, n), rng.uniform(10, 60, n),
                      np.zeros(n)], axis=1)
    boxes[:, 3] = boxes[:, 2] + rng.uniform(20, 60, n)
    boxes[:5, 0] = [0.01, TWO_PI - 0.02, 0.03, TWO_PI - 0.05, 3.0]  # straddle θ = 0
    boxes[:4, 2:] = [30, 80]
    scores = rng.normal(size=n)
    order = np.argsort(-scores)
    got = K.polar_nms(boxes, scores, order, 0.4)
    iou = polar_iou(boxes, boxes)
    keep, dead = [], np.zeros(n, bool)
    for i in order:
        if dead[i]:
            continue
        keep.append(i)
        dead |= iou[i] > 0.4
    assert list(got) == keep
    assert sum(1 for i in keep if i < 4) == 1  # the four boxes around θ = 0 are one detection


# ------------------------------------------------------------------------------------------ the fused fast path
def test_unsigned_angle_matches_atan2_mod_pi():
    rng = np.random.default_rng(5)
    gt, gr = rng.normal(size=(2, 5000)) * rng.choice([1e-3, 1.0, 300.0], (2, 5000))
    gt = np.r_[gt, 0.0, 0.0, 1.0, -1.0, 1.0, -1e-9, 2.0]  # the axes, the diagonal, a tiny negative tangent
    gr = np.r_[gr, 1.0, -1.0, 0.0, 0.0, 1.0, -1.0, -2.0]
    got = np.array([K.unsigned_angle(a, b) for a, b in zip(gt, gr)])
    want = np.mod(np.arctan2(gt, gr), math.pi)
    err = np.abs(got - want)
    assert np.all(np.minimum(err, math.pi - err) < 1e-5)
    assert np.all((got >= 0) & (got < math.pi))


@pytest.mark.parametrize("case", ["plain", "image_borders", "mirror_centre"])
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_fused_binning_equals_gradients_then_binning(case, dtype):
    ikw, lkw, _ = EDGE_CASES[case]
    img = donut_image(dtype=dtype, **ikw)
    lat = lattice(**lkw)
    rng = np.random.default_rng(0)
    fr, ft = rng.uniform(0.5, 2.0, (2, len(lat.pix))).astype(np.float32)  # the gradient-coding Jacobians
    gx, gy = K.gradients(img)
    want = K.bin_orientations(gx, gy, lat.pix, lat.pbin, lat.cosp, lat.sinp, fr, ft, lat.nbins, 9)
    got = np.empty_like(want)
    K.bin_image_orientations_into(got, img, lat.pix, lat.pbin, lat.cosp, lat.sinp, fr, ft)
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=2e-3)
    assert got.sum() > 0


@pytest.mark.parametrize("case", ["plain", "image_borders", "mirror_centre"])
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_one_pass_integral_equals_binning_then_integral(case, dtype):
    """The extractor's one-pass kernel (border pixels dropped, no fine histogram, the per-pixel gradients
    vectorised) gives the two-pass integral to float rounding (the same arithmetic, evaluated in SIMD lanes: a few
    ulp per vote, measured ≤ 5e-6 relative)."""
    ikw, lkw, _ = EDGE_CASES[case]
    img = donut_image(dtype=dtype, **ikw)
    lat = lattice(**lkw)
    rng = np.random.default_rng(1)
    fr, ft = rng.uniform(0.5, 2.0, (2, len(lat.pix))).astype(np.float32)
    H = np.empty((lat.nbins, 9))
    K.bin_image_orientations_into(H, img, lat.pix, lat.pbin, lat.cosp, lat.sinp, fr, ft)
    want = K.integral(H, lat.nr, lat.na)
    h, w = img.shape
    y, x = np.divmod(lat.pix, w)
    inner = (x > 0) & (x < w - 1) & (y > 0) & (y < h - 1)
    start = np.searchsorted(lat.pbin[inner], np.arange(lat.nbins + 1))
    got = np.full_like(want, np.nan)
    K.integral_image_orientations_into(got, img, lat.pix[inner], start, lat.cosp[inner], lat.sinp[inner],
                                       fr[inner], ft[inner])
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-6)
    assert want[-1, -1].sum() > 0


def test_lattice_pixels_are_visited_in_bin_order():
    lat = lattice()
    assert np.all(np.diff(lat.pbin) >= 0)


def test_fractional_windows_reduce_to_integer_ones_and_rotate():
    """A window with denominator ``den`` whose bins are multiples of it is the integer window; and a fractional
    window turned by 90° (a0 + den·na/4) describes the rotated frame identically."""
    size = 64
    c = ((size - 1) / 2, (size - 1) / 2)
    img = donut_image(size=size, centre=c, seed=3)
    lat = PolarLattice.build(c, (size, size), np.linspace(3.0, 31.0, 15), 64)
    spec = DescriptorSpec.make("ram-hog", cells_radial=4, cells_angular=4, ring_px=1, angle_px=1,
                               context_radial=0.0, context_angular=0.0)
    ex = RamExtractor(spec, cam=None, lattice=lat)
    S = ex.integral(img).copy()
    w6 = np.array([[2, 12, 5, 12, 0, 0], [2, 12, 60, 8, 1, 1]], np.int64)
    w7 = np.c_[w6[:, :2], 3 * w6[:, 2:4], w6[:, 4:], np.full(2, 3)]
    np.testing.assert_array_equal(ex.describe_windows(S, w7), ex.describe_windows(S, w6))
    # cell corners at round((a0 + v·naw/nca) / den): 64 bins in 11 columns, starting at column 3
    frac = np.array([[2, 12, 3 * 64, 4 * 64, 0, 0, 11]], np.int64)
    cells = K.cell_sums(S, frac, 4, 4, True)[0]
    corners = [int(math.floor((3 + v) * 64 / 11 + 0.5)) for v in range(5)]
    want = K.cell_sums(S, np.array([[2, 12, corners[0], corners[-1] - corners[0], 0, 0]], np.int64), 4, 1, True)
    np.testing.assert_allclose(cells.sum(axis=1), want[0, :, 0], rtol=1e-12)
    for v in range(4):
        one = K.cell_sums(S, np.array([[2, 12, corners[v], corners[v + 1] - corners[v], 0, 0]], np.int64), 4, 1,
                          True)[0, :, 0]
        np.testing.assert_allclose(cells[:, v], one, rtol=1e-12)
    rot = np.ascontiguousarray(np.rot90(img, k=-1))
    frac90 = frac.copy()
    frac90[:, 2] += 11 * 16  # + na/4 bins = 16 · den
    np.testing.assert_allclose(ex.describe_windows(ex.integral(rot), frac90), ex.describe_windows(S, frac), atol=1e-6)


def hog_scan_setup(img_seed: int, w_seed: int, block_stride: int):
    """The integral of a random donut frame and random SVM weights for an 8 × 4-cell, 2 × 2-block window →
    (S, lattice, ncr, nca, block, clip, k, nbr, nba, blen, W, b)."""
    lat = lattice()
    S = integral_of(donut_image(seed=img_seed), lat)
    ncr, nca, block, clip, k = 8, 4, 2, 0.2, 9
    nbr = (ncr - block) // block_stride + 1
    nba = (nca - block) // block_stride + 1
    blen = block * block * k
    W = np.random.default_rng(w_seed).normal(size=(nbr, nba, blen)).astype(np.float32)
    return S, lat, ncr, nca, block, clip, k, nbr, nba, blen, W, np.float32(0.3)


@pytest.mark.parametrize("flip_r", [0, 1])
@pytest.mark.parametrize("block_stride", [1, 2])
def test_scan_row_cascade_equals_per_window_descriptors(flip_r, block_stride):
    """The fused row scan with a cascade (stage-1 cell rows formed whole, the others cell by cell for the windows
    that pass, orientation bins reflected on a radial flip, columns wrapping at θ = 0): each passing window scores
    as its descriptor from :func:`hog_windows` dotted with the weights, and exactly the windows whose stage-1
    partial score is below the threshold are rejected."""
    S, lat, ncr, nca, block, clip, k, nbr, nba, blen, W, b = hog_scan_setup(4, 9, block_stride)
    i0, i1, ncols = 2, 11, 13  # 13 columns of 48 bins: fractional column edges
    starts = np.arange(0, ncols, 1, dtype=np.int64)
    win = np.zeros((ncols, 7), np.int64)
    win[:, 0], win[:, 1], win[:, 2], win[:, 3], win[:, 4], win[:, 6] = i0, i1, starts * lat.na, nca * lat.na, flip_r, ncols
    X = K.hog_windows(S, win, ncr, nca, block, block_stride, clip, 1e-3).astype(np.float64)
    Wf = W.reshape(-1).astype(np.float64)
    full = X @ Wf + b
    stage1 = np.array([1, nbr - 1], np.int64)
    dims = (stage1[:, None] * nba * blen + np.arange(nba * blen)).ravel()
    part = X[:, dims] @ Wf[dims] + b
    t1 = np.float32(np.median(part))
    for st, thr in ((stage1, t1), (np.zeros(0, np.int64), np.float32(-np.inf))):
        out = np.full(ncols, np.nan, np.float32)
        K.scan_row(S, i0, i1, ncols, ncr, nca, block, block_stride, clip, 1e-3, bool(flip_r), True, W, b, starts,
                   out, st, thr)
        passed = np.isfinite(out)
        if len(st):
            assert 0 < passed.sum() < ncols
            margin = np.abs(part - t1) > 1e-4
            np.testing.assert_array_equal(passed[margin], part[margin] >= t1)
        else:
            assert passed.all()
        np.testing.assert_allclose(out[passed], full[passed], atol=2e-4)
