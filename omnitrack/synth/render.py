"""Render frames through a camera model and derive exact ground truth.

- :class:`RayTable`: every pixel's ray (``CameraModel.unproject``, once per camera), rotated into the world frame
  for the rig's mount, the validity mask (finite ray inside the annulus) and the per-tile culling cones. With
  ``supersample=s`` it holds s×s rays per pixel (for anti-aliased checkerboards).
- :func:`render_tables`: one call of the numba kernel → colour, depth, object / person index buffers and the
  per-person unoccluded pixel counts.
- :func:`polar_box_of_points`: the tight polar box about the camera centre of a person's projected surface samples.

World frame: metres, floor z = 0, z up; the camera's viewpoint at ``(0, 0, height_m)``; world x = camera x.
Ceiling mount: camera +z = world −z, camera +y = world −y. Floor mount: camera axes = world axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import geometry
from ..errors import InputDataError
from ..kernels import render as K


def camera_rotation(mount: str) -> np.ndarray:
    """R (3×3) with world = R · camera (directions)."""
    if mount == "ceiling":
        return np.diag([1.0, -1.0, -1.0])
    if mount == "floor":
        return np.eye(3)
    raise InputDataError(f"camera mount {mount!r} is not ceiling or floor; fix the camera's mount")


def camera_origin(camera) -> np.ndarray:
    h = camera.height_m
    if h is None or not math.isfinite(h) or h <= 0:
        raise InputDataError(f"camera height_m = {h!r}; synth needs the camera's height above the floor "
                             f"(set height_m in camera.yaml)")
    return np.array([0.0, 0.0, float(h)])


def world_to_camera(camera, points_world: np.ndarray) -> np.ndarray:
    R = camera_rotation(camera.mount)
    return (np.asarray(points_world, float) - camera_origin(camera)) @ R  # R orthonormal: cam = Rᵀ (p − o)


def project_world(camera, points_world: np.ndarray) -> np.ndarray:
    """World points (N, 3) → pixels (N, 2) (NaN where not imageable)."""
    return camera.project(world_to_camera(camera, points_world))


@dataclass
class RayTable:
    camera: object
    rays: np.ndarray  # (H·s, W·s, 3) world-frame unit rays (0 where invalid)
    valid: np.ndarray  # (H·s, W·s) bool
    supersample: int
    tile: int
    tdirs: np.ndarray
    thalf: np.ndarray
    origin: np.ndarray

    @classmethod
    def build(cls, camera, supersample: int = 1, tile: int = 16) -> "RayTable":
        w, h = camera.image_size
        s = int(supersample)
        xs = (np.arange(w * s) + 0.5) / s - 0.5
        ys = (np.arange(h * s) + 0.5) / s - 0.5
        gx, gy = np.meshgrid(xs, ys)
        pix = np.stack([gx.ravel(), gy.ravel()], axis=1)
        rays_c = np.asarray(camera.unproject(pix), float).reshape(h * s, w * s, 3)
        r = np.hypot(gx - camera.centre[0], gy - camera.centre[1])
        valid = np.all(np.isfinite(rays_c), axis=2) & (r >= camera.annulus[0]) & (r <= camera.annulus[1])
        rays_c = np.where(valid[..., None], rays_c, 0.0)
        n = np.linalg.norm(rays_c, axis=2, keepdims=True)
        rays_c = np.where(n > 0, rays_c / np.where(n > 0, n, 1.0), 0.0)
        rays_w = np.ascontiguousarray(rays_c @ camera_rotation(camera.mount).T)
        tdirs, thalf = K.tile_cones(rays_w, valid, int(tile) * s)
        return cls(camera, rays_w, valid, s, int(tile) * s, tdirs, thalf, camera_origin(camera))

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape


@dataclass
class RenderOut:
    img: np.ndarray  # (H, W, 3) float32 (visible: linear rgb; thermal: radiance in °C units)
    depth: np.ndarray  # (H, W) float32
    obj: np.ndarray  # (H, W) int32
    pid: np.ndarray  # (H, W) int32, −1 background
    unocc: np.ndarray  # (P,) int64 unoccluded pixel count per person


def noise_texture(rng: np.random.Generator, size: int = 128) -> np.ndarray:
    """A tileable smooth noise texture in [0, 1] (random Fourier modes with a 1/f^1.6 spectrum); ``size`` must be a
    power of two (the kernel wraps texel indices with a bit mask)."""
    if size & (size - 1):
        raise ValueError(f"noise texture size {size} is not a power of two")
    spec = rng.standard_normal((size, size)) + 1j * rng.standard_normal((size, size))
    f = np.fft.fftfreq(size) * size
    fr = np.hypot(f[:, None], f[None, :])
    spec *= 1.0 / (1.0 + fr) ** 1.6
    spec[0, 0] = 0
    n = np.real(np.fft.ifft2(spec))
    n = (n - n.min()) / (n.max() - n.min() + 1e-12)
    return np.ascontiguousarray(n)


_DEFAULT_NOISE = None


def render_tables(table: RayTable, prims: np.ndarray, n_people: int, room: np.ndarray, room_mat: np.ndarray,
                  lights: np.ndarray, shade: np.ndarray, blobs: np.ndarray, ntex: np.ndarray | None = None
                  ) -> RenderOut:
    H, W = table.shape
    img = np.empty((H, W, 3), np.float32)
    depth = np.empty((H, W), np.float32)
    obj = np.empty((H, W), np.int32)
    pid = np.empty((H, W), np.int32)
    unocc = np.zeros(max(n_people, 1), np.int64)
    K.render(table.rays, table.valid, table.origin, table.tile, table.tdirs, table.thalf,
             np.ascontiguousarray(prims, np.float64), int(n_people), np.asarray(room, np.float64),
             np.asarray(room_mat, np.float64), pad_lights(lights), pad_shade(shade), pad_blobs(blobs),
             _noise_or_default(ntex), img, depth, obj, pid, unocc)
    s = table.supersample
    if s > 1:
        img = img.reshape(H // s, s, W // s, s, 3).mean(axis=(1, 3)).astype(np.float32)
        depth = depth.reshape(H // s, s, W // s, s).min(axis=(1, 3))
        obj = obj[s // 2::s, s // 2::s].copy()
        pid = pid[s // 2::s, s // 2::s].copy()
        unocc = unocc // (s * s)
    return RenderOut(img, depth, obj, pid, unocc[:n_people])


def pad_lights(lights) -> np.ndarray:
    """Lights as the kernel's (L, 8) rows: (L, 4) omni lights get a zero spot axis and exponent."""
    return _widen_rows(lights, 4, 8)


def pad_shade(shade) -> np.ndarray:
    """Shade parameters as the kernel's (8,): a 4-vector gets no sun."""
    a = np.asarray(shade, np.float64).ravel()
    out = np.zeros(8)
    out[:len(a)] = a[:8]
    return out


def pad_blobs(blobs) -> np.ndarray:
    """Floor blobs as the kernel's (B, 6) rows: (B, 3) = x, y, radius are round shadows of strength 1."""
    return _widen_rows(blobs, 3, 6, fill={5: 1.0})


def _widen_rows(rows, short: int, full: int, fill=None) -> np.ndarray:
    """``rows`` as a contiguous (N, full) float64 array: rows already ``full`` wide pass through; (N, short) rows
    get the extra columns zero, or ``fill[column]``."""
    a = np.asarray(rows, np.float64)
    a = a.reshape(-1, a.shape[-1] if a.size else short)
    if a.shape[1] == full:
        return np.ascontiguousarray(a)
    out = np.zeros((a.shape[0], full))
    out[:, :short] = a[:, :short]
    for col, v in (fill or {}).items():
        out[:, col] = v
    return out


def _noise_or_default(ntex):
    global _DEFAULT_NOISE
    if ntex is not None:
        return np.ascontiguousarray(ntex, np.float64)
    if _DEFAULT_NOISE is None:
        _DEFAULT_NOISE = noise_texture(np.random.default_rng(0))
    return _DEFAULT_NOISE


def polar_box_of_points(pixels: np.ndarray, centre, margin_px: float = 0.5) -> tuple[float, float, float, float] | None:
    """Tight polar box (theta, dtheta, r_in, r_out) about ``centre`` of pixel points (NaN rows ignored).

    The angular extent is the complement of the largest empty angular gap; when the points surround the centre
    (largest gap < 0.2π, e.g. a person right under the camera) the box is the full disc: dtheta = 2π, r_in = 0.
    ``margin_px`` widens the box by that many pixels radially and tangentially (at r_in), so points between the
    surface samples are inside too.
    """
    p = np.asarray(pixels, float).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return None
    th, r = geometry.to_polar(p, centre)
    r_in = max(0.0, float(r.min()) - margin_px)
    r_out = float(r.max()) + margin_px
    ths = np.sort(th)
    gaps = np.diff(np.concatenate([ths, [ths[0] + geometry.TWO_PI]]))
    g = int(np.argmax(gaps))
    if gaps[g] < 0.2 * math.pi or r.min() < 1.0:
        return (float(geometry.wrap_angle(ths[0])), geometry.TWO_PI, 0.0, r_out)
    start = ths[(g + 1) % len(ths)]
    span = geometry.TWO_PI - float(gaps[g])
    pad = margin_px / max(float(r.min()), 1.0)
    span = min(geometry.TWO_PI, span + 2 * pad)
    theta = float(geometry.wrap_angle(start - pad + span / 2))
    if span >= geometry.TWO_PI:
        return (theta, geometry.TWO_PI, 0.0, r_out)
    return (theta, float(span), r_in, r_out)


def point_in_polar_box(pixels: np.ndarray, box, centre, tol: float = 1e-9) -> np.ndarray:
    """Bool (N,): pixels inside the annular sector ``box`` (wrap-aware)."""
    th, r = geometry.to_polar(pixels, centre)
    theta, dth, rin, rout = box
    ok_r = (r >= rin - tol) & (r <= rout + tol)
    if dth >= geometry.TWO_PI - 1e-12:
        return ok_r
    return ok_r & (np.abs(geometry.angle_diff(th, theta)) <= dth / 2 + tol)
