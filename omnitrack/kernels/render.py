"""Ray-casting kernels of the synthetic renderer (``omnitrack.synth``).

One ray per pixel comes from a precomputed table (world-frame unit directions, from ``CameraModel.unproject``); the
kernel finds the nearest surface among the room (an axis-aligned box seen from inside) and a list of primitives,
shades it, and writes colour, depth, an object-index buffer and a person-index buffer. Culling is per tile: each
``tile × tile`` block of pixels has a bounding cone of its rays (precomputed once per camera), and only primitives
whose bounding sphere's cone overlaps the tile's cone are tested on that tile's pixels.

Primitive table ``prims`` (N, NCOL) float64, one row per primitive (columns ``C_*`` below):
  type (PRIM_*), object index, person index (−1 if not a person), p0 (centre or capsule/cylinder end a),
  p1 (capsule/cylinder end b, or box half-extents), radius, a 3×3 matrix (ellipsoid: world → unit sphere;
  box: rows = local axes), colour 1, colour 2, texture type (TEX_*), texture params, bounding sphere.
Room ``room`` (6,) = xmin, xmax, ymin, ymax, zmin(floor), zmax(ceiling); ``room_mat`` (3, 9): floor, walls, ceiling
material rows = colour1 (3), colour2 (3), tex type, p1, p2.
Shading: ``value = albedo · (ambient + k_view·|n·d| + sun·max(0, n·ŝ) + Σ_lights I·spot·max(0, n·l̂)/(1 + (dist/falloff)²))``
times floor light/shadow blobs (on the floor and on floor-level prims that are not people); ``spot`` =
max(0, 1 − e·(1 + l̂·a)/2)² (≈ (−l̂·a)^e near the axis) for a light with axis a and exponent e > 0 (a spotlight),
else 1. Thermal rendering uses no lights
(emission with a mild view-angle term). Lights (L, 8) = x, y, z, I, ax, ay, az, e ((L, 4) rows are omni lights);
shade (8,) = ambient, k_view, falloff, blob strength, sun direction ŝ (3, towards the sun), sun intensity; blobs
(B, 6) = x, y, radius, dx, dy, s: a soft capsule from (x, y) to (x + dx, y + dy) that darkens by s·blob strength
(s > 0, shadows) or brightens by −s (s < 0, flat-topped sunlight patches). Shadows only change ``img``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

PRIM_ELLIPSOID = 0
PRIM_CAPSULE = 1
PRIM_BOX = 2
PRIM_CYLINDER = 3

TEX_FLAT = 0
TEX_STRIPES = 1  # horizontal stripes along world z: period p1, duty p2 (c2 inside the duty fraction)
TEX_TILES = 2  # floor tiles in world x, y: tile size p1, grout width p2 (grout = c2)
TEX_SPLIT = 3  # c1 below world z = p1, c2 above (hair on a head, shoes/trousers)
TEX_NOISE = 4  # value noise at scale p1 with amplitude p2, mixing c1 → c2
TEX_BOARD = 5  # checkerboard in the box's local x/y: square p1, squares nx = C_X0, ny = C_X1; margin = c2
TEX_PLAID = 6  # checks in world z and the horizontal coordinate along the part: period p1, c1/c2 mixed by p2
# plane textures below are laid on the plane the surface normal picks (floor/ceiling: x, y; walls: horizontal, z)
TEX_PLANKS = 7  # wood planks: width p1, length 6·p1 (staggered rows), dark seams (c2), per-plank tone and grain
TEX_TEXT = 8  # text-like print: c1 paper, c2 ink; line height p1, ink density p2 (posters, screens, papers)
TEX_CHECKS = 9  # checkerboard of cell p1, c2 mixed in by p2 (patterned mats, two-tone tiles, chequered floors)
TEX_CARPET = 10  # carpet speckle: cells of p1 with random tone + coarse noise, amplitude p2
TEX_PRINT = 11  # 3-D cell print (patterned clothing): cells of p1, c2 where the cell hash exceeds p2

C_TYPE, C_OBJ, C_PID = 0, 1, 2
C_P0 = 3
C_P1 = 6
C_RAD = 9
C_M = 10
C_COL1 = 19
C_COL2 = 22
C_TEX, C_TP1, C_TP2 = 25, 26, 27
C_BC, C_BR = 28, 31
C_X0, C_X1 = 32, 33
NCOL = 36

ROOM_FLOOR, ROOM_WALL, ROOM_CEIL = 0, 1, 2


@nb.njit(cache=True, fastmath=False)
def _hash3(ix, iy, iz):
    h = (ix * 73856093) ^ (iy * 19349663) ^ (iz * 83492791)
    h = (h ^ (h >> 13)) * 1274126177
    h = h ^ (h >> 16)
    return (h & 0xFFFF) / 65535.0


@nb.njit(cache=True)
def _noise_tex(ntex, u, v):
    """Bilinear lookup in a tileable (S, S) noise texture (S a power of two) at texel coordinates (u, v)."""
    m = ntex.shape[0] - 1
    fu = math.floor(u)
    fv = math.floor(v)
    tu = u - fu
    tv = v - fv
    iu = np.int64(fu) & m
    iv = np.int64(fv) & m
    ju = (iu + 1) & m
    jv = (iv + 1) & m
    a = ntex[iv, iu] + (ntex[iv, ju] - ntex[iv, iu]) * tu
    b = ntex[jv, iu] + (ntex[jv, ju] - ntex[jv, iu]) * tu
    return a + (b - a) * tv


@nb.njit(cache=True)
def _plane_uv(nrm, x, y, z):
    """Texture plane coordinates picked by the surface normal: floor/ceiling (x, y), walls (horizontal, z)."""
    ax = math.fabs(nrm[0])
    ay = math.fabs(nrm[1])
    az = math.fabs(nrm[2])
    if az >= ax and az >= ay:
        return x, y
    if ax >= ay:
        return y, z
    return x, z


@nb.njit(cache=True)
def _texture(tex, p1, p2, c1r, c1g, c1b, c2r, c2g, c2b, x, y, z, lx, ly, nx, ny, nrm, ntex, out):
    """Albedo at a hit point into out[0:3]. (x, y, z) world point; (lx, ly) local board coordinates; ``nrm`` the
    surface normal (picks the plane the noise texture is laid on)."""
    w = 0.0
    if tex == TEX_STRIPES:
        f = z / p1 - math.floor(z / p1)
        w = 1.0 if f < p2 else 0.0
    elif tex == TEX_TILES:
        fx = x / p1 - math.floor(x / p1)
        fy = y / p1 - math.floor(y / p1)
        g = p2 / p1
        if fx < g or fy < g:
            w = 1.0
        else:
            ix = np.int64(math.floor(x / p1))
            iy = np.int64(math.floor(y / p1))
            w = 0.18 * _hash3(ix, iy, 7)  # tile-to-tile variation
    elif tex == TEX_SPLIT:
        w = 1.0 if z > p1 else 0.0
    elif tex == TEX_NOISE:
        ax = math.fabs(nrm[0])
        ay = math.fabs(nrm[1])
        az = math.fabs(nrm[2])
        if az >= ax and az >= ay:
            u = x
            v = y
        elif ax >= ay:
            u = y
            v = z
        else:
            u = x
            v = z
        sc = 16.0 / p1
        n = 0.65 * _noise_tex(ntex, u * sc, v * sc) + 0.35 * _noise_tex(ntex, u * sc * 3.7 + 17.0, v * sc * 3.7)
        w = p2 * n
    elif tex == TEX_BOARD:
        s = p1
        hx = 0.5 * nx * s
        hy = 0.5 * ny * s
        if lx < -hx or lx >= hx or ly < -hy or ly >= hy:
            w = 1.0  # margin colour
        else:
            ix = np.int64(math.floor((lx + hx) / s))
            iy = np.int64(math.floor((ly + hy) / s))
            w = 0.0 if (ix + iy) % 2 == 0 else 1.0
            # squares alternate c1 (dark) / c2 (light)
    elif tex == TEX_PLAID:
        a = z / p1 - math.floor(z / p1)
        b = (x + y) / p1 - math.floor((x + y) / p1)
        w = p2 * ((1.0 if a < 0.35 else 0.0) + (1.0 if b < 0.35 else 0.0)) * 0.5
    elif tex == TEX_PLANKS:
        u, v = _plane_uv(nrm, x, y, z)
        row = math.floor(v / p1)
        fv = v / p1 - row
        irow = np.int64(row)
        ln = 6.0 * p1
        uu = u / ln + 0.37 * _hash3(irow, 3, 11)
        col = math.floor(uu)
        fu = uu - col
        if fv < 0.04 or fu < 0.006:
            w = 1.0
        else:
            k = _hash3(irow, np.int64(col), 5)
            grain = _noise_tex(ntex, u * 40.0 / p1, v * 2.0 / p1 + 31.0 * k)
            w = 0.45 * k + 0.3 * grain
    elif tex == TEX_TEXT:
        u, v = _plane_uv(nrm, x, y, z)
        lh = p1
        line = math.floor(v / lh)
        fv = v / lh - line
        il = np.int64(line)
        if fv > 0.2 and fv < 0.85 and _hash3(il, 1, 3) < 0.85:
            cw = 0.55 * lh
            ci = math.floor(u / cw)
            ic = np.int64(ci)
            wi = np.int64(math.floor(u / (cw * 6.0) + _hash3(il, 2, 9)))
            if _hash3(il, wi, 13) < p2 + 0.25 and _hash3(il, ic, 17) > 0.15:  # words and spaces
                fu = u / cw - ci
                sx = np.int64(fu * 3.0)
                sy = np.int64((fv - 0.2) / 0.65 * 4.0)
                if _hash3(ic * 4 + sy, il * 3 + sx, 19) < 0.5:  # glyph strokes
                    w = 1.0
    elif tex == TEX_CHECKS:
        u, v = _plane_uv(nrm, x, y, z)
        iu = np.int64(math.floor(u / p1))
        iv = np.int64(math.floor(v / p1))
        w = p2 if (iu + iv) % 2 == 0 else 0.0
    elif tex == TEX_CARPET:
        u, v = _plane_uv(nrm, x, y, z)
        iu = np.int64(math.floor(u / p1))
        iv = np.int64(math.floor(v / p1))
        w = p2 * (0.55 * _hash3(iu, iv, 23) + 0.45 * _noise_tex(ntex, u * 0.8 / p1, v * 0.8 / p1))
    elif tex == TEX_PRINT:
        ix = np.int64(math.floor(x / p1))
        iy = np.int64(math.floor(y / p1))
        iz = np.int64(math.floor(z / p1))
        w = 1.0 if _hash3(ix, iy, iz) > p2 else 0.0
    out[0] = c1r + (c2r - c1r) * w
    out[1] = c1g + (c2g - c1g) * w
    out[2] = c1b + (c2b - c1b) * w


@nb.njit(cache=True)
def _hit_ellipsoid(pr, ox, oy, oz, dx, dy, dz, nrm):
    cx = ox - pr[C_P0]
    cy = oy - pr[C_P0 + 1]
    cz = oz - pr[C_P0 + 2]
    m = C_M
    lox = pr[m] * cx + pr[m + 1] * cy + pr[m + 2] * cz
    loy = pr[m + 3] * cx + pr[m + 4] * cy + pr[m + 5] * cz
    loz = pr[m + 6] * cx + pr[m + 7] * cy + pr[m + 8] * cz
    ldx = pr[m] * dx + pr[m + 1] * dy + pr[m + 2] * dz
    ldy = pr[m + 3] * dx + pr[m + 4] * dy + pr[m + 5] * dz
    ldz = pr[m + 6] * dx + pr[m + 7] * dy + pr[m + 8] * dz
    a = ldx * ldx + ldy * ldy + ldz * ldz
    b = lox * ldx + loy * ldy + loz * ldz
    c = lox * lox + loy * loy + loz * loz - 1.0
    h = b * b - a * c
    if h < 0.0:
        return -1.0
    t = (-b - math.sqrt(h)) / a
    if t <= 1e-6:
        return -1.0
    px = lox + t * ldx
    py = loy + t * ldy
    pz = loz + t * ldz
    # gradient of |M x|² is Mᵀ M x
    gx = pr[m] * px + pr[m + 3] * py + pr[m + 6] * pz
    gy = pr[m + 1] * px + pr[m + 4] * py + pr[m + 7] * pz
    gz = pr[m + 2] * px + pr[m + 5] * py + pr[m + 8] * pz
    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
    nrm[0] = gx / gn
    nrm[1] = gy / gn
    nrm[2] = gz / gn
    return t


@nb.njit(cache=True)
def _hit_capsule(pr, ox, oy, oz, dx, dy, dz, nrm, capped_flat):
    ax = pr[C_P0]
    ay = pr[C_P0 + 1]
    az = pr[C_P0 + 2]
    bax = pr[C_P1] - ax
    bay = pr[C_P1 + 1] - ay
    baz = pr[C_P1 + 2] - az
    r = pr[C_RAD]
    oax = ox - ax
    oay = oy - ay
    oaz = oz - az
    baba = bax * bax + bay * bay + baz * baz
    bard = bax * dx + bay * dy + baz * dz
    baoa = bax * oax + bay * oay + baz * oaz
    rdoa = dx * oax + dy * oay + dz * oaz
    oaoa = oax * oax + oay * oay + oaz * oaz
    k2 = baba - bard * bard
    k1 = baba * rdoa - baoa * bard
    k0 = baba * oaoa - baoa * baoa - r * r * baba
    t = -1.0
    y = 0.0
    if k2 > 1e-12:
        h = k1 * k1 - k2 * k0
        if h < 0.0:
            return -1.0
        h = math.sqrt(h)
        t = (-k1 - h) / k2
        y = baoa + t * bard
        if y > 0.0 and y < baba and t > 1e-6:
            px = oax + t * dx - bax * y / baba
            py = oay + t * dy - bay * y / baba
            pz = oaz + t * dz - baz * y / baba
            nrm[0] = px / r
            nrm[1] = py / r
            nrm[2] = pz / r
            return t
    else:
        y = baoa
        h = 0.0
    if capped_flat:
        # flat caps: plane through a (y < 0) or b (y > baba)
        if math.fabs(bard) < 1e-12:
            return -1.0
        tc = ((0.0 if y < 0.0 else baba) - baoa) / bard
        if tc <= 1e-6:
            return -1.0
        # point within radius of the axis at the cap?
        px = oax + tc * dx
        py = oay + tc * dy
        pz = oaz + tc * dz
        along = (px * bax + py * bay + pz * baz) / baba
        qx = px - bax * along
        qy = py - bay * along
        qz = pz - baz * along
        if qx * qx + qy * qy + qz * qz > r * r:
            return -1.0
        sgn = -1.0 if y < 0.0 else 1.0
        lb = math.sqrt(baba)
        nrm[0] = sgn * bax / lb
        nrm[1] = sgn * bay / lb
        nrm[2] = sgn * baz / lb
        return tc
    # spherical caps
    if y <= 0.0:
        cx = oax
        cy = oay
        cz = oaz
    else:
        cx = ox - pr[C_P1]
        cy = oy - pr[C_P1 + 1]
        cz = oz - pr[C_P1 + 2]
    b = dx * cx + dy * cy + dz * cz
    c = cx * cx + cy * cy + cz * cz - r * r
    h = b * b - c
    if h <= 0.0:
        return -1.0
    t = -b - math.sqrt(h)
    if t <= 1e-6:
        return -1.0
    nrm[0] = (cx + t * dx) / r
    nrm[1] = (cy + t * dy) / r
    nrm[2] = (cz + t * dz) / r
    return t


@nb.njit(cache=True)
def _hit_box(pr, ox, oy, oz, dx, dy, dz, nrm, loc):
    m = C_M
    cx = ox - pr[C_P0]
    cy = oy - pr[C_P0 + 1]
    cz = oz - pr[C_P0 + 2]
    tnear = -1e30
    tfar = 1e30
    axis = -1
    sgn = 0.0
    lo0 = 0.0
    lo1 = 0.0
    ld0 = 0.0
    ld1 = 0.0
    for k in range(3):
        lo = pr[m + 3 * k] * cx + pr[m + 3 * k + 1] * cy + pr[m + 3 * k + 2] * cz
        ld = pr[m + 3 * k] * dx + pr[m + 3 * k + 1] * dy + pr[m + 3 * k + 2] * dz
        if k == 0:
            lo0 = lo
            ld0 = ld
        elif k == 1:
            lo1 = lo
            ld1 = ld
        hk = pr[C_P1 + k]
        if math.fabs(ld) < 1e-15:
            if lo < -hk or lo > hk:
                return -1.0
            continue
        t1 = (-hk - lo) / ld
        t2 = (hk - lo) / ld
        if t1 > t2:
            t1, t2 = t2, t1
        if t1 > tnear:
            tnear = t1
            axis = k
            sgn = -1.0 if ld > 0 else 1.0
        if t2 < tfar:
            tfar = t2
        if tnear > tfar:
            return -1.0
    if tnear <= 1e-6 or axis < 0:
        return -1.0
    nrm[0] = sgn * pr[m + 3 * axis]
    nrm[1] = sgn * pr[m + 3 * axis + 1]
    nrm[2] = sgn * pr[m + 3 * axis + 2]
    loc[0] = lo0 + tnear * ld0
    loc[1] = lo1 + tnear * ld1
    return tnear


@nb.njit(cache=True)
def _hit_prim(pr, ox, oy, oz, dx, dy, dz, nrm, loc):
    ty = np.int64(pr[C_TYPE])
    if ty == PRIM_ELLIPSOID:
        return _hit_ellipsoid(pr, ox, oy, oz, dx, dy, dz, nrm)
    if ty == PRIM_CAPSULE:
        return _hit_capsule(pr, ox, oy, oz, dx, dy, dz, nrm, False)
    if ty == PRIM_BOX:
        return _hit_box(pr, ox, oy, oz, dx, dy, dz, nrm, loc)
    return _hit_capsule(pr, ox, oy, oz, dx, dy, dz, nrm, True)


@nb.njit(cache=True)
def tile_cones(rays, valid, tile):
    """Per tile: mean ray direction (TH, TW, 3) and half-angle (TH, TW) of the cone holding all its valid rays.

    Tiles with no valid ray get half-angle −1 (never tested).
    """
    h, w = valid.shape
    th = (h + tile - 1) // tile
    tw = (w + tile - 1) // tile
    dirs = np.zeros((th, tw, 3))
    half = np.full((th, tw), -1.0)
    for ti in range(th):
        for tj in range(tw):
            sx = 0.0
            sy = 0.0
            sz = 0.0
            n = 0
            for i in range(ti * tile, min(h, ti * tile + tile)):
                for j in range(tj * tile, min(w, tj * tile + tile)):
                    if valid[i, j]:
                        sx += rays[i, j, 0]
                        sy += rays[i, j, 1]
                        sz += rays[i, j, 2]
                        n += 1
            if n == 0:
                continue
            nn = math.sqrt(sx * sx + sy * sy + sz * sz)
            if nn < 1e-9:
                # rays spanning more than a hemisphere: cull nothing
                dirs[ti, tj, 2] = 1.0
                half[ti, tj] = 4.0
                continue
            sx /= nn
            sy /= nn
            sz /= nn
            mind = 1.0
            for i in range(ti * tile, min(h, ti * tile + tile)):
                for j in range(tj * tile, min(w, tj * tile + tile)):
                    if valid[i, j]:
                        c = sx * rays[i, j, 0] + sy * rays[i, j, 1] + sz * rays[i, j, 2]
                        if c < mind:
                            mind = c
            dirs[ti, tj, 0] = sx
            dirs[ti, tj, 1] = sy
            dirs[ti, tj, 2] = sz
            half[ti, tj] = math.acos(max(-1.0, min(1.0, mind))) + 1e-6
    return dirs, half


@nb.njit(cache=True)
def _tile_lists(origin, tdirs, thalf, prims):
    th, tw = thalf.shape
    n = prims.shape[0]
    lists = np.empty((th, tw, max(n, 1)), dtype=np.int32)
    counts = np.zeros((th, tw), dtype=np.int32)
    # per-primitive cone about the origin
    pdir = np.empty((n, 3))
    palpha = np.empty(n)
    for k in range(n):
        vx = prims[k, C_BC] - origin[0]
        vy = prims[k, C_BC + 1] - origin[1]
        vz = prims[k, C_BC + 2] - origin[2]
        d = math.sqrt(vx * vx + vy * vy + vz * vz)
        rr = prims[k, C_BR]
        if d <= rr * 1.0001:
            palpha[k] = 10.0  # origin inside the bound: always test
            pdir[k, 0] = 0.0
            pdir[k, 1] = 0.0
            pdir[k, 2] = 1.0
        else:
            palpha[k] = math.asin(rr / d)
            pdir[k, 0] = vx / d
            pdir[k, 1] = vy / d
            pdir[k, 2] = vz / d
    for ti in range(th):
        for tj in range(tw):
            hh = thalf[ti, tj]
            if hh < 0:
                continue
            c = 0
            for k in range(n):
                if palpha[k] > 5.0 or hh > 3.2:
                    lists[ti, tj, c] = k
                    c += 1
                    continue
                dot = tdirs[ti, tj, 0] * pdir[k, 0] + tdirs[ti, tj, 1] * pdir[k, 1] + tdirs[ti, tj, 2] * pdir[k, 2]
                lim = hh + palpha[k]
                if lim >= math.pi or dot >= math.cos(lim):
                    lists[ti, tj, c] = k
                    c += 1
            counts[ti, tj] = c
    pcos = np.empty(n)
    for k in range(n):
        pcos[k] = -2.0 if palpha[k] >= math.pi / 2 else math.cos(palpha[k])
    return lists, counts, pdir, pcos


@nb.njit(cache=True)
def render(rays, valid, origin, tile, tdirs, thalf, prims, n_people, room, room_mat, lights, shade, blobs, ntex,
           img, depth, obj, pid, unocc):
    """Cast every valid pixel's ray; fill ``img`` (H, W, 3) float32 albedo·shading, ``depth`` (H, W) float32 range
    (inf where invalid), ``obj`` (H, W) int32 object index (−1 room / invalid), ``pid`` (H, W) int32 person index
    (−1 background), and ``unocc`` (n_people,) int64: per person, the number of valid pixels whose ray hits that
    person's body regardless of occlusion (within the room: the room's shell bounds the scene). ``shade`` = (ambient, k_view, light falloff, blob strength).
    ``lights`` (L, 8) = x, y, z, intensity, spot axis (3), spot exponent (0 = omni). ``blobs`` (B, 6) = x, y,
    radius, dx, dy, strength of soft floor shadows (strength > 0) and sunlight patches (< 0); see the module doc.
    ``shade`` (8,) adds the sun direction (3) and intensity.
    ``ntex`` (S, S) float64 tileable noise in [0, 1] for TEX_NOISE (S texels per 16·p1 metres).
    """
    h, w = valid.shape
    ox = origin[0]
    oy = origin[1]
    oz = origin[2]
    lists, counts, pdir, pcos = _tile_lists(origin, tdirs, thalf, prims)
    nrm = np.zeros(3)
    bn = np.zeros(3)
    loc = np.zeros(2)
    bloc = np.zeros(2)
    alb = np.zeros(3)
    seen = np.zeros(max(n_people, 1), dtype=np.int64)
    amb = shade[0]
    kview = shade[1]
    fall = shade[2]
    bstr = shade[3]
    sunx = shade[4]
    suny = shade[5]
    sunz = shade[6]
    sun_i = shade[7]
    nl = lights.shape[0]
    nb_ = blobs.shape[0]
    # per-blob bounding boxes (cheap rejection before the capsule distance)
    bbox = np.empty((nb_, 4))
    for b in range(nb_):
        rr = 2.0 * blobs[b, 2]
        bbox[b, 0] = min(blobs[b, 0], blobs[b, 0] + blobs[b, 3]) - rr
        bbox[b, 1] = max(blobs[b, 0], blobs[b, 0] + blobs[b, 3]) + rr
        bbox[b, 2] = min(blobs[b, 1], blobs[b, 1] + blobs[b, 4]) - rr
        bbox[b, 3] = max(blobs[b, 1], blobs[b, 1] + blobs[b, 4]) + rr
    for i in range(h):
        ti = i // tile
        for j in range(w):
            if not valid[i, j]:
                img[i, j, 0] = 0.0
                img[i, j, 1] = 0.0
                img[i, j, 2] = 0.0
                depth[i, j] = np.inf
                obj[i, j] = -1
                pid[i, j] = -1
                continue
            tj = j // tile
            dx = rays[i, j, 0]
            dy = rays[i, j, 1]
            dz = rays[i, j, 2]
            # --- room: exit distance of the box from inside
            tbest = 1e30
            surf = ROOM_WALL
            for k in range(3):
                dk = dx if k == 0 else (dy if k == 1 else dz)
                ok = ox if k == 0 else (oy if k == 1 else oz)
                if dk > 1e-12:
                    t = (room[2 * k + 1] - ok) / dk
                    if t < tbest:
                        tbest = t
                        surf = ROOM_CEIL if k == 2 else ROOM_WALL
                        nrm[0] = -1.0 if k == 0 else 0.0
                        nrm[1] = -1.0 if k == 1 else 0.0
                        nrm[2] = -1.0 if k == 2 else 0.0
                elif dk < -1e-12:
                    t = (room[2 * k] - ok) / dk
                    if t < tbest:
                        tbest = t
                        surf = ROOM_FLOOR if k == 2 else ROOM_WALL
                        nrm[0] = 1.0 if k == 0 else 0.0
                        nrm[1] = 1.0 if k == 1 else 0.0
                        nrm[2] = 1.0 if k == 2 else 0.0
            best = -1
            troom = tbest  # nothing beyond the room's shell is part of the scene (not even for ``unocc``)
            # --- primitives of this tile
            c = counts[ti, tj]
            for q in range(c):
                k = lists[ti, tj, q]
                if dx * pdir[k, 0] + dy * pdir[k, 1] + dz * pdir[k, 2] < pcos[k]:
                    continue
                pr = prims[k]
                t = _hit_prim(pr, ox, oy, oz, dx, dy, dz, bn, bloc)
                if t > 0.0 and t < troom:
                    pp = np.int64(pr[C_PID])
                    if pp >= 0 and seen[pp] != i * w + j + 1:
                        seen[pp] = i * w + j + 1
                        unocc[pp] += 1
                    if t < tbest:
                        tbest = t
                        best = k
                        nrm[0] = bn[0]
                        nrm[1] = bn[1]
                        nrm[2] = bn[2]
                        loc[0] = bloc[0]
                        loc[1] = bloc[1]
            px = ox + tbest * dx
            py = oy + tbest * dy
            pz = oz + tbest * dz
            if best >= 0:
                pr = prims[best]
                _texture(np.int64(pr[C_TEX]), pr[C_TP1], pr[C_TP2], pr[C_COL1], pr[C_COL1 + 1], pr[C_COL1 + 2],
                         pr[C_COL2], pr[C_COL2 + 1], pr[C_COL2 + 2], px, py, pz, loc[0], loc[1],
                         pr[C_X0], pr[C_X1], nrm, ntex, alb)
                obj[i, j] = np.int64(pr[C_OBJ])
                pid[i, j] = np.int64(pr[C_PID])
            else:
                rm = room_mat[surf]
                _texture(np.int64(rm[6]), rm[7], rm[8], rm[0], rm[1], rm[2], rm[3], rm[4], rm[5],
                         px, py, pz, 0.0, 0.0, 0.0, 0.0, nrm, ntex, alb)
                obj[i, j] = -1
                pid[i, j] = -1
            on_floor = (best < 0 and surf == ROOM_FLOOR) or (best >= 0 and pid[i, j] < 0 and pz < room[4] + 0.03
                                                               and nrm[2] > 0.9)
            # --- shading
            ndv = -(nrm[0] * dx + nrm[1] * dy + nrm[2] * dz)
            if ndv < 0.0:
                ndv = -ndv
            s = amb + kview * ndv
            if sun_i > 0.0:
                nds = nrm[0] * sunx + nrm[1] * suny + nrm[2] * sunz
                if nds > 0.0:
                    s += sun_i * nds
            for L in range(nl):
                lx = lights[L, 0] - px
                ly = lights[L, 1] - py
                lz = lights[L, 2] - pz
                dl = math.sqrt(lx * lx + ly * ly + lz * lz) + 1e-9
                ndl = (nrm[0] * lx + nrm[1] * ly + nrm[2] * lz) / dl
                if ndl > 0.0:
                    q = dl / fall
                    sp = 1.0
                    ex_ = lights[L, 7]
                    if ex_ > 0.0:
                        ca = -(lx * lights[L, 4] + ly * lights[L, 5] + lz * lights[L, 6]) / dl
                        qq = 1.0 - 0.5 * ex_ * (1.0 - ca)  # ≈ ca^e near the axis, without a pow per pixel
                        sp = qq * qq if qq > 0.0 else 0.0
                    s += lights[L, 3] * sp * ndl / (1.0 + q * q)
            if on_floor and bstr > 0.0:
                for b in range(nb_):
                    if px < bbox[b, 0] or px > bbox[b, 1] or py < bbox[b, 2] or py > bbox[b, 3]:
                        continue
                    ex = px - blobs[b, 0]
                    ey = py - blobs[b, 1]
                    sx = blobs[b, 3]
                    sy = blobs[b, 4]
                    ll = sx * sx + sy * sy
                    if ll > 1e-12:
                        tt = (ex * sx + ey * sy) / ll
                        tt = 0.0 if tt < 0.0 else (1.0 if tt > 1.0 else tt)
                        ex -= tt * sx
                        ey -= tt * sy
                    rr = blobs[b, 2]
                    d2 = (ex * ex + ey * ey) / (rr * rr)
                    if d2 < 4.0:
                        st = blobs[b, 5]
                        if st >= 0.0:
                            s *= 1.0 - bstr * st * math.exp(-d2)
                        else:
                            s *= 1.0 - st * math.exp(-d2 * d2 * d2)
            img[i, j, 0] = alb[0] * s
            img[i, j, 1] = alb[1] * s
            img[i, j, 2] = alb[2] * s
            depth[i, j] = tbest


@nb.njit(cache=True)
def tone_map(img, valid, rmap, thermal, lo, hi, contrast, wb, exposure, gamma_lut, vign, r_min, r_max,
             disc_level, rim_level, out):
    """Radiance → display values in [0, 1]-ish (float32, before blur and noise).

    Visible: white balance · exposure, clip to [0, 1], gamma through ``gamma_lut`` (4096 entries over [0, 1]),
    contrast about 0.45. Thermal: ``(T − lo)/(hi − lo)``, contrast about 0.5. Both: vignetting
    ``1 − vign·(r/r_max)²``; the blind centre disc (r < r_min) gets ``disc_level·(0.6 + 0.4 r/r_min)``; other invalid
    pixels (outside the rim) get ``rim_level``.
    """
    h, w = valid.shape
    nl = gamma_lut.shape[0] - 1
    inv = 1.0 / (hi - lo)
    rmx = max(r_max, 1.0)
    rmn = max(r_min, 1.0)
    for i in range(h):
        for j in range(w):
            r = rmap[i, j]
            if not valid[i, j]:
                if r < r_min:
                    v = disc_level * (0.6 + 0.4 * r / rmn)
                else:
                    v = rim_level
                out[i, j, 0] = v
                out[i, j, 1] = v
                out[i, j, 2] = v
                continue
            q = r / rmx
            vg = 1.0 - vign * q * q
            if thermal:
                g = (img[i, j, 0] - lo) * inv
                g = (0.5 + (g - 0.5) * contrast) * vg
                out[i, j, 0] = g
                out[i, j, 1] = g
                out[i, j, 2] = g
            else:
                for c in range(3):
                    v = img[i, j, c] * wb[c] * exposure
                    if v < 0.0:
                        v = 0.0
                    elif v > 1.0:
                        v = 1.0
                    x = v * nl
                    k = min(np.int64(x), nl - 1)
                    f = x - k
                    v = gamma_lut[k] + (gamma_lut[k + 1] - gamma_lut[k]) * f
                    out[i, j, c] = (0.45 + (v - 0.45) * contrast) * vg


@nb.njit(cache=True)
def _mix64(x):
    # splitmix64 finaliser: a well-mixed 64-bit hash of x
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@nb.njit(cache=True)
def _gauss(seed, idx):
    """Approximately standard normal deviate from (seed, idx): Irwin–Hall sum of four 16-bit uniforms."""
    h = _mix64(seed + idx * np.uint64(0x9E3779B97F4A7C15))
    s = 0.0
    for k in range(4):
        s += np.float64((h >> np.uint64(16 * k)) & np.uint64(0xFFFF))
    return (s / 65535.0 - 2.0) * 1.7320508075688772


@nb.njit(cache=True)
def quantize(val, seed, sigma, colnoise, chroma_sigma, out):
    """``val`` (H, W, 3) float RGB + sensor noise → ``out`` (H, W, 3) uint8 **BGR**.

    Noise: luminance N(0, sigma²) per pixel, plus ``colnoise`` (W,) per column (thermal fixed pattern), plus
    chroma N(0, chroma_sigma²) per channel on a half-resolution grid; deterministic in ``seed`` (counter-based
    hash, so every frame's noise is a pure function of its seed).
    """
    h = val.shape[0]
    w = val.shape[1]
    hw = np.uint64(h * w)
    sd = _mix64(np.uint64(seed))
    for i in range(h):
        for j in range(w):
            n = sigma * _gauss(sd, np.uint64(i * w + j)) + colnoise[j]
            for c in range(3):
                ch = 0.0
                if chroma_sigma > 0.0:
                    ch = chroma_sigma * _gauss(sd, hw + np.uint64(((i >> 1) * w + (j >> 1)) * 3 + c))
                v = (val[i, j, c] + n + ch) * 255.0 + 0.5
                if v < 0.0:
                    v = 0.0
                elif v > 255.0:
                    v = 255.0
                out[i, j, 2 - c] = np.uint8(v)
