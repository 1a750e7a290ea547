"""The contour stage (thesis §7): the exact distance transform against brute force and cv2.distanceTransform, the
oriented chamfer matcher against a plain-Python reference, its 90° rotation equivariance, fragment learning on a
scene where people have a contour the background lacks, and the artefact round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnitrack.detect import contour as C
from omnitrack.errors import ArtefactError, InputDataError
from omnitrack.kernels import chamfer as KC


# synthetic scenes are flat but for their shapes: any nonzero gradient is a shape's edge, so Canny's high threshold
# is taken low in the distribution
EP = C.ContourParams(edge_quantile=0.3)


def _brute_dt(e):
    ys, xs = np.nonzero(e)
    h, w = e.shape
    if not len(ys):
        return np.full((h, w), np.inf)
    Y, X = np.mgrid[:h, :w]
    return np.sqrt(((Y[..., None] - ys) ** 2 + (X[..., None] - xs) ** 2).min(-1))


@pytest.mark.parametrize("case", ["empty", "one-corner", "full", "row", "column", "sparse", "dense", "1x1",
                                  "one-wide", "tall"])
def test_edt_equals_brute_force_with_nearest_edge(case):
    rng = np.random.default_rng(abs(hash(case)) % 2**32)
    shapes = {"row": (1, 37), "column": (41, 1), "1x1": (1, 1), "one-wide": (23, 2), "tall": (60, 9)}
    h, w = shapes.get(case, (31, 44))
    e = np.zeros((h, w), np.uint8)
    if case == "one-corner":
        e[-1, -1] = 1
    elif case == "full":
        e[:] = 7
    elif case in ("sparse", "row", "column", "tall", "one-wide"):
        e = (rng.random((h, w)) < 0.05).astype(np.uint8)
        e.flat[rng.integers(e.size)] = 1
    elif case == "dense":
        e = (rng.random((h, w)) < 0.5).astype(np.uint8)
    elif case == "1x1":
        e[0, 0] = 1
    d, nn = KC.edt(e)
    ref = _brute_dt(e)
    if case == "empty":
        assert np.all(np.isinf(d)) and np.all(nn == -1)
        return
    np.testing.assert_allclose(d, ref, atol=1e-5)
    assert np.all(e.flat[nn.ravel()] != 0)  # the nearest pixel is an edge pixel ...
    Y, X = np.mgrid[:h, :w]
    np.testing.assert_allclose(np.hypot(nn // w - Y, nn % w - X), ref, atol=1e-5)  # ... at that distance


def test_edt_matches_opencv_precise_distance_transform():
    import cv2

    rng = np.random.default_rng(1)
    for density in (0.002, 0.03, 0.3):
        e = (rng.random((120, 170)) < density).astype(np.uint8)
        ref = cv2.distanceTransform((e == 0).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        np.testing.assert_allclose(KC.edt(e)[0], ref, atol=1e-4)


def _ring_scene(size=161, people=((0.6, 40.0, 70.0),), clutter=0, seed=0):
    """A gray frame with, per person, a bright blob whose outline lies inside polar box (theta, 0.5, r0, r1)."""
    import cv2

    rng = np.random.default_rng(seed)
    img = np.full((size, size), 60, np.uint8)
    c = (size - 1) / 2
    for _ in range(clutter):  # straight bars: edges, but not a person's outline
        x0, y0 = rng.integers(0, size, 2)
        a = rng.uniform(0, np.pi)
        x1, y1 = int(x0 + 25 * np.cos(a)), int(y0 + 25 * np.sin(a))
        cv2.line(img, (int(x0), int(y0)), (x1, y1), int(rng.integers(120, 250)), 2)
    boxes = []
    for th, r0, r1 in people:
        rm = (r0 + r1) / 2
        cx, cy = c + rm * np.cos(th), c + rm * np.sin(th)
        ax = (r1 - r0) * 0.4
        ay = rm * 0.5 * 0.35
        cv2.ellipse(img, (int(round(cx)), int(round(cy))), (int(ax), int(ay)), math.degrees(th), 0, 360, 200, -1)
        boxes.append((th, 0.5, r0, r1))
    return img, np.array(boxes, float), (c, c)


def _py_ocm(ef, box, centre, flip, frag, ds, dt, tau_frac, lam):
    """The d_OCM search of :func:`omnitrack.kernels.chamfer.fragment_scores`, written out plainly."""
    th, dth, r0, r1 = box
    rl = r1 - r0
    tau = max(tau_frac * rl, 1.0)
    h, w = ef.dist.shape
    best = (np.inf, 0.0, 0.0)
    for b in dt:
        for a in ds:
            tot = 0.0
            for s, t, al in frag:
                s, t = s + a, t + b
                r = r1 - s * rl if flip else r0 + s * rl
                phi = th + (t - 0.5) * dth
                x = int(math.floor(centre[0] + r * math.cos(phi) + 0.5))
                y = int(math.floor(centre[1] + r * math.sin(phi) + 0.5))
                if r < 0 or not (0 <= x < w and 0 <= y < h) or not ef.dist[y, x] < tau:
                    tot += 1.0
                    continue
                j = ef.nearest[y, x]
                e = phi - al if flip else phi + al
                dd = abs(float(ef.ori.flat[j]) - e) % math.pi
                dd = min(dd, math.pi - dd)
                tot += (1 - lam) * ef.dist[y, x] / tau + lam * dd / (math.pi / 2)
            cost = tot / len(frag)
            if cost < best[0]:
                best = (cost, a, b)
    return 1 - best[0], best[1], best[2]


@pytest.mark.parametrize("flip", [False, True])
def test_fragment_scores_equal_plain_reference_and_self_match_is_perfect(flip):
    img, boxes, centre = _ring_scene(people=((0.6, 40.0, 70.0), (2.0 * math.pi - 0.1, 30.0, 60.0)), clutter=6)
    ef = C.edge_frame(img, EP)
    frag = C.box_points(ef, boxes[0], centre, flip)
    assert len(frag) > 20
    frags = [frag[:15], frag[15:40], frag[[0]]]
    pts = np.concatenate(frags)
    starts = np.array([0, 15, 15 + len(frags[1]), len(pts)])
    p = C.ContourParams(edge_quantile=0.3, search=0.1, search_steps=3)
    test_boxes = np.concatenate([boxes, [[3.0, 0.4, 20.0, 75.0], [0.62, 0.55, 38.0, 72.0]]])
    F = C.match_fragments(ef, test_boxes, centre, flip, pts, starts, p)
    off = p.offsets()
    for i, b in enumerate(test_boxes):
        for k, fr in enumerate(frags):
            sc, a, t = _py_ocm(ef, b, centre, flip, fr, off, off, p.tau, p.lam)
            assert F[i, k, 2] == pytest.approx(sc, abs=1e-6)  # float32 distances
            assert (F[i, k, 0], F[i, k, 1]) == pytest.approx((a, t))
    # each fragment's own edge pixels, matched in the box they came from: distance 0, same orientation
    # (a lone point may tie at another offset)
    assert np.all(F[0, :, 2] == pytest.approx(1.0, abs=1e-6)) and np.all(F[0, :2, :2] == 0)


def test_fragment_matching_is_equivariant_under_a_90_degree_rotation():
    """np.rot90 about the centre of a square frame with an odd side is exact: the same fragments at the box turned
    by the same angle score the same (the edge map and its orientations turn with the frame)."""
    img, boxes, centre = _ring_scene(people=((0.6, 40.0, 70.0), (4.0, 25.0, 62.0)), clutter=8, seed=2)
    ef = C.edge_frame(img, EP)
    frag = C.box_points(ef, boxes[0], centre, False)
    starts = np.array([0, len(frag) // 2, len(frag)])
    p = C.ContourParams()
    F0 = C.match_fragments(ef, boxes, centre, False, frag, starts, p)
    import cv2

    # Canny's non-maximum suppression breaks ties by direction, so its edge map is turned with the frame rather
    # than recomputed; Sobel gradients are exactly equivariant
    r = np.rot90(img).copy()
    ef1 = C.edge_frame_of(np.rot90(ef.edges), cv2.Sobel(r, cv2.CV_16S, 1, 0, ksize=3),
                          cv2.Sobel(r, cv2.CV_16S, 0, 1, ksize=3))
    # rot90 (counter-clockwise on screen) maps pixel (x, y) to (y, W-1-x): polar angle theta -> theta - pi/2
    # (image y points down)
    rb = boxes.copy()
    rb[:, 0] = np.mod(rb[:, 0] - math.pi / 2, 2 * math.pi)
    np.testing.assert_allclose(ef1.dist, np.rot90(ef.dist))
    F1 = C.match_fragments(ef1, rb, centre, False, frag, starts, p)
    # equal but where a point is equally near two edge pixels: the transform keeps either, and which one is not
    # rotation-symmetric, so that point may read the other pixel's orientation
    d = np.abs(F1 - F0)
    assert np.median(d) < 1e-9 and d.max() < 0.01
    assert np.abs(F1[..., 2] - F0[..., 2]).mean() < 1e-3


def test_gmm_log_density_equals_scipy_mixture():
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(0)
    w = np.array([0.2, 0.5, 0.3])
    mu = rng.normal(size=(3, 3))
    A = rng.normal(size=(3, 3, 3))
    cov = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(3)
    g = C._GMM(w, mu, cov)
    X = rng.normal(size=(50, 3))
    ref = np.log(sum(w[m] * multivariate_normal(mu[m], cov[m]).pdf(X) for m in range(3)))
    np.testing.assert_allclose(g.logpdf(X), ref, rtol=1e-10)


def test_auc_equals_sklearn_with_ties():
    from sklearn.metrics import roc_auc_score

    rng = np.random.default_rng(3)
    pos, neg = np.round(rng.normal(1, 1, 70), 1), np.round(rng.normal(0, 1, 90), 1)
    ref = roc_auc_score(np.r_[np.ones(70), np.zeros(90)], np.r_[pos, neg])
    assert C._auc(pos, neg) == pytest.approx(ref, abs=1e-12)


def _fit_scene_model(seed=0):
    """A contour model learnt from blob people against clutter bars, and held-out scores of both."""
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(16):
        ppl = [(rng.uniform(0, 2 * np.pi), r0, r0 + rng.uniform(28, 36)) for r0 in rng.uniform(25, 40, 2)]
        img, boxes, centre = _ring_scene(people=ppl, clutter=10, seed=seed * 100 + i)
        bg = boxes.copy()
        bg[:, 0] = np.mod(bg[:, 0] + np.pi / 2 + rng.uniform(-0.3, 0.3, len(bg)), 2 * np.pi)
        frames.append((C.edge_frame(img, EP), boxes, bg, centre))
    fit, held = frames[:10], frames[10:]
    ex = [C.box_points(ef, b, c, False) for ef, bb, _, c in fit[:4] for b in bb]

    def matcher(items, which):
        return lambda pts, st: np.concatenate([C.match_fragments(ef, it[which], c, False, pts, st, params)
                                               for ef, *it, c in items])

    params = C.ContourParams(edge_quantile=0.3, n_fragments=8, n_candidates=40, search_steps=3)
    cm = C.fit_contour_model(ex, matcher(fit, 0), matcher(fit, 1), params, seed=seed)
    Sp = np.concatenate([cm.llr(cm.features(ef, b, c, False)) for ef, b, _, c in held])
    Sn = np.concatenate([cm.llr(cm.features(ef, g, c, False)) for ef, _, g, c in held])
    return cm, Sp, Sn


def test_fit_contour_model_separates_people_from_clutter_and_round_trips(tmp_path):
    cm, Sp, Sn = _fit_scene_model()
    assert 1 <= cm.n_fragments <= 8 and np.all(np.array(cm.meta["auc"]) > 0.5)
    assert cm.weights.sum() == pytest.approx(1.0)
    assert C._auc(Sp, Sn) > 0.9  # held-out people against held-out background boxes
    # the combination: the contour term carries weight when the SVM score says nothing
    f = np.zeros(len(Sp) + len(Sn))
    y = np.r_[np.ones(len(Sp), bool), np.zeros(len(Sn), bool)]
    comb = C.fit_combination(f, np.r_[Sp, Sn], y)
    assert comb[1] > 0
    cm.combine = comb
    p = cm.save(tmp_path / "contour.npz")
    cm2 = C.ContourModel.load(p)
    img, boxes, centre = _ring_scene(people=((1.0, 30.0, 62.0),), clutter=5, seed=9)
    ef = C.edge_frame(img, EP)
    F = cm.features(ef, boxes, centre, False)
    np.testing.assert_allclose(cm2.llr(cm2.features(ef, boxes, centre, False)), cm.llr(F))
    np.testing.assert_allclose(cm2.prob([0.3], cm2.llr(F)), cm.prob([0.3], cm.llr(F)))
    # frame centring: the frame's median S, shrunk towards the stored training median by centre_prior detections
    import dataclasses

    cm.s_ref = 0.7
    cm.params = dataclasses.replace(cm.params, frame_centre=True)
    cm2 = C.ContourModel.load(cm.save(tmp_path / "contour2.npz"))
    assert cm2.s_ref == 0.7
    Sf = cm2.frame_llr(F)
    n = len(F)
    w = n / (n + cm2.params.centre_prior)
    np.testing.assert_allclose(Sf, cm.llr(F) - (w * np.median(cm.llr(F)) + (1 - w) * 0.7))
    assert len(cm2.frame_llr(F[:0])) == 0
    cm2.params = dataclasses.replace(cm2.params, frame_centre=False)
    np.testing.assert_allclose(cm2.frame_llr(F), cm.llr(F))
    # the same seed gives the same model
    cm3, Sp3, _ = _fit_scene_model()
    np.testing.assert_array_equal(cm3.points, cm.points)
    np.testing.assert_allclose(Sp3, Sp)


def test_contour_model_errors(tmp_path):
    from omnitrack.workspace import save_npz

    with pytest.raises(InputDataError, match="candidate fragments"):
        C.fit_contour_model([np.zeros((3, 3))], None, None, C.ContourParams())
    with pytest.raises(InputDataError, match="true and false"):
        C.fit_combination([1.0, 2.0], [0.0, 1.0], [True, True])
    bad = save_npz(tmp_path / "bad.npz", "omnitrack-contour", {"params": C.ContourParams().__dict__},
                   points=np.zeros((4, 3)), starts=np.array([0, 5]), weights=np.ones(1), combine=np.zeros(3))
    with pytest.raises(ArtefactError, match="inconsistent fragment arrays|retrain"):
        C.ContourModel.load(bad)
    with pytest.raises(ArtefactError, match="not a complete contour model"):
        C.ContourModel.load(save_npz(tmp_path / "b2.npz", "omnitrack-contour", {}, points=np.zeros((4, 3))))
    svm = save_npz(tmp_path / "svm.npz", "omnitrack-svm", {}, w=np.zeros(3))
    with pytest.raises(ArtefactError):
        C.ContourModel.load(svm)


TINY_EXTRA = "  contour: true\n  contour_frames: 12\n"


def test_train_svm_learns_a_contour_stage_that_detect_applies(tmp_path):
    """train-svm fits the contour stage on training frames and its combination on held-out ones, writes
    contour.npz beside svm.npz; a loaded model carries it (and its digest), detect re-scores with it unless
    detect.contour is off, a damaged file is refused, and retraining without it removes the stale file."""
    import dataclasses
    import json

    from omnitrack import camera as camera_mod
    from omnitrack.detect.model import Detector, build
    from omnitrack.detect.scan import RamDetector
    from omnitrack.features.dataset import read_dataset
    from omnitrack.features.sampling import gray_of
    from omnitrack.io.frames import open_source
    from omnitrack.stages import train_svm

    from .test_platt_frames import tiny_workspace, two_sequence_config

    ws, ws_dir, cfg, data = tiny_workspace(tmp_path, two_sequence_config(TINY_EXTRA))
    train_svm.run(ws, cfg, progress=False)
    mdir = ws_dir / "models" / "ram-hog"
    rec = json.loads((mdir / "spec.json").read_text())["contour"]
    assert rec["applied"], rec
    assert rec["combine"]["contour"] > 0 and rec["heldout_ap_combined"] >= rec["heldout_ap_svm"]
    assert rec["fit_frames"] == 12 and rec["calibration_frames"] == 12 and 1 <= rec["n_fragments"] <= 30
    # fitted and combined on different sequences
    assert rec["fit_sequences"] and rec["calibration_sequences"]
    assert not set(rec["fit_sequences"]) & set(rec["calibration_sequences"])
    det = Detector.load(mdir)
    assert det.contour is not None and det.contour.n_fragments == rec["n_fragments"]
    seq = read_dataset(data, split=None)[0]
    cam = camera_mod.load(seq.camera)
    frames = [fr.image for fr in open_source(seq.source).frames(step=6)][:3]
    v = build(det, cam, cfg.detect)
    assert isinstance(v, C.ContourVerifier) and isinstance(v.scanner, RamDetector)
    plain = build(det, cam, dataclasses.replace(cfg.detect, contour=False))
    assert isinstance(plain, RamDetector)
    n_boxes = 0
    for im in frames:
        g = gray_of(im, v.ex.spec)
        b0, f0, p0 = plain.detect(g)
        b, f, p = v.detect(g)
        # the combined posterior of exactly the scan's detections, thresholded and re-ranked
        S = det.contour.frame_llr(det.contour.features(C.edge_frame(g, det.contour.params), b0, cam.centre, False))
        want = det.contour.prob(f0, S)
        keep = want >= cfg.detect.threshold
        assert len(b) == int(keep.sum()) and np.all(np.diff(p) <= 0)
        np.testing.assert_allclose(np.sort(p), np.sort(want[keep]))
        np.testing.assert_allclose(np.sort(f), np.sort(det.contour.logit(f0, S)[keep]))  # scores: its logits
        np.testing.assert_allclose(np.sort(v.last_svm), np.sort(f0[keep]))
        np.testing.assert_allclose(p0, det.model.prob(f0))
        n_boxes += len(b)
    assert n_boxes > 0
    # the digest covers the contour stage
    saved = (mdir / "contour.npz").read_bytes()
    (mdir / "contour.npz").unlink()
    assert Detector.load(mdir).digest != det.digest and Detector.load(mdir).contour is None
    (mdir / "contour.npz").write_bytes(saved[: len(saved) // 2])
    with pytest.raises(ArtefactError, match="contour.npz"):
        Detector.load(mdir)
    train_svm.run(ws, cfg.replace("train_svm", contour=False), progress=False)
    assert not (mdir / "contour.npz").exists()
    assert json.loads((mdir / "spec.json").read_text()).get("contour") is None


def test_contour_fit_frames_are_feature_frames_disjoint_from_the_calibration_frames(tmp_path):
    from omnitrack.stages.train_svm import calibration_frames, fit_frames

    from .test_platt_frames import _ann

    seqs = [{"annotations": _ann(tmp_path / "a.json", range(30))},
            {"annotations": _ann(tmp_path / "b.json", range(10))}]
    fit = fit_frames(seqs, 3, 8)
    cal, held = calibration_frames(seqs, 3, 8)
    assert held and sum(map(len, fit)) == 8 and len(fit[1]) == 4  # round robin over the sequences
    assert all(i % 3 == 0 for f in fit for i in f)  # the frames extract-features read
    assert fit[0][0] == 0 and fit[0][-1] == 27  # spread over the sequence
    assert not any(set(f) & set(c) for f, c in zip(fit, cal))
    assert sum(map(len, fit_frames(seqs, 3, 1000))) == 10 + 4  # capped by the frames there are
