"""The person size of an ``annulus`` camera (the non-parametric rig): the generic equidistant-lens prior that
``calibrate --model annulus`` writes when no annotations are given, and the fit to annotations when they are."""

from __future__ import annotations

import json

import numpy as np
import pytest

from omnitrack import camera as C
from omnitrack.camera import presets
from omnitrack.camera.annulus import AnnulusCamera, equidistant_proxy, size_prior
from omnitrack.camera.neighbourhood import NeighbourhoodMap
from omnitrack.errors import ArtefactError, InputDataError

from .._cli import omni


def _annulus_like(cam) -> AnnulusCamera:
    return AnnulusCamera(image_size=cam.image_size, centre=cam.centre, annulus=cam.annulus, mount=cam.mount,
                         height_m=cam.height_m)


@pytest.mark.parametrize("fov", [150.0, 180.0, 220.0])
def test_equidistant_proxy_angle_is_proportional_to_radius(fov):
    cam = AnnulusCamera(image_size=(801, 641), centre=(400.3, 319.8), annulus=(12.0, 300.0))
    px = equidistant_proxy(cam, fov)
    r = np.linspace(0.5, 300.0, 37)
    pts = np.stack([cam.centre[0] + r * np.cos(1.1), cam.centre[1] + r * np.sin(1.1)], axis=1)
    ang = np.degrees(np.arccos(np.clip(px.unproject(pts)[:, 2], -1, 1)))
    np.testing.assert_allclose(ang, r / 300.0 * fov / 2.0, atol=1e-3)  # the even polynomial's fit


@pytest.mark.parametrize("size,height", [(640, 2.5), (1024, 3.5)])
def test_prior_matches_the_neighbourhood_map_of_a_near_equidistant_fisheye(size, height, tmp_path):
    """The fisheye preset is Scaramuzza, 190°, close to equidistant: the prior of an annulus camera with only its
    centre and rim (and the true height) must give its person boxes within 2 % wherever a person is >= 20 px long,
    and survive a camera.yaml round trip."""
    fe = presets.get_preset("fisheye", size, "ceiling", height)
    prior = _annulus_like(fe).with_size_prior(190.0, height)
    assert prior.size_fit["source"].startswith("prior: equidistant 190 deg") and prior.size_fit["n_boxes"] == 0
    prior.save(tmp_path / "camera.yaml")
    back = C.load(tmp_path / "camera.yaml")
    nm = NeighbourhoodMap(fe)
    lo, hi = nm.radius_range(full=False)
    r = np.linspace(lo, hi, 200)
    t_in, t_out, t_dth = (np.asarray(v) for v in nm.box_at_radius(r))
    p_in, p_out, p_dth = (np.asarray(v) for v in back.person_size(r))
    lo_p, hi_p = back.size_fit["r0_range"]
    ok = np.isfinite(t_out - t_in) & (t_out - t_in >= 20.0) & (r >= lo_p) & (r <= hi_p)
    assert ok.sum() > 100 and np.all(np.isfinite(p_out[ok]))
    np.testing.assert_allclose((p_out - p_in)[ok], (t_out - t_in)[ok], rtol=0.02)
    np.testing.assert_allclose(p_dth[ok], t_dth[ok], rtol=0.02)
    # the detector's size model reads it like any fitted annulus camera
    assert NeighbourhoodMap(back).radius_range(full=False)[1] > 0.9 * fe.annulus[1]


def test_prior_errors_and_table_validation(tmp_path):
    cam = AnnulusCamera(image_size=(640, 640), centre=(319.5, 319.5), annulus=(10.0, 300.0), height_m=3.0)
    with pytest.raises(InputDataError, match="field of view"):
        size_prior(cam, 10.0)
    sf = size_prior(cam, 180.0)
    bad = dict(sf, table={**sf["table"], "r0": sf["table"]["r0"][::-1]})
    with pytest.raises(ArtefactError, match="table"):
        AnnulusCamera(image_size=(640, 640), centre=(319.5, 319.5), annulus=(10.0, 300.0), size_fit=bad)
    # the prior covers the people a 3 m ceiling camera images inside the ring
    lo, hi = sf["r0_range"]
    assert 10.0 <= lo < 0.3 * 300 and hi > 0.9 * 300


def _rim_frame(path, size=480, r_max=200.0, r_min=20.0):
    import cv2

    rng = np.random.default_rng(4)
    img = np.zeros((size, size), np.uint8)
    yy, xx = np.mgrid[:size, :size]
    rr = np.hypot(xx - size / 2 + 0.5, yy - size / 2 + 0.5)
    tex = (120 + 60 * rng.random((size, size))).astype(np.uint8)
    img[(rr < r_max) & (rr > r_min)] = tex[(rr < r_max) & (rr > r_min)]
    cv2.imwrite(str(path), cv2.GaussianBlur(img, (3, 3), 0.8))


def test_cli_annulus_prior_then_annotation_fit_then_detect(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    _rim_frame(frames / "000000.png")
    ws = tmp_path / "ws"
    p = omni(ws, "calibrate", "--model", "annulus", frames, "--fov", "185")
    cam = C.load(ws / "camera.yaml")
    assert cam.model == "annulus" and cam.size_fit["source"].startswith("prior: equidistant 185 deg")
    assert "person size" in p.stderr
    rep = json.loads((ws / "calibration" / "report.json").read_text())
    assert rep["size_fit_source"] == cam.size_fit["source"] and rep["size_fit_boxes"] == 0
    # an uncalibrated rig is scanned straight away with the shipped model and the prior
    omni(ws, "detect", frames)
    assert (ws / "detections" / "frames.csv").exists()
    # a user's annotations (CEPDOF rotated boxes) replace the prior by a fit to them
    c = cam.centre
    anns, images = [], [{"id": 1, "file_name": "000000.png", "width": 480, "height": 480}]
    from omnitrack.geometry import polar_to_rotated

    for k, (r, a) in enumerate([(60, 0.3), (100, 1.9), (140, 3.6), (170, 5.0), (120, 2.4)]):
        polar = np.array([a, 20.0 / r, r - 0.175 * r, r + 0.175 * r])  # radial length 0.35 r, 20 px wide
        rb = polar_to_rotated(polar, c).reshape(-1).tolist()
        anns.append({"id": k + 1, "image_id": 1, "person_id": k + 1, "bbox": rb})
    gt = tmp_path / "gt.json"
    gt.write_text(json.dumps({"images": images, "annotations": anns}))
    omni(ws, "calibrate", "--model", "annulus", frames, "--annotations", gt)
    fitted = C.load(ws / "camera.yaml")
    assert fitted.size_fit["source"] == "annotations" and fitted.size_fit["n_boxes"] == 5
    r_in, r_out, _ = fitted.person_size(np.array([100.0]))
    assert 0.3 * 100 < float(r_out[0] - r_in[0]) < 0.45 * 100  # the annotated boxes' radial length, ~0.35 r
    # too few annotated people: one line, exit 1
    gt1 = tmp_path / "gt1.json"
    gt1.write_text(json.dumps({"images": images, "annotations": anns[:2]}))
    p = omni(ws, "calibrate", "--model", "annulus", frames, "--annotations", gt1, check=False)
    assert p.returncode == 1 and "at least 3" in p.stderr and "Traceback" not in p.stderr
    # --fov / --annotations without --model annulus: usage error
    p = omni(ws, "calibrate", frames, "--pattern", "7x5", "--square", "30", "--model", "mei", "--fov", "180",
             check=False)
    assert p.returncode == 2 and "--model annulus" in p.stderr
