"""The per-camera polar lattice of the RAM scan (DESIGN §6): fine polar bins (ring × angle) and the lookup table
that drops every pixel into exactly one of them, without interpolation.

Rings are equally spaced in viewing-sphere elevation (ray angle) for parametric cameras, equally in radius for
``annulus`` cameras; angle bins are equal in θ. ``na`` is a multiple of 8 and each pixel's angle bin is computed in
its own quadrant, so the table is exactly equivariant under 90° rotations about a centre at the middle of a square
image (a property the tests check bit for bit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ArtefactError

TWO_PI = 2.0 * math.pi

# Angle-bin counts the lattice chooses from: multiples of 8 (exact 90° equivariance) with many divisors, so the
# scan's cell columns (a divisor of na bins wide) tile the circle exactly at nearly any width (steps ≤ 20 %).
ANGLE_BIN_COUNTS = (240, 480, 840, 1680, 3360, 6720)


@dataclass(frozen=True)
class PolarLattice:
    centre: tuple[float, float]
    image_size: tuple[int, int]  # (w, h)
    edges: np.ndarray  # (nr + 1,) ring edge radii in pixels, increasing
    na: int  # angle bins over [0, 2π)
    spherical: bool  # rings equal in ray angle (parametric camera) or in radius
    pix: np.ndarray  # (P,) int64 flat image indices of the pixels inside the lattice
    pbin: np.ndarray  # (P,) int64 fine bin ring * na + abin
    cosp: np.ndarray  # (P,) float32 radial unit vector of each pixel
    sinp: np.ndarray
    jr: np.ndarray  # (P,) float32 radial Jacobian factor to the viewing sphere (1 for annulus cameras)
    jt: np.ndarray  # (P,) float32 tangential factor

    @property
    def nr(self) -> int:
        return len(self.edges) - 1

    @property
    def nbins(self) -> int:
        return self.nr * self.na

    @property
    def dtheta(self) -> float:
        return TWO_PI / self.na

    # --- construction ------------------------------------------------------------------------------------------
    @classmethod
    def from_camera(cls, cam, ring_px: float, angle_px: float) -> "PolarLattice":
        """Lattice over the camera's annulus: rings about ``ring_px`` pixels apart on average, angle bins about
        ``angle_px`` pixels long at the outer rim."""
        r_min, r_max = cam.annulus
        nr = max(1, int(math.ceil((r_max - r_min) / ring_px)))
        spherical = bool(getattr(cam, "is_parametric", False))
        if spherical:
            a = np.asarray(cam.ray_angle(np.array([r_min, r_max], float)), float)
            if not np.all(np.isfinite(a)):
                raise ArtefactError(f"camera annulus {list(cam.annulus)} reaches beyond the model's valid radius "
                                    f"({cam.max_valid_radius():.1f} px); shrink annulus r_max in camera.yaml")
            alpha = np.linspace(a[0], a[1], nr + 1)
            edges = np.asarray(cam.radius_of_angle(alpha), float)
            edges[0], edges[-1] = r_min, r_max
        else:
            alpha = None
            edges = np.linspace(r_min, r_max, nr + 1)
        want = TWO_PI * r_max / angle_px
        na = min(ANGLE_BIN_COUNTS, key=lambda n: abs(math.log(n / want)))
        return cls.build(cam.centre, cam.image_size, edges, na, alpha=alpha)

    @classmethod
    def build(cls, centre, image_size, edges, na: int, alpha=None) -> "PolarLattice":
        """Lattice from explicit ring edges (pixels). ``alpha`` (ray angles of the edges) makes it spherical and
        supplies the Jacobian factors ``jr = dr/dα`` and ``jt = r / sin α`` of each pixel."""
        edges = np.asarray(edges, float)
        if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0):
            raise ValueError("ring edges must be an increasing 1-D array of at least 2 radii")
        if na % 8:
            raise ValueError(f"na = {na} must be a multiple of 8")
        w, h = int(image_size[0]), int(image_size[1])
        cx, cy = float(centre[0]), float(centre[1])
        yy, xx = np.mgrid[0:h, 0:w]
        dx = (xx - cx).ravel()
        dy = (yy - cy).ravel()
        r = np.hypot(dx, dy)
        ring = np.searchsorted(edges, r, side="right") - 1
        inside = (r >= edges[0]) & (r < edges[-1]) & (ring >= 0) & (ring < len(edges) - 1)
        idx = np.nonzero(inside)[0]
        dx, dy, r, ring = dx[idx], dy[idx], r[idx], ring[idx]
        abin = quadrant_angle_bin(dx, dy, na)
        # visit pixels in fine-bin order: the binning pass then writes its histogram sequentially
        order = np.argsort(ring * na + abin, kind="stable")
        idx, dx, dy, r, ring, abin = idx[order], dx[order], dy[order], r[order], ring[order], abin[order]
        with np.errstate(invalid="ignore", divide="ignore"):
            cosp = np.where(r > 0, dx / np.where(r > 0, r, 1.0), 1.0)
            sinp = np.where(r > 0, dy / np.where(r > 0, r, 1.0), 0.0)
        if alpha is not None:
            alpha = np.asarray(alpha, float)
            dr_da = np.diff(edges) / np.diff(alpha)  # per ring
            a_pix = np.interp(r, edges, alpha)
            jr = dr_da[ring]
            s = np.sin(a_pix)
            jt = np.where(s > 1e-9, r / np.maximum(s, 1e-9), dr_da[ring])
        else:
            jr = np.ones(len(idx))
            jt = np.ones(len(idx))
        return cls(centre=(cx, cy), image_size=(w, h), edges=edges, na=int(na), spherical=alpha is not None,
                   pix=idx.astype(np.int64), pbin=(ring * na + abin).astype(np.int64),
                   cosp=cosp.astype(np.float32), sinp=sinp.astype(np.float32),
                   jr=jr.astype(np.float32), jt=jt.astype(np.float32))

    # --- polar boxes <-> lattice windows -----------------------------------------------------------------------
    def ring_index(self, r) -> np.ndarray:
        """Fractional ring index of radii (linear in the ring edges, extrapolated beyond the lattice)."""
        r = np.asarray(r, float)
        e = self.edges
        i = np.interp(r, e, np.arange(len(e), dtype=float))
        lo = r < e[0]
        hi = r > e[-1]
        i = np.where(lo, (r - e[0]) / (e[1] - e[0]), i)
        i = np.where(hi, self.nr + (r - e[-1]) / (e[-1] - e[-2]), i)
        return i

    def ring_radius(self, i) -> np.ndarray:
        """Radius of (integer or fractional) ring indices, extrapolated beyond the lattice."""
        i = np.asarray(i, float)
        e = self.edges
        r = np.interp(i, np.arange(len(e), dtype=float), e)
        r = np.where(i < 0, e[0] + i * (e[1] - e[0]), r)
        r = np.where(i > self.nr, e[-1] + (i - self.nr) * (e[-1] - e[-2]), r)
        return np.maximum(r, 0.0)

    def windows(self, boxes, flip_r: bool = False, flip_a=False) -> np.ndarray:
        """Polar boxes (N, 4) → lattice windows (N, 6) int64 ``(i0, i1, a0, na_w, flip_r, flip_a)``."""
        b = np.asarray(boxes, float).reshape(-1, 4)
        i0 = np.round(self.ring_index(b[:, 2])).astype(np.int64)
        i1 = np.round(self.ring_index(b[:, 3])).astype(np.int64)
        i1 = np.maximum(i1, i0 + 1)
        naw = np.clip(np.round(b[:, 1] / self.dtheta), 1, self.na).astype(np.int64)
        a0 = np.round((b[:, 0] - 0.5 * b[:, 1]) / self.dtheta).astype(np.int64)
        a0 = np.mod(a0, self.na)
        fa = np.broadcast_to(np.asarray(flip_a, dtype=np.int64), (len(b),))
        return np.stack([i0, i1, a0, naw, np.full(len(b), int(bool(flip_r))), fa], axis=1).astype(np.int64)

    def boxes(self, windows) -> np.ndarray:
        """Lattice windows (N, ≥4; a 7th column is the angle denominator) → the polar boxes they cover (N, 4)."""
        w = np.asarray(windows)
        w = w.reshape(-1, w.shape[-1] if w.ndim > 1 else 6)
        den = np.maximum(w[:, 6], 1).astype(float) if w.shape[1] > 6 else np.ones(len(w))
        rin = self.ring_radius(w[:, 0])
        rout = self.ring_radius(w[:, 1])
        dth = w[:, 3] / den * self.dtheta
        th = np.mod((w[:, 2] + 0.5 * w[:, 3]) / den * self.dtheta, TWO_PI)
        return np.stack([th, dth, rin, rout], axis=1)


def quadrant_angle_bin(dx, dy, na: int) -> np.ndarray:
    """Angle bin in [0, na) of offsets (dx, dy) from the centre, computed inside each pixel's quadrant so that a
    90° rotation of the offsets shifts the bin by exactly na / 4 (no rounding asymmetry). The centre itself → 0."""
    dx = np.asarray(dx, float)
    dy = np.asarray(dy, float)
    q = np.zeros(dx.shape, np.int64)
    u = dx.copy()
    v = dy.copy()
    m1 = (dx <= 0) & (dy > 0)  # (dx, dy) = rot90(u, v): u = dy, v = -dx
    m2 = (dx < 0) & (dy <= 0)
    m3 = (dx >= 0) & (dy < 0)
    q[m1], u[m1], v[m1] = 1, dy[m1], -dx[m1]
    q[m2], u[m2], v[m2] = 2, -dx[m2], -dy[m2]
    q[m3], u[m3], v[m3] = 3, -dy[m3], dx[m3]
    local = np.arctan2(v, u)  # in [0, π/2)
    quarter = na // 4
    b = np.floor(local / (TWO_PI / na)).astype(np.int64)
    b = np.clip(b, 0, quarter - 1)
    return q * quarter + b
