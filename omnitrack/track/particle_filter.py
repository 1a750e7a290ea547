"""Per-person particle filter: rotational-kinematics proposal, pluggable likelihood, adaptive noise and particle count,
systematic resampling on a seeded ``numpy.random.Generator``."""

from __future__ import annotations

import math

import numpy as np

from ..geometry import TWO_PI
from .motion import LOGS, PHI, U, WPHI, WU, RotationalMotion, circular_mean, reflect_and_wrap
from .likelihood import polar_offsets


def systematic_resample(weights, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (n,) drawn by systematic resampling from ``weights`` (any non-negative scale).

    Weights are renormalised and the cumulative sum's last entry is forced to 1, so positions ``(u + i)/n < 1`` can
    never index past the end (filterpy's resampler can when the weights sum just under 1).
    """
    w = np.asarray(weights, dtype=float).ravel()
    total = float(w.sum())
    if not (np.isfinite(total) and total > 0) or (w < 0).any():
        raise ValueError(f"resampling needs non-negative weights with a positive finite sum, got sum {total}")
    c = np.cumsum(w / total)
    c[-1] = 1.0
    positions = (rng.random() + np.arange(n)) / n
    return np.minimum(np.searchsorted(c, positions, side="right"), len(w) - 1)


def kld_particle_count(k: int, epsilon: float, z: float) -> int:
    """KLD-sampling bound (Fox 2003): particles needed for k occupied bins, error ε, quantile z."""
    if k <= 1:
        return 1
    a = 2.0 / (9.0 * (k - 1))
    return int(math.ceil((k - 1) / (2.0 * epsilon) * (1.0 - a + math.sqrt(a) * z) ** 3))


class ParticleFilter:
    """One person's particle cloud.

    ``phi`` (image theta), ``r`` (image radius of the box centre) and the person's size ``width`` × ``length`` (px)
    initialise the cloud; ``radial`` maps r ↔ u (see :mod:`omnitrack.track.motion`).
    """

    def __init__(self, phi: float, r: float, width: float, length: float, cfg, rng: np.random.Generator, radial,
                 motion: RotationalMotion | None = None):
        self.cfg = cfg
        self.rng = rng
        self.radial = radial
        self.motion = motion or RotationalMotion(cfg, radial)
        self.width = float(width)
        self.length = float(length)
        n = cfg.n_particles
        s = np.zeros((5, n))
        sp = cfg.init_spread
        rr = max(float(r), 1e-6)
        s[PHI] = phi + rng.standard_normal(n) * sp * self.width / max(rr, 0.5 * self.width)
        u0 = float(radial.to_u(rr))
        s[U] = u0 + rng.standard_normal(n) * sp * self.length / float(radial.dr_du(u0))
        s[LOGS] = rng.standard_normal(n) * cfg.obs_size_sigma * 0.5
        reflect_and_wrap(s)
        self.state = s
        self.weights = np.full(n, 1.0 / n)
        self.noise = 1.0
        self.last_max_lik = 1.0
        self.last_neff = 1.0

    # --- basics --------------------------------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return self.state.shape[1]

    def radii(self) -> np.ndarray:
        return self.radial.to_r(self.state[U])

    def windows(self, dtheta: float | None = None) -> np.ndarray:
        """Each particle's polar window (N, 4): its azimuth, the person's angular width at its radius, and the
        reference length times its scale."""
        r = self.radii()
        sc = np.exp(self.state[LOGS])
        half_len = 0.5 * self.length * sc
        if dtheta is None:
            dth = 2.0 * np.arcsin(np.clip(0.5 * self.width * sc / np.maximum(r, 0.5 * self.width), 0.0, 1.0))
        else:
            dth = np.full(self.n, float(dtheta)) * sc
        return np.stack([self.state[PHI], dth, np.maximum(r - half_len, 0.0), r + half_len], axis=1)

    # --- filter steps --------------------------------------------------------------------------------------------
    def predict(self) -> None:
        self.motion.propagate(self.state, self.rng, self.width, self.length, factor=self.noise)

    def update(self, likelihood: np.ndarray | None, peak: float = 1.0) -> None:
        """Weight by ``likelihood`` (N,) (``None``: no observation this frame), adapt noise and particle count,
        resample when the effective sample size is low. ``peak`` is the likelihood's best possible value."""
        c = self.cfg
        trouble = True
        if likelihood is not None:
            lik = np.asarray(likelihood, dtype=float)
            self.last_max_lik = float(lik.max()) / max(peak, 1e-12)
            w = self.weights * lik
            total = float(w.sum())
            if not (np.isfinite(total) and total > 0):
                w = np.full(self.n, 1.0 / self.n)
            else:
                w /= total
            self.weights = w
            self.last_neff = 1.0 / float(np.dot(w, w)) / self.n
            trouble = self.last_max_lik < c.lik_low or self.last_neff < c.neff_low
        # (i) adaptive process noise: ×inflate per troubled frame up to the cap, relax back when it recovers
        if trouble:
            self.noise = min(self.noise * c.noise_inflate, c.noise_cap)
        else:
            self.noise = max(1.0, self.noise / c.noise_inflate)
        # (ii) adaptive particle count
        n_new = self.n
        if c.adapt_particles == "neff":
            n_new = min(2 * self.n, c.n_max) if trouble else max(self.n // 2, c.n_min)
        elif c.adapt_particles == "kld":
            n_new = int(np.clip(kld_particle_count(self._occupied_bins(), c.kld_epsilon, c.kld_z), c.n_min, c.n_max))
        neff = 1.0 / float(np.dot(self.weights, self.weights))
        if n_new != self.n or neff < c.resample_neff * self.n:
            idx = systematic_resample(self.weights, n_new, self.rng)
            self.state = self.state[:, idx]
            self.weights = np.full(n_new, 1.0 / n_new)

    def reseed(self, phi: float, r: float) -> None:
        """Redraw the cloud around (phi, r) as at birth, keeping the current weighted velocities."""
        c = self.cfg
        w = self.weights
        om_phi, om_u = float(np.dot(w, self.state[WPHI])), float(np.dot(w, self.state[WU]))
        n = max(c.n_min, min(self.n, c.n_particles))
        rr = max(float(r), 1e-6)
        u0 = float(self.radial.to_u(rr))
        s = np.zeros((5, n))
        s[PHI] = phi + self.rng.standard_normal(n) * c.init_spread * self.width / max(rr, 0.5 * self.width)
        s[U] = u0 + self.rng.standard_normal(n) * c.init_spread * self.length / float(self.radial.dr_du(u0))
        s[WPHI], s[WU] = om_phi, om_u
        s[LOGS] = self.rng.standard_normal(n) * c.obs_size_sigma * 0.5
        reflect_and_wrap(s)
        self.state = s
        self.weights = np.full(n, 1.0 / n)

    def _occupied_bins(self) -> int:
        e = self.estimate()
        t, d = polar_offsets(self.state[PHI], self.radii(), e["theta"], e["r"])
        bt = np.floor(t / (self.cfg.kld_bin * self.width)).astype(np.int64)
        br = np.floor(d / (self.cfg.kld_bin * self.length)).astype(np.int64)
        return int(len(np.unique(bt * 1_000_003 + br)))

    # --- estimates -----------------------------------------------------------------------------------------------
    def estimate(self) -> dict:
        """Weighted estimate: circular mean azimuth, mean radius, velocities, scale, and the cloud's spread (px)."""
        w = self.weights
        s = self.state
        # position: the weighted mean in the image plane — continuous across θ = 0 and through the centre, where
        # the cloud straddles azimuths φ and φ + π and a circular mean of φ alone would point anywhere
        radii = self.radii()
        c, sn = np.cos(s[PHI]), np.sin(s[PHI])
        cx, cy = float(np.dot(w, radii * c)), float(np.dot(w, radii * sn))
        r = math.hypot(cx, cy)
        phi = math.atan2(cy, cx) % TWO_PI if r > 1e-9 else circular_mean(s[PHI], w)
        u = float(self.radial.to_u(r))
        cp, sp = math.cos(phi), math.sin(phi)
        t = radii * (sn * cp - c * sp)   # polar_offsets(φ_i, r_i, phi, r) from the cached sines and cosines
        d = radii * (c * cp + sn * sp) - r
        return {"theta": phi, "u": u, "r": r, "omega_phi": float(np.dot(w, s[WPHI])),
                "omega_u": float(np.dot(w, s[WU])), "scale": float(math.exp(float(np.dot(w, s[LOGS])))),
                "spread_t": float(math.sqrt(float(np.dot(w, t * t)))),
                "spread_r": float(math.sqrt(float(np.dot(w, d * d))))}
