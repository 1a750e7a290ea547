"""Polar boxes and their conversions (DESIGN §4). Pure numpy, no cv2.

Conventions, used everywhere in omnitrack:
- pixels: x = column, y = row, origin at the centre of the top-left pixel;
- polar angle about the camera centre c: ``theta = atan2(y - cy, x - cx)`` wrapped to [0, 2π). This is
  counter-clockwise in the camera's own (x right, y down) frame — it *looks* clockwise on a screen. It equals the
  world azimuth in the camera frame for the Mei / Scaramuzza models (see thesis §3.1);
- a **polar box** is ``(theta, dtheta, r_in, r_out)``: the annular sector of angular width ``dtheta`` centred on
  ``theta`` between radii ``r_in < r_out`` (feet/head radii, whichever is nearer the centre is ``r_in``);
- a **rotated box** is ``[cx, cy, w, h, angle_deg]`` in the CEPDOF/RAPiD convention: centre, width, height (h along
  the person), angle in degrees clockwise on screen from upright, normalised to [-90, 90).
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(a):
    """Wrap angles to [0, 2π)."""
    out = np.mod(a, TWO_PI)
    # np.mod can return exactly 2π for tiny negative inputs
    return np.where(out >= TWO_PI, out - TWO_PI, out) if isinstance(out, np.ndarray) else (0.0 if out >= TWO_PI else out)


def angle_diff(a, b):
    """Signed smallest difference a − b in (−π, π]."""
    d = np.mod(np.asarray(a, dtype=float) - np.asarray(b, dtype=float) + math.pi, TWO_PI) - math.pi
    return np.where(d == -math.pi, math.pi, d) if np.ndim(d) else (math.pi if d == -math.pi else float(d))


def to_polar(xy, centre) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) → (theta in [0, 2π), r) about ``centre``."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    dx = xy[:, 0] - centre[0]
    dy = xy[:, 1] - centre[1]
    return wrap_angle(np.arctan2(dy, dx)), np.hypot(dx, dy)


def from_polar(theta, r, centre) -> np.ndarray:
    """(theta, r) → pixels (N, 2)."""
    theta = np.asarray(theta, dtype=float).ravel()
    r = np.asarray(r, dtype=float).ravel()
    return np.stack([centre[0] + r * np.cos(theta), centre[1] + r * np.sin(theta)], axis=1)


def polar_box_centre(box, centre) -> np.ndarray:
    """Pixel position of a polar box's centre (mid radius on the mid angle). ``box`` (..., 4)."""
    b = np.asarray(box, dtype=float).reshape(-1, 4)
    rm = 0.5 * (b[:, 2] + b[:, 3])
    return from_polar(b[:, 0], rm, centre)


def polar_to_rotated(box, centre) -> np.ndarray:
    """Polar boxes (N, 4) → the tightest radially aligned rotated boxes (N, 5) ``[cx, cy, w, h, angle_deg]``.

    The rectangle spans radially from ``r_in·cos(dtheta/2)`` to ``r_out`` and tangentially ±``r_out·sin(dtheta/2)``
    (for ``dtheta < π``), so it contains the whole sector.
    """
    b = np.asarray(box, dtype=float).reshape(-1, 4)
    th, dth, rin, rout = b.T
    half = np.minimum(dth, math.pi - 1e-9) / 2
    a = rin * np.cos(half)
    h = rout - a
    w = 2 * rout * np.sin(half)
    rc = 0.5 * (a + rout)
    cx = centre[0] + rc * np.cos(th)
    cy = centre[1] + rc * np.sin(th)
    ang = np.degrees(th) - 90.0
    ang = np.mod(ang + 90.0, 180.0) - 90.0
    return np.stack([cx, cy, w, h, ang], axis=1)


def rotated_to_polar(rbox, centre) -> np.ndarray:
    """Rotated boxes (N, 5) → polar boxes (N, 4): the smallest sector about ``centre`` containing each box's corners.

    Boxes that contain the centre get ``r_in = 0`` and ``dtheta = 2π``.
    """
    rb = np.asarray(rbox, dtype=float).reshape(-1, 5)
    out = np.empty((len(rb), 4))
    for i, corners in enumerate(rotated_corners(rb)):
        # sample the edges so the nearest point to the centre is found, not just the corners
        t = np.linspace(0.0, 1.0, 33)[:-1]
        pts = np.concatenate([corners[k] + t[:, None] * (corners[(k + 1) % 4] - corners[k]) for k in range(4)])
        th, r = to_polar(pts, centre)
        if _point_in_quad(np.asarray(centre, float), corners):
            c_th = to_polar(rb[i:i + 1, :2], centre)[0][0]
            out[i] = (c_th, TWO_PI, 0.0, r.max())
            continue
        ref = to_polar(rb[i:i + 1, :2], centre)[0][0]
        d = angle_diff(th, ref)
        lo, hi = d.min(), d.max()
        out[i] = (wrap_angle(ref + 0.5 * (lo + hi)), hi - lo, r.min(), r.max())
    return out


def rotated_corners(rbox) -> np.ndarray:
    """Rotated boxes (N, 5) → corners (N, 4, 2) in order around the box."""
    rb = np.asarray(rbox, dtype=float).reshape(-1, 5)
    cx, cy, w, h, ang = rb.T
    a = np.radians(ang)
    # clockwise on screen by `a` in y-down coordinates: the usual rotation matrix
    ca, sa = np.cos(a), np.sin(a)
    local = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    lx = local[None, :, 0] * w[:, None]
    ly = local[None, :, 1] * h[:, None]
    x = cx[:, None] + lx * ca[:, None] - ly * sa[:, None]
    y = cy[:, None] + lx * sa[:, None] + ly * ca[:, None]
    return np.stack([x, y], axis=2)


def _point_in_quad(p, quad) -> bool:
    s = []
    for k in range(4):
        a, b = quad[k], quad[(k + 1) % 4]
        s.append((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]))
    s = np.asarray(s)
    return bool(np.all(s >= 0) or np.all(s <= 0))


def polar_to_aabb(box, centre) -> np.ndarray:
    """Polar boxes (N, 4) → axis-aligned boxes (N, 4) ``[left, top, width, height]`` bounding each sector."""
    b = np.asarray(box, dtype=float).reshape(-1, 4)
    out = np.empty((len(b), 4))
    for i, (th, dth, rin, rout) in enumerate(b):
        angs = [th - dth / 2, th + dth / 2]
        # axis crossings inside the sector
        for k in range(4):
            a = k * math.pi / 2
            if abs(angle_diff(a, th)) <= dth / 2:
                angs.append(a)
        angs = np.asarray(angs)
        pts = np.concatenate([from_polar(angs, np.full(len(angs), rin), centre),
                              from_polar(angs, np.full(len(angs), rout), centre)])
        x0, y0 = pts.min(axis=0)
        x1, y1 = pts.max(axis=0)
        out[i] = (x0, y0, x1 - x0, y1 - y0)
    return out
