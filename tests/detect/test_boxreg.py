"""Box regression (omnitrack.detect.boxreg): the target / apply round trip across θ = 0, the ridge from sufficient
statistics against scikit-learn's Ridge, recovery of a known linear correction with whole-group folds, the
artefact round trip and its errors, and the train-svm → detect plumbing on a tiny synthetic workspace."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from omnitrack.detect import boxreg as R
from omnitrack.errors import ArtefactError


def _boxes(rng, n):
    th = rng.uniform(0, 2 * math.pi, n)
    dth = rng.uniform(0.1, 1.2, n)
    r0 = rng.uniform(20, 200, n)
    return np.stack([th, dth, r0, r0 + rng.uniform(20, 80, n)], axis=1)


def test_targets_and_apply_are_inverse_across_the_seam():
    rng = np.random.default_rng(0)
    g = _boxes(rng, 200)
    b, src = R.jitter_boxes(g, 3, rng)
    assert len(b) > 300 and np.all(b[:, 3] > b[:, 2])
    np.testing.assert_allclose(R.apply(b, R.targets(b, src)), src, atol=1e-9)
    # a box just below 2π and its person just above 0: a small positive shift, not a turn of almost 2π
    b0 = np.array([[2 * math.pi - 0.05, 0.4, 50.0, 100.0]])
    g0 = np.array([[0.03, 0.4, 50.0, 100.0]])
    t = R.targets(b0, g0)
    assert t[0, 0] == pytest.approx(0.08 / 0.4) and t[0, 1] == pytest.approx(0.0)
    np.testing.assert_allclose(R.apply(b0, t), g0, atol=1e-12)
    # a floor mount (windows read reversed along the radius): the radial targets are those of the radially
    # mirrored boxes on a ceiling mount (r -> R - r), so one map serves both; round trip with mixed mounts
    flip = rng.random(len(b)) < 0.5

    def mirror(x, R=400.0):
        m = x.copy()
        m[:, 2], m[:, 3] = R - x[:, 3], R - x[:, 2]
        return m

    tf = R.targets(b[flip], src[flip], True)
    np.testing.assert_allclose(tf, R.targets(mirror(b[flip]), mirror(src[flip]), False), atol=1e-9)
    np.testing.assert_allclose(R.apply(b, R.targets(b, src, flip), flip), src, atol=1e-9)
    # the jittered boxes overlap their person at least MIN_IOU
    from omnitrack.evaluate.matching import polar_iou_elem

    assert np.all(polar_iou_elem(b, src) >= R.MIN_IOU)


def test_ridge_from_sufficient_statistics_equals_sklearn():
    from sklearn.linear_model import Ridge

    rng = np.random.default_rng(1)
    X = rng.normal(size=(500, 40)) + 2.0
    T = X @ rng.normal(size=(40, 4)) * 0.1 + rng.normal(size=(500, 4)) + 0.5
    for alpha in (0.1, 10.0, 1000.0):
        coef, icpt = R._ridge_solve(R._ridge_stats(X, T), alpha)
        ref = Ridge(alpha=alpha).fit(X, T)
        np.testing.assert_allclose(coef, ref.coef_, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(icpt, ref.intercept_, rtol=1e-8, atol=1e-10)


def test_fit_recovers_a_linear_correction_and_clamps():
    """Descriptors that carry the corrections linearly (plus noise): the fit raises the mean IoU well above the
    uncorrected boxes', held out over whole groups, and predictions stay inside LIMITS."""
    rng = np.random.default_rng(2)
    g = _boxes(rng, 300)
    b, src = R.jitter_boxes(g, 8, rng)
    T = R.targets(b, src)
    D = 30
    M = rng.normal(size=(4, D))
    X = T @ M + 0.05 * rng.normal(size=(len(T), D))
    groups = np.repeat(np.arange(6), int(math.ceil(len(T) / 6)))[: len(T)]
    reg, rep = R.fit(X, b, src, groups, alphas=(0.01, 1.0, 100.0))
    assert rep["n_groups"] == 6 and rep["n_samples"] == len(T)
    assert rep["uncorrected_mean_iou"] < 0.75
    assert rep["cv_mean_iou"][f"{rep['alpha']:g}"] > 0.95
    assert reg.dim == D and reg.W.dtype == np.float32
    out = reg.refine(b, X)
    assert R.mean_iou(out, src) > 0.95
    # a descriptor far outside the training range: the correction is clamped, the box stays a box
    t = reg.predict(1e3 * X[:5])
    assert np.all(np.abs(t) <= R.LIMITS + 1e-12)
    big = reg.refine(b[:5], 1e3 * X[:5])
    assert np.all(big[:, 1] > 0) and np.all(big[:, 3] >= big[:, 2]) and np.all(big[:, 2] >= 0)
    # deterministic
    reg2, rep2 = R.fit(X, b, src, groups, alphas=(0.01, 1.0, 100.0))
    np.testing.assert_array_equal(reg2.W, reg.W)
    assert rep2 == rep
    with pytest.raises(ValueError, match="too few"):
        R.fit(X[:10], b[:10], src[:10], groups[:10])


def test_artefact_round_trip_and_errors(tmp_path):
    from omnitrack.workspace import save_npz

    rng = np.random.default_rng(3)
    reg = R.BoxRegressor(rng.normal(size=(4, 12)).astype(np.float32), rng.normal(size=4), "abc", {"alpha": 3.0})
    p = reg.save(tmp_path / "boxreg.npz")
    back = R.BoxRegressor.load(p)
    np.testing.assert_array_equal(back.W, reg.W)
    np.testing.assert_array_equal(back.b, reg.b)
    assert back.spec_digest == "abc" and back.meta["alpha"] == 3.0
    X = rng.normal(size=(7, 12))
    b = _boxes(rng, 7)
    np.testing.assert_array_equal(back.refine(b, X), reg.refine(b, X))
    bad = save_npz(tmp_path / "bad.npz", R.FORMAT, {"targets": list(R.TARGETS)}, W=np.zeros((3, 12)), b=np.zeros(4))
    with pytest.raises(ArtefactError, match=r"\(4, D\)"):
        R.BoxRegressor.load(bad)
    nan = save_npz(tmp_path / "nan.npz", R.FORMAT, {"targets": list(R.TARGETS)}, W=np.full((4, 12), np.nan),
                   b=np.zeros(4))
    with pytest.raises(ArtefactError, match="finite"):
        R.BoxRegressor.load(nan)
    other = save_npz(tmp_path / "other.npz", R.FORMAT, {"targets": ["x", "y", "w", "h"]}, W=np.zeros((4, 12)),
                     b=np.zeros(4))
    with pytest.raises(ArtefactError, match="targets"):
        R.BoxRegressor.load(other)
    with pytest.raises(ArtefactError):
        R.BoxRegressor.load(save_npz(tmp_path / "svm.npz", "omnitrack-svm", {}, w=np.zeros(3)))


TINY_EXTRA = "  box_regression_frames: 24\n  box_jitter: 6\n"


def test_train_svm_learns_a_box_regression_that_detect_applies(tmp_path, monkeypatch):
    """train-svm writes boxreg.npz beside svm.npz and records the fit; its held-out IoU beats the uncorrected
    boxes'; a loaded model carries it (in its digest); detect moves exactly the boxes the plain scan gives, by
    the regression of their own descriptors, and scores each by the mean of the two windows' decision values
    (``detect.regressed_weight`` 0.5; 0 keeps the scan box's); a model of other features and a damaged file
    are refused; retraining without it removes the stale file."""
    import dataclasses

    from omnitrack import camera as camera_mod
    from omnitrack.detect import scan as scan_mod
    from omnitrack.detect.model import Detector, build
    from omnitrack.features.dataset import read_dataset
    from omnitrack.features.sampling import gray_of
    from omnitrack.features.sizes import clip_boxes
    from omnitrack.io.frames import open_source
    from omnitrack.stages import train_svm

    from .test_platt_frames import tiny_workspace, two_sequence_config

    ws, ws_dir, cfg, data = tiny_workspace(tmp_path, two_sequence_config(TINY_EXTRA))
    train_svm.run(ws, cfg, progress=False)
    mdir = ws_dir / "models" / "ram-hog"
    rec = json.loads((mdir / "spec.json").read_text())["box_regression"]
    assert rec["applied"] and rec["n_samples"] > 100 and rec["frames_used"] >= 12
    assert rec["cv_mean_iou"][f"{rec['alpha']:g}"] > rec["uncorrected_mean_iou"]
    det = Detector.load(mdir)
    assert det.boxreg is not None and det.boxreg.dim == det.model.dim
    seq = read_dataset(data, split=None)[0]
    cam = camera_mod.load(seq.camera)
    # compare before the duplicate suppression (which may keep other boxes once they have moved)
    monkeypatch.setattr(scan_mod, "suppress_duplicates", lambda boxes, scores, *a, **k: np.arange(len(boxes)))
    on = build(det, cam, cfg.detect)
    keep_score = build(det, cam, dataclasses.replace(cfg.detect, regressed_weight=0.0))
    off = build(det, cam, dataclasses.replace(cfg.detect, box_regression=False))
    assert on.boxreg is det.boxreg and off.boxreg is None and on.regressed_weight == 0.5
    n = moved = 0
    for fr in list(open_source(seq.source).frames(step=6))[:3]:
        g = gray_of(fr.image, on.ex.spec)
        f_scan = off.scores(g)
        np.testing.assert_array_equal(keep_score.scores(g), f_scan)
        np.testing.assert_array_equal(on.scores(g), f_scan)
        b0, f0, p0 = off.postprocess(f_scan)
        b2, f2, p2 = keep_score.postprocess(f_scan)
        np.testing.assert_array_equal(f2, f0)  # weight 0: the scan box's score
        np.testing.assert_array_equal(p2, p0)
        want = det.boxreg.refine(b0, off.ex.describe(off.ex._S, b0), off.ex.flip_r)
        ann = getattr(off.ex.sizes, "annulus", None)
        if ann is not None:
            want = clip_boxes(want, ann)
        np.testing.assert_allclose(b2, want, atol=1e-9)
        # weight 0.5: the mean of the scan box's and the corrected box's decision values
        b1, f1, p1 = on.postprocess(f_scan)
        f_moved = off._rescore(off.ex._S, want)
        keep = 0.5 * (f0 + f_moved) >= on.f_min
        np.testing.assert_allclose(b1, want[keep], atol=1e-9)
        np.testing.assert_allclose(f1, 0.5 * (f0 + f_moved)[keep], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(p1, det.model.prob(f1))
        n += len(b0)
        moved += int(np.sum(np.abs(b2 - b0).max(axis=1) > 1e-6))
    assert n > 0 and moved > 0
    # the digest covers it; other features or a damaged file are refused
    saved = (mdir / "boxreg.npz").read_bytes()
    (mdir / "boxreg.npz").unlink()
    assert Detector.load(mdir).digest != det.digest and Detector.load(mdir).boxreg is None
    R.BoxRegressor(det.boxreg.W, det.boxreg.b, "0123456789abcdef").save(mdir / "boxreg.npz")
    with pytest.raises(ArtefactError, match="boxreg.npz.*other features"):
        Detector.load(mdir)
    (mdir / "boxreg.npz").write_bytes(saved[: len(saved) // 2])
    with pytest.raises(ArtefactError, match="boxreg.npz"):
        Detector.load(mdir)
    train_svm.run(ws, cfg.replace("train_svm", box_regression=False), progress=False)
    assert not (mdir / "boxreg.npz").exists()
    assert json.loads((mdir / "spec.json").read_text()).get("box_regression") is None
    # a regression that does not beat the uncorrected boxes on held-out sequences is not kept
    real_fit = R.fit

    def no_gain(*a, **k):
        reg, rep = real_fit(*a, **k)
        rep["cv_mean_iou"] = {key: rep["uncorrected_mean_iou"] for key in rep["cv_mean_iou"]}
        return reg, rep

    monkeypatch.setattr(R, "fit", no_gain)
    train_svm.run(ws, cfg, progress=False)
    rec = json.loads((mdir / "spec.json").read_text())["box_regression"]
    assert not rec["applied"] and "does not raise the held-out mean IoU" in rec["reason"]
    assert not (mdir / "boxreg.npz").exists() and Detector.load(mdir).boxreg is None
    monkeypatch.setattr(R, "fit", real_fit)
    # the training frames gone: one line naming them and the setting that does without them
    from omnitrack.errors import InputDataError

    (data / "frames").rename(tmp_path / "frames-moved")
    with pytest.raises(InputDataError, match=r"needs the training frames, but .* are gone .*restore the dataset"):
        train_svm.run(ws, cfg, force=True, progress=False)
    with pytest.raises(InputDataError, match="box regression needs the training frames.*box_regression: false"):
        train_svm.run(ws, cfg.replace("train_svm", hard_negative_rounds=0, calibration_frames=0), force=True,
                      progress=False)
