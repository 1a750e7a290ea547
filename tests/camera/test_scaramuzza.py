import json
import math

import numpy as np
import pytest

from omnitrack.camera import (ScaramuzzaCamera, find_invpol, from_ocam_matlab, load_ocamcalib_txt,
                              load_ocamcalib_yaml, save_ocamcalib_txt)

from ._helpers import random_scaramuzza, rays_at

TXT = "pyomniunwarp-catadioptric/v0.2/calib_results.txt"


@pytest.mark.parametrize("seed", range(5))
def test_pixel_ray_pixel_round_trip_over_whole_annulus(seed):
    cam = random_scaramuzza(seed)
    pix = cam.annulus_pixels()
    rays = cam.unproject(pix)
    assert np.all(np.isfinite(rays))
    back = cam.project(rays)
    assert np.abs(back - pix).max() < 1e-6
    # OCamCalib's fast world2cam (invpol only) is ~0.01 px: the exact solve is what makes the round trip
    fast = cam.project(rays, exact=False)
    assert 1e-6 < np.abs(fast - pix).max() < 0.05


def test_real_calibration_round_trip_whole_annulus(shared_data):
    cam = load_ocamcalib_txt(shared_data / TXT)
    assert cam.annulus == (235.0, 600.0)  # from the file's "ROI max min radius 600 235"
    pix = cam.annulus_pixels()
    back = cam.project(cam.unproject(pix))
    assert np.isfinite(back).all()
    assert np.abs(back - pix).max() < 1e-6


def test_frame_mapping_centre_looks_along_plus_z_and_rows_are_y():
    cam = random_scaramuzza(7)
    ray = cam.unproject([cam.centre])[0]
    np.testing.assert_allclose(ray, [0, 0, 1], atol=1e-12)
    # a pixel to the right of the centre (larger column) sees +X, one below (larger row) sees +Y
    rx = cam.unproject([[cam.centre[0] + 50, cam.centre[1]]])[0]
    ry = cam.unproject([[cam.centre[0], cam.centre[1] + 50]])[0]
    assert rx[0] > 0.3 and abs(rx[1]) < 0.02
    assert ry[1] > 0.3 and abs(ry[0]) < 0.02
    # the frame mapping (X, Y, Z) = (y', x', -z') is a proper rotation
    M = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    assert np.linalg.det(M) == pytest.approx(1.0)


@pytest.mark.parametrize("name, expected", [("VMRImage", 0.386), ("Fisheye1_", 0.842), ("Fisheye2_", 0.152)])
def test_reproduces_ocamcalib_reprojection_rms(shared_data, name, expected):
    """Project the board points through the toolbox's stored model + extrinsics; compare with its corners."""
    ref = json.loads((shared_data / "ocamcalib/reference/CalibData_ALL2.json").read_text())
    rec = next(c for c in ref["calibrations"] if c["calib_name"] == name)
    assert rec["check"]["xc_yc_names_swapped_in_source"] is False
    m = rec["ocam_model"]
    cam = from_ocam_matlab(np.ravel(m["ss"]), m["xc"], m["yc"], m["c"], m["d"], m["e"], m["width"], m["height"])
    Xt, Yt = np.asarray(rec["board"]["Xt"]), np.asarray(rec["board"]["Yt"])
    sq = []
    for k in map(str, rec["ima_proc_1based"]):
        RR = np.asarray(rec["RRfin_per_image_1based"][k])  # [r1 r2 t], rows as stored
        Po = np.outer(Xt, RR[:, 0]) + np.outer(Yt, RR[:, 1]) + RR[:, 2]  # OCamCalib camera frame
        P = np.stack([Po[:, 1], Po[:, 0], -Po[:, 2]], axis=1)  # → omnitrack frame
        uv = cam.project(P)
        corners = np.asarray(rec["corners_Xp_abs_Yp_abs_1based"][k])  # (row, col), 1-based
        sq.append(np.sum((uv - (corners[:, ::-1] - 1.0)) ** 2, axis=1))
    rms = math.sqrt(np.concatenate(sq).mean())
    assert rms == pytest.approx(rec["check"]["reprojection_rms_px_euclidean"], abs=1e-9)
    assert rms == pytest.approx(expected, abs=1e-3)


def test_calib_results_txt_round_trip_is_byte_identical(shared_data, tmp_path):
    src = shared_data / TXT
    cam = load_ocamcalib_txt(src)
    assert cam.image_size == (1300, 1080)
    assert cam.centre == (674.318875, 545.872616)  # (column, row) from the file's 0-based "row column"
    np.testing.assert_array_equal(cam.pol, [-2.665880e+02, 0.0, 1.220001e-03, -5.781730e-07, 2.003631e-09])
    out = tmp_path / "calib_results.txt"
    save_ocamcalib_txt(cam, out)
    assert out.read_bytes() == src.read_bytes()
    again = load_ocamcalib_txt(out)
    assert again == cam
    # through camera.yaml as well
    from omnitrack.camera import load

    cam.save(tmp_path / "camera.yaml")
    save_ocamcalib_txt(load(tmp_path / "camera.yaml"), tmp_path / "again.txt")
    assert (tmp_path / "again.txt").read_bytes() == src.read_bytes()


def test_full_precision_export_is_lossless(tmp_path):
    cam = random_scaramuzza(3)
    save_ocamcalib_txt(cam, tmp_path / "c.txt", full_precision=True)
    back = load_ocamcalib_txt(tmp_path / "c.txt", annulus=cam.annulus)
    np.testing.assert_array_equal(back.pol, cam.pol)
    np.testing.assert_array_equal(back.invpol, cam.invpol)
    assert back.centre == cam.centre and (back.c, back.d, back.e) == (cam.c, cam.d, cam.e)


def test_find_invpol_reproduces_ocamcalib_export(shared_data):
    cam = load_ocamcalib_txt(shared_data / TXT)
    w, h = cam.image_size
    inv = find_invpol(cam.pol, math.hypot(w / 2, h / 2))
    assert len(inv) == len(cam.invpol) == 12
    # the file prints %f: agreement to its 6 decimals (relative to the coefficient sizes)
    np.testing.assert_allclose(inv, cam.invpol, rtol=1e-5, atol=2e-5)
    # and the file's invpol agrees with our exact projection to OCamCalib's 0.01 px target in the fitted range
    pix = cam.annulus_pixels()[::50]
    rays = cam.unproject(pix)
    assert np.abs(cam.project(rays, exact=False) - pix).max() < 0.01


def test_ocamcalib_yaml_and_matlab_centre_offset(shared_data):
    cam = load_ocamcalib_yaml(shared_data / "pyomniunwarp-catadioptric/v0.1/scara.yaml")
    assert cam.image_size == (1230, 1000)
    assert cam.centre == (608.819613, 489.624522)
    assert len(cam.invpol) == 17
    m = from_ocam_matlab(cam.pol, xc=10.0, yc=20.0, c=1, d=0, e=0, width=100, height=80)
    assert m.centre == (19.0, 9.0)


def test_beyond_monotone_branch_is_nan():
    # f(ρ) = -100 + 0.002 ρ²: ρ f' - f = 0.002 ρ² + 100 > 0 always → capped by the image diagonal
    cam = ScaramuzzaCamera(pol=[-100.0, 0.0, 0.002], image_size=(200, 200), centre=(100, 100))
    assert cam.rho_max == pytest.approx(math.hypot(200, 200))
    # a polynomial that turns back: f = -100 + 0.01 ρ² - 2e-5 ρ³ … angle stops increasing at its rho_max
    cam2 = ScaramuzzaCamera(pol=[-100.0, 0.0, 0.01, -1e-4], image_size=(400, 400), centre=(200, 200))
    assert cam2.rho_max < 200
    P = np.polynomial.polynomial
    q = P.polysub(P.polymulx(P.polyder(cam2.pol)), cam2.pol)
    assert abs(P.polyval(cam2.rho_max, q)) < 1e-6
    a_max = cam2._max_angle()
    assert np.isfinite(cam2.project(rays_at([a_max - 1e-3], [0.0]))).all()
    assert np.isnan(cam2.project(rays_at([a_max + 1e-2], [0.0]))).all()
    assert np.isnan(cam2.unproject([[200 + cam2.rho_max * 1.01, 200]])).all()


def test_replacing_pol_refits_invpol():
    cam = random_scaramuzza(4)
    pol = cam.pol.copy()
    pol[2] *= 1.02
    new = cam.replace(pol=pol)
    assert not np.array_equal(new.invpol, cam.invpol)
    rays = new.unproject(new.annulus_pixels()[::40])
    assert np.abs(new.project(rays, exact=False) - new.annulus_pixels()[::40]).max() < 0.05
