"""Numba kernels of the contour stage (thesis §7): the exact Euclidean distance transform of an edge map with the
nearest edge pixel of every pixel, and normalised oriented chamfer matching (Shotton, Blake & Cipolla 2008) of
contour fragments placed in a person's polar box.

Arrays and scalars in, arrays out; no omnitrack imports. Conventions:

- images are ``(H, W)``, row ``y`` then column ``x``; a pixel's linear index is ``y * W + x``;
- a polar box is ``(theta, dtheta, r_in, r_out)`` about the camera centre ``(cx, cy)``, ``theta`` the sector's
  middle, ``x = cx + r cos(theta)``, ``y = cy + r sin(theta)`` (``omnitrack.geometry``);
- a fragment point is ``(s, t, alpha)``: ``s`` the radial fraction of the box from ``r_in`` (``r_out`` when the
  box is flipped: a floor-mounted rig sees heads inwards), ``t`` the angular fraction from ``theta - dtheta/2``,
  ``alpha`` the point's gradient direction relative to the outward radial direction at it, modulo π (unsigned:
  a thermal polarity switch does not change it).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

BIG = 1 << 30  # the squared "distance" of a pixel whose column holds no edge pixel (> any real one; sides < 2^15)
_INF = 1 << 62


@nb.njit(cache=True, nogil=True)
def edt(edges):
    """Exact Euclidean distance transform of the nonzero pixels of ``edges (H, W)``: ``(dist (H, W) float32,
    nearest (H, W) int32)``, ``nearest`` the linear index of the nearest edge pixel (ties: any nearest one). With
    no edge pixel at all every distance is +inf and every ``nearest`` −1.

    Two separable passes (Felzenszwalb & Huttenlocher 2012): per column the nearest edge row (two row-major sweeps,
    exact in 1-D), then per row the lower envelope of the parabolas ``(x − p)² + g(p)`` over those squared column
    distances. The envelope's breakpoints are kept as integer fractions and compared by cross-multiplication, so
    the whole transform is integer arithmetic (exact; no division in the inner loop)."""
    h, w = edges.shape
    if h >= 32768 or w >= 32768:
        raise ValueError("edt: the edge map must be under 32768 pixels on each side")
    colrow = np.empty((h, w), np.int32)  # the nearest edge row in the pixel's column (-1: none)
    g = np.empty((h, w), np.int32)  # its squared distance (BIG: none); int32 halves the memory traffic
    last = np.full(w, -1, np.int32)
    for y in range(h):  # the last edge row above (or at) each pixel
        for x in range(w):
            if edges[y, x] != 0:
                last[x] = y
            colrow[y, x] = last[x]
    nxt = np.full(w, -1, np.int32)
    for y in range(h - 1, -1, -1):  # the next one below, if nearer
        for x in range(w):
            if edges[y, x] != 0:
                nxt[x] = y
            a = colrow[y, x]
            n = nxt[x]
            if n >= 0 and (a < 0 or n - y < y - a):
                colrow[y, x] = n
                a = n
            g[y, x] = BIG if a < 0 else (y - a) * (y - a)
    dist = np.empty((h, w), np.float32)
    nearest = np.empty((h, w), np.int32)
    v = np.empty(w, np.int64)  # the parabolas of the envelope
    zn = np.empty(w + 1, np.int64)  # breakpoint k is zn[k] / zd[k] (zd > 0); k = 0 is -inf
    zd = np.empty(w + 1, np.int64)
    for y in range(h):
        f = g[y]
        k = 0
        v[0] = 0
        zn[1] = _INF
        zd[1] = 1
        for q in range(1, w):
            fq = np.int64(f[q]) + q * q
            while True:
                p = v[k]
                num = fq - (np.int64(f[p]) + p * p)
                den = 2 * (q - p)
                # the intersection num / den lies right of breakpoint k: q's parabola joins after p's
                if k == 0 or num * zd[k] > zn[k] * den:
                    break
                k -= 1
            k += 1
            v[k] = q
            zn[k] = num
            zd[k] = den
            zn[k + 1] = _INF
            zd[k + 1] = 1
        k = 0
        for x in range(w):
            while zn[k + 1] != _INF and zn[k + 1] < x * zd[k + 1]:
                k += 1
            p = v[k]
            dd = (x - p) * (x - p) + np.int64(f[p])
            if dd >= BIG:
                dist[y, x] = np.inf
                nearest[y, x] = -1
            else:
                dist[y, x] = np.float32(math.sqrt(dd))
                nearest[y, x] = colrow[y, p] * w + p
    return dist, nearest


@nb.njit(cache=True, nogil=True)
def edge_orientation(gx, gy, edges):
    """Gradient direction modulo π (in [0, π)) at each edge pixel, ``(H, W)`` float32 (0 off the edges): read
    through ``nearest`` of :func:`edt`, the orientation channel of oriented chamfer matching in O(1)."""
    h, w = edges.shape
    out = np.zeros((h, w), np.float32)
    for y in range(h):
        for x in range(w):
            if edges[y, x] == 0:
                continue
            a = math.atan2(gy[y, x], gx[y, x])
            if a < 0:
                a += math.pi
            if a >= math.pi:
                a -= math.pi
            out[y, x] = a
    return out


@nb.njit(cache=True, nogil=True)
def fragment_scores(dist, nearest, eori, cx, cy, boxes, flips, pts, starts, ds, dt, tau_frac, lam, out_score,
                    out_ds, out_dt):
    """Normalised oriented chamfer matching of every fragment at every box, searched over box-relative offsets.

    ``dist``, ``nearest``: :func:`edt` of the edge map; ``eori``: :func:`edge_orientation`. ``boxes (N, 4)`` polar
    boxes, ``flips (N,)`` whether each box's radial axis runs from ``r_out`` inwards; fragment ``k``'s points are
    ``pts[starts[k]:starts[k + 1]]`` (``(s, t, alpha)`` rows, module docstring); offsets ``(ds[i], dt[j])`` are
    added to every point's ``(s, t)``. At an offset the fragment's cost is ``d_OCM = (1 − lam)·d_tau +
    lam·d_orient``: ``d_tau = mean(min(DT, tau)) / tau`` (``tau = tau_frac ·`` the box's radial length, at least
    1 px) and ``d_orient = mean(|Δ orientation|) / (π/2)`` against the nearest edge pixel's orientation
    (differences modulo π, folded to [0, π/2]). A point with no edge within ``tau`` (or outside the image) costs 1
    in both terms: a far edge's orientation says nothing about this fragment. Outputs ``(N, K)``: the score
    ``1 − min d_OCM`` over the offsets and the offset that gives it."""
    h, w = dist.shape
    n = boxes.shape[0]
    nk = starts.shape[0] - 1
    na = ds.shape[0]
    half_pi = 0.5 * math.pi
    cost = np.empty(na, np.float64)
    for i in range(n):
        th = boxes[i, 0]
        dth = boxes[i, 1]
        r0 = boxes[i, 2]
        r1 = boxes[i, 3]
        rl = r1 - r0
        tau = max(tau_frac * rl, 1.0)
        fl = flips[i]
        for k in range(nk):
            p0 = starts[k]
            p1 = starts[k + 1]
            m = p1 - p0
            best = np.inf
            bs = 0.0
            bt = 0.0
            for b in range(dt.shape[0]):
                for a in range(na):
                    cost[a] = 0.0
                for p in range(p0, p1):
                    phi = th + (pts[p, 1] + dt[b] - 0.5) * dth  # the angle is shared by every radial offset
                    c = math.cos(phi)
                    sn = math.sin(phi)
                    # the template's gradient direction in the image: alpha about the outward radial direction;
                    # a flipped box is the template mirrored along the radius, so alpha turns the other way
                    e = phi - pts[p, 2] if fl else phi + pts[p, 2]
                    for a in range(na):
                        s = pts[p, 0] + ds[a]
                        r = r1 - s * rl if fl else r0 + s * rl
                        x = int(math.floor(cx + r * c + 0.5))
                        y = int(math.floor(cy + r * sn + 0.5))
                        if r < 0.0 or x < 0 or y < 0 or x >= w or y >= h:
                            cost[a] += 1.0
                            continue
                        dv = dist[y, x]
                        if not dv < tau:
                            cost[a] += 1.0
                            continue
                        j = nearest[y, x]
                        dd = abs(eori[j // w, j % w] - e) % math.pi
                        if dd > half_pi:
                            dd = math.pi - dd
                        cost[a] += (1.0 - lam) * dv / tau + lam * dd / half_pi
                for a in range(na):
                    cm = cost[a] / m if m > 0 else 1.0
                    if cm < best:
                        best = cm
                        bs = ds[a]
                        bt = dt[b]
            out_score[i, k] = 1.0 - best
            out_ds[i, k] = bs
            out_dt[i, k] = bt
