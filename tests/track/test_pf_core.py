"""Resampler, motion model and particle filter core."""

import dataclasses
import math

import numpy as np
import pytest

from omnitrack.config.track import TrackConfig
from omnitrack.errors import ConfigError
from omnitrack.track.motion import LOGS, PHI, U, WPHI, WU, ImageRadius, RotationalMotion, CameraElevation, \
    circular_mean, radial_map, reflect_and_wrap
from omnitrack.track.particle_filter import ParticleFilter, kld_particle_count, systematic_resample
from omnitrack.track.likelihood import DetectionLikelihood, polar_offsets


# --- systematic resampling -----------------------------------------------------------------------------------------
def test_resample_counts_are_floor_or_ceil_of_expected(rng):
    w = rng.random(50) ** 3
    n = 200
    for _ in range(50):
        idx = systematic_resample(w, n, rng)
        counts = np.bincount(idx, minlength=len(w))
        expected = n * w / w.sum()
        assert counts.sum() == n
        assert np.all(counts >= np.floor(expected) - 1e-9) and np.all(counts <= np.ceil(expected) + 1e-9)


def test_resample_is_unbiased(rng):
    w = np.array([0.5, 0.25, 0.125, 0.0625, 0.0625 - 1e-3, 1e-3])
    n = 7  # not a multiple of the weights' denominators
    acc = np.zeros(len(w))
    trials = 20000
    for _ in range(trials):
        acc += np.bincount(systematic_resample(w, n, rng), minlength=len(w))
    mean = acc / trials / n
    np.testing.assert_allclose(mean, w / w.sum(), atol=0.005)


def test_resample_sum_just_below_one_never_indexes_past_the_end():
    class _EdgeRng:  # offset u as close to 1 as a double gets: the last position is (u + n - 1) / n ≈ 1
        def random(self):
            return np.nextafter(1.0, 0.0)

    n = 1000
    w = np.full(n, (1.0 - 1e-9) / n)  # sums just under 1: a raw cumsum ends below the last position
    assert np.cumsum(w)[-1] < (np.nextafter(1.0, 0.0) + n - 1) / n
    idx = systematic_resample(w, n, _EdgeRng())
    assert len(idx) == n and idx.max() == n - 1 and idx.min() >= 0  # the last position lands on the last particle


def test_resample_skips_zero_weights_and_is_seeded():
    w = np.array([0.0, 1.0, 0.0, 3.0, 0.0])
    a = systematic_resample(w, 100, np.random.default_rng(7))
    b = systematic_resample(w, 100, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    assert set(np.unique(a)) == {1, 3}
    assert np.sum(a == 3) == 75


@pytest.mark.parametrize("bad", [[0.0, 0.0], [1.0, -0.5], [np.nan, 1.0]])
def test_resample_rejects_bad_weights(bad, rng):
    with pytest.raises(ValueError, match="non-negative weights"):
        systematic_resample(bad, 4, rng)


def test_kld_bound_matches_formula():
    # Fox 2003: n = (k−1)/(2ε)·(1 − 2/(9(k−1)) + sqrt(2/(9(k−1)))·z)³
    k, eps, z = 50, 0.05, 2.326
    a = 2 / (9 * 49)
    assert kld_particle_count(k, eps, z) == math.ceil(49 / 0.1 * (1 - a + math.sqrt(a) * z) ** 3)
    assert kld_particle_count(1, eps, z) == 1
    assert kld_particle_count(10, eps, z) < kld_particle_count(100, eps, z)


# --- motion model --------------------------------------------------------------------------------------------------
def _quiet_cfg(**kw):
    base = dict(sigma_phi_deg=0.0, sigma_tan=0.0, sigma_rad=0.0, sigma_vel=0.0, sigma_scale=0.0, sigma_elev_deg=0.0,
                velocity_damping=1.0, mix_cv=1.0, mix_rw=0.0, mix_stop=0.0)
    base.update(kw)
    return TrackConfig(**base)


def test_constant_velocity_wraps_at_two_pi(rng):
    cfg = _quiet_cfg()
    m = RotationalMotion(cfg, ImageRadius())
    s = np.zeros((5, 3))
    s[PHI] = [2 * math.pi - 0.05, 0.02, math.pi]
    s[U] = 300.0
    s[WPHI] = [0.04, -0.05, 0.01]
    for _ in range(3):
        m.propagate(s, rng, 40.0, 80.0)
    np.testing.assert_allclose(s[PHI], np.mod(np.array([2 * math.pi - 0.05, 0.02, math.pi]) + 3 * s[WPHI], 2 * math.pi))
    assert np.all((s[PHI] >= 0) & (s[PHI] < 2 * math.pi))


def test_reflection_through_centre():
    s = np.zeros((5, 1))
    s[PHI], s[U], s[WU] = 0.3, -20.0, -5.0
    reflect_and_wrap(s)
    assert s[U, 0] == 20.0 and s[WU, 0] == 5.0
    assert s[PHI, 0] == pytest.approx(0.3 + math.pi)


def test_stop_reverse_mode_and_noise_scale(rng):
    cfg = _quiet_cfg(mix_cv=0.0, mix_stop=1.0)
    m = RotationalMotion(cfg, ImageRadius())
    s = np.zeros((5, 4000))
    s[PHI], s[U], s[WPHI] = 1.0, 300.0, 0.01
    m.propagate(s, rng, 40.0, 80.0)
    w = s[WPHI]
    assert set(np.round(np.unique(w), 6)) == {0.0, -0.01}
    assert 0.4 < np.mean(w == 0.0) < 0.6
    # tangential noise of sigma_tan·W px is sigma_tan·W/r rad
    cfg = _quiet_cfg(sigma_tan=0.1)
    s = np.zeros((5, 20000))
    s[PHI], s[U] = 1.0, 400.0
    RotationalMotion(cfg, ImageRadius()).propagate(s, rng, 40.0, 80.0)
    assert np.std(s[PHI]) == pytest.approx(0.1 * 40.0 / 400.0, rel=0.03)


def test_circular_mean_across_seam():
    assert circular_mean([2 * math.pi - 0.1, 0.1]) == pytest.approx(0.0, abs=1e-12)
    assert circular_mean([2 * math.pi - 0.3, 0.1], [1, 1]) == pytest.approx(2 * math.pi - 0.1)


def test_polar_offsets_are_euclidean():
    pa = np.array([[0.1, 300.0], [6.2, 10.0], [3.0, 50.0]])
    pb = np.array([[6.25, 310.0], [3.0, 12.0], [3.0, 50.0]])
    t, d = polar_offsets(pa[:, 0], pa[:, 1], pb[:, 0], pb[:, 1])
    xa = pa[:, 1, None] * np.stack([np.cos(pa[:, 0]), np.sin(pa[:, 0])], 1)
    xb = pb[:, 1, None] * np.stack([np.cos(pb[:, 0]), np.sin(pb[:, 0])], 1)
    np.testing.assert_allclose(np.hypot(t, d), np.linalg.norm(xa - xb, axis=1), atol=1e-9)


class _EquidistantCamera:
    """r = f·ϑ: an ideal fisheye (stand-in for a parametric camera)."""

    is_parametric = True
    f = 300.0

    def ray_angle(self, r):
        return np.asarray(r, float) / self.f

    def radius_of_angle(self, a):
        return np.asarray(a, float) * self.f


def test_camera_elevation_radial_map():
    rm = radial_map(_EquidistantCamera())
    assert isinstance(rm, CameraElevation)
    np.testing.assert_allclose(rm.to_r(rm.to_u([10.0, 250.0])), [10.0, 250.0])
    np.testing.assert_allclose(rm.dr_du(np.array([0.5, 1.0])), 300.0, rtol=1e-6)
    assert isinstance(radial_map(None), ImageRadius)

    class _Annulus:
        is_parametric = False

        def ray_angle(self, r):
            raise AssertionError("must not be called")

        radius_of_angle = ray_angle

    assert isinstance(radial_map(_Annulus()), ImageRadius)


@pytest.mark.parametrize("camera", [None, _EquidistantCamera()])
def test_filter_converges_on_detection_and_estimates_velocity(camera):
    cfg = TrackConfig(velocity_damping=1.0)  # undamped: the constant-velocity estimate is unbiased
    rng = np.random.default_rng(3)
    rm = radial_map(camera)
    pf = ParticleFilter(0.05, 300.0, 40.0, 80.0, cfg, rng, rm)
    omega = -0.02  # walks clockwise across θ = 0
    for k in range(1, 40):
        th = (0.05 + omega * k) % (2 * math.pi)
        pf.predict()
        det = DetectionLikelihood([[th, 0.13, 260.0, 340.0]], [0.9], cfg.obs_sigma, cfg.obs_size_sigma,
                                  cfg.obs_floor)
        pf.update(det(k, pf.windows()), det.peak)
        assert cfg.n_min <= pf.n <= cfg.n_max
        assert abs(pf.weights.sum() - 1) < 1e-9
    e = pf.estimate()
    assert abs(math.remainder(e["theta"] - th, 2 * math.pi)) * 300 < 4.0
    assert e["r"] == pytest.approx(300.0, abs=4.0)
    assert e["omega_phi"] == pytest.approx(omega, abs=0.005)


def test_noise_inflates_on_loss_and_relaxes_back():
    cfg = TrackConfig()
    pf = ParticleFilter(1.0, 300.0, 40.0, 80.0, cfg, np.random.default_rng(0), ImageRadius())
    for _ in range(5):
        pf.predict()
        pf.update(None)
    assert pf.noise == cfg.noise_cap
    assert pf.n == min(cfg.n_max, cfg.n_particles * 2 ** 5)
    for _ in range(8):
        pf.predict()
        det = DetectionLikelihood([[1.0, 0.13, 260.0, 340.0]], [0.9], cfg.obs_sigma, cfg.obs_size_sigma,
                                  cfg.obs_floor)
        pf.update(det(0, pf.windows()), det.peak)
    assert pf.noise == 1.0
    assert pf.n == cfg.n_min


def test_kld_adaptive_count_grows_with_spread():
    cfg = TrackConfig(adapt_particles="kld")
    tight = ParticleFilter(1.0, 300.0, 40.0, 80.0, cfg, np.random.default_rng(0), ImageRadius())
    wide = ParticleFilter(1.0, 300.0, 40.0, 80.0, dataclasses.replace(cfg, init_spread=1.5),
                          np.random.default_rng(0), ImageRadius())
    for pf in (tight, wide):
        pf.update(np.ones(pf.n))
    assert cfg.n_min <= tight.n < wide.n <= cfg.n_max


def test_config_validation_names_key_value_and_choices():
    with pytest.raises(ConfigError, match=r"track.tracker = 'sort'.*polar-pf \| kalman-xy"):
        TrackConfig(tracker="sort")
    with pytest.raises(ConfigError, match="n_particles"):
        TrackConfig(n_min=300)
    with pytest.raises(ConfigError, match="mix_cv"):
        TrackConfig(mix_cv=0.5)
    with pytest.raises(ConfigError, match="adapt_particles"):
        TrackConfig(adapt_particles="always")
    # every field is a plain YAML type
    for f in dataclasses.fields(TrackConfig):
        assert isinstance(getattr(TrackConfig(), f.name), (str, int, float, bool, tuple))


def test_unused_state_rows_documented():
    assert (PHI, U, WPHI, WU, LOGS) == (0, 1, 2, 3, 4)
