"""Mirror-rim mode on rigs whose mirror is surrounded by rings (issue #4): the mirror's outer zone reflecting the
black housing, a grey bevel ring, the housing. The rim is the mirror's edge (the bevel's inner edge), not the
scene's boundary inside it nor the bevel's outer edge."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.camera.calibrate import rim

CX, CY = 372.3, 341.8  # off the image centre
R_DISC, R_SCENE, R_RIM, R_BEVEL = 45.0, 250.0, 285.0, 318.0


def _ringed_frame(seed: int = 0) -> np.ndarray:
    """A textured mirrored scene out to R_SCENE, the mirror's dark outer zone (reflected housing) to R_RIM, a bright
    bevel ring to R_BEVEL, a dark housing, a bright surround outside 380 px; a dark blind disc of R_DISC."""
    import cv2

    h, w = 720, 760
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    r = np.hypot(xx - CX, yy - CY)
    th = np.arctan2(yy - CY, xx - CX)
    # scene: blocks in polar cells (walls, furniture) plus fine texture, mostly brighter than the reflected housing
    cells = rng.uniform(70.0, 230.0, size=(64, 24))
    scene = cells[((th + math.pi) / (2 * math.pi) * 64).astype(int) % 64, np.minimum((r / 12.0).astype(int), 23)]
    scene = scene + 25.0 * np.sin(xx / 5.0) * np.sin(yy / 7.0)
    img = np.select([r < R_DISC, r < R_SCENE, r < R_RIM, r < R_BEVEL, r < 380.0],
                    [15.0, scene, 35.0, 160.0, 25.0], 200.0)
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 1.0)
    return img + rng.normal(scale=3.0, size=img.shape).astype(np.float32)


def test_rim_is_the_bevels_inner_edge_not_the_scene_boundary_or_the_bevels_outer_edge():
    det = rim.detect_rim(_ringed_frame())
    assert abs(det["r_max"] - R_RIM) < 2.0, det
    assert math.hypot(det["centre"][0] - CX, det["centre"][1] - CY) < 1.0
    assert det["scene_radius"] < det["r_max"]  # the scene's extent was found inside the rim
    assert abs(det["r_min"] - R_DISC) < 1.5 and det["disc_centre"] is not None


def test_same_result_for_other_noise_and_seeds():
    img = _ringed_frame(seed=3)
    for seed in (0, 1, 2):
        det = rim.detect_rim(img, seed=seed)
        assert abs(det["r_max"] - R_RIM) < 2.0
        assert math.hypot(det["centre"][0] - CX, det["centre"][1] - CY) < 1.0


def test_choose_rim_rules():
    def cand(r, support, polarity=1.0):
        return {"circle": (100.0, 100.0, r), "support": support, "polarity": polarity, "n_rays": 1, "rms": 1.0}

    # the scene's ragged boundary (low support) loses to the mirror's edge outside it
    cands = [cand(477.0, 0.63, -1.0), cand(540.0, 0.94), cand(608.0, 1.0, -1.0)]
    assert rim.choose_rim(cands, [False, True, True])["circle"][2] == 540.0
    # equally consistent: beyond the scene (textureless band inside) wins over the scene's boundary
    cands = [cand(252.0, 1.0, -1.0), cand(307.0, 1.0, -1.0)]
    assert rim.choose_rim(cands, [False, True])["circle"][2] == 307.0
    # the scene reaches the rim: the innermost consistent circle
    assert rim.choose_rim(cands, [False, False])["circle"][2] == 252.0
    assert rim.choose_rim(cands, None)["circle"][2] == 252.0
    # the two sides of a thin line at the rim: the outer side
    cands = [cand(523.0, 0.42, 1.0), cand(531.0, 0.40, -1.0)]
    assert rim.choose_rim(cands, [True, True])["circle"][2] == 531.0
    assert rim.choose_rim([], None) is None


def test_pyomniunwarp_v01_rim_is_the_mirror_edge(shared_data):
    """v0.1: the author unwarps with Rmax = 540 px; the bevel's outer edge (~608 px) is not the rim."""
    path = shared_data / "pyomniunwarp-catadioptric/v0.1/example.jpg"
    assert path.exists(), f"the reference data at {shared_data} is incomplete: no pyomniunwarp v0.1 frame at {path}"
    det = rim.detect_rim(rim.mean_frame(path))
    assert abs(det["r_max"] - 540.0) / 540.0 < 0.02
    assert det["disc_centre"] is not None
    assert math.hypot(det["disc_centre"][0] - det["centre"][0], det["disc_centre"][1] - det["centre"][1]) < 8.0


def test_choose_blank_rim_rules():
    def cand(r, support, polarity=-1.0):
        return {"circle": (100.0, 100.0, r), "support": support, "polarity": polarity, "n_rays": 1, "rms": 1.0,
                "strength": 1.0}

    # an inner scene edge whose outside looks blank next to its own big step loses to the mirror's fainter edge
    cands = [cand(263.0, 0.78), cand(307.0, 0.96)]
    assert rim.choose_blank_rim(cands, [(50.0, 9.7, -40.0), (10.8, 1.0, -50.0)])["circle"][2] == 307.0
    # a structured outside (a housing, a textured surround) is not blank: no pick
    assert rim.choose_blank_rim(cands, [(50.0, 40.0, -40.0), (10.8, 9.0, -50.0)]) is None
    # a plain surround brighter than the mirror's interior is a lit background beyond a housing
    assert rim.choose_blank_rim([cand(307.0, 0.96, +1.0)], [(-150.0, 1.0, 120.0)]) is None
    # too few supporting rays, or a step whose sign contradicts the edge's polarity, do not count
    assert rim.choose_blank_rim([cand(307.0, 0.4)], [(10.8, 1.0, -50.0)]) is None
    assert rim.choose_blank_rim([cand(307.0, 0.96, +1.0)], [(10.8, 1.0, -50.0)]) is None
    assert rim.choose_blank_rim([cand(307.0, 0.96)], [(float("nan"),) * 3]) is None
    # a thermal mirror's cold ceiling band can be darker than the outside: a rising last step is fine
    assert rim.choose_blank_rim([cand(192.0, 0.95, +1.0)], [(-3.1, 0.4, -30.0)])["circle"][2] == 192.0


def test_outside_blank_ignores_a_lighting_gradient_but_not_a_housing_ring():
    import cv2

    h = w = 400
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    r = np.hypot(xx - 199.5, yy - 199.5)
    plain = np.where(r < 150.0, 120.0, 10.0 + 0.03 * xx)  # mirror disc, dark surround with a lighting gradient
    ringed = np.where(r < 150.0, 120.0, np.where(r < 175.0, 90.0, 10.0))  # a bevel ring outside the mirror
    for img, blank in ((plain, True), (ringed, False)):
        sm = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 2.0)
        step, spread, lift = rim.outside_blank(rim._frame_samples(sm), (199.5, 199.5, 150.0))
        assert lift < -50.0
        assert step > (100.0 if blank else 25.0)  # the circle's own step: 120 → 10, or 120 → 90 onto the bevel
        assert (spread <= rim.BLANK_RATIO * step) is blank, (step, spread)


def _synth_thermal_mean(camera_preset: str, seed: int, size: int = 400, frames: int = 10):
    """Temporal mean of a short thermal sequence rendered by omnitrack synth (mixed preset: real-camera degradations
    such as low resolution, halo, JPEG, lighting gradients) → (grey mean frame, true camera)."""
    import cv2

    from omnitrack.config.synth import SynthConfig
    from omnitrack.synth.dataset import make_specs, spec_camera
    from omnitrack.synth.sequence import iter_frames

    cfg = SynthConfig(preset="mixed", seed=seed, sequences=1, frames=frames, size=size, camera_preset=camera_preset,
                      mount="ceiling", modality="thermal", polarity_fraction=0.0, write_video=False,
                      write_frames=False)
    spec = make_specs(cfg, splits=("train",))[0]
    cam = spec_camera(spec)
    grey = [cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float32) for _, img, _, _ in iter_frames(spec, cam, cfg)]
    return np.mean(grey, axis=0), cam


@pytest.mark.parametrize("camera_preset, seed", [("hyperbolic", 0), ("hyperbolic", 3), ("parabolic", 0),
                                                  ("fisheye", 2), ("fisheye", 3)])
def test_synthetic_thermal_rim_within_2_percent(camera_preset, seed):
    """Plain thermal walls have little texture, and the mirror's outer zone sees the cold ceiling as a dark uniform
    band: the scene's texture ends well inside the rim (hyperbolic / parabolic), or the wall's edge is stronger than
    the mirror's faint last step to the black outside (fisheye). The rim is the edge against the blank outside."""
    img, cam = _synth_thermal_mean(camera_preset, seed)
    det = rim.detect_rim(img)
    r_true = cam.annulus[1]
    assert abs(det["r_max"] - r_true) / r_true < 0.02, (det["r_max"], r_true, det["rim_rule"])
    assert math.hypot(det["centre"][0] - cam.centre[0], det["centre"][1] - cam.centre[1]) < 3.0
    assert det["rim_rule"] == "blank outside"
