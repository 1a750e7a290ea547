"""Real-camera degradations (appearance.Degrade): ground truth untouched, images changed the way each one should,
deterministic, and only where a preset asks for them."""

import numpy as np

from omnitrack.camera.presets import get_preset
from omnitrack.config.synth import SynthConfig
from omnitrack.synth import appearance, sequence
from omnitrack.synth.dataset import make_specs


def _frames(spec, cam):
    return [(img, gt) for _f, img, gt, _o in sequence.iter_frames(spec, cam, SynthConfig())]


def test_degrade_changes_pixels_not_ground_truth():
    cam = get_preset("fisheye", 96, "ceiling", 2.8)
    base = dict(name="d", seed=9, modality="thermal", switched=False, frames=2, fps=10.0, people=3)
    plain = _frames(base, cam)
    deg = _frames({**base, "degrade": True}, cam)
    again = _frames({**base, "degrade": True}, cam)
    d = appearance.random_degrade(np.random.default_rng([9, 3]), "thermal", 96)
    assert d != appearance.NO_DEGRADE
    for (a, ga), (b, gb), (c, _gc) in zip(plain, deg, again):
        assert [p.polar for p in ga] == [p.polar for p in gb]
        assert [p.visibility for p in ga] == [p.visibility for p in gb]
        assert not np.array_equal(a, b)
        assert np.array_equal(b, c)  # deterministic


def test_each_degradation_does_what_it_says():
    cam = get_preset("hyperbolic", 128, "ceiling", 3.0)
    rng = np.random.default_rng(0)
    radiance = rng.uniform(0.2, 0.8, (128, 128, 3)).astype(np.float32)
    valid = np.ones((128, 128), bool)
    look = appearance.random_look(np.random.default_rng(1), "visible", False, SynthConfig(noise=(0.0, 0.0),
                                                                                           blur=(0.0, 0.0),
                                                                                           vignetting=(0.0, 0.0)))

    def fin(**kw):
        return appearance.finish(radiance, valid, look, cam, np.random.default_rng(2),
                                 appearance.Degrade(**kw)).astype(float)

    ref = fin()
    # low resolution removes pixel-scale detail
    hf = lambda im: np.abs(np.diff(im[20:100, 20:100, 1], axis=1)).mean()  # noqa: E731
    assert hf(fin(lowres=0.4)) < 0.6 * hf(ref)
    # the lighting gradient brightens one side and darkens the other (direction 0 = +x)
    g = fin(gradient=(0.4, 0.0))
    assert g[:, 100:].mean() > ref[:, 100:].mean() + 5 and g[:, :28].mean() < ref[:, :28].mean() - 5
    # JPEG at low quality changes the image but keeps its mean level
    j = fin(jpeg=30)
    assert not np.array_equal(j, ref) and abs(j.mean() - ref.mean()) < 3


def test_only_the_mixed_preset_degrades():
    assert all(s["degrade"] for s in make_specs(SynthConfig(preset="mixed", seed=2)))
    assert not any(s["degrade"] for s in make_specs(SynthConfig(preset="demo", seed=2)))
    mixed = make_specs(SynthConfig(preset="mixed", seed=3, sequences=30))
    assert max(s["people"] for s in mixed) >= 10  # crowds
    assert max(s["height_m"] for s in mixed if s["mount"] == "ceiling") > 3.6
    assert all(s["clutter"] == [8, 22] for s in mixed)  # busier rooms
    assert not any("clutter" in s for s in make_specs(SynthConfig(preset="mixed", seed=3, clutter=(1, 2))))
