import math

import numpy as np
import pytest

from omnitrack.camera import NeighbourhoodMap, get_preset, person_polar_box
from omnitrack.errors import ConfigError


@pytest.mark.parametrize("name", ["hyperbolic", "parabolic", "fisheye"])
@pytest.mark.parametrize("size", [320, 640])
def test_preset_geometry(name, size):
    cam = get_preset(name, size=size)
    assert cam.image_size == (size, size)
    assert cam.centre == ((size - 1) / 2, (size - 1) / 2)
    assert cam.annulus[1] == pytest.approx(0.48 * size)
    assert cam.mount == "ceiling" and cam.height_m == 3.0
    frac = cam.annulus[0] / cam.annulus[1]
    assert (0.0 if name == "fisheye" else 0.08) <= frac <= (0.0 if name == "fisheye" else 0.12)
    # the whole rim is imaged and unprojects
    rim = cam.from_polar(np.linspace(0, 2 * np.pi, 64), np.full(64, cam.annulus[1]))
    assert np.isfinite(cam.unproject(rim)).all()
    # a 1.7 m person 1–6 m from the axis lies wholly inside the annulus
    _, dth, rin, rout = person_polar_box(cam, np.linspace(1, 6, 26))
    assert np.all(rin >= cam.annulus[0]) and np.all(rout <= cam.annulus[1])
    assert np.all(dth > 0)


def test_fisheye_field_of_view_is_190_degrees():
    cam = get_preset("fisheye")
    assert math.degrees(cam.ray_angle(cam.annulus[1])) == pytest.approx(95.0, abs=0.5)
    assert cam.pol[1] == 0.0 and cam.pol[0] < 0


def test_mei_presets_xi():
    assert get_preset("hyperbolic").xi == 0.85
    assert get_preset("parabolic").xi == 1.0
    assert math.degrees(get_preset("parabolic").ray_angle(0.48 * 640)) == pytest.approx(100.0)


def test_floor_preset_and_bad_names():
    cam = get_preset("hyperbolic", mount="floor", height_m=0.8)
    assert cam.mount == "floor" and cam.height_m == 0.8
    lo, hi = NeighbourhoodMap(cam).radius_range()
    assert lo < hi
    with pytest.raises(ConfigError, match="did you mean 'fisheye'"):
        get_preset("fisheye2")
    with pytest.raises(ConfigError, match="mount"):
        get_preset("fisheye", mount="wall")
