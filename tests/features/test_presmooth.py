"""Pre-smoothing of the frame before the descriptors' gradients (feature spec ``smooth``, config
``extract_features.smooth_px``) and the gradient floor (``min_gradient``): against a naive separable Gaussian and
the two-pass reference, the spec round trip and old specs, the extractor's use of them, and the config error
paths (rotation invariance with smoothing: tests/features/test_ram_kernels.py)."""

from __future__ import annotations

import numpy as np
import pytest

from omnitrack.errors import ConfigError
from omnitrack.features.descriptors import DescriptorSpec, RamExtractor, presmooth
from tests.features.test_ram_kernels import donut_image, lattice


def naive_gaussian(img, sigma, truncate=4.0):
    """Separable Gaussian in float64, replicated borders, truncated where OpenCV truncates for ksize (0, 0):
    ksize = round(2·truncate·σ + 1) rounded up to odd (truncate 4 for float images, 3 for uint8)."""
    r = (int(round(2 * truncate * sigma + 1)) | 1) // 2
    x = np.arange(-r, r + 1, dtype=float)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    a = np.asarray(img, float)
    p = np.pad(a, r, mode="edge")
    rows = sum(g[i] * p[:, i:i + a.shape[1]] for i in range(2 * r + 1))
    return sum(g[i] * rows[i:i + a.shape[0], :] for i in range(2 * r + 1))


@pytest.mark.parametrize("sigma", [0.8, 1.2, 2.0])
def test_presmooth_equals_naive_separable_gaussian(sigma):
    img = donut_image(size=40, seed=2).astype(np.float32)
    got = presmooth(img, sigma)
    assert got.dtype == np.float32 and got.shape == img.shape
    np.testing.assert_allclose(got, naive_gaussian(img, sigma), atol=2e-3)
    assert np.abs(got - img).max() > 1.0  # it did smooth


def test_presmooth_keeps_uint8_and_colour_and_converts_other_dtypes():
    img = donut_image(size=32, seed=4)
    col = np.ascontiguousarray(np.stack([img, 255 - img, img // 2], axis=2))
    out = presmooth(col, 1.2)
    assert out.dtype == np.uint8 and out.shape == col.shape
    # each channel smoothed on its own (to the uint8 rounding)
    for c in range(3):
        np.testing.assert_allclose(out[..., c], naive_gaussian(col[..., c], 1.2, truncate=3.0), atol=1.01)
    i32 = presmooth(img.astype(np.int32), 1.2)
    assert i32.dtype == np.float32
    assert presmooth(img, 0.0) is img  # σ 0: the frame itself


def test_spec_round_trip_and_old_specs_read_as_unsmoothed():
    spec = DescriptorSpec.make("ram-hog", cells_radial=8, cells_angular=4, ring_px=1.5, angle_px=2.0,
                               context_radial=0.1, context_angular=0.2, smooth=1.2)
    assert DescriptorSpec.from_dict(spec.to_dict()) == spec
    old = spec.to_dict()
    del old["smooth"]  # a model trained before the field existed was trained on unsmoothed frames
    assert DescriptorSpec.from_dict(old).smooth == 0.0


@pytest.mark.parametrize("descriptor", ["ram-hog", "ram-haar"])
def test_extractor_smooths_the_frame_before_every_descriptor(descriptor):
    img = donut_image(seed=5).astype(np.float32)
    lat = lattice()
    kw = dict(cells_radial=4, cells_angular=4, ring_px=1, angle_px=1, context_radial=0.0, context_angular=0.0)
    smooth = RamExtractor(DescriptorSpec.make(descriptor, smooth=1.5, **kw), cam=None, lattice=lat)
    plain = RamExtractor(DescriptorSpec.make(descriptor, **kw), cam=None, lattice=lat)
    wins = np.array([[2, 10, 44, 8, 0, 0], [3, 11, 10, 8, 0, 1], [0, 12, 30, 12, 0, 0]], np.int64)
    d_s = smooth.describe_windows(smooth.integral(img), wins)
    d_ref = plain.describe_windows(plain.integral(naive_gaussian(img, 1.5).astype(np.float32)), wins)
    np.testing.assert_allclose(d_s, d_ref, atol=2e-4)
    d_raw = plain.describe_windows(plain.integral(img), wins)
    assert np.abs(d_s - d_raw).max() > 1e-2  # smoothing changes the descriptor


@pytest.mark.parametrize("bad", [-0.5, 12.0])
def test_config_rejects_a_bad_smoothing_with_one_line(bad):
    from omnitrack.config.features import FeaturesConfig

    with pytest.raises(ConfigError, match="smooth_px.*give e.g. 1.2"):
        FeaturesConfig(smooth_px=bad)


@pytest.mark.parametrize("kernel", ["gray", "colour"])
def test_gradient_floor_drops_exactly_the_weak_pixels_votes(kernel):
    """``min_gradient``: the one-pass kernels with floor g equal the two-pass reference on the gradients with every
    pixel of magnitude < g zeroed (a zero gradient votes nothing); the floor sits midway between two pixels'
    magnitudes, so float rounding cannot move a pixel across it."""
    from omnitrack.kernels import ram as K

    img = donut_image(seed=6)
    lat = lattice()
    h, w = img.shape
    y, x = np.divmod(lat.pix, w)
    inner = (x > 0) & (x < w - 1) & (y > 0) & (y < h - 1)
    start = np.searchsorted(lat.pbin[inner], np.arange(lat.nbins + 1))
    ones = np.ones(len(lat.pix), np.float32)
    gx, gy = K.gradients(img)
    mag = np.hypot(gx.astype(float), gy.astype(float)).ravel()[lat.pix[inner]]
    u = np.unique(np.round(mag, 6))
    gaps = np.diff(u)
    i = int(np.argmax(gaps * (np.abs(u[:-1] - np.median(mag)) < 0.3 * np.median(mag))))  # a clear gap mid-range
    g = 0.5 * (u[i] + u[i + 1])
    weak = np.hypot(gx.astype(float), gy.astype(float)) < g
    assert 0.2 < weak.ravel()[lat.pix[inner]].mean() < 0.8
    gx0, gy0 = gx.copy(), gy.copy()
    gx0[weak], gy0[weak] = 0.0, 0.0
    want = K.integral(K.bin_orientations(gx0, gy0, lat.pix, lat.pbin, lat.cosp, lat.sinp, ones, ones, lat.nbins, 9),
                      lat.nr, lat.na)
    got = np.full_like(want, np.nan)
    if kernel == "gray":
        K.integral_image_orientations_into(got, img, lat.pix[inner], start, lat.cosp[inner], lat.sinp[inner],
                                           ones[inner], ones[inner], g)
    else:  # equal channels: the colour kernel is the gray one
        col = np.ascontiguousarray(np.repeat(img[:, :, None], 3, axis=2))
        buf = np.zeros(col.shape[:2], np.float32)
        K.integral_colour_orientations_into(got, col, lat.pix[inner], start, lat.cosp[inner], lat.sinp[inner],
                                            ones[inner], ones[inner], g, buf, buf.copy())
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-6)
    full = np.full_like(want, np.nan)
    K.integral_image_orientations_into(full, img, lat.pix[inner], start, lat.cosp[inner], lat.sinp[inner],
                                       ones[inner], ones[inner])
    assert got[-1, -1].sum() < full[-1, -1].sum()  # the floor removed votes
