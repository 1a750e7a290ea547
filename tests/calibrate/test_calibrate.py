"""Calibration: projection agreement with the camera classes, synthetic truth, real OCamCalib corners, the stage,
mirror-rim detection."""

import json
import math

import numpy as np
import pytest

from omnitrack.camera import MeiCamera, ScaramuzzaCamera, load
from omnitrack.camera.calibrate import bundle, corners as C, fit_mei, mei_fit, rim, scaramuzza_fit, synthetic
from omnitrack.config.calibrate import CalibrateConfig
from omnitrack.errors import ArtefactError, InputDataError, UsageError

CFG = CalibrateConfig()  # the config defaults (soft_l1, 1 px scale, 5 sigmas / 2 px outliers, degrees 3..5)
LINEAR = bundle.Robust("linear", 1.0, 5.0, 2.0)


def _points(rng, n=200):
    d = rng.normal(size=(n, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.2
    return d * rng.uniform(100, 2000, size=(n, 1))


def test_mei_projection_matches_camera_class(rng):
    cam = MeiCamera(xi=1.2, fx=300, fy=290, s=0.7, k1=-0.1, k2=0.02, p1=0.001, p2=-0.002, image_size=(1024, 768),
                    centre=(510, 380))
    P = _points(rng)
    a = cam.project(P)
    b = mei_fit.project(mei_fit.from_camera(cam), P)
    ok = np.all(np.isfinite(a), axis=1)
    assert ok.sum() > 150
    assert np.max(np.abs(a[ok] - b[ok])) < 1e-9


def test_scaramuzza_projection_matches_camera_class(rng):
    cam = ScaramuzzaCamera(pol=[-130.7, 0.0, 1.75e-3, 7.7e-7, -1.6e-9], c=0.9998, d=6e-5, e=-3e-5,
                           image_size=(1024, 768), centre=(515.4, 382.3))
    model = scaramuzza_fit.Model(4, 0.5 * math.hypot(1024, 768))
    intr = model.intr_from(cam.centre, (cam.c, cam.d, cam.e), cam.pol)
    assert np.allclose(model.pol(intr), cam.pol)
    P = _points(rng)
    a = cam.project(P)
    ok = np.all(np.isfinite(a), axis=1)
    # Newton seeded from a perturbed observation converges to the same root
    b = model.project(intr, P[ok], a[ok] + rng.normal(scale=3.0, size=a[ok].shape))
    assert ok.sum() > 100
    assert np.max(np.abs(a[ok] - b)) < 1e-7


def test_rodrigues_matches_cv2(rng):
    import cv2

    r = rng.normal(size=(5, 3))
    R = bundle.rodrigues(r)
    for i in range(5):
        assert np.allclose(R[i], cv2.Rodrigues(r[i])[0], atol=1e-12)
    assert np.allclose(bundle.rodrigues(np.zeros((1, 3)))[0], np.eye(3))


def test_pose_from_rays_recovers_pose(rng):
    obj = C.board_points((7, 5), 30.0)
    rv = np.array([0.3, -0.2, 0.1])
    t = np.array([-50.0, 20.0, 400.0])
    P = obj @ bundle.rodrigues(rv[None])[0].T + t
    pose = bundle.pose_from_rays(P / np.linalg.norm(P, axis=1, keepdims=True), obj)
    assert np.allclose(pose[:3], rv, atol=1e-9) and np.allclose(pose[3:], t, atol=1e-6)


def test_corners_file_round_trip_and_errors(tmp_path):
    cs = C.CornerSet((640, 480), [C.View("a.png", [[1.5, 2.5], [3, 4]], [[0, 0, 0], [1, 0, 0]])])
    p = cs.save(tmp_path / "c.json")
    obj = json.loads(p.read_text())
    assert obj["format"] == "omnitrack-corners" and obj["version"] == 1 and obj["image_size"] == [640, 480]
    back = C.load_corners(p)
    assert back.views[0].image == "a.png" and np.allclose(back.views[0].image_points, [[1.5, 2.5], [3, 4]])
    obj["views"][0]["object_points"] = [[0, 0, 0]]
    (tmp_path / "bad.json").write_text(json.dumps(obj))
    with pytest.raises(ArtefactError, match="pair up"):
        C.load_corners(tmp_path / "bad.json")
    obj["format"] = "something-else"
    (tmp_path / "bad2.json").write_text(json.dumps(obj))
    with pytest.raises(ArtefactError, match="format"):
        C.load_corners(tmp_path / "bad2.json")


def test_ocamcalib_conversion_convention(shared_data):
    """Converted corners (0-based, u = column) reproject through the toolbox's own model at its stored RMS."""
    from omnitrack.camera import from_ocam_matlab

    d = json.loads((shared_data / "ocamcalib/reference/CalibData_ALL2.json").read_text())
    rec = next(r for r in d["calibrations"] if r["calib_name"] == "VMRImage")
    cs = C.from_ocamcalib_record(rec)
    om = rec["ocam_model"]
    cam = from_ocam_matlab(np.ravel(om["ss"]), om["xc"], om["yc"], om["c"], om["d"], om["e"], om["width"],
                           om["height"])
    sq = 0.0
    n = 0
    for k, v in zip(rec["ima_proc_1based"], cs.views):
        RR = np.asarray(rec["RRfin_per_image_1based"][str(k)])  # OCamCalib frame: [r1 r2 t]
        Po = v.object_points[:, 0:1] * RR[:, 0] + v.object_points[:, 1:2] * RR[:, 1] + RR[:, 2]
        P = Po @ scaramuzza_fit.M_OCAM.T
        sq += np.sum((cam.project(P) - v.image_points) ** 2)
        n += len(P)
    assert abs(math.sqrt(sq / n) - rec["check"]["reprojection_rms_px_euclidean"]) < 1e-3


SYN_TRUE = dict(xi=1.1, fx=280.0, fy=279.0, k1=0.05, k2=0.01, image_size=(1024, 768), centre=(515.3, 384.7),
                annulus=(60, 370))


def _synthetic(n_views, seed):
    true = MeiCamera(**SYN_TRUE)
    a0, a1 = (float(v) for v in true.ray_angle(np.array([63.0, 367.0])))
    cs, _ = synthetic.board_views(true, n_views, (9, 6), 30.0, 0.2, np.random.default_rng(seed),
                                  distance=(0.5 * 270, 1.2 * 270), angle_range=(a0, a1), max_tilt_deg=50)
    return true, cs


def _floor(fit):
    m = fit.solution.residuals.size
    return 0.2 * math.sqrt(2) * math.sqrt((m - fit.solution.jac.shape[1]) / m)


def test_mei_synthetic_truth():
    true, cs = _synthetic(20, 2)
    fit = fit_mei(cs, CFG, False)
    assert abs(fit.rms / _floor(fit) - 1) < 0.10
    mx, rms = synthetic.ray_error_deg(true, fit.camera)
    assert rms < 0.05 and mx < 0.1


def test_scaramuzza_synthetic_truth():
    true, cs = _synthetic(20, 2)
    data = bundle.Data.from_views(cs.views)
    model, sol, cv = scaramuzza_fit.fit(data, cs.image_size, LINEAR, (3, 4), 3)
    assert set(cv) == {3, 4}
    cam = scaramuzza_fit.to_camera(model, sol, cs.image_size)
    m = sol.residuals.size
    assert abs(sol.rms / (0.2 * math.sqrt(2) * math.sqrt((m - sol.jac.shape[1]) / m)) - 1) < 0.10
    mx, rms = synthetic.ray_error_deg(true, cam)
    assert rms < 0.05 and mx < 0.1


def test_vmrimage_reference_corners_beat_anchors(shared_data):
    """On OCamCalib's own sub-pixel corners: Mei ≤ Urban BA (0.347), Mei with skew ≤ cv2.omnidir (0.326),
    Scaramuzza (degree 4, Urban's) at Urban's 0.3473."""
    d = json.loads((shared_data / "ocamcalib/reference/CalibData_ALL2.json").read_text())
    rec = next(r for r in d["calibrations"] if r["calib_name"] == "VMRImage")
    cs = C.from_ocamcalib_record(rec)
    assert len(cs.views) == 10 and cs.image_size == (1024, 768)
    mei = fit_mei(cs, CFG, False)
    assert mei.rms <= 0.347 and mei.camera.xi > 0.9
    mei_s = fit_mei(cs, CalibrateConfig(robust_loss="linear"), True)
    assert mei_s.rms <= 0.3262
    data = bundle.Data.from_views(cs.views)
    model, sol = scaramuzza_fit.fit_degree(data, cs.image_size, 4, None)
    assert sol.rms <= 0.3474
    cam = scaramuzza_fit.to_camera(model, sol, cs.image_size)
    # the reference centre (col 515.39, row 382.28 0-based): same camera, within a few px
    assert math.hypot(cam.centre[0] - 515.39, cam.centre[1] - 382.28) < 3.0


def _stage_cfg(**kw):
    from omnitrack.config.calibrate import CalibrateConfig

    return CalibrateConfig(**kw)


def test_stage_from_corners_writes_artefacts(tmp_path):
    from omnitrack.stages import calibrate as stage
    from omnitrack.workspace import Workspace, read_json

    true, cs = _synthetic(6, 5)
    cs.save(tmp_path / "corners.json")
    ws = Workspace(tmp_path / "ws")
    out = stage.run(ws, _stage_cfg(model="mei"), corners=tmp_path / "corners.json", progress=False)
    cam = load(out)
    assert cam.model == "mei" and abs(cam.xi - 1.1) < 0.3
    rep = read_json(ws.calibration_dir / "report.json", "omnitrack-calibration-report")
    assert rep["model"] == "mei" and len(rep["views"]) == 6 and rep["rms_px"] < 0.35
    assert set(rep["fits"]["mei"]["parameters"]) >= {"xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"}
    assert rep["fits"]["mei"]["parameters"]["fx"]["std"] > 0
    assert (ws.calibration_dir / "errors.png").stat().st_size > 0
    assert len(list((ws.calibration_dir / "overlays").glob("*.png"))) == 6


def test_stage_errors(tmp_path):
    from omnitrack.stages import calibrate as stage
    from omnitrack.workspace import Workspace

    ws = Workspace(tmp_path / "ws")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputDataError, match="no images"):
        stage.run(ws, _stage_cfg(pattern=(9, 6), square=25.0), images=tmp_path / "empty", progress=False)
    with pytest.raises(UsageError, match="--pattern"):
        stage.run(ws, _stage_cfg(square=25.0), images=tmp_path / "empty", progress=False)
    # a picture without any board
    import cv2

    (tmp_path / "noboard").mkdir()
    cv2.imwrite(str(tmp_path / "noboard" / "a.png"), np.full((120, 160), 128, np.uint8))
    with pytest.raises(InputDataError, match="no 9x6 checkerboard"):
        stage.run(ws, _stage_cfg(pattern=(9, 6), square=25.0), images=tmp_path / "noboard", progress=False)
    _, cs = _synthetic(2, 3)
    cs.save(tmp_path / "two.json")
    with pytest.raises(InputDataError, match="at least 3"):
        stage.run(ws, _stage_cfg(model="mei"), corners=tmp_path / "two.json", progress=False)


def _rendered_board():
    import cv2

    cam = MeiCamera(xi=1.0, fx=200, fy=200, image_size=(640, 480), centre=(320, 240))
    obj = C.board_points((8, 6), 1.0)
    # render squares by inverse mapping: pixel → ray → board plane → checker parity
    rv, t = np.array([0.2, -0.1, 0.3]), np.array([-3.5, -2.5, 6.0])
    R = bundle.rodrigues(rv[None])[0]
    yy, xx = np.mgrid[0:480, 0:640]
    px = np.stack([xx.ravel(), yy.ravel()], 1).astype(float)
    ray = cam.unproject(px)
    n = R[:, 2]
    lam = (n @ t) / (ray @ n)
    Xb = (ray * lam[:, None] - t) @ R  # board coordinates
    par = (np.floor(Xb[:, 0] + 1) + np.floor(Xb[:, 1] + 1)) % 2
    inside = (Xb[:, 0] > -1) & (Xb[:, 0] < 8) & (Xb[:, 1] > -1) & (Xb[:, 1] < 6) & (lam > 0)
    img = np.where(inside, np.where(par > 0, 230, 25), 128).reshape(480, 640).astype(np.uint8)
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    return img, cam.project(obj @ R.T + t)


def test_detects_rendered_board():
    """A board drawn through a distorting camera is found with sub-pixel accuracy."""
    img, truth = _rendered_board()
    pts, how = C.detect_corners(img, (8, 6))
    assert pts is not None, how
    # the detector may start from either end of the board: compare as sets
    d = np.min(np.linalg.norm(pts[:, None] - truth[None], axis=2), axis=1)
    assert np.max(d) < 0.5


def test_corner_check_repairs_an_edge_corner():
    """A corner pushed onto a square's edge (as the detectors do on strongly distorted boards) fails the 180°
    symmetry test and is moved back to the X-junction; exact corners pass untouched."""
    img, truth = _rendered_board()
    pts = C._refine(img, truth, (8, 6))
    sym = C.corner_symmetry(img, pts, C._subpix_window(pts, (8, 6)))
    assert np.all(sym > C.MIN_SYMMETRY)
    bad = pts.copy()
    i = 20
    step = pts[i + 1] - pts[i]
    bad[i] = pts[i] + 0.3 * step  # a third of the way along the edge to the next corner
    assert C.corner_symmetry(img, bad[i:i + 1], C._subpix_window(pts, (8, 6)))[0] < C.MIN_SYMMETRY
    fixed = C.check_corners(img, bad, (8, 6))
    assert np.linalg.norm(fixed[i] - pts[i]) < 0.3
    assert np.allclose(np.delete(fixed, i, 0), np.delete(pts, i, 0))


def test_rim_synthetic_and_real(shared_data):
    h, w = 480, 640
    yy, xx = np.mgrid[0:h, 0:w]
    r = np.hypot(xx - 331.3, yy - 236.8)
    img = np.where(r < 210.0, 170.0, 10.0) - np.where(r < 40.0, 150.0, 0.0)
    img += np.random.default_rng(0).normal(scale=5.0, size=img.shape)
    det = rim.detect_rim(img.astype(np.float32))
    assert math.hypot(det["centre"][0] - 331.3, det["centre"][1] - 236.8) < 0.5
    assert abs(det["r_max"] - 210.0) < 1.0 and abs(det["r_min"] - 40.0) < 1.5
    # real catadioptric frames: centre vs OCamCalib's calibrated centre (col 515.39, row 382.28), radius vs the
    # radial intensity profile's steepest step about that centre
    img = rim.mean_frame(shared_data / "ocamcalib/images/VMRImage")
    det = rim.detect_rim(img)
    assert math.hypot(det["centre"][0] - 515.39, det["centre"][1] - 382.28) < 5.0
    ref = rim.profile_radius(img, (515.39, 382.28), 0.3 * det["r_max"], 1.2 * det["r_max"])
    assert abs(det["r_max"] - ref) / ref < 0.02


def test_own_corners_match_ocamcalib_on_fisheye1_view5(shared_data):
    """Fisheye1_5: SB puts one corner 17 px off on a square's edge; after the corner check every corner is within
    0.2 px of the toolbox's sub-pixel corner."""
    d = json.loads((shared_data / "ocamcalib/reference/CalibData_ALL2.json").read_text())
    rec = next(r for r in d["calibrations"] if r["calib_name"] == "Fisheye1_")
    ref = next(v for v in C.from_ocamcalib_record(rec).views if v.image == "Fisheye1_5.jpg")
    pts, how = C.detect_corners(C.read_grey(shared_data / "ocamcalib/images/Fisheye1_/Fisheye1_5.jpg"), (6, 8))
    assert pts is not None and np.all(np.isfinite(pts)), how
    dist = np.min(np.linalg.norm(ref.image_points[:, None] - pts[None], axis=2), axis=1)
    assert np.max(dist) < 0.2


def test_rim_reads_a_folder_of_videos(tmp_path):
    """The nightly layout: ``calibrate --model annulus videos/`` on a folder holding only videos reads frames spread
    over all of them (the mean of both clips here), finds the rim, and a folder with neither images nor videos is
    a one-line input error naming both kinds."""
    import cv2

    from omnitrack.errors import InputDataError

    h, w = 360, 480
    yy, xx = np.mgrid[0:h, 0:w]
    r = np.hypot(xx - 241.2, yy - 178.6)
    base = np.where(r < 150.0, 160.0, 12.0) - np.where(r < 30.0, 140.0, 0.0)
    folder = tmp_path / "videos"
    folder.mkdir()
    for n, level in (("a.avi", 0.0), ("b.avi", 40.0)):  # the second clip 40 grey levels brighter inside the rim
        vw = cv2.VideoWriter(str(folder / n), cv2.VideoWriter_fourcc(*"MJPG"), 10, (w, h))
        assert vw.isOpened()
        img = np.clip(base + np.where(r < 150.0, level, 0.0), 0, 255).astype(np.uint8)
        for _ in range(4):
            vw.write(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
        vw.release()
    mean = rim.mean_frame(folder)
    assert mean.shape == (h, w)
    assert abs(float(np.median(mean[(r > 40) & (r < 140)])) - 180.0) < 3.0  # halfway between the two clips
    det = rim.detect_rim(mean)
    assert math.hypot(det["centre"][0] - 241.2, det["centre"][1] - 178.6) < 1.0
    assert abs(det["r_max"] - 150.0) < 1.5
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputDataError, match="no images .* or videos"):
        rim.mean_frame(empty)


def test_rim_prefers_texture_boundary_over_outer_housing_edge():
    """A textured mirror disc (r = 210) inside a flat dark housing whose outer edge (r = 300) meets a bright
    surround: the stronger, outer housing edge must not be taken for the rim."""
    h, w = 720, 720
    yy, xx = np.mgrid[0:h, 0:w]
    r = np.hypot(xx - 352.4, yy - 366.1)
    rng = np.random.default_rng(1)
    scene = 140.0 + 60.0 * np.sign(np.sin(xx / 7.0) * np.sin(yy / 9.0)) + rng.normal(scale=5.0, size=(h, w))
    img = np.where(r < 210.0, scene, np.where(r < 300.0, 20.0, 250.0)) + rng.normal(scale=2.0, size=(h, w))
    det = rim.detect_rim(img.astype(np.float32))
    assert math.hypot(det["centre"][0] - 352.4, det["centre"][1] - 366.1) < 1.0
    assert abs(det["r_max"] - 210.0) < 2.0


def test_rim_pyomniunwarp_v02_radius(shared_data):
    """v0.2: the mirror (author's ROI max radius 600 px), not the 883 px housing edge."""
    img = rim.mean_frame(shared_data / "pyomniunwarp-catadioptric/v0.2/example.jpg")
    det = rim.detect_rim(img)
    assert abs(det["r_max"] - 600.0) / 600.0 < 0.02


def test_horner_and_pose_refine_match_references(rng):
    a = rng.normal(size=6)
    x = rng.uniform(0, 3, size=50)
    assert np.allclose(scaramuzza_fit._horner(x, a), np.polynomial.polynomial.polyval(x, a), rtol=1e-13, atol=1e-12)
    # the Gauss-Newton pose fit of the held-out views reaches MINPACK's optimum
    true, cs = _synthetic(6, 3)
    data = bundle.Data.from_views(cs.views)
    fit = fit_mei(cs, CFG, False)
    intr = fit.solution.intr * (1 + 1e-3)  # intrinsics of a slightly different fold
    for v in range(3):
        d1 = data.subset([v])
        _, r_ref = bundle.fit_pose(mei_fit.project, intr, fit.solution.poses[v], d1)
        _, _, r = bundle.refine(mei_fit.project, intr, fit.solution.poses[v:v + 1], d1, np.zeros(len(intr), bool))
        assert abs(np.sum(r ** 2) - np.sum(r_ref ** 2)) <= 1e-9 * np.sum(r_ref ** 2)


def test_auto_kfold_heldout_protocol():
    from omnitrack.camera.calibrate import calibrate_corners

    true, cs = _synthetic(10, 4)
    best, fits = calibrate_corners(cs, CalibrateConfig(degrees=(3, 4)), heldout_folds=5)
    assert set(fits) == {"mei", "mei+skew", "scaramuzza"}
    for f in fits.values():
        assert f.extra["heldout_protocol"] == "5-fold over views"
        # held out errors exceed the fit's own error (the views were not seen) and every view was held out once
        assert f.heldout_rms > f.rms and np.all(np.isfinite(f.heldout_per_view))
    assert best.heldout_rms == min(f.heldout_rms for f in fits.values())
    # the skew-free start gives the skew fit at least the skew-free optimum
    assert fits["mei+skew"].rms <= fits["mei"].rms + 1e-9


def test_mei_skew_matches_cv2_omnidir_on_toolbox_corners(shared_data):
    """Same model (Mei + skew) and the same corners as cv2.omnidir.calibrate: our optimum is at least as low
    (Euclidean RMS over ALL corners, nothing dropped) — golden: cv2.omnidir 0.3261283 on VMRImage."""
    import cv2

    d = json.loads((shared_data / "ocamcalib/reference/CalibData_ALL2.json").read_text())
    rec = next(r for r in d["calibrations"] if r["calib_name"] == "VMRImage")
    cs = C.from_ocamcalib_record(rec)
    obj = [v.object_points.reshape(-1, 1, 3).astype(np.float64) for v in cs.views]
    img = [v.image_points.reshape(-1, 1, 2).astype(np.float64) for v in cs.views]
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 300, 1e-10)
    rms_cv, *_ = cv2.omnidir.calibrate(obj, img, cs.image_size, None, None, None, 0, crit)
    assert abs(rms_cv - 0.3261283) < 1e-5
    fit = fit_mei(cs, CFG, True)
    assert not (~fit.solution.inliers).any()  # the reported RMS is over every corner
    assert fit.rms <= rms_cv + 1e-7


def test_synthetic_fit_is_the_ml_optimum():
    """The ray error on synthetic boards is estimation noise, not a convergence failure: the bundle adjustment
    started at the true intrinsics and poses reaches the same optimum as the blind fit."""
    true, cs = _synthetic(8, 3)
    fit = fit_mei(cs, CFG, False)
    rng_free = np.ones(mei_fit.N_INTR, bool)
    rng_free[mei_fit.NAMES.index("s")] = False
    data = bundle.Data.from_views(cs.views)
    # true poses by a pose-only fit at the true intrinsics, then the full adjustment from there
    ti = mei_fit.from_camera(true)
    p0 = np.array([bundle.fit_pose(mei_fit.project, ti, fit.solution.poses[v], data.subset([v]))[0]
                   for v in range(data.n_views)])
    s = bundle.adjust(mei_fit.project, ti, p0, data, rng_free, None)
    assert abs(fit.rms - s.rms) < 1e-6
    assert np.allclose(fit.solution.intr, s.intr, rtol=1e-4, atol=1e-3)


def test_rim_centre_agrees_with_blind_disc_on_pyomniunwarp_v02(shared_data):
    """v0.2: the rim circle and the separately fitted blind disc (the camera's reflection, on the mirror axis)
    share a centre within 4 px; the radius is the mirror's (author's ROI 600 px), not the housing's."""
    det = rim.detect_rim(rim.mean_frame(shared_data / "pyomniunwarp-catadioptric/v0.2/example.jpg"))
    bd = det["disc_centre"]
    assert bd is not None
    assert math.hypot(bd[0] - det["centre"][0], bd[1] - det["centre"][1]) < 4.0
    assert abs(det["r_max"] - 600.0) / 600.0 < 0.02 and 200 < det["r_min"] < 260
