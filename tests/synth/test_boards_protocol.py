"""The board protocol of ``omnitrack synth --boards`` (omnitrack/synth/boards.py): its geometry, and the ray
accuracy it buys (issue #4: σ = 0.2 px corner noise, 20 boards → ray error < 0.05° over the whole annulus)."""

import math

import numpy as np
import pytest

from omnitrack.camera.calibrate import bundle, fit_mei, mei_fit, synthetic
from omnitrack.camera.calibrate.corners import CornerSet, View
from omnitrack.camera.presets import get_preset
from omnitrack.config.calibrate import CalibrateConfig
from omnitrack.synth import boards as B
from omnitrack.synth.render import camera_origin, camera_rotation

PATTERN, SQUARE = (9, 6), 0.06


@pytest.fixture(scope="module")
def cam():
    return get_preset("hyperbolic", 1024, "ceiling", 2.8)  # the camera of `synth --preset boards` at 1024 px


def test_protocol_pose_geometry(cam):
    rng = np.random.default_rng(5)
    n = 40
    strata = B.stratified_positions(rng, n)
    assert len(strata) == sum(not B.near_rim_view(v) for v in range(n)) == 30
    assert sorted(np.floor(strata * len(strata)).astype(int)) == list(range(len(strata)))  # one per stratum
    a_min, a_max = (float(np.ravel(cam.ray_angle(np.array([r])))[0]) for r in cam.annulus)
    R = camera_rotation(cam.mount)
    axis = R @ np.array([0.0, 0.0, 1.0])
    size = max(PATTERN) * SQUARE
    for v in range(n):
        c, (ex, ey, nrm) = B.protocol_pose(rng, cam, PATTERN, SQUARE, v, strata)
        assert np.allclose(np.cross(ex, ey), nrm) and np.isclose(ex @ ey, 0.0)  # right-handed, orthonormal
        d = c - camera_origin(cam)
        dist = np.linalg.norm(d)
        d /= dist
        ang = math.acos(np.clip(d @ axis, -1, 1))
        assert a_min <= ang <= a_max
        if B.near_rim_view(v):
            assert ang >= a_max - 0.08 * (a_max - a_min) - 1e-9
        span = math.degrees(2 * math.atan(size / (2 * dist)))
        assert B.SPAN_DEG[0] - 1e-6 <= span <= B.SPAN_DEG[1] + 1e-6
        assert math.degrees(math.acos(np.clip(-nrm @ d, -1, 1))) <= B.TILT_MAX_DEG + 1e-6  # faces the camera
        tang = np.cross(axis, d)
        tang -= (tang @ nrm) * nrm
        tang /= np.linalg.norm(tang)
        assert math.degrees(math.acos(min(1.0, abs(ex @ tang)))) <= B.ORIENT_JITTER_DEG + 1e-6  # longer side azimuthal


def test_board_layout_extrinsics_reproduce_the_corners(cam):
    views = B.board_layout(cam, 8, PATTERN, SQUARE, np.random.default_rng(2))
    assert len(views) == 8 and sum(len(v["image_points"]) for v in views) > 8 * 20
    full = B.board_corners(PATTERN, SQUARE)
    for v in views:
        X = v["object_points"]
        if len(X):
            np.testing.assert_allclose(cam.project(X @ v["R"].T + v["tvec"]), v["image_points"], atol=1e-6)
            assert cam.in_annulus(v["image_points"]).all()
        assert v["complete"] == (len(X) == len(full))


def _noisy_set(cam, views, seed, sigma=0.2):
    rng = np.random.default_rng(seed)
    keep = [v for v in views if len(v["image_points"]) >= 6]
    noisy = [v["image_points"] + rng.normal(scale=sigma, size=v["image_points"].shape) for v in keep]
    cs = CornerSet(cam.image_size, [View(f"v{i}", p, v["object_points"]) for i, (p, v) in enumerate(zip(noisy, keep))])
    poses = np.array([np.concatenate([bundle.rotvec(v["R"]), v["tvec"]]) for v in keep])
    return cs, poses


def _floor_fit(cam, cs, poses):
    """Plain least squares from the true intrinsics and poses (skew fixed): the estimation floor of the draw."""
    free = np.ones(mei_fit.N_INTR, bool)
    free[mei_fit.NAMES.index("s")] = False
    return bundle.adjust(mei_fit.project, mei_fit.from_camera(cam), poses, bundle.Data.from_views(cs.views), free, None)


def test_protocol_pins_the_principal_point(cam, monkeypatch):
    """What limits the ray accuracy on these boards is the principal point; the close, azimuthal boards of the
    protocol halve its standard deviation against boards spanning 45-75° (≈ 0.2 px per axis, the old protocol
    that missed 0.05° on 2 of 10 seeds)."""
    cs, poses = _noisy_set(cam, B.board_layout(cam, 20, PATTERN, SQUARE, np.random.default_rng(11)), 1011)
    sol = _floor_fit(cam, cs, poses)
    sd = sol.intr_std()[[mei_fit.NAMES.index("cx"), mei_fit.NAMES.index("cy")]]
    assert np.all(sd < 0.14), sd
    mx, rms = synthetic.ray_error_deg(cam, mei_fit.to_camera(sol, cs.image_size), step=8)
    assert rms < 0.05 and mx < 0.1
    monkeypatch.setattr(B, "SPAN_DEG", (45.0, 75.0))
    cs2, poses2 = _noisy_set(cam, B.board_layout(cam, 20, PATTERN, SQUARE, np.random.default_rng(11)), 1011)
    sd2 = _floor_fit(cam, cs2, poses2).intr_std()[[mei_fit.NAMES.index("cx"), mei_fit.NAMES.index("cy")]]
    assert np.all(sd2 > 0.16) and np.all(sd2 > 1.4 * sd), (sd, sd2)


def test_blind_mei_fit_reaches_the_floor_on_the_protocol(cam):
    """The default Mei fit (robust pass, γ-grid start) on 20 protocol boards lands on the plain least-squares
    optimum from the truth: same ray map within 0.003°, ray error < 0.05° over the whole annulus."""
    cs, poses = _noisy_set(cam, B.board_layout(cam, 20, PATTERN, SQUARE, np.random.default_rng(3)), 1003)
    fit = fit_mei(cs, CalibrateConfig(), False)
    assert fit.solution.inliers.all()  # pure Gaussian noise: the outlier cut drops nothing
    floor = _floor_fit(cam, cs, poses)
    _, r_fit = synthetic.ray_error_deg(cam, fit.camera, step=8)
    _, r_floor = synthetic.ray_error_deg(cam, mei_fit.to_camera(floor, cs.image_size), step=8)
    assert r_fit < 0.05 and abs(r_fit - r_floor) < 0.003, (r_fit, r_floor)
    assert abs(fit.rms - floor.rms) < 1e-3
