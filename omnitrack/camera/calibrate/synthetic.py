"""Synthetic board views with known truth: board corners projected through a known camera plus Gaussian noise.

Used by the tests, the figures script and the benchmark (``omnitrack synth --boards`` renders images; this module
only needs the corner positions, so it is exact and fast).
"""

from __future__ import annotations

import math

import numpy as np

from .bundle import rodrigues
from .corners import CornerSet, View, board_points


def _look_rotation(normal_towards_camera: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A board rotation whose +Z (board normal) is ``-normal_towards_camera`` up to a random in-plane spin."""
    z = -normal_towards_camera / np.linalg.norm(normal_towards_camera)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    spin = rng.uniform(0, 2 * math.pi)
    c, s = math.cos(spin), math.sin(spin)
    x, y = c * x + s * y, -s * x + c * y
    return np.stack([x, y, z], axis=1)


def board_views(camera, n_views: int, pattern=(9, 6), square: float = 30.0, sigma: float = 0.2,
                rng: np.random.Generator | None = None, angle_range=None, distance=None, max_tilt_deg: float = 45.0,
                margin_px: float = 3.0, max_tries: int = 20000) -> tuple[CornerSet, np.ndarray]:
    """``n_views`` fully visible boards seen by ``camera`` (a parametric :class:`CameraModel`), corners with
    N(0, σ²) noise per coordinate. Returns (corners, true poses (V, 6) = rvec, t).

    Board centres are spread uniformly over the camera's field (azimuth uniform, angle from the axis in
    ``angle_range``, default 25 %–95 % of the model's valid angle inside the annulus); boards face the camera
    within ``max_tilt_deg``.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    obj = board_points(pattern, square)
    obj_c = obj - obj.mean(axis=0)
    size = float(np.ptp(obj[:, 0]) + square)
    if angle_range is None:
        a_max = float(camera.ray_angle(np.array([camera.annulus[1] - margin_px]))[0])
        a_min = float(camera.ray_angle(np.array([camera.annulus[0] + margin_px]))[0]) if camera.annulus[0] > 0 else 0
        angle_range = (a_min + 0.15 * (a_max - a_min), a_min + 0.97 * (a_max - a_min))
    if distance is None:
        distance = (1.2 * size, 3.0 * size)
    views, poses = [], []
    tries = 0
    while len(views) < n_views:
        tries += 1
        if tries > max_tries:
            raise RuntimeError(f"could only place {len(views)} of {n_views} visible boards")
        alpha = rng.uniform(*angle_range)
        az = rng.uniform(0, 2 * math.pi)
        d = rng.uniform(*distance)
        dirn = np.array([math.sin(alpha) * math.cos(az), math.sin(alpha) * math.sin(az), math.cos(alpha)])
        centre = d * dirn
        tilt = math.radians(rng.uniform(0, max_tilt_deg))
        tax = rng.normal(size=3)
        tax -= tax @ dirn * dirn
        tax /= np.linalg.norm(tax)
        Rt = rodrigues((tilt * tax)[None])[0]
        R = _look_rotation(Rt @ (-dirn), rng)
        P = obj_c @ R.T + centre
        px = camera.project(P)
        if not np.all(np.isfinite(px)) or not np.all(camera.in_annulus(px)):
            continue
        w, h = camera.image_size
        if np.any(px < margin_px) or np.any(px[:, 0] > w - 1 - margin_px) or np.any(px[:, 1] > h - 1 - margin_px):
            continue
        # pose of the board frame whose origin is obj[0]: P = R (X - m) + centre = R X + (centre - R m)
        t = centre - R @ obj.mean(axis=0)
        import cv2

        rv = cv2.Rodrigues(R)[0].ravel()
        noisy = px + rng.normal(scale=sigma, size=px.shape)
        views.append(View(f"synthetic{len(views):03d}", noisy, obj))
        poses.append(np.concatenate([rv, t]))
    return CornerSet(camera.image_size, views), np.array(poses)


def ray_error_deg(true_cam, fitted_cam, step: int = 4, align: bool = True) -> tuple[float, float]:
    """Angle (deg) between the rays of ``true_cam`` and ``fitted_cam`` over the true camera's annulus pixels
    (every ``step``-th pixel in each direction): (max, RMS). Pixels either model cannot unproject are skipped.

    ``align``: first rotate the fitted rays by the best rotation onto the true ones (Kabsch). A central camera's
    frame is only defined up to a rotation that the board poses absorb (a small tilt is nearly indistinguishable
    from a centre shift plus tangential distortion), so the rotation-free ray map is what a calibration recovers.
    """
    px = true_cam.annulus_pixels()
    if step > 1:
        px = px[(px[:, 0] % step == 0) & (px[:, 1] % step == 0)]
    a = true_cam.unproject(px)
    b = fitted_cam.unproject(px)
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    a, b = a[ok], b[ok]
    if align:
        U, _, Vt = np.linalg.svd(b.T @ a)
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
        b = b @ (U @ D @ Vt)
    ang = np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1)))
    return float(ang.max()), float(np.sqrt(np.mean(ang ** 2)))
