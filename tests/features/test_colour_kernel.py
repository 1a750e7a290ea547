"""The fused colour one-pass kernel (Dalal–Triggs colour HOG: each pixel's gradient from its strongest channel)
against the numpy colour path, the gray kernel and a naive per-pixel reference, on the named edge cases (image
borders, the mirror centre, θ wrap, ties between channels, equal channels)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.features.descriptors import DescriptorSpec, RamExtractor, colour_gradients
from omnitrack.kernels import ram as K

from .test_ram_kernels import EDGE_CASES, donut_image, lattice


def colour_donut(seed=0, **ikw):
    """Three different channels: the donut with three noise seeds, one channel shifted and one inverted."""
    c0 = donut_image(seed=seed, **ikw)
    c1 = np.roll(donut_image(seed=seed + 1, **ikw), 3, axis=1)
    c2 = 255 - donut_image(seed=seed + 2, **ikw)
    return np.ascontiguousarray(np.stack([c0, c1, c2], axis=2))


def inner_of(lat, img):
    h, w = img.shape[:2]
    y, x = np.divmod(lat.pix, w)
    inner = (x > 0) & (x < w - 1) & (y > 0) & (y < h - 1)
    start = np.searchsorted(lat.pbin[inner], np.arange(lat.nbins + 1)).astype(np.int64)
    return inner, start


def fused(img, lat, fr, ft, k=9):
    inner, start = inner_of(lat, img)
    S = np.full((lat.nr + 1, lat.na + 1, k), np.nan)
    g = np.zeros(img.shape[:2], np.float32)
    K.integral_colour_orientations_into(S, img, lat.pix[inner], start, lat.cosp[inner], lat.sinp[inner],
                                        fr[inner], ft[inner], 0.0, g, g.copy())
    return S


def naive_colour_integral(img, lat, fr, ft, k=9, last_wins=False):
    """Plain per-pixel loops: per-channel central differences in Python ints, the channel with the largest squared
    magnitude (the first one on ties; ``last_wins`` the last, to show the rule matters), radial frame, atan2 mod π,
    linear vote, then the integral by cumulative sums."""
    h, w = img.shape[:2]
    f = img.astype(int)
    H = np.zeros((lat.nbins, k))
    for n, p in enumerate(lat.pix):
        y, x = divmod(int(p), w)
        if x == 0 or y == 0 or x == w - 1 or y == h - 1:
            continue
        best = None
        for ch in range(3):
            gx = f[y, x + 1, ch] - f[y, x - 1, ch]
            gy = f[y + 1, x, ch] - f[y - 1, x, ch]
            m = gx * gx + gy * gy
            if best is None or m > best[2] or (last_wins and m == best[2]):
                best = (gx, gy, m)
        gx, gy, _ = best
        if gx == 0 and gy == 0:
            continue
        c, s = float(lat.cosp[n]), float(lat.sinp[n])
        gr = (gx * c + gy * s) * float(fr[n])
        gt = (gy * c - gx * s) * float(ft[n])
        mag = math.hypot(gr, gt)
        beta = math.atan2(gt, gr) % math.pi
        pos = beta / (math.pi / k) - 0.5
        b0 = math.floor(pos)
        t = pos - b0
        H[lat.pbin[n], b0 % k] += mag * (1 - t)
        H[lat.pbin[n], (b0 + 1) % k] += mag * t
    S = np.zeros((lat.nr + 1, lat.na + 1, k))
    S[1:, 1:] = np.cumsum(np.cumsum(H.reshape(lat.nr, lat.na, k), axis=0), axis=1)
    return S, H


CASES = ["plain", "image_borders", "mirror_centre", "theta_wrap"]


def jacobians(lat, seed, unit):
    if unit:
        one = np.ones(len(lat.pix), np.float32)
        return one, one
    rng = np.random.default_rng(seed)
    return tuple(rng.uniform(0.5, 2.0, (2, len(lat.pix))).astype(np.float32))


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("unit", [True, False])
def test_fused_colour_kernel_is_the_numpy_colour_path_bit_for_bit(case, unit):
    """colour_gradients → the same one-pass rotation/binning/integral gives the fused kernel's S exactly; the
    previous colour path (gradients → bin_orientations_into with math.atan2 → integral_into) to the polynomial
    atan's rounding."""
    ikw, lkw, _ = EDGE_CASES[case]
    img = colour_donut(**ikw)
    lat = lattice(**lkw)
    fr, ft = jacobians(lat, 3, unit)
    got = fused(img, lat, fr, ft)
    gx, gy = colour_gradients(img)
    inner, start = inner_of(lat, img)
    want = np.full_like(got, np.nan)
    K.integral_gradient_orientations_into(want, gx, gy, lat.pix[inner], start, lat.cosp[inner], lat.sinp[inner],
                                          fr[inner], ft[inner])
    np.testing.assert_array_equal(got, want)
    H = np.empty((lat.nbins, 9))
    K.bin_orientations_into(H, gx, gy, lat.pix, lat.pbin, lat.cosp, lat.sinp, fr, ft)
    np.testing.assert_allclose(got, K.integral(H, lat.nr, lat.na), rtol=2e-5, atol=2e-3)
    assert got[-1, -1].sum() > 0


@pytest.mark.parametrize("case", CASES)
def test_fused_colour_kernel_matches_naive_per_pixel_reference(case):
    ikw, lkw, win = EDGE_CASES[case]
    img = colour_donut(seed=7, **ikw)
    lat = lattice(**lkw)
    fr, ft = jacobians(lat, 4, False)
    got = fused(img, lat, fr, ft)
    want, H = naive_colour_integral(img, lat, fr, ft)
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=2e-3)
    # the window of the case read off S (θ wrap: angles 44..51 of 48) equals the naive fine bins summed with wrap
    i0, i1, a0, naw = win[:4]
    cells = K.cell_sums(got, np.array([win], np.int64), 1, 1, True)[0, 0, 0]
    Hg = H.reshape(lat.nr, lat.na, 9)
    ii = np.arange(max(i0, 0), min(i1, lat.nr))
    direct = sum(Hg[ii, a % lat.na].sum(axis=0) for a in range(a0, a0 + naw))
    np.testing.assert_allclose(cells, direct, rtol=2e-5, atol=2e-3)
    if case == "mirror_centre":  # the pixel on the centre has r = 0 (unit vector (1, 0) by convention)
        assert lat.pix.size and np.any(np.hypot(*np.divmod(lat.pix, 48)[::-1] - np.array([[24.0], [24.0]])) == 0)


def test_channel_ties_go_to_the_first_channel():
    """Values in {0..3}: equal squared magnitudes in different directions are common; the kernel takes the lowest
    channel, as colour_gradients does, and that rule changes the histogram."""
    rng = np.random.default_rng(11)
    img = rng.integers(0, 4, (48, 48, 3)).astype(np.uint8)
    lat = lattice()
    fr, ft = jacobians(lat, 0, True)
    got = fused(img, lat, fr, ft)
    want, _ = naive_colour_integral(img, lat, fr, ft)
    other, _ = naive_colour_integral(img, lat, fr, ft, last_wins=True)
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=2e-3)
    assert np.abs(other - want).max() > 1.0  # the tie rule is visible


@pytest.mark.parametrize("case", ["plain", "image_borders", "mirror_centre"])
def test_equal_channels_give_the_gray_kernel_bit_for_bit(case):
    ikw, lkw, _ = EDGE_CASES[case]
    g = donut_image(seed=2, **ikw)
    img = np.ascontiguousarray(np.repeat(g[:, :, None], 3, axis=2))
    lat = lattice(**lkw)
    fr, ft = jacobians(lat, 5, False)
    got = fused(img, lat, fr, ft)
    inner, start = inner_of(lat, img)
    for gray in (g, g.astype(np.float32)):
        want = np.full_like(got, np.nan)
        K.integral_image_orientations_into(want, gray, lat.pix[inner], start, lat.cosp[inner], lat.sinp[inner],
                                           fr[inner], ft[inner])
        np.testing.assert_array_equal(got, want)


def test_extractor_colour_path_uses_the_fused_kernel():
    """The extractor's colour integral is the fused kernel's; a non-8-bit colour frame takes the numpy gradients
    and gives the same histogram; a colour spec on a gray frame is the gray path."""
    c = (31.5, 31.5)
    from omnitrack.features.lattice import PolarLattice

    lat = PolarLattice.build(c, (64, 64), np.linspace(3.0, 31.0, 15), 64)
    kw = dict(cells_radial=4, cells_angular=4, ring_px=1, angle_px=1, context_radial=0.0, context_angular=0.0)
    ex = RamExtractor(DescriptorSpec.make("ram-hog", **kw, colour=True), cam=None, lattice=lat)
    img = colour_donut(size=64, centre=c, seed=4)
    one = np.ones(len(lat.pix), np.float32)
    S = ex.integral(img).copy()
    np.testing.assert_array_equal(S, fused(img, lat, one, one))
    np.testing.assert_array_equal(ex.integral(img.astype(np.float32)), S)
    g = img[:, :, 1].astype(np.float32)
    gray = RamExtractor(DescriptorSpec.make("ram-hog", **kw), cam=None, lattice=lat)
    np.testing.assert_array_equal(ex.integral(g), gray.integral(g))


def test_gray_of_takes_colour_only_when_channels_differ_anywhere():
    """gray_of's channel check samples first: a frame whose channels differ in one pixel off the sample grid is
    still colour; equal channels (thermal video) and a gray spec give float32 gray."""
    from omnitrack.features.sampling import gray_of

    kw = dict(cells_radial=4, cells_angular=4, ring_px=1, angle_px=1, context_radial=0.0, context_angular=0.0)
    spec = DescriptorSpec.make("ram-hog", **kw, colour=True)
    rng = np.random.default_rng(3)
    g = np.repeat(rng.integers(0, 256, (60, 70, 1)).astype(np.uint8), 3, axis=2)
    assert gray_of(g, spec).dtype == np.float32 and gray_of(g, spec).ndim == 2
    one = g.copy()
    one[33, 21, 2] ^= 1  # row 33 is not a multiple of 7: outside the sample
    assert gray_of(one, spec) is one
    assert gray_of(one, DescriptorSpec.make("ram-hog", **kw)).ndim == 2


def test_colour_gradient_image_equals_colour_gradients_inside_and_leaves_the_border():
    """The extractor's colour gradient images (one vectorised pass over the frame) are ``colour_gradients``
    exactly at every interior pixel, ties to the first channel included; border pixels keep what the buffer held."""
    img = colour_donut(size=40, centre=(19.5, 19.5), seed=8)
    img[5, 5] = img[5, 6] = img[5, 4] = img[4, 5] = img[6, 5] = (10, 10, 10)  # flat: zero gradient in every channel
    gx = np.full(img.shape[:2], 7.0, np.float32)
    gy = np.full(img.shape[:2], -7.0, np.float32)
    K.colour_gradient_image_into(img, gx, gy)
    rx, ry = colour_gradients(img)
    np.testing.assert_array_equal(gx[1:-1, 1:-1], rx[1:-1, 1:-1])
    np.testing.assert_array_equal(gy[1:-1, 1:-1], ry[1:-1, 1:-1])
    assert gx[5, 5] == 0.0 and gy[5, 5] == 0.0
    for border in (gx[0], gx[-1], gx[:, 0], gx[:, -1]):
        assert np.all(border == 7.0)
    assert np.abs(rx[1:-1, 1:-1]).sum() > 0


def _at_offset(a, off):
    """A copy of ``a`` whose data starts ``off`` bytes past a 64-byte boundary."""
    buf = np.empty(a.nbytes + 128, np.uint8)
    start = (-buf.ctypes.data) % 64 + off
    b = buf[start:start + a.nbytes].view(a.dtype).reshape(a.shape)
    b[...] = a
    return b


def test_one_pass_kernels_do_not_depend_on_where_the_arrays_lie():
    """The same inputs at different memory alignments give the same histogram bit for bit. With the whole
    fast-math flag set the vectorised loop and its scalar remainder rounded differently and the split moved with
    the addresses, so results changed from run to run (ram.FASTMATH)."""
    lat = lattice()
    rng = np.random.default_rng(5)
    fr = rng.uniform(0.5, 2.0, len(lat.pix)).astype(np.float32)
    ft = rng.uniform(0.5, 2.0, len(lat.pix)).astype(np.float32)
    for img in (donut_image(seed=2).astype(np.float32), colour_donut(seed=3)):
        inner, start = inner_of(lat, img)
        arrays = (lat.pix[inner], lat.cosp[inner], lat.sinp[inner], fr[inner], ft[inner])
        outs = []
        for off in range(0, 64, 4):
            S = np.full((lat.nr + 1, lat.na + 1, 9), np.nan)
            pix, cosp, sinp, a, b = (_at_offset(x, off) for x in arrays)
            if img.ndim == 3:
                g = np.zeros(img.shape[:2], np.float32)
                K.integral_colour_orientations_into(S, _at_offset(img, off), pix, start, cosp, sinp, a, b, 0.0,
                                                    _at_offset(g, off), _at_offset(g, off))
            else:
                K.integral_image_orientations_into(S, _at_offset(img, off), pix, start, cosp, sinp, a, b)
            outs.append(S)
        for S in outs[1:]:
            np.testing.assert_array_equal(S, outs[0])
