"""The annulus-clipped person-size model and the radius-dependent learnt size correction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.errors import ArtefactError
from omnitrack.features.sizes import SizeCorrection, SizeModel, clip_boxes, radial_coordinate


def _fisheye(mount, height_m, size=640):
    from omnitrack.camera import get_preset

    return get_preset("fisheye", mount=mount, height_m=height_m, size=size)


def _truth(u):
    """A known ratio curve: radial length 0.75 → 0.95 and angular width 1.3 → 0.9 across the radius."""
    return np.exp(np.log(0.75) + 0.6 * u - 0.35 * u ** 2), np.exp(np.log(1.3) - 0.5 * u + 0.2 * u ** 2)


def test_radial_correction_recovers_a_known_ratio_curve_despite_outliers():
    rng = np.random.default_rng(7)
    u = rng.uniform(0.1, 0.9, 800)
    h, d = _truth(u)
    rat = np.stack([h, d], axis=1) * np.exp(rng.normal(0, 0.05, (len(u), 2)))
    bad = rng.random(len(u)) < 0.1  # 10 % gross outliers (bags, arms, occluders)
    rat[bad] *= rng.choice([0.4, 2.5], size=(int(bad.sum()), 1))
    rat[:5] = np.nan  # ignored
    corr = SizeCorrection.fit({"ceiling": (u, rat)})
    m = corr.mounts["ceiling"]
    assert m["n"] == len(u) - 5
    grid = np.linspace(0.15, 0.85, 15)
    fh = np.exp(np.polyval(m["height"], grid))
    fd = np.exp(np.polyval(m["dtheta"], grid))
    th, td = _truth(grid)
    np.testing.assert_allclose(fh, th, rtol=0.03)
    np.testing.assert_allclose(fd, td, rtol=0.03)
    # a plain least-squares fit on the same data is pulled off by the outliers: the robust fit is what recovers it
    ok = np.all(np.isfinite(rat), axis=1)
    ls = np.polyfit(u[ok], np.log(rat[ok, 1]), 2)
    assert np.max(np.abs(np.exp(np.polyval(ls, grid)) / td - 1)) > np.max(np.abs(fd / td - 1))


def test_correction_falls_back_per_mount_and_round_trips():
    rng = np.random.default_rng(3)
    u = rng.uniform(0.2, 0.6, 50)
    rat = np.stack([np.full(50, 0.8), np.full(50, 1.2)], axis=1) * np.exp(rng.normal(0, 0.02, (50, 2)))
    corr = SizeCorrection.fit({"ceiling": (u, rat), "floor": (u[:10], rat[:10])})
    assert "floor" not in corr.mounts  # too few boxes: no curve
    c = corr.mounts["ceiling"]
    assert len(c["height"]) == 1  # few boxes: a constant, the robust median
    assert math.exp(c["height"][0]) == pytest.approx(0.8, rel=0.02)
    again = SizeCorrection.from_dict(corr.to_dict())
    assert again.mounts == corr.mounts
    cam_f = _fisheye("floor", 0.8)
    fh, fd = again.factors(cam_f, np.array([100.0, 200.0]))
    np.testing.assert_array_equal(fh, 1.0)  # no floor curve → unchanged
    with pytest.raises(ArtefactError, match="malformed"):
        SizeCorrection.from_dict({"kind": "radial"})


def test_corrected_size_model_applies_the_curve_row_by_row():
    cam = _fisheye("ceiling", 3.0)
    sz = SizeModel.from_camera(cam, 1.7, 0.5, 12.0, min_visible=0.25)
    rng = np.random.default_rng(1)
    r = rng.uniform(*sz.r_range, 600)
    u = radial_coordinate(cam, r)
    h, d = sz.at(r)
    th, td = _truth(u)
    boxes = np.stack([rng.uniform(0, 2 * math.pi, len(r)), d * td, r - 0.5 * h * th, r + 0.5 * h * th], axis=1)
    rat = sz.ratios(boxes)
    corr = SizeCorrection.fit({"ceiling": (u, rat)})
    cs = sz.corrected(corr.to_dict(), cam)
    lo, hi = corr.mounts["ceiling"]["u_range"]
    rr = sz.r_mid[(radial_coordinate(cam, sz.r_mid) > lo) & (radial_coordinate(cam, sz.r_mid) < hi)]
    ch, cd = cs.at(rr)
    h0, d0 = sz.at(rr)
    eh, ed = _truth(radial_coordinate(cam, rr))
    np.testing.assert_allclose(ch / h0, eh, rtol=0.02)
    np.testing.assert_allclose(cd / d0, ed, rtol=0.02)
    # the old global form still works
    g = sz.corrected({"height": 0.9, "dtheta": 1.1}, cam)
    np.testing.assert_allclose(g.height, 0.9 * sz.height)
    assert sz.corrected(None, cam) is sz


def test_clipped_size_model_keeps_every_box_inside_the_annulus():
    cam = _fisheye("floor", 0.8)
    sz = SizeModel.from_camera(cam, 1.7, 0.5, 12.0, min_visible=0.25)
    assert sz.annulus == tuple(float(v) for v in cam.annulus)
    lo, hi = sz.r_range
    assert hi - lo > 0.25 * cam.annulus[1]
    r = np.linspace(lo, hi, 40)
    for s in (1 / 1.15, 1.0, 1.15):
        b = sz.box(np.zeros(len(r)), r, s)
        assert np.all(b[:, 2] >= cam.annulus[0]) and np.all(b[:, 3] <= cam.annulus[1])
        assert np.all(b[:, 3] > b[:, 2])
    assert SizeModel.from_dict(sz.to_dict()).annulus == sz.annulus
    # the whole-person model of the same rig has a narrow scan range only (the old failure): its widest monotone
    # branch spans 19 px here, against 109 px with partly visible people counted
    try:
        whole = SizeModel.from_camera(cam, 1.7, 0.5, 12.0)
        span = whole.r_range[1] - whole.r_range[0]
    except ArtefactError:
        span = 0.0
    assert span < 0.25 * (hi - lo)


def test_clip_boxes():
    b = clip_boxes([[0.1, 0.2, -5.0, 50.0], [1.0, 0.3, 280.0, 900.0], [2.0, 0.1, 400.0, 500.0]], (10.0, 300.0))
    np.testing.assert_allclose(b[:, 2], [10.0, 280.0, 300.0])
    np.testing.assert_allclose(b[:, 3], [50.0, 300.0, 300.0])
    np.testing.assert_allclose(b[:, :2], [[0.1, 0.2], [1.0, 0.3], [2.0, 0.1]])


def test_clipped_scan_windows_stay_inside_the_annulus():
    """The RAM scan on a floor rig with partly visible people: every scan box (the detections' boxes) lies inside
    the annulus, the rows cover the size model's whole radius range, and a person box clipped at the rim gives the
    same descriptor as the clipped box the size model hands out there (training and scanning agree)."""
    from omnitrack.detect.scan import RamDetector
    from omnitrack.detect.svm import LinearModel
    from omnitrack.features.descriptors import DescriptorSpec, RamExtractor

    cam = _fisheye("floor", 0.8, size=320)
    sz = SizeModel.from_camera(cam, 1.7, 0.5, 12.0, min_visible=0.25)
    spec = DescriptorSpec.make("ram-hog", cells_radial=8, cells_angular=4, ring_px=1.5, angle_px=2.0,
                               context_radial=0.125, context_angular=0.25)
    ex = RamExtractor(spec, cam, sz)
    det = RamDetector(ex, LinearModel(np.zeros(spec.dim, np.float32), 0.0, -1.0, 0.0), scale_steps=1,
                      scale_step=1.15, radial_stride=0.25, angular_stride=0.5, threshold=0.5, nms_iou=0.5)
    r_min, r_max = cam.annulus
    assert np.all(det.boxes[:, 2] >= r_min - 1e-9) and np.all(det.boxes[:, 3] <= r_max + 1e-9)
    mid = 0.5 * (det.boxes[:, 2] + det.boxes[:, 3])
    lo, hi = sz.r_range
    assert mid.min() <= lo + 0.1 * (hi - lo) and mid.max() >= hi - 0.1 * (hi - lo)
    rng = np.random.default_rng(0)
    gray = rng.uniform(0, 255, (cam.image_size[1], cam.image_size[0]))
    S = ex.integral(gray)
    b = sz.box([0.7], [0.5 * (lo + hi)])
    unclipped = b.copy()
    unclipped[:, 3] = r_max + 40.0  # an annotation reaching beyond the image
    np.testing.assert_allclose(ex.describe(S, clip_boxes(unclipped, cam.annulus)), ex.describe(S, b))


def test_colour_gradients_reduce_to_gray_and_see_isoluminant_edges():
    """Colour HOG: three identical channels give the gray frame's integral histogram (to float32 rounding); an edge between two
    colours of equal gray level is invisible in gray and seen in colour."""
    from omnitrack.camera import get_preset
    from omnitrack.features.descriptors import DescriptorSpec, RamExtractor
    from omnitrack.features.sampling import gray_of

    cam = get_preset("fisheye", mount="ceiling", height_m=3.0, size=160)
    kw = dict(cells_radial=8, cells_angular=4, ring_px=1.5, angle_px=2.0, context_radial=0.125,
              context_angular=0.25)
    spec = DescriptorSpec.make("ram-hog", **kw, colour=True)
    assert DescriptorSpec.from_dict({k: v for k, v in spec.to_dict().items() if k != "colour"}).colour is False
    ex = RamExtractor(spec, cam)
    rng = np.random.default_rng(5)
    g = rng.integers(0, 256, (160, 160)).astype(np.uint8)
    col = np.repeat(g[:, :, None], 3, axis=2)
    assert gray_of(col, spec).ndim == 2  # equal channels (thermal video): the gray path
    S_col = ex.integral(col).copy()
    S_gray = ex.integral(g.astype(np.float32)).copy()
    np.testing.assert_allclose(S_col, S_gray, rtol=1e-4, atol=1e-3)  # the fused gray kernel runs fastmath float32
    # an isoluminant edge: two colours of the same gray level side by side
    img = np.zeros((160, 160, 3), np.uint8)
    img[:, :80] = (200, 60, 120)
    img[:, 80:] = (40, 101, 100)  # 0.114 B + 0.587 G + 0.299 R equal on both sides
    gray = gray_of(img)
    assert np.ptp(gray[:, 70:90]) <= 2.0  # nearly invisible in gray
    e_col = ex.integral(img)[-1, -1].sum()
    e_gray = ex.integral(gray)[-1, -1].sum()
    assert e_col > 20 * max(e_gray, 1.0)
