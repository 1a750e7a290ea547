"""Polar-box geometry: wrap, conversions to rotated and axis-aligned boxes, against brute-force sampling."""

import math

import numpy as np
import pytest

from omnitrack import geometry as G

C = (320.0, 300.0)


def _sector_points(box, n=60):
    th, dth, rin, rout = box
    t = th + np.linspace(-dth / 2, dth / 2, n)
    r = np.linspace(rin, rout, n)
    T, R = np.meshgrid(t, r)
    return G.from_polar(T.ravel(), R.ravel(), C)


def test_wrap_and_diff():
    assert G.wrap_angle(-0.1) == pytest.approx(2 * math.pi - 0.1)
    assert G.wrap_angle(2 * math.pi) == 0.0
    assert G.angle_diff(0.1, 2 * math.pi - 0.1) == pytest.approx(0.2)
    assert G.angle_diff(2 * math.pi - 0.1, 0.1) == pytest.approx(-0.2)


def test_to_from_polar_round_trip(rng):
    xy = rng.uniform(0, 640, size=(100, 2))
    th, r = G.to_polar(xy, C)
    assert th.min() >= 0 and th.max() < 2 * math.pi
    np.testing.assert_allclose(G.from_polar(th, r, C), xy, atol=1e-9)


def test_theta_is_atan2_row_over_col():
    th, r = G.to_polar([[C[0], C[1] + 10]], C)  # straight down the image (increasing row)
    assert th[0] == pytest.approx(math.pi / 2) and r[0] == pytest.approx(10)


@pytest.mark.parametrize("box", [(0.3, 0.4, 50, 150), (0.0, 0.5, 100, 200), (6.2, 0.3, 20, 80),
                                 (math.pi, 1.0, 120, 260)])
def test_rotated_box_contains_sector_and_points_radially(box):
    rb = G.polar_to_rotated(np.array(box), C)[0]
    pts = _sector_points(box)
    # express points in the box frame: all inside
    corners = G.rotated_corners(rb[None])[0]
    u = corners[1] - corners[0]
    v = corners[3] - corners[0]
    rel = pts - corners[0]
    a = rel @ u / (u @ u)
    b = rel @ v / (v @ v)
    assert a.min() >= -1e-9 and a.max() <= 1 + 1e-9 and b.min() >= -1e-9 and b.max() <= 1 + 1e-9
    # the h axis (v) points along the radial direction of theta
    radial = np.array([math.cos(box[0]), math.sin(box[0])])
    assert abs(abs(v @ radial) / np.linalg.norm(v) - 1) < 1e-9
    assert -90 <= rb[4] < 90


def test_rotated_to_polar_round_trip_is_tight():
    box = np.array([1.0, 0.3, 100, 200])
    back = G.rotated_to_polar(G.polar_to_rotated(box, C), C)[0]
    # the rectangle around the sector is a bit larger than the sector; the sector around it contains the original
    assert G.angle_diff(back[0], box[0]) == pytest.approx(0, abs=1e-6)
    assert back[1] >= box[1] - 1e-9 and back[2] <= box[2] + 1e-9 and back[3] >= box[3] - 1e-9
    # exact: the rectangle's inner corners are at radius r_in·cos(h) and tangential offset ±r_out·sin(h)
    h = box[1] / 2
    inner = box[2] * math.cos(h)
    assert back[1] == pytest.approx(2 * math.atan(box[3] * math.sin(h) / inner), rel=1e-6)
    assert back[2] == pytest.approx(inner, rel=1e-6)
    assert back[3] == pytest.approx(math.hypot(box[3], box[3] * math.sin(h)), rel=1e-6)


def test_rotated_box_over_centre_gives_full_circle():
    out = G.rotated_to_polar(np.array([[C[0], C[1], 40, 40, 0]]), C)[0]
    assert out[1] == pytest.approx(2 * math.pi) and out[2] == 0


@pytest.mark.parametrize("box", [(0.0, 0.6, 40, 90), (math.pi / 2, 0.2, 10, 250), (5.0, 1.5, 0, 100)])
def test_aabb_bounds_sector_tightly(box):
    x, y, w, h = G.polar_to_aabb(np.array(box), C)[0]
    pts = _sector_points(box, n=400)
    assert pts[:, 0].min() >= x - 1e-6 and pts[:, 0].max() <= x + w + 1e-6
    assert pts[:, 1].min() >= y - 1e-6 and pts[:, 1].max() <= y + h + 1e-6
    assert pts[:, 0].min() == pytest.approx(x, abs=0.5) and pts[:, 1].max() == pytest.approx(y + h, abs=0.5)
