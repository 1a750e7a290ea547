
import numpy as np
import pytest
import yaml

from omnitrack.camera import (AnnulusCamera, MeiCamera, from_dict, get_preset, load, load_opencv_yaml,
                              save_opencv_yaml)
from omnitrack.errors import ArtefactError, MissingArtefactError

from ._helpers import random_mei, random_scaramuzza


def _cameras():
    ann = AnnulusCamera(image_size=(640, 480), centre=(320.2, 240.7), annulus=(30, 230), mount="floor", height_m=1.1)
    return [random_mei(1), random_scaramuzza(2), ann, get_preset("fisheye"),
            ann.fit_person_size(np.array([[1.0, 0.3, 50, 90], [2.0, 0.2, 100, 150], [3.0, 0.15, 150, 200],
                                          [4.0, 0.12, 180, 225]]), degree=1)]


@pytest.mark.parametrize("i", range(5))
def test_camera_yaml_round_trip(tmp_path, i):
    cam = _cameras()[i]
    cam.save(tmp_path / "camera.yaml")
    back = load(tmp_path / "camera.yaml")
    assert type(back) is type(cam)
    assert back == cam
    assert back.digest() == cam.digest()
    obj = yaml.safe_load((tmp_path / "camera.yaml").read_text())
    assert list(obj)[:7] == ["format", "version", "model", "image_size", "centre", "annulus", "mount"]
    if cam.is_parametric:
        pix = cam.annulus_pixels()[::97]
        np.testing.assert_array_equal(back.unproject(pix), cam.unproject(pix))


def test_digest_ignores_calibration_report_but_not_geometry():
    cam = random_mei(4)
    assert cam.replace(calibration={"rms": 0.3}).digest() == cam.digest()
    assert cam.replace(k1=cam.k1 + 1e-9).digest() != cam.digest()


def test_opencv_yaml_round_trip(tmp_path):
    cv2 = pytest.importorskip("cv2")
    cam = random_mei(5).replace(height_m=2.5, mount="floor")
    p = tmp_path / "mei.yaml"
    save_opencv_yaml(cam, p)
    assert p.read_text().startswith("%YAML")  # 1.0 in OpenCV 4, 1.2 in OpenCV 5
    back = load_opencv_yaml(p)
    assert back.params_dict() == cam.params_dict()
    assert (back.image_size, back.centre, back.annulus, back.mount, back.height_m) == \
        (cam.image_size, cam.centre, cam.annulus, cam.mount, cam.height_m)
    # plain OpenCV reads the same numbers
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    np.testing.assert_array_equal(fs.getNode("K").mat(), cam.K)
    np.testing.assert_array_equal(fs.getNode("D").mat().ravel(), cam.D)
    assert fs.getNode("xi").mat()[0, 0] == cam.xi
    fs.release()


def test_opencv_yaml_without_omnitrack_extras(tmp_path):
    cv2 = pytest.importorskip("cv2")
    p = tmp_path / "plain.yml"
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    fs.write("camera_matrix", np.array([[300.0, 0.1, 321.0], [0, 299.0, 239.0], [0, 0, 1]]))
    fs.write("distortion_coefficients", np.array([[-0.1, 0.02, 0.001, -0.002]]))
    fs.write("xi", 0.95)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.release()
    cam = load_opencv_yaml(p)
    assert cam.image_size == (640, 480) and cam.centre == (321.0, 239.0)
    assert (cam.xi, cam.fx, cam.fy, cam.s, cam.k1, cam.p2) == (0.95, 300.0, 299.0, 0.1, -0.1, -0.002)
    assert cam.annulus == (0.0, 239.5)  # largest centred circle in the image


def test_pyomniunwarp_mei_yaml(shared_data):
    cam = load_opencv_yaml(shared_data / "pyomniunwarp-catadioptric/v0.1/mei.yaml", image_size=(1230, 1000))
    assert cam.xi == pytest.approx(1.518101, abs=1e-6)
    assert cam.fx == pytest.approx(471.3503, abs=1e-4) and cam.s == pytest.approx(0.9326, abs=1e-4)
    assert cam.centre == pytest.approx((616.8343, 518.7617), abs=1e-4)
    assert cam.D == pytest.approx([-0.15064, 0.67152, -0.01960, -0.00540], abs=1e-5)
    with pytest.raises(ArtefactError, match="image_size"):
        load_opencv_yaml(shared_data / "pyomniunwarp-catadioptric/v0.1/mei.yaml")


def _good() -> dict:
    return get_preset("hyperbolic").to_dict()


@pytest.mark.parametrize("mutate, needle", [
    (lambda d: d["params"].__setitem__("fx", float("nan")), ["params.fx", "nan", "NaN or inf"]),
    (lambda d: d["params"].__setitem__("fy", -210.0), ["params.fy", "-210.0", "must be > 0", "focal"]),
    (lambda d: d["params"].__setitem__("xi", -0.2), ["params.xi", "-0.2", ">= 0", "mirror parameter"]),
    (lambda d: d.__setitem__("centre", [700.0, 300.0]), ["centre", "700", "outside the 640x640 image", "[column, row]"]),
    (lambda d: d.__setitem__("annulus", [300.0, 200.0]), ["annulus", "r_min < r_max"]),
    (lambda d: d.__setitem__("annulus", [1.0, float("inf")]), ["annulus", "NaN or inf"]),
    (lambda d: d.__setitem__("version", 99), ["version 99", "not supported", "upgrade omnitrack"]),
    (lambda d: d.__setitem__("format", "omnitrack-svm"), ["format is 'omnitrack-svm'"]),
    (lambda d: d["params"].__setitem__("k3", 0.0), ["unknown key params.'k3'", "did you mean 'k"]),
    (lambda d: d.__setitem__("centr", [1, 2]), ["unknown key 'centr'", "did you mean 'centre'"]),
    (lambda d: d.__setitem__("model", "kannala"), ["model = 'kannala'", "mei, scaramuzza, annulus"]),
    (lambda d: d.__setitem__("mount", "wall"), ["mount = 'wall'", "ceiling, floor"]),
    (lambda d: d.__setitem__("height_m", -3), ["height_m", "-3", "must be > 0", "metres"]),
    (lambda d: d.__setitem__("image_size", [640.5, 640]), ["image_size", "two positive integers"]),
    (lambda d: d["params"].pop("fx"), ["missing key params.'fx'"]),
])
def test_validation_errors_are_one_line_and_name_the_problem(tmp_path, mutate, needle):
    d = _good()
    mutate(d)
    p = tmp_path / "camera.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    with pytest.raises(ArtefactError) as ei:
        load(p)
    msg = str(ei.value)
    assert "\n" not in msg
    assert str(p) in msg
    for n in needle:
        assert n in msg, (n, msg)


def test_scaramuzza_validation():
    d = random_scaramuzza(1).to_dict()
    d["params"]["pol"][0] = 5.0
    with pytest.raises(ArtefactError, match=r"a0 = 5.0 must be < 0"):
        from_dict(d)
    d = random_scaramuzza(1).to_dict()
    d["params"]["c"], d["params"]["d"], d["params"]["e"] = 1.0, 1.0, 1.0
    with pytest.raises(ArtefactError, match="singular affine"):
        from_dict(d)
    d = random_scaramuzza(1).to_dict()
    d["params"]["invpol"] = [1.0, float("inf")]
    with pytest.raises(ArtefactError, match="params.invpol.*NaN or inf"):
        from_dict(d)


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(MissingArtefactError):
        load(tmp_path / "nope.yaml")
    (tmp_path / "bad.yaml").write_text("format: [unclosed\n")
    with pytest.raises(ArtefactError, match="not valid YAML"):
        load(tmp_path / "bad.yaml")


def test_annulus_camera_has_no_rays():
    cam = AnnulusCamera(image_size=(100, 100), centre=(50, 50), annulus=(5, 45))
    for call in (lambda: cam.project([[0, 0, 1.0]]), lambda: cam.unproject([[50, 50]]), lambda: cam.ray_angle(3.0)):
        with pytest.raises(ArtefactError, match="has no ray model.*calibrate"):
            call()
    assert cam.in_annulus([[50, 50], [60, 50], [50, 96], [np.nan, 1]]).tolist() == [False, True, False, False]
    m = cam.valid_mask()
    assert m.shape == (100, 100) and m[50, 60] and not m[50, 50]
    th, r = cam.to_polar(cam.from_polar([0.5, 4.0], [10.0, 20.0]))
    np.testing.assert_allclose(th, [0.5, 4.0]) and np.testing.assert_allclose(r, [10, 20])


def test_mei_constructor_validates_directly():
    with pytest.raises(ArtefactError, match="params.fx = -1.0 must be > 0"):
        MeiCamera(xi=0.5, fx=-1.0, fy=1.0, image_size=(10, 10), centre=(5, 5))
    with pytest.raises(ArtefactError, match=r"centre = \[5, 50\] lies outside"):
        MeiCamera(xi=0.5, fx=1.0, fy=1.0, image_size=(10, 10), centre=(5, 50))
