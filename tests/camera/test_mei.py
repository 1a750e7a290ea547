import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omnitrack.camera import MeiCamera, get_preset

from ._helpers import random_mei, rays_at


@pytest.mark.parametrize("seed", range(6))
def test_pixel_ray_pixel_round_trip_over_whole_annulus(seed):
    cam = random_mei(seed)
    pix = cam.annulus_pixels()
    assert len(pix) > 10000
    rays = cam.unproject(pix)
    assert np.all(np.isfinite(rays)), "every annulus pixel is in the valid domain by construction"
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    back = cam.project(rays)
    err = np.abs(back - pix).max()
    assert err < 1e-6, err


def test_round_trip_beats_opencv_fixed_point_with_strong_distortion():
    cv2 = pytest.importorskip("cv2")
    cam = MeiCamera(xi=0.9, fx=120, fy=118, s=0.5, k1=-0.25, k2=0.05, p1=0.004, p2=-0.003, image_size=(320, 320),
                    centre=(160, 158), annulus=(5, 150))
    pix = cam.annulus_pixels()
    ours = np.abs(cam.project(cam.unproject(pix)) - pix).max()
    und = cv2.omnidir.undistortPoints(np.ascontiguousarray(pix[None]), cam.K, cam.D, np.array([[cam.xi]]),
                                      np.eye(3))
    # OpenCV's undistortPoints returns the perspective-normalised ray (x/z, y/z); project it back
    xy = und.reshape(-1, 2)
    pts = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
    ok = np.isfinite(pts).all(axis=1)
    theirs = np.nanmax(np.abs(cam.project(pts[ok]) - pix[ok]))
    assert ours < 1e-6
    assert theirs > 100 * ours  # the 20 fixed-point steps leave visible error; we iterate to convergence


@pytest.mark.parametrize("seed", range(5))
def test_project_matches_cv2_omnidir(seed):
    cv2 = pytest.importorskip("cv2")
    cam = random_mei(100 + seed)
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(2000, 3)) * [2, 2, 1] + [0, 0, 0.3]
    rvec = rng.normal(scale=0.3, size=3)
    tvec = rng.normal(scale=0.2, size=3)
    ref, _ = cv2.omnidir.projectPoints(np.ascontiguousarray(pts[None]), rvec, tvec, cam.K, cam.xi, cam.D)
    R, _ = cv2.Rodrigues(rvec)
    ours = cam.project(pts @ R.T + tvec)
    ok = np.isfinite(ours[:, 0])
    assert ok.mean() > 0.3
    np.testing.assert_allclose(ours[ok], ref.reshape(-1, 2)[ok], atol=1e-6, rtol=0)


def test_parabolic_closed_form():
    gamma = 250.0
    cam = MeiCamera(xi=1.0, fx=gamma, fy=gamma, image_size=(640, 640), centre=(319.5, 319.5))
    alpha = np.linspace(0, math.radians(150), 301)
    phi = np.linspace(0, 2 * np.pi, 301)
    _, r = cam.to_polar(cam.project(rays_at(alpha, phi)))
    np.testing.assert_allclose(r, gamma * np.tan(alpha / 2), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(cam.radius_of_angle(alpha), gamma * np.tan(alpha / 2), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(cam.ray_angle(gamma * np.tan(alpha / 2)), alpha, atol=1e-12)
    # behind the mirror focus (Xs_z = -1) the parabolic model has no image
    assert np.all(np.isnan(cam.project([[0.0, 0.0, -1.0]])))


def test_azimuth_preserved_and_radius_monotone_without_distortion():
    cam = get_preset("hyperbolic")
    alpha = np.linspace(0.01, 2.0, 200)
    for phi in (0.0, 1.0, 2.5, 4.0, 6.0):
        th, r = cam.to_polar(cam.project(rays_at(alpha, np.full_like(alpha, phi))))
        np.testing.assert_allclose(th, phi, atol=1e-12)
        assert np.all(np.diff(r) > 0)


def test_validity_domain_xi_above_one():
    xi = 1.5
    cam = MeiCamera(xi=xi, fx=200, fy=200, image_size=(800, 800), centre=(400, 400))
    # rays with Xs_z < -1/xi fold onto visible ones: NaN
    a_lim = math.acos(-1 / xi)
    assert np.all(np.isfinite(cam.project(rays_at([a_lim - 1e-3], [0.3]))))
    assert np.all(np.isnan(cam.project(rays_at([a_lim + 1e-3], [0.3]))))
    # the image of the domain is the disc r_n <= 1/sqrt(xi^2 - 1); beyond it the lift's sqrt argument is negative
    r_edge = 200 / math.sqrt(xi ** 2 - 1)
    inside = cam.from_polar([0.7], [r_edge * 0.999])
    outside = cam.from_polar([0.7], [r_edge * 1.001])
    assert np.all(np.isfinite(cam.unproject(inside)))
    assert np.all(np.isnan(cam.unproject(outside)))
    assert cam.max_valid_radius() == pytest.approx(r_edge, rel=1e-9)
    # zero vector and non-finite input
    assert np.all(np.isnan(cam.project([[0.0, 0.0, 0.0]])))
    assert np.all(np.isnan(cam.unproject([[np.nan, 3.0]])))


def test_radial_fold_is_outside_domain():
    cam = MeiCamera(xi=0.5, fx=200, fy=200, k1=-0.3, image_size=(800, 800), centre=(400, 400))
    r2_fold = 1 / 0.9  # 1 + 3 k1 t = 0
    a_fold = cam._theta_of_rn(math.sqrt(r2_fold))
    assert np.all(np.isfinite(cam.project(rays_at([a_fold * 0.99], [1.0]))))
    assert np.all(np.isnan(cam.project(rays_at([a_fold * 1.01], [1.0]))))


def test_ray_angle_inverts_radius_of_angle_with_distortion():
    cam = MeiCamera(xi=0.8, fx=210, fy=214, k1=-0.1, k2=0.01, image_size=(640, 640), centre=(320, 320))
    a = np.linspace(0, 0.95 * cam._max_angle(), 100)
    r = cam.radius_of_angle(a)
    np.testing.assert_allclose(cam.ray_angle(r), a, atol=1e-10)
    assert np.isnan(cam.ray_angle(cam.max_valid_radius() * 1.01))
    assert np.isnan(cam.radius_of_angle(cam._max_angle() * 1.01))


@settings(max_examples=60, deadline=None)
@given(xi=st.floats(0.0, 1.9), k1=st.floats(-0.2, 0.2), k2=st.floats(-0.05, 0.05), p1=st.floats(-0.01, 0.01),
       p2=st.floats(-0.01, 0.01), alpha=st.floats(0.0, 1.7), phi=st.floats(0.0, 6.283))
def test_ray_pixel_ray_round_trip_hypothesis(xi, k1, k2, p1, p2, alpha, phi):
    cam = MeiCamera(xi=xi, fx=300, fy=290, s=0.3, k1=k1, k2=k2, p1=p1, p2=p2, image_size=(1000, 1000),
                    centre=(500, 500))
    ray = rays_at([alpha], [phi])
    pix = cam.project(ray)
    if np.isnan(pix).any():
        return  # outside the model's domain: unproject has nothing to invert
    back = cam.unproject(pix)
    if np.isnan(back).any():
        # only allowed right at the edge of the domain (det J → 0 or the ξ limit)
        j11, j12, j22 = cam._jacobian(*(ray[0, :2] / (ray[0, 2] + xi)))
        assert j11 * j22 - j12 ** 2 < 1e-3 or xi > 1
        return
    assert np.abs(cam.project(back) - pix).max() < 1e-6


def test_fold_radius_is_stable_for_tiny_k2():
    """Regression (found by hypothesis): k2 = 2e-75 made the fold radius of 1 + 3k1 t + 5k2 t² = 0 cancel to
    garbage, so project() imaged rays beyond the fold that unproject() then refused."""
    a = MeiCamera(xi=0.25, fx=300, fy=290, s=0.3, k1=-0.125, k2=2.3e-75, image_size=(1000, 1000), centre=(500, 500))
    b = MeiCamera(xi=0.25, fx=300, fy=290, s=0.3, k1=-0.125, k2=0.0, image_size=(1000, 1000), centre=(500, 500))
    assert a._r2_fold == pytest.approx(b._r2_fold, rel=1e-12) == pytest.approx(1 / 0.375)
    ray = rays_at([1.625], [0.0])
    assert np.isnan(a.project(ray)).all()
