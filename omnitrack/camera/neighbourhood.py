"""Parameterised neighbourhood mapping (thesis §5.2–5.3): where and how big a standing person is in the image.

The person is a vertical cylinder of diameter ``person_width`` from the floor to ``person_height``, at horizontal
distance D from the mirror axis; the camera's effective viewpoint is ``height_m`` (H_c) above the floor. In the
camera frame (base.py) a world point at height z above the floor, distance D, azimuth φ is

    ceiling mount (+z looks down):  (D cos φ, D sin φ, H_c − z)
    floor mount   (+z looks up):    (D cos φ, D sin φ, z − H_c)

and its pixel is ``cam.project`` of that point — the real model, distortion included, no small-angle shortcut.
For an axially symmetric model the image radius increases with the ray's angle from the axis, and that angle is
monotone in both D and z, so the radial extremes of the cylinder are its four "corner" generators (near/far side ×
feet/head): ``r_in``/``r_out`` are the smallest/largest of their radii. The angular width is that of the cylinder's
two tangent generators, seen from the axis at ``±asin(w / 2D)`` about φ (a flat plate of width w would give the
thesis's ``2·atan(w / 2D)``), measured as image polar angles of their projections.

Ceiling mount: feet at ``r_in``, head at ``r_out`` (head outward). Floor mount: head at ``r_in`` (inward).

Partly visible people (:func:`person_visible_box`, ``NeighbourhoodMap(min_visible=...)``): a person whose feet or head
lie beyond the annulus (a low upward-looking rig sees people's legs leave the field of view; a ceiling rig sees heads
cross the rim) is described by the part of its box inside the annulus — its radial extent clipped to
``[r_min, r_max]``, its angular width that of the imaged heights — provided at least ``min_visible`` of its height is
imaged inside the annulus.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ArtefactError
from ..geometry import angle_diff, wrap_angle
from .base import CameraModel

# Documented fall-backs matching the thesis's adult (§5.3); stage code passes the config's values.
PERSON_HEIGHT_M = 1.7
PERSON_WIDTH_M = 0.5
# D samples between the axis and the first tabulated distance just beyond w/2 (NeighbourhoodMap(near_axis=True))
NEAR_AXIS_SAMPLES = 48


def _camera_height(cam: CameraModel, height_m):
    h = height_m if height_m is not None else cam.height_m
    if h is None:
        raise ArtefactError("camera.yaml has no height_m (viewpoint height above the floor, metres); set height_m "
                            "in camera.yaml or pass height_m to the neighbourhood mapping")
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise ArtefactError(f"height_m = {h!r} must be a positive number of metres; fix height_m")
    return float(h)


def world_to_camera(D, azimuth, z, height_m: float, mount: str) -> np.ndarray:
    """Camera-frame points (N, 3) of world points at horizontal distance ``D`` (m) from the axis, ``azimuth``
    (rad) and height ``z`` (m) above the floor (broadcast together)."""
    D, azimuth, z = np.broadcast_arrays(np.asarray(D, float), np.asarray(azimuth, float), np.asarray(z, float))
    Z = (height_m - z) if mount == "ceiling" else (z - height_m)
    return np.stack([(D * np.cos(azimuth)).ravel(), (D * np.sin(azimuth)).ravel(), Z.ravel()], axis=1)


def person_polar_box(cam: CameraModel, D, *, person_height: float = PERSON_HEIGHT_M,
                     person_width: float = PERSON_WIDTH_M, height_m: float | None = None, mount: str | None = None,
                     azimuth: float = 0.0):
    """Polar extent of a standing person at horizontal distance(s) ``D`` (m) and world ``azimuth``:
    ``(theta, dtheta, r_in, r_out)`` arrays (theta = image polar angle of the person's axis). NaN where some part
    of the person is not imaged by the model, or where ``D <= person_width/2`` (the person stands on the axis)."""
    if not cam.is_parametric:
        raise ArtefactError(f"camera model {cam.model!r} has no ray model; person_polar_box needs a mei or "
                            f"scaramuzza camera (annulus cameras use their fitted size: NeighbourhoodMap)")
    Hc = _camera_height(cam, height_m)
    mount = mount or cam.mount
    D = np.atleast_1d(np.asarray(D, dtype=np.float64))
    hw = 0.5 * person_width
    n = D.size
    with np.errstate(invalid="ignore"):
        ok = D > hw
    Dn = np.where(ok, D, 2 * hw + 1.0)
    # radial corners: near/far generator × feet/head (4 per D)
    rho = np.stack([Dn - hw, Dn - hw, Dn + hw, Dn + hw], axis=1)
    zz = np.broadcast_to(np.array([0.0, person_height, 0.0, person_height]), rho.shape)
    pts = world_to_camera(rho, azimuth, zz, Hc, mount)
    th_c, r_c = cam.to_polar(cam.project(pts))
    r_c = r_c.reshape(n, 4)
    # tangent generators at ±asin(hw/D), at feet / mid / head
    half = np.arcsin(np.clip(hw / Dn, -1.0, 1.0))
    t = np.sqrt(np.maximum(Dn * Dn - hw * hw, 0.0))
    az = azimuth + np.stack([-half, -half, -half, half, half, half], axis=1)
    zt = np.broadcast_to(np.array([0.0, 0.5, 1.0, 0.0, 0.5, 1.0]) * person_height, az.shape)
    tp = world_to_camera(np.repeat(t[:, None], 6, axis=1), az, zt, Hc, mount)
    th_t, _ = cam.to_polar(cam.project(tp))
    th_t = th_t.reshape(n, 6)
    # axis of the person at mid height: the box's polar angle
    axis = world_to_camera(Dn, azimuth, 0.5 * person_height, Hc, mount)
    th_axis, _ = cam.to_polar(cam.project(axis))
    d = angle_diff(th_t, th_axis[:, None])
    lo, hi = d.min(axis=1), d.max(axis=1)
    theta = wrap_angle(th_axis + 0.5 * (lo + hi))
    dtheta = hi - lo
    r_in = r_c.min(axis=1)
    r_out = r_c.max(axis=1)
    good = ok & np.all(np.isfinite(r_c), axis=1) & np.all(np.isfinite(th_t), axis=1) & np.isfinite(th_axis)
    nan = np.nan
    return (np.where(good, theta, nan), np.where(good, dtheta, nan), np.where(good, r_in, nan),
            np.where(good, r_out, nan))


def _clipped_setup(cam: CameraModel, D, height_m, mount, what: str):
    """Shared set-up of the annulus-clipped box functions: ``(H_c, mount, r_min, r_max, D as a 1-D array)``."""
    if not cam.is_parametric:
        raise ArtefactError(f"camera model {cam.model!r} has no ray model; {what} needs a mei or scaramuzza camera")
    r_min, r_max = (float(v) for v in cam.annulus)
    return (_camera_height(cam, height_m), mount or cam.mount, r_min, r_max,
            np.atleast_1d(np.asarray(D, dtype=np.float64)))


def person_visible_box(cam: CameraModel, D, *, person_height: float = PERSON_HEIGHT_M,
                       person_width: float = PERSON_WIDTH_M, height_m: float | None = None, mount: str | None = None,
                       azimuth: float = 0.0, n_z: int = 33):
    """Annulus-clipped polar extent of a standing person at horizontal distance(s) ``D`` (m):
    ``(theta, dtheta, r_in, r_out, visible)``. ``visible`` is the fraction of the person's height (``n_z`` samples
    from feet to head) imaged inside the camera's annulus by the near or the far generator; ``r_in``/``r_out`` are
    the person's radial extremes clipped to the annulus (a point the model cannot image lies beyond the rim, the
    only place an axially symmetric model stops imaging); ``dtheta`` is the angular width of the tangent generators
    at the visible heights. NaN (visible 0) where no part is inside the annulus or ``D <= person_width / 2``."""
    Hc, mount, r_min, r_max, D = _clipped_setup(cam, D, height_m, mount, "person_visible_box")
    n = D.size
    hw = 0.5 * person_width
    with np.errstate(invalid="ignore"):
        ok = D > hw
    Dn = np.where(ok, D, 2 * hw + 1.0)
    z = np.linspace(0.0, person_height, int(n_z))
    # near and far generators at every sampled height: (n, 2, n_z)
    rho = np.stack([Dn - hw, Dn + hw], axis=1)[:, :, None] * np.ones(len(z))
    zz = np.broadcast_to(z, rho.shape)
    _, r = cam.to_polar(cam.project(world_to_camera(rho, azimuth, zz, Hc, mount)))
    r = r.reshape(n, 2, len(z))
    with np.errstate(invalid="ignore"):
        inside = np.isfinite(r) & (r >= r_min) & (r <= r_max)
    vis_z = inside.any(axis=1)  # (n, n_z)
    visible = vis_z.mean(axis=1)
    r_inf = np.where(np.isfinite(r), r, np.inf)  # not imaged = beyond the rim
    r_in = np.clip(r_inf.min(axis=(1, 2)), r_min, r_max)
    r_out = np.clip(r_inf.max(axis=(1, 2)), r_min, r_max)
    # angular width: tangent generators at the visible heights
    half = np.arcsin(np.clip(hw / Dn, -1.0, 1.0))
    t = np.sqrt(np.maximum(Dn * Dn - hw * hw, 0.0))
    az = azimuth + np.stack([-half, half], axis=1)[:, :, None] * np.ones(len(z))
    tp = world_to_camera(np.broadcast_to(t[:, None, None], az.shape), az, np.broadcast_to(z, az.shape), Hc, mount)
    pt = cam.project(tp)
    th_t, r_t = cam.to_polar(pt)
    th_t, r_t = th_t.reshape(n, 2, len(z)), r_t.reshape(n, 2, len(z))
    ax_pts = world_to_camera(np.broadcast_to(Dn[:, None], (n, len(z))), azimuth, np.broadcast_to(z, (n, len(z))),
                             Hc, mount)
    th_ax, _ = cam.to_polar(cam.project(ax_pts))
    th_ax = th_ax.reshape(n, len(z))
    with np.errstate(invalid="ignore"):
        t_ok = np.isfinite(r_t) & (r_t >= r_min) & (r_t <= r_max) & vis_z[:, None, :]
    # the axis direction at the first visible height (all heights share it for an axially symmetric model)
    k = np.argmax(vis_z & np.isfinite(th_ax), axis=1)
    th0 = th_ax[np.arange(n), k]
    d = angle_diff(th_t, th0[:, None, None])
    d = np.where(t_ok, d, np.nan)
    good = ok & (visible > 0) & t_ok.any(axis=(1, 2)) & np.isfinite(th0)
    dd = np.where(good[:, None, None], d, 0.0)  # a good row has a finite entry: no all-NaN reductions
    lo = np.nanmin(dd, axis=(1, 2))
    hi = np.nanmax(dd, axis=(1, 2))
    theta = wrap_angle(th0 + 0.5 * (lo + hi))
    dtheta = hi - lo
    good &= dtheta > 0
    nan = np.nan
    return (np.where(good, theta, nan), np.where(good, dtheta, nan), np.where(good, r_in, nan),
            np.where(good, r_out, nan), np.where(good, visible, 0.0))


def person_surface_box(cam: CameraModel, D, *, person_height: float = PERSON_HEIGHT_M,
                       person_width: float = PERSON_WIDTH_M, height_m: float | None = None, mount: str | None = None,
                       azimuth: float = 0.0, n_z: int = 33, n_phi: int = 180):
    """Annulus-clipped polar extent of a standing person from points sampled on its cylinder (``n_phi`` around ×
    ``n_z`` heights, and on the head's top disc): ``(theta, dtheta, r_in, r_out, visible)`` as
    :func:`person_visible_box`, but defined at every ``D >= 0``, the person on the mirror axis included.

    :func:`person_visible_box` measures the angular width at the cylinder's tangent generators; a person close to
    the axis has them at ``sqrt(D² − w²/4)`` from it, inside the blind disc of a catadioptric rig (or, for
    ``D <= w/2``, none at all), so it has no box there although its head and far shoulder are imaged around the
    blind disc — people walking under a ceiling camera. Here the box is that of the imaged points: radially from the
    annulus's inner edge to the farthest imaged point, angularly the spread of the imaged points about the person's
    azimuth (up to the whole circle for a person right under the camera). Where the tangent generators are imaged the
    two agree to the sampling (``n_phi``, 2° steps by default). ``visible``: share of the sampled heights with an
    imaged point."""
    Hc, mount, r_min, r_max, D = _clipped_setup(cam, D, height_m, mount, "person_surface_box")
    hw = 0.5 * person_width
    z = np.linspace(0.0, person_height, int(n_z))
    phi = np.linspace(0.0, 2 * np.pi, int(n_phi), endpoint=False)
    # side points (n, n_phi, n_z), then the head's top disc at half the radius and at its centre (n, n_phi, 2)
    f = np.concatenate([np.ones(len(z)), [0.5, 0.0]])
    x = D[:, None, None] + hw * f[None, None, :] * np.cos(phi)[None, :, None]
    y = np.broadcast_to(hw * f[None, None, :] * np.sin(phi)[None, :, None], x.shape)
    rho, az = np.hypot(x, y), azimuth + np.arctan2(y, x)
    zz = np.broadcast_to(np.concatenate([z, [person_height, person_height]]), rho.shape)
    th, r = cam.to_polar(cam.project(world_to_camera(rho, az, zz, Hc, mount)))
    th, r = th.reshape(rho.shape), r.reshape(rho.shape)
    with np.errstate(invalid="ignore"):
        inside = np.isfinite(r) & np.isfinite(th) & (r >= r_min) & (r <= r_max)
    visible = inside[:, :, :len(z)].any(axis=1).mean(axis=1)
    # the person's azimuth in the image: its axis at mid height (any height: axially symmetric model)
    th0, _ = cam.to_polar(cam.project(world_to_camera(np.maximum(D, 1e-6), azimuth, 0.5 * person_height, Hc, mount)))
    good = inside.any(axis=(1, 2)) & np.isfinite(th0)
    d = np.where(inside, angle_diff(th, np.where(np.isfinite(th0), th0, 0.0)[:, None, None]), np.nan)
    d = np.where(good[:, None, None], d, 0.0)  # a good row has a finite entry: no all-NaN reductions
    rr = np.where(inside, r, np.nan)
    rr = np.where(good[:, None, None], rr, r_min)
    lo, hi = np.nanmin(d, axis=(1, 2)), np.nanmax(d, axis=(1, 2))
    # the imaged arc may wrap past ±π (a person on the axis): take the widest gap between imaged angles instead
    dtheta = hi - lo
    centre = th0 + 0.5 * (lo + hi)
    wide = good & (dtheta > np.pi)
    for i in np.nonzero(wide)[0]:
        a = np.sort(np.mod(d[i][inside[i]], 2 * np.pi))
        gaps = np.diff(np.append(a, a[0] + 2 * np.pi))
        k = int(np.argmax(gaps))
        dtheta[i] = 2 * np.pi - gaps[k]
        centre[i] = th0[i] + a[(k + 1) % len(a)] + 0.5 * dtheta[i]
    # a part inside the blind disc puts the box's end at the annulus's edge, a part beyond the rim (or not imaged:
    # the only place an axially symmetric model stops imaging) at the rim, as person_visible_box clips them
    with np.errstate(invalid="ignore"):
        below = np.any(np.isfinite(r) & (r < r_min), axis=(1, 2))
        beyond = np.any(~np.isfinite(r) | (r > r_max), axis=(1, 2))
    r_in = np.where(below, r_min, np.clip(np.nanmin(rr, axis=(1, 2)), r_min, r_max))
    r_out = np.where(beyond, r_max, np.clip(np.nanmax(rr, axis=(1, 2)), r_min, r_max))
    good &= dtheta > 0
    nan = np.nan
    return (np.where(good, wrap_angle(centre), nan), np.where(good, dtheta, nan), np.where(good, r_in, nan),
            np.where(good, r_out, nan), np.where(good, visible, 0.0))


def stretch(cam: CameraModel, r, theta=None):
    """``(J_rad, J_tan)`` in px/rad at image radius ``r``: radial pixels per radian of ray angle from the axis
    (dr/dα) and pixels per radian of azimuth. Without ``theta`` the model's axially symmetric profile is used
    (J_tan = r); with ``theta`` (image polar angle) both are finite differences of the full model there."""
    r = np.asarray(r, dtype=np.float64)
    if theta is None:
        a = cam.ray_angle(r)
        h = 1e-6
        lo = np.maximum(a - h, 0.0)
        hi = a + h
        J_rad = (cam.radius_of_angle(hi) - cam.radius_of_angle(lo)) / (hi - lo)
        return J_rad, np.where(np.isfinite(a), r, np.nan)
    theta = np.broadcast_to(np.asarray(theta, dtype=np.float64), r.shape).ravel()
    rr = r.ravel()
    rays = cam.unproject(cam.from_polar(theta, rr))
    alpha = np.arctan2(np.hypot(rays[:, 0], rays[:, 1]), rays[:, 2])
    phi = np.arctan2(rays[:, 1], rays[:, 0])
    h = 1e-6

    def ray(a, p):
        return np.stack([np.sin(a) * np.cos(p), np.sin(a) * np.sin(p), np.cos(a)], axis=1)

    a_lo = np.maximum(alpha - h, 0.0)
    a_hi = alpha + h
    J_rad = np.linalg.norm(cam.project(ray(a_hi, phi)) - cam.project(ray(a_lo, phi)), axis=1) / (a_hi - a_lo)
    J_tan = np.linalg.norm(cam.project(ray(alpha, phi + h)) - cam.project(ray(alpha, phi - h)), axis=1) / (2 * h)
    return J_rad.reshape(r.shape), J_tan.reshape(r.shape)


class NeighbourhoodMap:
    """Person box as a function of its mid radius ``r0 = (r_in + r_out)/2``, vectorised, for the detector's scan
    and the tracker's window size.

    Parametric cameras: :func:`person_polar_box` tabulated over D (log-spaced from just beyond ``w/2`` to
    ``d_max``) and averaged over ``n_azimuths`` world azimuths (identical for symmetric models), then interpolated
    in r0. Only the longest run of D over which r0 is strictly monotone is kept (always all of it for a ceiling
    mount; for a floor mount people converge on the horizon circle as D grows and the near end is kept).
    Annulus cameras: their fitted ``size_fit`` polynomials.

    ``min_visible`` (parametric cameras): tabulate the annulus-clipped box of people with at least that fraction of
    their height imaged inside the annulus (:func:`person_visible_box`) instead of the whole person's box; every
    tabulated box then lies inside the annulus. None: the whole person, as before. ``near_axis`` (with
    ``min_visible``): the table also runs from the axis out to w/2 and fills the distances where the tangent
    generators are not imaged (people under a ceiling catadioptric camera) with :func:`person_surface_box`.
    """

    def __init__(self, cam: CameraModel, person_height: float = PERSON_HEIGHT_M,
                 person_width: float = PERSON_WIDTH_M, height_m: float | None = None, mount: str | None = None,
                 n: int = 512, n_azimuths: int = 8, d_max: float | None = None, min_visible: float | None = None,
                 near_axis: bool = False):
        self.cam = cam
        self.near_axis = bool(near_axis) and min_visible is not None
        self.min_visible = None if min_visible is None else float(min_visible)
        if self.min_visible is not None and not 0.0 < self.min_visible <= 1.0:
            raise ArtefactError(f"min_visible = {min_visible!r} must be in (0, 1] (share of a person's height "
                                f"inside the annulus); give e.g. 0.5")
        self.person_height = float(person_height)
        self.person_width = float(person_width)
        self.mount = mount or cam.mount
        if not cam.is_parametric:
            if getattr(cam, "size_fit", None) is None:
                raise ArtefactError("annulus camera has no size_fit; fit the person size from annotations "
                                    "(AnnulusCamera.fit_person_size) or calibrate a parametric camera")
            self.height_m = cam.height_m
            self.table = None
            return
        self.height_m = _camera_height(cam, height_m)
        hw = 0.5 * self.person_width
        d_max = float(d_max) if d_max is not None else 100.0 * self.height_m
        D = np.geomspace(hw * 1.02 + 1e-3, d_max, int(n))
        if self.near_axis:  # people under the camera, down to the axis (person_surface_box)
            D = np.concatenate([np.linspace(0.0, D[0], NEAR_AXIS_SAMPLES, endpoint=False), D])
        boxes = []
        for az in np.linspace(0.0, 2 * np.pi, int(n_azimuths), endpoint=False):
            if self.min_visible is None:
                _, dth, rin, rout = person_polar_box(cam, D, person_height=self.person_height,
                                                     person_width=self.person_width, height_m=self.height_m,
                                                     mount=self.mount, azimuth=az)
            else:
                _, dth, rin, rout, vis = person_visible_box(cam, D, person_height=self.person_height,
                                                            person_width=self.person_width, height_m=self.height_m,
                                                            mount=self.mount, azimuth=az)
                fill = ~np.isfinite(dth)
                if self.near_axis and fill.any():  # tangent generators not imaged: the imaged points' box
                    _, dth_s, rin_s, rout_s, vis_s = person_surface_box(
                        cam, D[fill], person_height=self.person_height, person_width=self.person_width,
                        height_m=self.height_m, mount=self.mount, azimuth=az)
                    dth, rin, rout, vis = (a_.copy() for a_ in (dth, rin, rout, vis))
                    dth[fill], rin[fill], rout[fill], vis[fill] = dth_s, rin_s, rout_s, vis_s
                bad = vis < self.min_visible - 1e-9
                rin, rout, dth = (np.where(bad, np.nan, v) for v in (rin, rout, dth))
            boxes.append(np.stack([rin, rout, dth], axis=1))
        b = np.mean(np.stack(boxes), axis=0)  # NaN anywhere → NaN
        r0 = 0.5 * (b[:, 0] + b[:, 1])
        lo, hi = _widest_monotone_run(r0)
        if hi - lo < 2:
            raise ArtefactError(f"no standing person ({self.person_height} m) is imaged by this camera at height "
                                f"{self.height_m} m ({self.mount} mount); check mount and height_m")
        sl = slice(lo, hi)
        order = np.argsort(r0[sl])
        self.table = {"D": D[sl][order], "r0": r0[sl][order], "r_in": b[sl, 0][order], "r_out": b[sl, 1][order],
                      "dtheta": b[sl, 2][order]}

    def box_at_radius(self, r0):
        """``(r_in, r_out, dtheta)`` of a standing person whose box's mid radius is ``r0``; NaN outside
        :meth:`radius_range` (``full=False``)."""
        r0 = np.asarray(r0, dtype=np.float64)
        if self.table is None:
            return self.cam.person_size(r0)
        t = self.table
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(r0) | (r0 < t["r0"][0]) | (r0 > t["r0"][-1])
        out = []
        for k in ("r_in", "r_out", "dtheta"):
            v = np.interp(np.where(bad, t["r0"][0], r0), t["r0"], t[k])
            out.append(np.where(bad, np.nan, v))
        return tuple(out)

    def distance_at_radius(self, r0):
        """Horizontal distance D (m) of the person whose box has mid radius ``r0`` (parametric cameras)."""
        if self.table is None:
            raise ArtefactError("an annulus camera has no metric model; distance_at_radius needs mei or scaramuzza")
        r0 = np.asarray(r0, dtype=np.float64)
        t = self.table
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(r0) | (r0 < t["r0"][0]) | (r0 > t["r0"][-1])
        return np.where(bad, np.nan, np.interp(np.where(bad, t["r0"][0], r0), t["r0"], t["D"]))

    def radius_range(self, full: bool = True) -> tuple[float, float]:
        """``(lo, hi)`` of r0 to scan. ``full``: the whole box lies inside the camera's annulus; otherwise every
        r0 with a defined box."""
        r_min, r_max = self.cam.annulus
        if self.table is None:
            lo, hi = (float(v) for v in self.cam.size_fit["r0_range"])
            grid = np.linspace(lo, hi, 2048)
        else:
            grid = self.table["r0"]
            lo, hi = float(grid[0]), float(grid[-1])
        if not full:
            return (max(lo, r_min), min(hi, r_max)) if self.table is None else (lo, hi)
        rin, rout, _ = self.box_at_radius(grid)
        inside = (rin >= r_min) & (rout <= r_max)
        if not np.any(inside):
            return (math.nan, math.nan)
        idx = np.nonzero(inside)[0]
        return float(grid[idx[0]]), float(grid[idx[-1]])


def _widest_monotone_run(r0: np.ndarray) -> tuple[int, int]:
    """[lo, hi) of the run of finite, strictly monotone (either way) samples that spans the widest range of radii
    (ties: the longer run). A low upward-looking rig has two: near people, clipped at the rim, whose box centre moves
    outward with distance over a wide band, and far people, whole and small, whose centre falls back toward the
    horizon's radius in a narrow one. The distances are sampled geometrically, so counting samples picked the far
    branch (a 15-pixel band of 25-pixel people on a 0.94 m floor rig whose people are 170–290 px long)."""
    best, best_key = (0, 0), (-1.0, 0)
    n = len(r0)
    i = 0
    while i < n:
        if not np.isfinite(r0[i]):
            i += 1
            continue
        j = i + 1
        sign = 0
        while j < n and np.isfinite(r0[j]):
            s = np.sign(r0[j] - r0[j - 1])
            if s == 0 or (sign != 0 and s != sign):
                break
            sign = s
            j += 1
        key = (float(abs(r0[j - 1] - r0[i])), j - i)
        if key > best_key:
            best, best_key = (i, j), key
        i = max(j - 1, i + 1)  # a turning point starts the next run
    return best
