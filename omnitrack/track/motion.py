"""Rotational-kinematics motion model on the viewing sphere (thesis §6.2).

A particle's state is a column of a ``(5, N)`` array::

    row 0  φ    azimuth = image polar angle theta, wrapped to [0, 2π)
    row 1  u    radial coordinate: the elevation (ray) angle ϑ when a parametric camera is given, else image radius r
    row 2  ω_φ  azimuth velocity, rad / frame
    row 3  ω_u  radial velocity, u / frame
    row 4  log σ  log of the scale factor about the person's reference size

Motion per frame (a mixture proposal, one mode drawn per particle):

- constant angular velocity (``mix_cv``): ω ← d·ω + n_ω ;  φ ← φ + ω_φ + n_φ ;  u ← u + ω_u + n_u
- random walk with larger noise (``mix_rw``): ω ← d·ω + n_ω ;  φ ← φ + k·n_φ ;  u ← u + k·n_u
- stop / reverse (``mix_stop``): ω ← 0 (half of them) or −ω (the other half), then as constant velocity

The noise follows the person's size: its tangential part is ``sigma_tan·W`` pixels, i.e. ``sigma_tan·W / r`` radians
(so it grows towards the centre, where a step of the same length turns the azimuth more), floored by
``sigma_phi_deg``; the radial part is ``sigma_rad·L`` pixels mapped through du/dr. A particle crossing the centre
(u < 0) is reflected: u ← −u, φ ← φ + π, ω_u ← −ω_u, so a person walking under the camera stays continuous.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputDataError
from ..geometry import TWO_PI

PHI, U, WPHI, WU, LOGS = range(5)


class ImageRadius:
    """Radial coordinate u = image radius r (no camera model)."""

    kind = "radius"

    def to_u(self, r):
        return np.asarray(r, dtype=float)

    def to_r(self, u):
        return np.asarray(u, dtype=float)

    def dr_du(self, u):
        return np.ones_like(np.asarray(u, dtype=float))


class CameraElevation:
    """Radial coordinate u = ray (elevation) angle ϑ through a parametric camera's ``ray_angle`` /
    ``radius_of_angle`` (image radius ↔ angle of the ray from the optical axis)."""

    kind = "elevation"

    def __init__(self, camera):
        for name in ("ray_angle", "radius_of_angle"):
            if not callable(getattr(camera, name, None)):
                raise InputDataError(f"camera {type(camera).__name__} has no {name}(); use a parametric camera "
                                     f"(mei / scaramuzza) or track with image radius (camera=None)")
        self.camera = camera

    def to_u(self, r):
        return np.asarray(self.camera.ray_angle(np.asarray(r, dtype=float)), dtype=float)

    def to_r(self, u):
        return np.asarray(self.camera.radius_of_angle(np.asarray(u, dtype=float)), dtype=float)

    def dr_du(self, u):
        """Pixels per radian of elevation at ``u`` (central difference of ``radius_of_angle``, which is direct)."""
        u = np.asarray(u, dtype=float)
        h = 1e-3
        d = (self.to_r(u + h) - self.to_r(np.maximum(u - h, 0.0))) / (u + h - np.maximum(u - h, 0.0))
        return np.where(np.isfinite(d) & (d > 1e-9), d, 1.0)


def radial_map(camera=None):
    """The radial coordinate for a camera: elevation when it is parametric, image radius otherwise."""
    if camera is None:
        return ImageRadius()
    if getattr(camera, "is_parametric", True) and callable(getattr(camera, "ray_angle", None)) \
            and callable(getattr(camera, "radius_of_angle", None)):
        return CameraElevation(camera)
    return ImageRadius()


class RotationalMotion:
    """The mixture-proposal constant-angular-velocity model. ``cfg`` is a :class:`~omnitrack.config.track.TrackConfig`."""

    def __init__(self, cfg, radial):
        self.cfg = cfg
        self.radial = radial
        self.p_cv = cfg.mix_cv
        self.p_rw = cfg.mix_cv + cfg.mix_rw

    def noise_scales(self, r, u, width, length):
        """Per-particle std of (φ, u, ω_φ, ω_u) at image radii ``r`` (radial coordinates ``u``) for a person of
        ``width`` × ``length`` px."""
        c = self.cfg
        r_eff = np.maximum(r, 0.5 * width)
        dudr = 1.0 / self.radial.dr_du(u)
        s_phi = np.hypot(math.radians(c.sigma_phi_deg), c.sigma_tan * width / r_eff)
        s_u = c.sigma_rad * length * dudr
        if self.radial.kind == "elevation":
            s_u = np.hypot(s_u, math.radians(c.sigma_elev_deg))
        s_wphi = c.sigma_vel * width / r_eff
        s_wu = c.sigma_vel * length * dudr
        return s_phi, s_u, s_wphi, s_wu

    def propagate(self, state, rng, width, length, factor=1.0, r=None):
        """Advance ``state`` (5, N) by one frame in place; returns it. ``factor`` inflates the position and
        velocity noise (adaptive process noise)."""
        n = state.shape[1]
        c = self.cfg
        if r is None:
            r = self.radial.to_r(state[U])
        s_phi, s_u, s_wphi, s_wu = self.noise_scales(r, state[U], width, length)
        z = rng.standard_normal((5, n))
        m = rng.random(n)
        f = float(factor)
        rw = (m >= self.p_cv) & (m < self.p_rw)
        stop = m >= self.p_rw
        # stop / reverse: lower half of the band stops, upper half reverses
        if stop.any():
            mid = 0.5 * (self.p_rw + 1.0)
            k = np.where(m >= mid, -1.0, 0.0)
            state[WPHI] = np.where(stop, k * state[WPHI], state[WPHI])
            state[WU] = np.where(stop, k * state[WU], state[WU])
        state[WPHI] = c.velocity_damping * state[WPHI] + f * s_wphi * z[2]
        state[WU] = c.velocity_damping * state[WU] + f * s_wu * z[3]
        move = ~rw  # cv and stop modes apply the velocity
        k_pos = np.where(rw, c.rw_factor, 1.0) * f
        state[PHI] += np.where(move, state[WPHI], 0.0) + k_pos * s_phi * z[0]
        state[U] += np.where(move, state[WU], 0.0) + k_pos * s_u * z[1]
        state[LOGS] += c.sigma_scale * z[4]
        reflect_and_wrap(state)
        return state


def reflect_and_wrap(state):
    """Reflect particles with u < 0 through the centre and wrap φ to [0, 2π), in place."""
    neg = state[U] < 0
    if neg.any():
        state[U] = np.abs(state[U])
        state[PHI] = np.where(neg, state[PHI] + math.pi, state[PHI])
        state[WU] = np.where(neg, -state[WU], state[WU])
    ph = np.mod(state[PHI], TWO_PI)
    ph[ph >= TWO_PI] -= TWO_PI
    state[PHI] = ph
    return state


def circular_mean(angles, weights=None) -> float:
    """Weighted circular mean in [0, 2π)."""
    a = np.asarray(angles, dtype=float)
    w = np.ones_like(a) if weights is None else np.asarray(weights, dtype=float)
    m = math.atan2(float(np.dot(w, np.sin(a))), float(np.dot(w, np.cos(a))))
    return m + TWO_PI if m < 0 else (0.0 if m >= TWO_PI else m)
