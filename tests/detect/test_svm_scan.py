"""SVM training / Platt posterior, the row scan against per-window descriptors, model loading errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.detect.scan import logit_threshold, nms
from omnitrack.detect.svm import LinearModel, fit_platt, platt_prob, train
from omnitrack.errors import ArtefactError, InputDataError
from omnitrack.features.descriptors import DescriptorSpec, RamExtractor
from omnitrack.features.lattice import PolarLattice
from omnitrack.kernels import ram as K


def test_platt_recovers_a_known_sigmoid():
    rng = np.random.default_rng(0)
    f = rng.normal(0, 2, 20000)
    A, B = -1.7, 0.4
    y = rng.random(len(f)) < platt_prob(f, A, B)
    a, b = fit_platt(f, y)
    assert a == pytest.approx(A, abs=0.08) and b == pytest.approx(B, abs=0.08)
    assert logit_threshold(0.5, a, b) == pytest.approx(-b / a)
    p = platt_prob(np.array([-800.0, 0.0, 800.0]), a, b)  # no overflow at extreme scores
    assert np.all(np.isfinite(p)) and p[0] < 1e-6 and p[2] > 1 - 1e-6


def test_platt_needs_both_classes():
    with pytest.raises(InputDataError, match="positives and negatives"):
        fit_platt(np.zeros(5), np.ones(5))


def test_train_separates_and_mines(tmp_path):
    rng = np.random.default_rng(1)
    d = 20
    Xp = rng.normal(0.6, 1, (200, d))
    Xn = rng.normal(-0.6, 1, (400, d))
    X = np.concatenate([Xp, Xn]).astype(np.float32)
    y = np.r_[np.ones(200), -np.ones(400)]
    calls = []

    def mine(w, b, cap):
        calls.append(cap)
        cand = rng.normal(-0.3, 1, (2000, d)).astype(np.float32)  # the top-scoring ones are hard
        f = cand @ w + b
        return cand[np.argsort(-f)[:cap]]

    model, rep = train(X, y, c_grid=(0.01, 1.0), cv_folds=3, hard_negative_rounds=2, hard_negatives_per_round=50,
                       platt_holdout=0.25, seed=0, mine=mine)
    assert calls == [50, 50]
    assert [r["round"] for r in rep["rounds"]] == [0, 1, 2]
    assert rep["rounds"][2]["n_neg"] > rep["rounds"][0]["n_neg"]
    assert rep["cv_ap"] > 0.9 and rep["holdout_ap"] > 0.85
    assert model.A < 0  # higher score → higher posterior
    p = model.prob(model.decision(Xp))
    assert np.mean(p) > 0.6
    path = model.save(tmp_path / "svm.npz")
    back = LinearModel.load(path)
    np.testing.assert_array_equal(back.w, model.w)
    assert (back.b, back.A, back.B) == (model.b, model.A, model.B)


class _Cam:
    """A minimal annulus-like camera for the scan (image size, centre, annulus, mount)."""

    def __init__(self, size=96, mount="ceiling"):
        self.image_size = (size, size)
        self.centre = ((size - 1) / 2, (size - 1) / 2)
        self.annulus = (6.0, size / 2 - 2)
        self.mount = mount
        self.is_parametric = False


def _sizes(lo, hi):
    from omnitrack.features.sizes import SizeModel

    r = np.linspace(lo, hi, 9)
    return SizeModel(r, 0.45 * r + 6.0, np.full(9, 0.35), "test")


@pytest.mark.parametrize("descriptor,mount", [("ram-hog", "ceiling"), ("ram-hog", "floor"),
                                              ("ram-gradcode", "ceiling")])
def test_row_scan_equals_per_window_descriptors(descriptor, mount):
    from omnitrack.detect.scan import RamDetector

    cam = _Cam(mount=mount)
    lat = PolarLattice.build(cam.centre, cam.image_size, np.linspace(6.0, 46.0, 41), 240)
    spec = DescriptorSpec.make(descriptor, cells_radial=8, cells_angular=4, ring_px=1, angle_px=1,
                               context_radial=0.1, context_angular=0.2)
    ex = RamExtractor(spec, cam, _sizes(14.0, 30.0), lattice=lat)
    rng = np.random.default_rng(2)
    img = rng.integers(0, 255, (96, 96)).astype(np.uint8)
    w = rng.normal(size=spec.dim).astype(np.float32)
    det = RamDetector(ex, LinearModel(w, 0.3, -1.0, 0.0), scale_steps=1, scale_step=1.2, radial_stride=0.25,
                      angular_stride=0.25, threshold=0.5, nms_iou=0.4)
    f = det.scores(img)
    X = ex.describe_windows(ex.integral(img), det.windows)
    np.testing.assert_allclose(f, X @ w + 0.3, atol=2e-4)
    assert np.all(det.windows[:, 4] == (mount == "floor"))
    # windows cover the whole circle at every row, including the seam at θ = 0
    for r in range(len(det.rows)):
        a0 = det.windows[det.row_of == r, 2]
        assert a0.min() == 0 and a0.max() + det.rows[r, 2] * det.rows[r, 3] >= lat.na


def test_nms_wrapper_handles_empty_and_seam():
    assert len(nms(np.zeros((0, 4)), np.zeros(0), 0.4)) == 0
    b = np.array([[0.01, 0.3, 50, 90], [2 * math.pi - 0.02, 0.3, 50, 90], [3.0, 0.3, 50, 90]])
    keep = nms(b, np.array([0.9, 0.8, 0.1]), 0.4)
    assert list(keep) == [0, 2]


def test_model_with_mismatched_feature_spec_is_refused(tmp_path):
    from omnitrack.detect.model import Detector
    from omnitrack.workspace import digest_obj, header, write_json

    spec = DescriptorSpec.make("ram-hog", cells_radial=8, cells_angular=4, ring_px=1, angle_px=1,
                               context_radial=0.1, context_angular=0.2)
    fs = spec.to_dict()
    dg = digest_obj(fs)
    m = LinearModel(np.zeros(spec.dim, np.float32), 0.0, -1.0, 0.0, {"spec_digest": dg})
    m.save(tmp_path / "svm.npz")
    write_json(tmp_path / "spec.json", {**header("omnitrack-model-spec"), "method": "ram-hog", "feature_spec": fs,
                                        "spec_digest": dg, "dim": spec.dim})
    assert Detector.load(tmp_path).method == "ram-hog"
    # the same SVM under a spec with other cells: dimension mismatch
    fs2 = dict(fs, cells_radial=16)
    write_json(tmp_path / "spec.json", {**header("omnitrack-model-spec"), "method": "ram-hog", "feature_spec": fs2,
                                        "spec_digest": digest_obj(fs2), "dim": spec.dim})
    with pytest.raises(ArtefactError, match="does not match"):
        Detector.load(tmp_path)
    LinearModel(np.zeros(spec.dim, np.float32), 0.0, -1.0, 0.0, {"spec_digest": digest_obj(fs2)}).save(
        tmp_path / "svm.npz")
    with pytest.raises(ArtefactError, match="dimensions"):
        Detector.load(tmp_path)


def test_hog_kernel_jit_off_agrees():
    """The pure-Python body of the kernels (numba's py_func) gives the same descriptor as the compiled one."""
    lat = PolarLattice.build((20.3, 20.6), (40, 40), np.linspace(3, 19, 9), 48)
    rng = np.random.default_rng(4)
    img = rng.integers(0, 255, (40, 40)).astype(np.float32)
    gx, gy = K.gradients.py_func(img)
    ones = np.ones(len(lat.pix), np.float32)
    H = K.bin_orientations.py_func(gx, gy, lat.pix, lat.pbin, lat.cosp, lat.sinp, ones, ones, lat.nbins, 9)
    S = K.integral(H, lat.nr, lat.na)
    win = np.array([[1, 9, 44, 12, 0, 0]], np.int64)
    a = K.hog_windows(S, win, 4, 4, 2, 1, 0.2, 1e-3)
    gx2, gy2 = K.gradients(img)
    H2 = K.bin_orientations(gx2, gy2, lat.pix, lat.pbin, lat.cosp, lat.sinp, ones, ones, lat.nbins, 9)
    b = K.hog_windows(K.integral(H2, lat.nr, lat.na), win, 4, 4, 2, 1, 0.2, 1e-3)
    np.testing.assert_allclose(a, b, atol=1e-6)


def _hog_scan(mount="ceiling", **kw):
    from omnitrack.detect.scan import RamDetector

    cam = _Cam(mount=mount)
    lat = PolarLattice.build(cam.centre, cam.image_size, np.linspace(6.0, 46.0, 41), 240)
    spec = DescriptorSpec.make("ram-hog", cells_radial=8, cells_angular=4, ring_px=1, angle_px=1,
                               context_radial=0.1, context_angular=0.2)
    ex = RamExtractor(spec, cam, _sizes(14.0, 30.0), lattice=lat)
    rng = np.random.default_rng(2)
    img = rng.integers(0, 255, (96, 96)).astype(np.uint8)
    w = rng.normal(size=spec.dim).astype(np.float32)
    model = LinearModel(w, 0.3, -1.0, 0.0, kw.pop("meta", {}))
    det = RamDetector(ex, model, scale_steps=1, scale_step=1.2, radial_stride=0.25, angular_stride=0.25,
                      threshold=0.5, nms_iou=0.4, **kw)
    return det, ex, img, w, spec


def test_cascade_rejects_exactly_the_windows_below_the_stage1_threshold():
    from omnitrack.detect.scan import calibrate_cascade, cascade_rows

    det0, ex, img, w, spec = _hog_scan()
    X = ex.describe_windows(ex.integral(img), det0.windows)
    full = X @ w + 0.3
    rows = cascade_rows(w, spec, 0.25)
    nbr = (spec.cells_radial - spec.block) // spec.block_stride + 1
    assert len(rows) == math.ceil(0.25 * nbr) and np.all(np.diff(rows) > 0)
    per = spec.dim // nbr
    dims = (rows[:, None] * per + np.arange(per)).ravel()
    part = X[:, dims] @ w[dims] + 0.3
    cas = calibrate_cascade(w, 0.3, spec, X, quantile=0.5, min_score=None)  # the "positives": every window
    assert cas["t1"] == pytest.approx(np.quantile(part, 0.5), abs=1e-4)
    det, *_ = _hog_scan(meta={"cascade": cas})
    f = det.scores(img)
    passed = np.isfinite(f)
    assert 0.3 < passed.mean() < 0.7
    np.testing.assert_allclose(f[passed], full[passed], atol=2e-4)
    assert np.all(part[~passed] < cas["t1"] + 1e-4) and np.all(part[passed] >= cas["t1"] - 1e-4)
    # positives the full model rejects do not lower the threshold
    hi = calibrate_cascade(w, 0.3, spec, X, quantile=0.5, min_score=float(np.median(full)))
    assert hi["n_pos"] == int(np.sum(full >= np.median(full))) and hi["t1"] >= cas["t1"]
    # the cascade is off on request, and for models without one
    f_off = _hog_scan(meta={"cascade": cas}, cascade=False)[0].scores(img)
    np.testing.assert_allclose(f_off, full, atol=2e-4)


def test_scan_widths_are_not_quantised_by_the_lattice():
    det, ex, img, w, spec = _hog_scan()
    lat = ex.lattice
    for (i0, i1, ncols, step), r in zip(det.rows, range(len(det.rows))):
        b = det.boxes[det.row_of == r]
        # the window's angular width is nca of ncols columns, whatever ncols is (no divisor of na needed)
        np.testing.assert_allclose(b[:, 1] * (1 + 2 * spec.context_angular), 2 * math.pi * 4 / ncols, rtol=1e-9)
    assert any(lat.na % n for n in det.rows[:, 2])


def test_local_search_only_improves_and_returns_real_window_scores():
    det, ex, img, w, spec = _hog_scan(width_search=(0.7, 1.0, 1.3), shift_search=(-0.1, 0.0, 0.1))
    S = ex.integral(img)
    boxes = det.boxes[::97][:6]
    f0 = ex.describe(S, boxes) @ w + 0.3
    nb, nf = det.local_search(S, boxes, f0.astype(float))
    assert np.all(nf >= f0 - 1e-6) and np.any(nf > f0)
    np.testing.assert_allclose(ex.describe(S, nb) @ w + 0.3, nf, atol=1e-4)
    np.testing.assert_allclose(nb[:, 2:], boxes[:, 2:])  # radii untouched


def test_detect_uses_the_models_geometry_not_the_config(tmp_path):
    from omnitrack.detect.model import Detector, size_params
    from omnitrack.workspace import digest_obj, header, write_json

    spec = DescriptorSpec.make("ram-hog", cells_radial=8, cells_angular=4, ring_px=1, angle_px=1,
                               context_radial=0.1, context_angular=0.2)
    fs = spec.to_dict()
    dg = digest_obj(fs)
    LinearModel(np.zeros(spec.dim, np.float32), 0.0, -1.0, 0.0, {"spec_digest": dg}).save(tmp_path / "svm.npz")
    doc = {**header("omnitrack-model-spec"), "method": "ram-hog", "feature_spec": fs, "spec_digest": dg,
           "dim": spec.dim, "params": {"person_height_m": 1.4, "person_width_m": 0.4, "min_person_px": 30.0}}
    write_json(tmp_path / "spec.json", doc)
    assert size_params(Detector.load(tmp_path)) == {"person_height_m": 1.4, "person_width_m": 0.4,
                                                    "min_person_px": 30.0}
    # a model from before the geometry was stored: the config section's defaults (what it was trained with)
    write_json(tmp_path / "spec.json", {**doc, "params": {}})
    from omnitrack.config.features import FeaturesConfig

    d = FeaturesConfig()
    assert size_params(Detector.load(tmp_path)) == {"person_height_m": d.person_height_m,
                                                    "person_width_m": d.person_width_m,
                                                    "min_person_px": d.min_person_px}


def test_near_axis_setting_travels_from_the_config_to_the_models_scan(tmp_path):
    """``extract_features.near_axis`` is a stored sampling parameter; a model's scan is built from its own stored
    parameters, so a near-axis model scans closer to the mirror axis than a plain one on the same camera whatever
    the current config says, and a model without the key (trained before it) scans as before."""
    from omnitrack.camera import get_preset
    from omnitrack.config import load as load_config
    from omnitrack.detect.model import Detector, build
    from omnitrack.stages.extract_features import sampling_params
    from omnitrack.workspace import digest_obj, header, write_json

    cfg = load_config(None)
    on = sampling_params(cfg.replace("extract_features", near_axis=True))
    off = sampling_params(cfg)
    assert on["near_axis"] is True and off["near_axis"] is False
    spec = DescriptorSpec.make("ram-hog", cells_radial=8, cells_angular=4, ring_px=1, angle_px=1,
                               context_radial=0.1, context_angular=0.2)
    fs, dg = spec.to_dict(), digest_obj(spec.to_dict())
    cam = get_preset("hyperbolic", 640, "ceiling", 2.9)
    lo = {}
    for name, params in (("on", on), ("off", off), ("old", {k: v for k, v in off.items() if k != "near_axis"})):
        d = tmp_path / name
        d.mkdir()
        LinearModel(np.zeros(spec.dim, np.float32), 0.0, -1.0, 0.0, {"spec_digest": dg}).save(d / "svm.npz")
        write_json(d / "spec.json", {**header("omnitrack-model-spec"), "method": "ram-hog", "feature_spec": fs,
                                     "spec_digest": dg, "dim": spec.dim, "params": params})
        lo[name] = build(Detector.load(d), cam, cfg.detect, contour=False).ex.sizes.r_range[0]
    assert lo["on"] < lo["off"] - 3.0 and lo["old"] == lo["off"]
