"""Random cameras for the camera tests (seeded numpy Generators)."""

from __future__ import annotations

import math

import numpy as np

from omnitrack.camera import MeiCamera, ScaramuzzaCamera


def random_mei(seed: int, size: int = 320, distortion: bool = True) -> MeiCamera:
    """A random Mei camera whose annulus lies inside the model's valid domain."""
    rng = np.random.default_rng(seed)
    xi = rng.uniform(0.0, 1.8)
    f = rng.uniform(0.25, 0.45) * size
    kw = dict(xi=xi, fx=f, fy=f * rng.uniform(0.95, 1.05), s=rng.uniform(-1, 1) if distortion else 0.0,
              k1=rng.uniform(-0.25, 0.25) if distortion else 0.0, k2=rng.uniform(-0.05, 0.05) if distortion else 0.0,
              p1=rng.uniform(-0.005, 0.005) if distortion else 0.0, p2=rng.uniform(-0.005, 0.005) if distortion else 0.0)
    centre = ((size - 1) / 2 + rng.uniform(-4, 4), (size - 1) / 2 + rng.uniform(-4, 4))
    cam = MeiCamera(**kw, image_size=(size, size), centre=centre)
    # the annulus: inside the image and inside the image of rays up to 0.9 of the valid angle (and <= 110°)
    a_lim = min(0.9 * cam._max_angle(), math.radians(110))
    phi = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    rays = np.stack([np.sin(a_lim) * np.cos(phi), np.sin(a_lim) * np.sin(phi), np.full_like(phi, np.cos(a_lim))], 1)
    _, r = cam.to_polar(cam.project(rays))
    r_max = min(0.98 * np.nanmin(r), cam.annulus[1])
    return cam.replace(annulus=(0.05 * r_max, r_max))


def random_scaramuzza(seed: int, size: int = 320) -> ScaramuzzaCamera:
    """A random OCamCalib-like camera: a degree-4 polynomial fitted to a random fisheye/catadioptric profile,
    perturbed, with a random affine part and centre."""
    rng = np.random.default_rng(seed)
    r_rim = 0.47 * size
    fov_half = math.radians(rng.uniform(80, 110))
    f_eq = r_rim / fov_half
    rho = np.linspace(0, 1.1 * r_rim, 200)
    x = rho / f_eq
    with np.errstate(invalid="ignore", divide="ignore"):
        target = -np.where(x > 0, rho / np.tan(x), f_eq)
    cols = [0, 2, 3, 4]
    A = np.stack([(rho / r_rim) ** k for k in cols], 1)
    coef, *_ = np.linalg.lstsq(A, target, rcond=None)
    coef *= 1 + rng.uniform(-0.05, 0.05, size=4)
    pol = np.zeros(5)
    for k, a in zip(cols, coef):
        pol[k] = a / r_rim ** k
    centre = ((size - 1) / 2 + rng.uniform(-4, 4), (size - 1) / 2 + rng.uniform(-4, 4))
    cam = ScaramuzzaCamera(pol=pol, c=1 + rng.uniform(-0.01, 0.01), d=rng.uniform(-0.01, 0.01),
                           e=rng.uniform(-0.01, 0.01), image_size=(size, size), centre=centre)
    r_max = min(0.97 * cam.rho_max, cam.annulus[1])
    return cam.replace(annulus=(0.0, r_max))


def rays_at(alpha, phi) -> np.ndarray:
    alpha, phi = np.broadcast_arrays(np.asarray(alpha, float), np.asarray(phi, float))
    return np.stack([np.sin(alpha) * np.cos(phi), np.sin(alpha) * np.sin(phi), np.cos(alpha)], axis=-1).reshape(-1, 3)
