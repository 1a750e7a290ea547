"""Ready-made cameras for the synthetic renderer and for tests.

All three are square ``size × size`` images with the centre at the image centre ``((size−1)/2, (size−1)/2)`` and
the mirror rim / lens circle at ``r_max = 0.48·size``; no lens distortion (so the closed forms of thesis §5.2 hold
exactly). With the default ceiling mount at 3 m, a 1.7 m person standing 1–6 m from the axis lies wholly inside the
annulus for every preset:

- ``hyperbolic``: Mei, ξ = 0.85, the rim at 100° from the axis, blind disc r_min = 0.08·r_max (≈ 12.8° — a
  catadioptric rig sees its own camera there).
- ``parabolic``: Mei, ξ = 1 (r = γ·tan(θ/2)), the rim at 100°, blind disc r_min = 0.09·r_max (≈ 10.9°).
- ``fisheye``: Scaramuzza, 190° field of view (rim at 95°), close to equidistant (α ≈ ρ / f with f = r_max / 95°),
  the polynomial ``a0 + a2 ρ² + a3 ρ³ + a4 ρ⁴`` fitted to ``−ρ / tan(ρ / f)``; no blind disc.

The preset's mount and height only label the rig (camera.yaml ``mount`` / ``height_m``); the camera frame is the same
(+z along the axis into the scene, see base.py).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from .base import CameraModel
from .mei import MeiCamera
from .scaramuzza import ScaramuzzaCamera

PRESETS = ("hyperbolic", "parabolic", "fisheye")
RIM_FRACTION = 0.48


def _common(size: int, mount: str, height_m: float | None, r_min_frac: float):
    if not (isinstance(size, (int, np.integer)) and size >= 16):
        raise ConfigError(f"camera preset size = {size!r} must be an integer >= 16 pixels")
    c = (size - 1) / 2.0
    r_max = RIM_FRACTION * size
    return dict(image_size=(int(size), int(size)), centre=(c, c), annulus=(r_min_frac * r_max, r_max), mount=mount,
                height_m=height_m, calibration={"source": "preset"})


def _mei(xi: float, rim_deg: float, r_min_frac: float, size, mount, height_m, name) -> MeiCamera:
    t = math.radians(rim_deg)
    rn = math.sin(t) / (math.cos(t) + xi)
    gamma = RIM_FRACTION * size / rn
    common = _common(size, mount, height_m, r_min_frac)
    common["calibration"] = {"source": f"preset:{name}"}
    return MeiCamera(xi=xi, fx=gamma, fy=gamma, **common)


def hyperbolic(size: int = 640, mount: str = "ceiling", height_m: float | None = 3.0) -> MeiCamera:
    return _mei(0.85, 100.0, 0.08, size, mount, height_m, "hyperbolic")


def parabolic(size: int = 640, mount: str = "ceiling", height_m: float | None = 3.0) -> MeiCamera:
    return _mei(1.0, 100.0, 0.09, size, mount, height_m, "parabolic")


def fisheye(size: int = 640, mount: str = "ceiling", height_m: float | None = 3.0,
            fov_deg: float = 190.0) -> ScaramuzzaCamera:
    common = _common(size, mount, height_m, 0.0)
    common["calibration"] = {"source": "preset:fisheye"}
    r_max = common["annulus"][1]
    f_eq = r_max / math.radians(fov_deg / 2.0)
    rho = np.linspace(0.0, 1.1 * r_max, 400)
    x = rho / f_eq
    with np.errstate(invalid="ignore", divide="ignore"):
        target = -np.where(x > 0, rho / np.tan(x), f_eq)  # f(ρ) = −ρ / tan(α(ρ))
    # least squares for a0, a2, a3, a4 (a1 = 0), columns scaled for conditioning
    cols = [0, 2, 3, 4]
    A = np.stack([(rho / r_max) ** k for k in cols], axis=1)
    coef, *_ = np.linalg.lstsq(A, target, rcond=None)
    pol = np.zeros(5)
    for k, a in zip(cols, coef):
        pol[k] = a / r_max ** k
    return ScaramuzzaCamera(pol=pol, **common)


def get_preset(name: str, size: int = 640, mount: str = "ceiling", height_m: float | None = 3.0) -> CameraModel:
    """``hyperbolic`` | ``parabolic`` | ``fisheye`` camera of ``size × size`` pixels."""
    makers = {"hyperbolic": hyperbolic, "parabolic": parabolic, "fisheye": fisheye}
    if name not in makers:
        import difflib

        close = difflib.get_close_matches(str(name), PRESETS, n=1)
        hint = f"did you mean {close[0]!r}?" if close else f"choose one of {', '.join(PRESETS)}"
        raise ConfigError(f"unknown camera preset {name!r}; {hint}")
    if mount not in ("ceiling", "floor"):
        raise ConfigError(f"camera preset mount = {mount!r} must be ceiling or floor")
    return makers[name](size=size, mount=mount, height_m=height_m)
