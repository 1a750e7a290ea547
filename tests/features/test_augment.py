"""Training-time photometric augmentation (omnitrack.features.augment) and its use in extract_sequence: each
transform against a naive reference or a known property, the draw reproducible for a seed, the identity when
neutral, values in range, gray frames kept gray, and augmentation off = the unaugmented features bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.features import augment as A


def _frame(rng, h=96, w=128, colour=True):
    base = rng.integers(0, 256, (h, w, 3 if colour else 1), dtype=np.uint8)
    return base if colour else np.repeat(base, 3, axis=2)


NEUTRAL = {"gamma": 1.0, "contrast": 1.0, "brightness": 0.0, "gains": None, "saturation": None, "blur": None,
           "noise": None, "jpeg": None, "shading": None, "texture": None}


def test_draw_is_reproducible_for_a_seed_and_varies_between_seeds():
    a = [A.draw(np.random.default_rng(5), True) for _ in range(2)]
    assert a[0] == a[1]
    b = A.draw(np.random.default_rng(6), True)
    assert b != a[0]
    g = A.draw(np.random.default_rng(5), False)
    assert g["gains"] is None and g["saturation"] is None  # no colour steps for gray frames
    # over many draws every optional step occurs and is also skipped
    draws = [A.draw(np.random.default_rng(s), True) for s in range(200)]
    for k in ("blur", "noise", "jpeg", "shading", "texture"):
        n = sum(d[k] is not None for d in draws)
        assert 0 < n < 200, k
    assert any(d["saturation"] == 0.0 for d in draws)


def test_apply_neutral_is_identity_and_apply_is_deterministic(rng):
    img = _frame(rng)
    assert np.array_equal(A.apply(img, NEUTRAL), img)
    t = A.draw(np.random.default_rng(1), True)
    t.update(blur=1.0, noise={"sigma": 4.0, "seed": 3}, jpeg=60,
             texture={"amp": 10.0, "angle": 0.3, "period": 6.0, "aniso": 0.5, "seed": 4},
             shading={"angle": 1.0, "ramp": 0.3, "blob": [0.5, 0.5], "blob_size": 0.3, "blob_depth": -0.3})
    o1, o2 = A.apply(img, t), A.apply(img.copy(), t)
    assert o1.dtype == np.uint8 and o1.shape == img.shape and np.array_equal(o1, o2)
    assert not np.array_equal(o1, img)


@pytest.mark.parametrize("seed", range(6))
def test_gray_frames_stay_gray_and_shapes_are_kept(seed):
    rng = np.random.default_rng(seed)
    g3 = _frame(rng, colour=False)
    t = A.draw(np.random.default_rng(seed), A.is_colour(g3))
    t.update(noise={"sigma": 5.0, "seed": seed}, jpeg=50)
    o = A.apply(g3, t)
    assert o.shape == g3.shape and not A.is_colour(o)
    o2 = A.apply(g3[:, :, 0], t)  # a 2-D gray frame: the same plane
    assert o2.shape == g3.shape[:2] and np.array_equal(o2, o[:, :, 0])


def test_tone_matches_the_formula(rng):
    img = rng.integers(0, 256, (40, 50), dtype=np.uint8)
    gamma, c, b = 1.4, 0.7, 12.0
    v = 255.0 * (img / 255.0) ** gamma
    want = np.clip(np.rint((v - v.mean()) * c + v.mean() + b), 0, 255)
    got = A.tone(img, gamma, c, b)
    assert np.max(np.abs(got.astype(float) - want)) <= 1.0  # the LUT rounds once
    assert np.array_equal(A.tone(img, 1.0, 1.0, 0.0), img)
    lut = A.tone_lut(0.6, 1.3, -5.0)
    assert lut.dtype == np.uint8 and np.all(np.diff(lut.astype(int)) >= 0)  # monotone


def test_colour_balance_gains_and_saturation(rng):
    x = rng.uniform(0, 200, (10, 12, 3)).astype(np.float32)
    g = (1.2, 0.9, 1.1)
    got = A.colour_balance(x, g, 1.0)
    assert np.allclose(got, np.clip(x * np.array(g, np.float32), 0, 255), atol=1e-3)
    grey = A.colour_balance(x, g, 0.0)
    mean = (x * np.array(g, np.float32)).mean(axis=2)
    assert np.allclose(grey, np.clip(mean, 0, 255)[:, :, None], atol=1e-3)
    s = 1.5
    xg = x * np.array(g, np.float32)
    want = np.clip(xg.mean(2, keepdims=True) + s * (xg - xg.mean(2, keepdims=True)), 0, 255)
    assert np.allclose(A.colour_balance(x, g, s), want, atol=1e-3)


def test_shading_field_is_smooth_and_matches_the_ramp():
    h, w = 120, 160
    f = A.shading_field((h, w), 0.0, 0.4, [0.5, 0.5], 0.3, 0.0)  # ramp along x only
    assert f.shape == (h, w)
    u = (np.arange(w) / (w - 1) - 0.5) * 2
    assert np.allclose(f[h // 2, 4:-4], (1 + 0.4 * u)[4:-4], atol=0.005)  # coarse grid, interpolated
    assert np.allclose(f[h // 2], 1 + 0.4 * u, atol=0.02)  # clamped within half a coarse cell of the border
    assert np.allclose(A.shading_field((h, w), 1.0, 0.0, [0.2, 0.7], 0.3, 0.0), 1.0, atol=1e-5)
    blob = A.shading_field((h, w), 0.0, 0.0, [0.25, 0.5], 0.1, -0.5)
    assert blob[60, 40] == pytest.approx(0.5, abs=0.05) and blob[60, 150] == pytest.approx(1.0, abs=0.01)


def test_texture_field_statistics_and_grain_direction():
    t = A.texture_field((200, 240), 12.0, 0.0, 8.0, 1.0, 7)
    assert t.shape == (200, 240) and t.dtype == np.float32
    assert t.std() == pytest.approx(12.0, rel=1e-3) and abs(t.mean()) < 3.0
    assert np.array_equal(t, A.texture_field((200, 240), 12.0, 0.0, 8.0, 1.0, 7))
    # grain along x (angle 0): the texture changes much faster across (y) than along (x)
    dy, dx = np.abs(np.diff(t, axis=0)).mean(), np.abs(np.diff(t, axis=1)).mean()
    assert dy > 2.5 * dx
    t90 = A.texture_field((200, 240), 12.0, math.pi / 2, 8.0, 1.0, 7)
    assert np.abs(np.diff(t90, axis=1)).mean() > 2.5 * np.abs(np.diff(t90, axis=0)).mean()


def test_blur_noise_jpeg(rng):
    flat = np.full((64, 64), 100, np.uint8)
    n = A.noise(flat, 5.0, 1)
    assert n.dtype == np.uint8 and (n.astype(float) - 100).std() == pytest.approx(5.0, rel=0.1)
    assert np.array_equal(n, A.noise(flat, 5.0, 1)) and not np.array_equal(n, A.noise(flat, 5.0, 2))
    assert np.array_equal(A.blur(flat, 1.5), flat)  # a constant image is unchanged
    b = A.blur(n, 1.5)
    assert b.dtype == np.uint8 and b.astype(float).std() < 0.4 * n.astype(float).std()
    img = A.blur(rng.integers(0, 256, (64, 80, 3), dtype=np.uint8), 3.0)
    e95 = np.abs(A.jpeg(img, 95).astype(float) - img).mean()
    e15 = np.abs(A.jpeg(img, 15).astype(float) - img).mean()
    assert A.jpeg(img, 50).shape == img.shape and e95 < 0.5 * e15
    assert A.jpeg(img[:, :, 0], 50).shape == img.shape[:2]


def test_people_mask_matches_the_polar_test():
    size, centre = (200, 180), (101.0, 88.5)
    boxes = np.array([[0.3, 0.6, 20.0, 70.0], [6.2, 0.5, 40.0, 90.0], [2.5, 2.0, 0.0, 30.0]])
    m = A.people_mask(size, centre, boxes, n_arc=64)
    yy, xx = np.mgrid[0:size[1], 0:size[0]]
    r = np.hypot(xx - centre[0], yy - centre[1])
    th = np.mod(np.arctan2(yy - centre[1], xx - centre[0]), 2 * np.pi)
    want = np.zeros_like(m)
    for tc, dt, r0, r1 in boxes:
        d = np.abs(np.mod(th - tc + np.pi, 2 * np.pi) - np.pi)
        want |= (r >= r0) & (r <= r1) & (d <= dt / 2)
    assert m.shape == (size[1], size[0])
    assert np.mean(m != want) < 0.015 and m[int(centre[1] + 45 * math.sin(0.3)), int(centre[0] + 45 * math.cos(0.3))]
    assert not A.people_mask(size, centre, np.zeros((0, 4))).any()


def test_texture_is_kept_off_the_people(rng):
    img = np.full((60, 80, 3), 120, np.uint8)
    mask = np.zeros((60, 80), bool)
    mask[20:40, 30:50] = True
    t = dict(NEUTRAL, texture={"amp": 15.0, "angle": 0.0, "period": 4.0, "aniso": 0.0, "seed": 1})
    o = A.apply(img, t, mask)
    assert np.all(o[mask] == 120) and np.abs(o[~mask].astype(int) - 120).mean() > 5


def test_config_validates_augment_fields():
    from omnitrack.config.features import FeaturesConfig
    from omnitrack.errors import ConfigError

    with pytest.raises(ConfigError, match="augment_copies"):
        FeaturesConfig(augment_copies=-1)
    with pytest.raises(ConfigError, match="augment_negatives"):
        FeaturesConfig(augment_negatives=-0.5)


@pytest.fixture(scope="module")
def tiny_sequence(tmp_path_factory):
    """One rendered visible training sequence (4 frames, 320 px) and its sampling parameters."""
    from omnitrack.config import load as load_config
    from omnitrack.features.dataset import read_dataset
    from omnitrack.features.sampling import seq_dict
    from omnitrack.stages import extract_features, synth
    from omnitrack.workspace import Workspace

    root = tmp_path_factory.mktemp("aug")
    (root / "config.yaml").write_text("synth:\n  preset: visible\n  sequences: 1\n  frames: 4\n  seed: 5\n"
                                      "  size: 320\n  write_video: false\nextract_features:\n  frame_step: 2\n"
                                      "  negatives_per_frame: 10\n  size_correction: 'off'\n")
    cfg = load_config(root / "config.yaml")
    synth.run(Workspace(root), cfg, root / "data", progress=False)
    seq = seq_dict(read_dataset(root / "data", split="train")[0])
    spec = extract_features.descriptor_spec("ram-hog", cfg.extract_features).to_dict()
    p = extract_features.sampling_params(cfg)
    p["size_correction"], p["box_correction"], p["radial_correction"] = "off", None, None
    return seq, spec, p


def test_extract_sequence_augmentation_adds_copies_and_leaves_the_rest(tiny_sequence):
    from omnitrack.features.sampling import KIND_AUG_NEGATIVE, KIND_AUG_POSITIVE, extract_sequence

    seq, spec, p = tiny_sequence
    off = extract_sequence(seq, spec, dict(p, augment_copies=0), 9)
    on = extract_sequence(seq, spec, dict(p, augment_copies=1, augment_negatives=0.5), 9)
    again = extract_sequence(seq, spec, dict(p, augment_copies=1, augment_negatives=0.5), 9)
    assert np.array_equal(on["X"], again["X"]) and np.array_equal(on["kind"], again["kind"])
    plain = on["kind"] < KIND_AUG_POSITIVE
    # the unaugmented samples are the same draws, bit for bit
    assert np.array_equal(on["X"][plain], off["X"]) and np.array_equal(on["box"][plain], off["box"])
    n_pos = int(np.sum(off["y"] > 0))
    aug_pos = on["kind"] == KIND_AUG_POSITIVE
    assert n_pos > 0 and int(aug_pos.sum()) == n_pos  # one augmented copy of every positive (and its jitter)
    assert np.all(on["y"][aug_pos] == 1) and np.all(on["y"][on["kind"] == KIND_AUG_NEGATIVE] == -1)
    n_frames = len(np.unique(off["frame"]))
    assert int(np.sum(on["kind"] == KIND_AUG_NEGATIVE)) == 5 * n_frames
    assert np.all(np.isfinite(on["X"])) and not np.allclose(on["X"][aug_pos], off["X"][off["y"] > 0])


def test_sampling_params_carry_the_copies_only_when_augment_is_on():
    from omnitrack import config
    from omnitrack.stages.extract_features import sampling_params

    cfg = config.defaults()
    assert sampling_params(cfg.replace("extract_features", augment=False, augment_copies=2))["augment_copies"] == 0
    assert sampling_params(cfg.replace("extract_features", augment=True, augment_copies=2))["augment_copies"] == 2
