"""The unwrap baseline's panorama geometry and the person-size model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.features.descriptors import DescriptorSpec
from omnitrack.features.sizes import SizeModel


def _cam(mount="ceiling"):
    from omnitrack.camera.presets import hyperbolic

    return hyperbolic(320, mount=mount, height_m=2.8)


@pytest.mark.parametrize("mount", ["ceiling", "floor"])
def test_size_model_follows_the_neighbourhood_map(mount):
    from omnitrack.camera.neighbourhood import NeighbourhoodMap

    cam = _cam(mount)
    sz = SizeModel.from_camera(cam, 1.7, 0.5, 12.0)
    nm = NeighbourhoodMap(cam, 1.7, 0.5)
    r = np.linspace(*sz.r_range, 7)[1:-1]
    rin, rout, dth = nm.box_at_radius(r)
    h, d = sz.at(r)
    np.testing.assert_allclose(h, rout - rin, rtol=0.02)
    np.testing.assert_allclose(d, dth, rtol=0.02)
    assert np.all(sz.height >= 12.0) and np.all(sz.dtheta <= math.pi / 3)
    b = sz.box([0.3], [r[0]], 1.2)[0]
    assert b[3] - b[2] == pytest.approx(1.2 * h[0]) and b[1] == pytest.approx(1.2 * d[0])
    rat = sz.scaled(0.9, 1.1).ratios(sz.box([0.0, 1.0], r[:2]))
    np.testing.assert_allclose(rat, [[1 / 0.9, 1 / 1.1]] * 2, rtol=1e-9)


def test_unwrap_maps_boxes_to_panorama_and_back():
    pytest.importorskip("cv2")
    from omnitrack.features.unwrap import WIN, UnwrapHog

    cam = _cam()
    sz = SizeModel.from_camera(cam, 1.7, 0.5, 12.0)
    spec = DescriptorSpec(descriptor="unwrap-hog", cells_radial=16, cells_angular=8, ring_px=1.0, angle_px=2.0,
                          context_radial=0.125, context_angular=0.25)
    u = UnwrapHog(spec, cam, sz, 1, 1.15)
    rm = np.linspace(*sz.r_range, 5)[1:-1]
    boxes = sz.box(np.array([0.05, 2.0, 6.2]), rm)
    back = u.people_of_rects(u.rects_of_people(boxes))
    np.testing.assert_allclose(back[:, 2:], boxes[:, 2:], atol=0.05)
    np.testing.assert_allclose(np.cos(back[:, 0] - boxes[:, 0]), 1.0, atol=1e-9)
    np.testing.assert_allclose(back[:, 1], boxes[:, 1], rtol=1e-6)
    # the smallest scanned window is the HOG window's height
    assert u.scale > 0 and u.n_rows > 0 and u.map_x.shape == (u.n_rows, u.n_cols + u.pad)
    # head up for a ceiling mount: row 0 is the outer rim
    r0 = math.hypot(u.map_x[0, 0] - cam.centre[0], u.map_y[0, 0] - cam.centre[1])
    r1 = math.hypot(u.map_x[-1, 0] - cam.centre[0], u.map_y[-1, 0] - cam.centre[1])
    assert r0 > r1
    # the wrap margin repeats the start of the panorama
    img = np.random.default_rng(0).integers(0, 255, cam.image_size[::-1]).astype(np.uint8)
    pano = u.integral(img)
    np.testing.assert_array_equal(pano[:, u.n_cols:u.n_cols + 4], pano[:, :4])
    X = u.describe(pano, boxes)
    assert X.shape == (3, u.hog.getDescriptorSize()) and np.all(np.isfinite(X))
    assert WIN == (32, 64)


def test_near_axis_size_model_reaches_toward_the_blind_disc_and_old_parameters_do_not():
    """``near_axis`` (with annulus-clipped people): the scan table starts closer to the axis — people under a
    ceiling catadioptric camera, short and wider than π/3 — and is the old table beyond the old start; stored
    sampling parameters without the key (models trained before it) rebuild the old table."""
    from omnitrack.features.sampling import near_axis_of
    from omnitrack.features.sizes import MAX_DTHETA, NEAR_AXIS_MAX_DTHETA

    from omnitrack.camera import get_preset

    cam = get_preset("hyperbolic", 640, "ceiling", 2.9)
    old = SizeModel.from_camera(cam, 1.7, 0.5, 24.0, min_visible=0.25)
    new = SizeModel.from_camera(cam, 1.7, 0.5, 24.0, min_visible=0.25, near_axis=True)
    assert new.r_range[0] < old.r_range[0] - 3.0 and new.r_range[1] == pytest.approx(old.r_range[1], rel=0.01)
    assert old.dtheta.max() <= MAX_DTHETA < new.dtheta.max() <= NEAR_AXIS_MAX_DTHETA
    assert np.all(new.height >= 24.0) and np.all(np.diff(new.r_mid) > 0)
    near = new.r_mid < old.r_range[0]
    b = new.box(np.zeros(near.sum()), new.r_mid[near])
    assert np.all(b[:, 2] >= cam.annulus[0] - 1e-9)  # clipped at the blind disc
    r = np.linspace(old.r_range[0] + 2.0, old.r_range[1] - 2.0, 9)
    np.testing.assert_allclose(new.at(r), old.at(r), rtol=0.02)  # the tables sample r_mid differently
    assert near_axis_of({}) is False and near_axis_of({"near_axis": True}) is True
    # whole people only (min_visible None): nothing to extend
    whole = SizeModel.from_camera(cam, 1.7, 0.5, 24.0, near_axis=True)
    assert whole.dtheta.max() <= MAX_DTHETA
