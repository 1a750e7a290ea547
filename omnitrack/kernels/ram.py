"""Numba kernels of the RAM scan (DESIGN §6): gradients, polar binning, the polar integral histogram with wrap,
and per-window descriptors read off it by O(1) look-ups.

Arrays and scalars in, arrays out; no omnitrack imports. Conventions:

- the **polar lattice** has ``nr`` rings × ``na`` angle bins; a pixel's fine bin is ``ring * na + abin`` (−1 when the
  pixel lies outside the lattice). The lookup table is built once per camera (``omnitrack.features.lattice``);
- the integral histogram ``S`` has shape ``(nr + 1, na + 1, k)``: ``S[i, a]`` sums the fine bins of rings ``< i``
  and angles ``< a``. Angles wrap: the sum over angles ``< a`` for any integer ``a`` (negative or ≥ na) is
  ``S[i, a mod na] + floor(a / na) · S[i, na]`` (:func:`_F`), so windows straddling θ = 0 need no special case;
- a **window** is ``(i0, i1, a0, na_w, flip_r, flip_a[, den])``: rings ``[i0, i1)`` (clamped to the lattice, so
  windows crossing the annulus edge read empty cells there), angles ``[a0, a0 + na_w) / den`` (any integers; ``den``
  defaults to 1 and lets the scan place cell columns at fractional bins: corner v is at
  ``round((a0 + v·na_w/nca) / den)``), and whether to read
  the cells in reversed radial order (a floor-mounted rig, where the head points inward) and reversed angular
  order (a mirror image: the orientation bins are reflected too, β → π − β).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# LLVM fast-math flags of the vectorised kernels. Not the whole set (``fastmath=True``): with reassociation,
# reciprocal and approximate-function rewrites the vectorised loop body and its scalar remainder round differently,
# and which pixels fall in which depends on the arrays' addresses, so a kernel's result changed (by ~1e-7
# relative) from run to run with the memory layout — seen on an AVX-512 host: the bit-for-bit colour-kernel tests
# failed one run in two and train-svm's hard-negative mining was not reproducible. These flags keep FMA contraction
# and the no-NaN / no-Inf assumptions, which change nothing between the two paths; the speed is the same within
# the VM's noise.
FASTMATH = {"nnan", "ninf", "contract"}

_PI = math.pi


@nb.njit(cache=True, nogil=True)
def gradients(img):
    """Central differences ``[-1, 0, 1]`` on the raw image (any numeric dtype, uint8 safe) → ``gx, gy`` float32.

    The one-pixel image border gets zero gradient (no neighbour on one side)."""
    h, w = img.shape
    gx = np.zeros((h, w), np.float32)
    gy = np.zeros((h, w), np.float32)
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            gx[y, x] = np.float32(img[y, x + 1]) - np.float32(img[y, x - 1])
            gy[y, x] = np.float32(img[y + 1, x]) - np.float32(img[y - 1, x])
    return gx, gy


@nb.njit(cache=True, nogil=True, inline="always")
def _vote(H, q, pos, mag, k):
    """Split ``mag`` linearly between the two orientation bins around ``pos`` (in bin units, wrapping at k)."""
    b0 = int(math.floor(pos))
    f = pos - b0
    b1 = b0 + 1
    if b0 < 0:
        b0 += k
    if b1 >= k:
        b1 -= k
    H[q, b0] += mag * (1.0 - f)
    H[q, b1] += mag * f


@nb.njit(cache=True, nogil=True)
def bin_orientations(gx, gy, pix, pbin, cosp, sinp, fr, ft, nbins, k):
    H = np.zeros((nbins, k), np.float64)
    bin_orientations_into(H, gx, gy, pix, pbin, cosp, sinp, fr, ft)
    return H


@nb.njit(cache=True, nogil=True)
def bin_orientations_into(H, gx, gy, pix, pbin, cosp, sinp, fr, ft):
    """Each lattice pixel's gradient, taken relative to its own radial direction and made unsigned, dropped into its
    fine polar bin with a magnitude-weighted linear vote between the two nearest of ``k`` orientation bins.

    ``pix`` flat image indices of the lattice pixels, ``pbin`` their fine bins, ``cosp/sinp`` their radial unit
    vectors, ``fr/ft`` per-pixel scale factors of the radial / tangential components (1 for HOG; the Jacobian to
    the viewing sphere for gradient coding). Returns ``H (nbins, k)`` float64. Orientation bin ``b`` is centred on
    ``(b + ½)·π/k``, β = atan2(g_t, g_r) mod π. ``_into`` zeroes and fills a preallocated ``H``."""
    H[:] = 0.0
    k = H.shape[1]
    w = gx.shape[1]
    step = _PI / k
    for n in range(pix.shape[0]):
        p = pix[n]
        y = p // w
        x = p - y * w
        gxv = gx[y, x]
        gyv = gy[y, x]
        if gxv == 0.0 and gyv == 0.0:
            continue
        c = cosp[n]
        s = sinp[n]
        gr = (gxv * c + gyv * s) * fr[n]
        gt = (gyv * c - gxv * s) * ft[n]
        mag = math.sqrt(gr * gr + gt * gt)
        beta = math.atan2(gt, gr)
        if beta < 0.0:
            beta += _PI
        if beta >= _PI:
            beta -= _PI
        _vote(H, pbin[n], beta / step - 0.5, mag, k)
    return H


@nb.njit(cache=True, nogil=True)
def bin_values(img, pix, pbin, nbins):
    """Intensity sum and pixel count per fine polar bin → ``H (nbins, 2)`` float64 (channels: Σ I, count)."""
    H = np.zeros((nbins, 2), np.float64)
    bin_values_into(H, img, pix, pbin)
    return H


@nb.njit(cache=True, nogil=True)
def bin_values_into(H, img, pix, pbin):
    H[:] = 0.0
    w = img.shape[1]
    for n in range(pix.shape[0]):
        p = pix[n]
        y = p // w
        x = p - y * w
        q = pbin[n]
        H[q, 0] += np.float64(img[y, x])
        H[q, 1] += 1.0
    return H


@nb.njit(cache=True, nogil=True)
def integral(H, nr, na):
    """Fine histogram ``H (nr·na, k)`` → polar integral histogram ``S (nr + 1, na + 1, k)`` (sums over rings < i and
    angles < a)."""
    S = np.empty((nr + 1, na + 1, H.shape[1]), np.float64)
    integral_into(S, H)
    return S


@nb.njit(cache=True, nogil=True)
def integral_into(S, H):
    nr = S.shape[0] - 1
    na = S.shape[1] - 1
    k = H.shape[1]
    S[0, :, :] = 0.0
    S[:, 0, :] = 0.0
    row = np.zeros(k, np.float64)
    for i in range(nr):
        for c in range(k):
            row[c] = 0.0
        for a in range(na):
            q = i * na + a
            for c in range(k):
                row[c] += H[q, c]
                S[i + 1, a + 1, c] = S[i, a + 1, c] + row[c]
    return S


@nb.njit(cache=True, nogil=True, inline="always")
def _F(S, i, a, c):
    """Sum over rings < i (clamped to the lattice) and angles < a (any integer, wrapping) of channel c."""
    nr = S.shape[0] - 1
    na = S.shape[1] - 1
    if i <= 0:
        return 0.0
    if i > nr:
        i = nr
    q = a // na
    m = a - q * na
    return S[i, m, c] + q * S[i, na, c]


@nb.njit(cache=True, nogil=True, inline="always")
def _corner(a0, naw, v, nca, den):
    """Angle-bin index of the window's v-th cell corner, ``round((a0 + v·naw/nca) / den)`` (halves up), in exact
    integer arithmetic so the row scan's column edges and a window described alone agree bit for bit."""
    return (2 * (a0 * nca + v * naw) + nca * den) // (2 * nca * den)


@nb.njit(cache=True, nogil=True)
def _cells(S, win, ncr, nca, orient, cells):
    """Cell sums of one window into ``cells (ncr, nca, k)``, in the window's reading order (reversed radially after
    ``flip_r``, angularly after ``flip_a``). Each flip alone is a reflection of the window, which maps the relative
    orientation β to π − β, so when ``orient`` (the channels are orientation bins) and exactly one flip is set the
    bins are reflected too (b → k − 1 − b); both flips together are a 180° rotation, which leaves unsigned β alone.

    The (ncr + 1) × (nca + 1) cell corners are read once each (one wrap computation per corner), then differenced."""
    k = S.shape[2]
    nr = S.shape[0] - 1
    na = S.shape[1] - 1
    i0 = win[0]
    i1 = win[1]
    a0 = win[2]
    naw = win[3]
    flip_r = win[4] != 0
    flip_a = win[5] != 0
    den = win[6] if win.shape[0] > 6 else 1
    if den < 1:
        den = 1
    refl = orient and (flip_r != flip_a)
    corner = np.empty((ncr + 1, nca + 1, k), np.float64)
    for u in range(ncr + 1):
        i = i0 + int(math.floor(u * (i1 - i0) / ncr + 0.5))
        if i > nr:
            i = nr
        for v in range(nca + 1):
            a = _corner(a0, naw, v, nca, den)
            if i <= 0:
                for c in range(k):
                    corner[u, v, c] = 0.0
                continue
            q = a // na
            m = a - q * na
            if q == 0:
                for c in range(k):
                    corner[u, v, c] = S[i, m, c]
            else:
                for c in range(k):
                    corner[u, v, c] = S[i, m, c] + q * S[i, na, c]
    for u in range(ncr):
        uu = ncr - 1 - u if flip_r else u
        for v in range(nca):
            vv = nca - 1 - v if flip_a else v
            for c in range(k):
                val = corner[u + 1, v + 1, c] - corner[u, v + 1, c] - corner[u + 1, v, c] + corner[u, v, c]
                cc = k - 1 - c if refl else c
                cells[uu, vv, cc] = val


@nb.njit(cache=True, nogil=True)
def cell_sums(S, windows, ncr, nca, orient):
    """Raw cell sums of many windows → ``(M, ncr, nca, k)`` (the look-up step alone; for tests and the tracker)."""
    k = S.shape[2]
    out = np.zeros((windows.shape[0], ncr, nca, k), np.float64)
    for m in range(windows.shape[0]):
        _cells(S, windows[m], ncr, nca, orient, out[m])
    return out


@nb.njit(cache=True, nogil=True)
def _l2hys(v, clip, eps):
    s = 0.0
    for j in range(v.shape[0]):
        s += v[j] * v[j]
    nrm = math.sqrt(s + eps * eps)
    for j in range(v.shape[0]):
        v[j] /= nrm
    if clip < 1.0:
        s = 0.0
        for j in range(v.shape[0]):
            if v[j] > clip:
                v[j] = clip
            s += v[j] * v[j]
        nrm = math.sqrt(s + eps * eps)
        for j in range(v.shape[0]):
            v[j] /= nrm


@nb.njit(cache=True, nogil=True)
def hog_dim(ncr, nca, k, block, stride):
    nbr = (ncr - block) // stride + 1
    nba = (nca - block) // stride + 1
    return nbr * nba * block * block * k


@nb.njit(cache=True, nogil=True)
def _hog_one(S, win, ncr, nca, block, stride, clip, eps, cells, out):
    k = S.shape[2]
    _cells(S, win, ncr, nca, True, cells)
    nbr = (ncr - block) // stride + 1
    nba = (nca - block) // stride + 1
    blen = block * block * k
    o = 0
    for br in range(nbr):
        for ba in range(nba):
            st = o
            for u in range(block):
                for v in range(block):
                    for c in range(k):
                        out[o] = cells[br * stride + u, ba * stride + v, c]
                        o += 1
            _l2hys(out[st:st + blen], clip, eps)


@nb.njit(cache=True, nogil=True)
def hog_windows(S, windows, ncr, nca, block, stride, clip, eps):
    """HOG-style descriptors of many windows: cells (ncr × nca) of orientation histograms, blocks of block × block
    cells every ``stride`` cells, each L2-Hys normalised (``clip`` < 1) or L2 (``clip`` ≥ 1) → ``(M, D)`` float32."""
    k = S.shape[2]
    d = hog_dim(ncr, nca, k, block, stride)
    out = np.zeros((windows.shape[0], d), np.float32)
    cells = np.zeros((ncr, nca, k), np.float64)
    buf = np.zeros(d, np.float64)
    for m in range(windows.shape[0]):
        _hog_one(S, windows[m], ncr, nca, block, stride, clip, eps, cells, buf)
        for j in range(d):
            out[m, j] = buf[j]
    return out


@nb.njit(cache=True, nogil=True)
def haar_dim(ncr, nca):
    n2 = (ncr - 1) * (nca - 1)
    n4 = ((ncr - 4) // 2 + 1) * ((nca - 4) // 2 + 1) if ncr >= 4 and nca >= 4 else 0
    return 3 * (n2 + n4) + ncr * nca


@nb.njit(cache=True, nogil=True)
def _haar_one(S, win, ncr, nca, clip, eps, cells, means, out):
    _cells(S, win, ncr, nca, False, cells)
    tot = 0.0
    cnt = 0.0
    for u in range(ncr):
        for v in range(nca):
            sI = cells[u, v, 0]
            n = cells[u, v, 1]
            means[u, v] = sI / n if n > 0 else 0.0
            tot += sI
            cnt += n
    mu = tot / cnt if cnt > 0 else 0.0
    for u in range(ncr):
        for v in range(nca):
            means[u, v] -= mu
    o = 0
    # 2x2-cell Haar responses (radial edge, tangential edge, diagonal), stride 1; absolute value (polarity-free)
    for u in range(ncr - 1):
        for v in range(nca - 1):
            a = means[u, v]
            b = means[u, v + 1]
            c = means[u + 1, v]
            d = means[u + 1, v + 1]
            out[o] = abs((c + d) - (a + b))
            out[o + 1] = abs((b + d) - (a + c))
            out[o + 2] = abs(a - b - c + d)
            o += 3
    # 4x4-cell responses (quadrants of 2x2 cells), stride 2
    if ncr >= 4 and nca >= 4:
        for u in range(0, ncr - 3, 2):
            for v in range(0, nca - 3, 2):
                q00 = means[u, v] + means[u, v + 1] + means[u + 1, v] + means[u + 1, v + 1]
                q01 = means[u, v + 2] + means[u, v + 3] + means[u + 1, v + 2] + means[u + 1, v + 3]
                q10 = means[u + 2, v] + means[u + 2, v + 1] + means[u + 3, v] + means[u + 3, v + 1]
                q11 = means[u + 2, v + 2] + means[u + 2, v + 3] + means[u + 3, v + 2] + means[u + 3, v + 3]
                out[o] = abs((q10 + q11) - (q00 + q01))
                out[o + 1] = abs((q01 + q11) - (q00 + q10))
                out[o + 2] = abs(q00 - q01 - q10 + q11)
                o += 3
    # cell contrast against the window mean, sign-free
    for u in range(ncr):
        for v in range(nca):
            out[o] = abs(means[u, v])
            o += 1
    _l2hys(out[:o], clip, eps)


@nb.njit(cache=True, nogil=True)
def haar_windows(S, windows, ncr, nca, clip, eps):
    """Haar-like responses on the window's polar cell lattice from an intensity/count integral ``S (.., .., 2)``:
    |2-cell and 4-cell radial, tangential and diagonal differences| of mean-subtracted cell means plus |cell − window
    mean|, L2-Hys over the window → ``(M, D)`` float32. Invariant to contrast sign and scale."""
    d = haar_dim(ncr, nca)
    out = np.zeros((windows.shape[0], d), np.float32)
    cells = np.zeros((ncr, nca, 2), np.float64)
    means = np.zeros((ncr, nca), np.float64)
    buf = np.zeros(d, np.float64)
    for m in range(windows.shape[0]):
        _haar_one(S, windows[m], ncr, nca, clip, eps, cells, means, buf)
        for j in range(d):
            out[m, j] = buf[j]
    return out


@nb.njit(cache=True, nogil=True)
def polar_nms(boxes, scores, order, iou_max):
    """Greedy NMS of polar boxes ``(theta, dtheta, r_in, r_out)`` in descending-score ``order``; the sector IoU is
    closed form with wrap at 2π (same formula as ``omnitrack.evaluate.matching.polar_iou``). Returns kept indices."""
    n = boxes.shape[0]
    keep = np.zeros(n, np.int64)
    dead = np.zeros(n, np.bool_)
    nk = 0
    two_pi = 2.0 * _PI
    for oi in range(n):
        i = order[oi]
        if dead[i]:
            continue
        keep[nk] = i
        nk += 1
        ai = 0.5 * min(boxes[i, 1], two_pi) * (boxes[i, 3] ** 2 - boxes[i, 2] ** 2)
        for oj in range(oi + 1, n):
            j = order[oj]
            if dead[j]:
                continue
            rin = max(boxes[i, 2], boxes[j, 2])
            rout = min(boxes[i, 3], boxes[j, 3])
            if rout <= rin:
                continue
            la = min(boxes[i, 1], two_pi)
            lb = min(boxes[j, 1], two_pi)
            d = (boxes[j, 0] - boxes[i, 0] + _PI) % two_pi - _PI
            ang = 0.0
            for sh in (-two_pi, 0.0, two_pi):
                lo = max(-0.5 * la, d - 0.5 * lb + sh)
                hi = min(0.5 * la, d + 0.5 * lb + sh)
                if hi > lo:
                    ang += hi - lo
            ang = min(ang, min(la, lb))
            inter = ang * 0.5 * (rout * rout - rin * rin)
            aj = 0.5 * lb * (boxes[j, 3] ** 2 - boxes[j, 2] ** 2)
            union = ai + aj - inter
            if union > 0 and inter / union > iou_max:
                dead[j] = True
    return keep[:nk]


@nb.njit(cache=True, nogil=True)
def block_grid(S, i0, i1, cw, ncr, block, bstride, clip, eps, flip_r, orient):
    """The shared half of a row scan: for one row of windows (rings ``[i0, i1)``, cell columns ``cw`` angle bins
    wide on a uniform grid that tiles the circle, ``na % cw == 0``), every normalised block at every cell column.

    Returns ``G (nbr, ncols, block·block·k)`` float32: ``G[br, m]`` is the L2-Hys block whose top-left cell is
    (radial cell ``br·bstride`` in reading order, column ``m``), columns wrapping at 2π. A window starting at column
    m0 has exactly the descriptor :func:`hog_windows` gives window ``(i0, i1, m0·cw, nca·cw, flip_r, 0)``."""
    k = S.shape[2]
    na = S.shape[1] - 1
    nr = S.shape[0] - 1
    ncols = na // cw
    cells = np.empty((ncr, ncols, k), np.float64)
    refl = orient and flip_r
    top = np.empty((ncols + 1, k), np.float64)
    bot = np.empty((ncols + 1, k), np.float64)
    for u in range(ncr):
        ra = i0 + int(math.floor(u * (i1 - i0) / ncr + 0.5))
        rb = i0 + int(math.floor((u + 1) * (i1 - i0) / ncr + 0.5))
        ra = min(max(ra, 0), nr)
        rb = min(max(rb, 0), nr)
        for m in range(ncols + 1):
            a = m * cw
            for c in range(k):
                top[m, c] = S[ra, a, c]
                bot[m, c] = S[rb, a, c]
        uu = ncr - 1 - u if flip_r else u
        for m in range(ncols):
            for c in range(k):
                val = bot[m + 1, c] - top[m + 1, c] - bot[m, c] + top[m, c]
                cc = k - 1 - c if refl else c
                cells[uu, m, cc] = val
    nbr = (ncr - block) // bstride + 1
    blen = block * block * k
    G = np.empty((nbr, ncols, blen), np.float32)
    v = np.empty(blen, np.float64)
    for br in range(nbr):
        for m in range(ncols):
            o = 0
            for du in range(block):
                for dv in range(block):
                    mm = m + dv
                    if mm >= ncols:
                        mm -= ncols
                    for c in range(k):
                        v[o] = cells[br * bstride + du, mm, c]
                        o += 1
            _l2hys(v, clip, eps)
            for j in range(blen):
                G[br, m, j] = v[j]
    return G


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def score_row(G, W, b, starts, bstride):
    """Linear SVM scores of the windows of one row starting at cell columns ``starts``: Σ over the window's blocks
    of ``W[br, ba] · G[br, (m0 + ba·bstride) mod ncols]`` + b. ``W (nbr, nba, blen)`` is the weight vector in the
    descriptor's block layout."""
    nbr, ncols, blen = G.shape
    nba = W.shape[1]
    out = np.empty(starts.shape[0], np.float32)
    for n in range(starts.shape[0]):
        m0 = starts[n]
        s = np.float32(0.0)
        for br in range(nbr):
            for ba in range(nba):
                m = m0 + ba * bstride
                while m >= ncols:
                    m -= ncols
                for j in range(blen):
                    s += W[br, ba, j] * G[br, m, j]
        out[n] = s + b
    return out


# ------------------------------------------------------------------------------------------ the fused fast path
@nb.njit(cache=True, nogil=True, inline="always")
def _octant_angle(z, swap, gr):
    """The angle in [0, π) from ``z = min/max`` of the folded gradient's |components| ∈ [0, 1]: the degree-11 odd
    minimax polynomial for atan(z), unfolded by ``swap`` (|gt| > |gr|) and the sign of ``gr``. Inlined into its
    callers (Numba IR inlining), so each compiles it with its own flags."""
    z2 = z * z
    p = z * (0.99999934166683 + z2 * (-0.33329856541159 + z2 * (0.19946536022672 + z2 * (
        -0.13908534890322 + z2 * (0.09642004815390 + z2 * (-0.05590988691350 + z2 * (0.02186124325360
        - 0.00405540768500 * z2)))))))
    p = 0.5 * _PI - p if swap else p
    p = _PI - p if gr < 0.0 else p
    return p - _PI if p >= _PI else p


@nb.njit(cache=True, nogil=True, inline="always")
def unsigned_angle(gt, gr):
    """``atan2(gt, gr) mod π`` in [0, π) by octant reduction and a degree-11 odd minimax polynomial for atan on
    [0, 1] (max error about 1e-7 rad — far below an orientation bin; several times cheaper than ``math.atan2``).
    A deterministic function of (gt, gr), so rotation invariance of the descriptors is exact."""
    # written as selects (min / max, conditional expressions) rather than branches: the octant is random from pixel
    # to pixel, so branches would mispredict; the arithmetic is the same either way
    neg = gt < 0.0  # unsigned: (gr, gt) and (−gr, −gt) are one orientation
    gr = -gr if neg else gr
    ax = abs(gr)
    ay = abs(gt)
    if ax == 0.0 and ay == 0.0:
        return 0.0
    swap = ay > ax
    z = min(ax, ay) / max(ax, ay)
    return _octant_angle(z, swap, gr)


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def bin_image_orientations_into(H, img, pix, pbin, cosp, sinp, fr, ft):
    """:func:`gradients` + :func:`bin_orientations_into` in one pass over the lattice pixels (the gradient of each
    lattice pixel computed where it is needed; image-border pixels have zero gradient). Same votes; the pixels are
    visited in the lattice's order (sorted by fine bin, so the writes to ``H`` are sequential)."""
    H[:] = 0.0
    k = H.shape[1]
    h = img.shape[0]
    w = img.shape[1]
    flat = img.ravel()
    step = _PI / k
    inv = 1.0 / step
    for n in range(pix.shape[0]):
        p = pix[n]
        if p < w or p >= (h - 1) * w:  # first / last image row
            continue
        x = p % w
        if x == 0 or x == w - 1:
            continue
        mag, beta = _pixel_gradient(flat, p, w, cosp[n], sinp[n], fr[n], ft[n])
        if mag < 0.0:
            continue
        _vote(H, pbin[n], beta * inv - 0.5, mag, k)
    return H


@nb.njit(cache=True, nogil=True, inline="always")
def _pixel_gradient(flat, p, w, c, s, fr, ft):
    """Central-difference gradient of interior pixel ``p`` of the flattened image (row width ``w``) in the pixel's
    own frame (radial, tangential; scaled by the lattice factors ``fr``, ``ft``) → ``(magnitude, unsigned
    orientation)``; ``(-1, 0)`` when the gradient is exactly zero (the pixel votes nothing)."""
    gxv = np.float32(flat[p + 1]) - np.float32(flat[p - 1])
    gyv = np.float32(flat[p + w]) - np.float32(flat[p - w])
    return _frame_gradient(gxv, gyv, c, s, fr, ft)


@nb.njit(cache=True, nogil=True, inline="always")
def _frame_gradient(gxv, gyv, c, s, fr, ft):
    """Image gradient ``(gxv, gyv)`` (float32) in the pixel's radial frame → ``(magnitude, unsigned orientation)``,
    ``(-1, 0)`` for a zero gradient: the arithmetic every one-pass kernel shares, so they agree bit for bit."""
    if gxv == 0.0 and gyv == 0.0:
        return -1.0, 0.0
    gr = (gxv * c + gyv * s) * fr
    gt = (gyv * c - gxv * s) * ft
    return math.sqrt(gr * gr + gt * gt), unsigned_angle(gt, gr)


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH, inline="always")
def _block_into(G, br, mm, cells2, k, cn, ncols, block, bstride, clip, eps2):
    """Normalised block (br, column mm mod ncols) of a row into ``G[br, mm]``: its L2 norm from the cells' squared
    norms ``cn``, then (``clip`` < 1) clip and renormalise (L2-Hys) — the clip and the second norm in the same pass
    as the first scaling."""
    u0 = br * bstride
    m = mm % ncols
    s2 = np.float32(0.0)
    for du in range(block):
        for dv in range(block):
            s2 += cn[u0 + du, m + dv]
    sc = np.float32(1.0 / math.sqrt(s2 + eps2))
    run = block * k  # cells2[u, m·k:(m + block)·k] is one block row of the block
    base = m * k
    g = G[br, mm]
    if clip < 1.0:
        cl = np.float32(clip)
        s2 = np.float32(0.0)
        for du in range(block):
            o = du * run
            src = cells2[u0 + du]
            for j in range(run):
                t = min(src[base + j] * sc, cl)
                g[o + j] = t
                s2 += t * t
        sc = np.float32(1.0 / math.sqrt(s2 + eps2))
        for j in range(g.shape[0]):
            g[j] *= sc
    else:
        for du in range(block):
            o = du * run
            src = cells2[u0 + du]
            for j in range(run):
                g[o + j] = src[base + j] * sc


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH, inline="always")
def _cell_row(S, cells2, cn, uu, ra, rb, edges, ncols, block, k, refl, band):
    """Cell row ``uu`` of a scan row (rings ``[ra, rb)``, columns between ``edges``) into ``cells2[uu]`` (flat
    ``(ncols + block)·k``, the first ``block`` columns repeated after the last) and its cells' squared norms
    ``cn[uu]``: the ring band's cumulative sums at the column edges, then one contiguous difference."""
    for m in range(ncols + 1):
        e = edges[m]
        o = m * k
        for c in range(k):
            band[o + c] = S[rb, e, c] - S[ra, e, c]
    row = cells2[uu]
    for j in range(ncols * k):
        row[j] = np.float32(band[j + k] - band[j])
    if refl:  # one radial flip reflects the orientation bins
        for m in range(ncols):
            o = m * k
            for c in range(k // 2):
                t = row[o + c]
                row[o + c] = row[o + k - 1 - c]
                row[o + k - 1 - c] = t
    for m in range(ncols):
        o = m * k
        q = np.float32(0.0)
        for c in range(k):
            q += row[o + c] * row[o + c]
        cn[uu, m] = q
    for m in range(block):  # wrap columns
        mm = m % ncols
        for c in range(k):
            row[(ncols + m) * k + c] = row[mm * k + c]
        cn[uu, ncols + m] = cn[uu, mm]


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH, inline="always")
def _cell_one(S, cells, cn, uu, ra, rb, e0, e1, m, ncols, block, k, refl):
    """Cell (``uu``, column ``m``) alone, as :func:`_cell_row` forms it (and its wrap copy)."""
    q = np.float32(0.0)
    for c in range(k):
        val = np.float32((S[rb, e1, c] - S[ra, e1, c]) - (S[rb, e0, c] - S[ra, e0, c]))
        cc = k - 1 - c if refl else c
        cells[uu, m, cc] = val
    for c in range(k):
        q += cells[uu, m, c] * cells[uu, m, c]
    cn[uu, m] = q
    if m < block:
        for c in range(k):
            cells[uu, ncols + m, c] = cells[uu, m, c]
        cn[uu, ncols + m] = q


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def scan_row(S, i0, i1, ncols, ncr, nca, block, bstride, clip, eps, flip_r, orient, W, b, starts, out,
             stage1, t1):
    """Linear-SVM scores of one scan row, fused: cell sums → block normalisation → dot products.

    The row's windows span rings ``[i0, i1)`` and ``nca`` of ``ncols`` equal cell columns that tile the circle
    (column m spans angle bins ``[round(m·na/ncols), round((m+1)·na/ncols))``, so any ``ncols`` works and the
    window width is not quantised to divisors of ``na``). The window starting at column ``m0`` is exactly window
    ``(i0, i1, m0·na, nca·na, flip_r, 0, ncols)`` of :func:`hog_windows` (up to float32 rounding). Each normalised
    block is formed at most once per row. Scores of the windows starting at ``starts`` go to ``out`` (float32).

    Cascade: when ``stage1`` (block-row indices) is not empty, each window is first scored on those block rows
    alone; a window whose partial score + b is below ``t1`` is rejected (score −inf) and its other blocks are
    never formed. With ``stage1`` empty every window is scored in full."""
    k = S.shape[2]
    na = S.shape[1] - 1
    nr = S.shape[0] - 1
    refl = orient and flip_r
    cells = np.empty((ncr, ncols + block, k), np.float32)
    cn = np.zeros((ncr, ncols + block), np.float32)
    edges = np.empty(ncols + 1, np.int64)
    for m in range(ncols + 1):
        edges[m] = (2 * m * na + ncols) // (2 * ncols)
    # ring range of each cell row, in reading order
    ra = np.empty(ncr, np.int64)
    rb = np.empty(ncr, np.int64)
    for u in range(ncr):
        uu = ncr - 1 - u if flip_r else u
        ra[uu] = min(max(i0 + int(math.floor(u * (i1 - i0) / ncr + 0.5)), 0), nr)
        rb[uu] = min(max(i0 + int(math.floor((u + 1) * (i1 - i0) / ncr + 0.5)), 0), nr)
    nbr = W.shape[0]
    is1 = np.zeros(nbr, np.bool_)
    for t in range(stage1.shape[0]):
        is1[stage1[t]] = True
    cascade = stage1.shape[0] > 0
    # the cell rows every window needs (those of the stage-1 block rows; all without a cascade) are formed whole;
    # the others cell by cell, for the windows that pass stage 1 only
    have_c = np.zeros((ncr, ncols), np.bool_)
    band = np.empty((ncols + 1) * k, np.float64)
    cells2 = cells.reshape(ncr, (ncols + block) * k)
    for br in range(nbr):
        if cascade and not is1[br]:
            continue
        for du in range(block):
            uu = br * bstride + du
            if have_c[uu, 0]:
                continue
            _cell_row(S, cells2, cn, uu, ra[uu], rb[uu], edges, ncols, block, k, refl, band)
            for m in range(ncols):
                have_c[uu, m] = True
    nba = W.shape[1]
    blen = W.shape[2]
    span = (nba - 1) * bstride + 1  # block columns a window spans
    ntot = ncols + span
    # normalised blocks of the row, wrapped so a window's blocks are G[br, m0 + ba·bstride] with no modulo
    G = np.empty((nbr, ntot, blen), np.float32)
    have = np.zeros((nbr, ntot), np.bool_)
    eps2 = np.float32(eps * eps)
    Gf = G.reshape(nbr, ntot * blen)
    Wf = W.reshape(nbr, nba * blen)
    # every window needs its stage-1 blocks (or, without a cascade, all): form them in one sweep
    for br in range(nbr):
        if cascade and not is1[br]:
            continue
        for mm in range(ntot):
            _block_into(G, br, mm, cells2, k, cn, ncols, block, bstride, clip, eps2)
            have[br, mm] = True
    for n in range(starts.shape[0]):
        m0 = starts[n]
        acc = np.float32(0.0)
        if cascade:
            for t in range(stage1.shape[0]):
                br = stage1[t]
                if bstride == 1:  # the window's blocks of this row are contiguous in G, as are their weights
                    wv = Wf[br]
                    gv = Gf[br, m0 * blen:(m0 + nba) * blen]
                    for j in range(nba * blen):
                        acc += wv[j] * gv[j]
                else:
                    for ba in range(nba):
                        m = m0 + ba * bstride
                        for j in range(blen):
                            acc += W[br, ba, j] * G[br, m, j]
            if acc + b < t1:
                out[n] = -np.inf
                continue
        for br in range(nbr):
            if cascade and is1[br]:
                continue
            for ba in range(nba):
                m = m0 + ba * bstride
                if not have[br, m]:
                    for du in range(block):
                        uu = br * bstride + du
                        for dv in range(block):
                            mc = (m + dv) % ncols
                            if not have_c[uu, mc]:
                                _cell_one(S, cells, cn, uu, ra[uu], rb[uu], edges[mc], edges[mc + 1], mc, ncols,
                                          block, k, refl)
                                have_c[uu, mc] = True
                    _block_into(G, br, m, cells2, k, cn, ncols, block, bstride, clip, eps2)
                    have[br, m] = True
                if bstride != 1:
                    for j in range(blen):
                        acc += W[br, ba, j] * G[br, m, j]
            if bstride == 1:  # the row's blocks are formed: one contiguous dot product
                wv = Wf[br]
                gv = Gf[br, m0 * blen:(m0 + nba) * blen]
                for j in range(nba * blen):
                    acc += wv[j] * gv[j]
        out[n] = acc + b


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def integral_image_orientations_into(S, img, pix, bstart, cosp, sinp, fr, ft, gmin=0.0):
    """Gradients, binning and the polar integral histogram in one pass, with no fine histogram in memory:
    ``S (nr + 1, na + 1, k)`` of :func:`integral` ∘ :func:`bin_image_orientations_into` (to float rounding: the
    per-pixel arithmetic is the same, its vectorised evaluation may round differently).

    ``pix`` are the lattice pixels **off the image border** (the border ones have zero gradient and vote nothing),
    in fine-bin order; fine bin q owns ``pix[bstart[q]:bstart[q + 1]]`` (``bstart (nr·na + 1,)``). Ring by ring:
    the ring's pixel gradients gathered into two contiguous buffers, every pixel's magnitude and orientation from
    them (:func:`_ring_orientations`, one branch-free loop the compiler vectorises), then each bin's votes summed
    in pixel order and the running sums of the integral updated."""
    nr = S.shape[0] - 1
    na = S.shape[1] - 1
    k = S.shape[2]
    w = img.shape[1]
    flat = img.ravel()
    inv = 1.0 / (_PI / k)
    mags, poss, acc, row = _ring_buffers(bstart, nr, na, k)
    gxr = np.empty(mags.shape[0], np.float32)
    gyr = np.empty(mags.shape[0], np.float32)
    S[0, :, :] = 0.0
    for i in range(nr):
        n0 = bstart[i * na]
        n1 = bstart[(i + 1) * na]
        for n in range(n0, n1):
            p = pix[n]
            gxr[n - n0] = np.float32(flat[p + 1]) - np.float32(flat[p - 1])
            gyr[n - n0] = np.float32(flat[p + w]) - np.float32(flat[p - w])
        _ring_orientations(gxr, gyr, cosp, sinp, fr, ft, n0, n1, inv, mags, poss, gmin)
        _ring_votes(S, i, bstart, n0, mags, poss, acc, row)
    return S

@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def colour_gradient_image_into(img, gx, gy):
    """Dalal–Triggs colour gradient of an 8-bit (h, w, 3) frame into float32 ``gx, gy (h, w)``: at each interior
    pixel the central differences of the channel with the largest squared magnitude (the lowest channel index on
    ties; integer arithmetic, so the choice is exact and equals ``colour_gradients``); the border pixels are left
    as they are. Row by row over contiguous memory, so it vectorises; with the gather of
    :func:`integral_gradient_orientations_into` after it, it replaced picking the channel pixel by pixel inside
    the ring loop (one A/B on a 640² frame: 8.3 → 6.7–7.1 ms; the VM's run-to-run noise is ±15 %)."""
    h = img.shape[0]
    w = img.shape[1]
    for y in range(1, h - 1):
        a = img[y]
        up = img[y - 1]
        dn = img[y + 1]
        gxr = gx[y]
        gyr = gy[y]
        for x in range(1, w - 1):
            bx = np.int32(a[x + 1, 0]) - np.int32(a[x - 1, 0])
            by = np.int32(dn[x, 0]) - np.int32(up[x, 0])
            bm = bx * bx + by * by
            for ch in range(1, 3):
                cx = np.int32(a[x + 1, ch]) - np.int32(a[x - 1, ch])
                cy = np.int32(dn[x, ch]) - np.int32(up[x, ch])
                m = cx * cx + cy * cy
                better = m > bm
                bx = cx if better else bx
                by = cy if better else by
                bm = m if better else bm
            gxr[x] = np.float32(bx)
            gyr[x] = np.float32(by)


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def integral_colour_orientations_into(S, img, pix, bstart, cosp, sinp, fr, ft, gmin, gx, gy):
    """:func:`integral_image_orientations_into` for an 8-bit (h, w, 3) colour frame: each lattice pixel's gradient
    from its channel with the largest central-difference gradient (Dalal & Triggs's colour HOG, the rule of
    ``colour_gradients``; :func:`colour_gradient_image_into`), then the same frame rotation, orientation, vote and
    running sums (:func:`integral_gradient_orientations_into`). Equal channels give
    :func:`integral_image_orientations_into` of one channel bit for bit; any frame gives
    :func:`integral_gradient_orientations_into` of ``colour_gradients(img)`` bit for bit. ``pix`` are flat pixel
    indices ``y·w + x`` off the image border, as for the gray kernel. ``gx, gy``: float32 (h, w) buffers for the
    gradient images (their border pixels are never read, so any values there do)."""
    colour_gradient_image_into(img, gx, gy)
    return integral_gradient_orientations_into(S, gx, gy, pix, bstart, cosp, sinp, fr, ft, gmin)


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def integral_gradient_orientations_into(S, gx, gy, pix, bstart, cosp, sinp, fr, ft, gmin=0.0):
    """:func:`integral_image_orientations_into` from precomputed gradient images ``gx, gy`` (float32, e.g.
    ``colour_gradients``): the reference the fused colour kernel is checked against bit for bit."""
    nr = S.shape[0] - 1
    na = S.shape[1] - 1
    k = S.shape[2]
    fx = gx.ravel()
    fy = gy.ravel()
    inv = 1.0 / (_PI / k)
    mags, poss, acc, row = _ring_buffers(bstart, nr, na, k)
    gxr = np.empty(mags.shape[0], np.float32)
    gyr = np.empty(mags.shape[0], np.float32)
    S[0, :, :] = 0.0
    for i in range(nr):
        n0 = bstart[i * na]
        n1 = bstart[(i + 1) * na]
        for n in range(n0, n1):
            p = pix[n]
            gxr[n - n0] = np.float32(fx[p])
            gyr[n - n0] = np.float32(fy[p])
        _ring_orientations(gxr, gyr, cosp, sinp, fr, ft, n0, n1, inv, mags, poss, gmin)
        _ring_votes(S, i, bstart, n0, mags, poss, acc, row)
    return S


@nb.njit(cache=True, nogil=True, inline="always")
def _frame_gradient_nb(gxv, gyv, c, s, fr, ft):
    """:func:`_frame_gradient` without a branch: magnitude −1 (no vote) for a zero gradient."""
    gr = (gxv * c + gyv * s) * fr
    gt = (gyv * c - gxv * s) * ft
    zero = gxv == 0.0 and gyv == 0.0
    return (-1.0 if zero else math.sqrt(gr * gr + gt * gt)), unsigned_angle(gt, gr)


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH, inline="always")
def _unsigned_angle_sel(gt, gr):
    """:func:`unsigned_angle` with no early return (a zero gradient divides by 1 instead and gives 0 all the
    same), so a loop calling it has no control flow and vectorises; the arithmetic is otherwise the same."""
    neg = gt < 0.0
    gr = -gr if neg else gr
    ax = abs(gr)
    ay = abs(gt)
    swap = ay > ax
    hi = max(ax, ay)
    z = min(ax, ay) / (hi if hi > 0.0 else 1.0)
    return _octant_angle(z, swap, gr)


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def _ring_orientations(gx, gy, cosp, sinp, fr, ft, n0, n1, inv, mags, poss, gmin):
    """Magnitude and orientation-vote position of the lattice pixels ``n0 .. n1 - 1`` (one ring) from their image
    gradients ``gx/gy[n - n0]`` (float32): the pixel's frame rotation and Jacobian factors, the magnitude (−1, no
    vote, for a zero gradient) into ``mags[n - n0]`` and ``unsigned orientation · inv − ½`` into ``poss``.
    Magnitudes below ``gmin`` do not vote either (the descriptors' gradient floor: on a smoothed frame, flat
    walls keep faint but coherent ramps from the 8-bit steps, which block normalisation would blow up to full
    strength). One compiled loop without branches, shared by every one-pass kernel (so they agree bit for bit),
    which the compiler vectorises."""
    for n in range(n0, n1):
        j = n - n0
        gxv = gx[j]
        gyv = gy[j]
        c = cosp[n]
        s = sinp[n]
        gr = (gxv * c + gyv * s) * fr[n]
        gt = (gyv * c - gxv * s) * ft[n]
        zero = (gxv == 0.0) & (gyv == 0.0)
        m = math.sqrt(gr * gr + gt * gt)
        mags[j] = -1.0 if zero or m < gmin else m
        poss[j] = _unsigned_angle_sel(gt, gr) * inv - 0.5


@nb.njit(cache=True, nogil=True, inline="always")
def _ring_buffers(bstart, nr, na, k):
    """Per-ring scratch of the one-pass kernels: magnitudes and vote positions (longest ring), bin accumulator,
    running row sums."""
    maxn = 1
    for i in range(nr):
        maxn = max(maxn, bstart[(i + 1) * na] - bstart[i * na])
    return np.empty(maxn, np.float64), np.empty(maxn, np.float64), np.zeros(k, np.float64), np.zeros(k, np.float64)


@nb.njit(cache=True, nogil=True, inline="always")
def _ring_votes(S, i, bstart, n0, mags, poss, acc, row):
    """Ring ``i`` of the integral from its pixels' magnitudes and vote positions (``mags/poss[n - n0]``): each
    fine bin's votes summed in pixel order, then the running sums."""
    na = S.shape[1] - 1
    k = S.shape[2]
    for c in range(k):
        row[c] = 0.0
        S[i + 1, 0, c] = 0.0
    for a in range(na):
        q = i * na + a
        for c in range(k):
            acc[c] = 0.0
        for n in range(bstart[q], bstart[q + 1]):
            mag = mags[n - n0]
            if mag < 0.0:
                continue
            _acc_vote(acc, poss[n - n0], mag, k)
        for c in range(k):
            row[c] += acc[c]
            S[i + 1, a + 1, c] = S[i, a + 1, c] + row[c]


@nb.njit(cache=True, nogil=True, inline="always")
def _acc_vote(acc, pos, mag, k):
    """:func:`_vote` into one fine bin's accumulator ``acc (k,)``."""
    b0 = int(math.floor(pos))
    f = pos - b0
    b1 = b0 + 1
    if b0 < 0:
        b0 += k
    if b1 >= k:
        b1 -= k
    acc[b0] += mag * (1.0 - f)
    acc[b1] += mag * f


# ------------------------------------------------------------------------------- the whole scan in one call
@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def _row_cells_sel(S, edges, bnd, ncols, ncr, k, block, span, flip_r, refl, BB, CT, CN, sel):
    """The cells of one scan row at the cell rows ``uu`` with ``sel[uu]`` (all of them for the full scan), bin
    planes with the columns contiguous: ``CT[uu, c, m]`` for cell row ``uu``, bin ``c`` (reflected on a radial
    flip), cell column ``m < ncols``, then ``block + span`` wrap copies of the first columns, and the cells' squared
    norms ``CN[uu, m]`` (same wrap). Ring boundary ``u`` (``bnd[u]``) is read at most once at the column edges,
    bin-major, and shared by the two cell rows it separates (``BB``: two ``(k, ncols + 1)`` float64 buffers); each
    cell is ``float32((S[b1, e1] − S[b0, e1]) − (S[b1, e0] − S[b0, e0]))``, the arithmetic of :func:`scan_row`'s
    cells."""
    have = -1  # the reading-order boundary whose band BB[have % 2] holds
    for u in range(ncr):
        uu = ncr - 1 - u if flip_r else u
        if not sel[uu]:
            continue
        prev = BB[u % 2]
        cur = BB[(u + 1) % 2]
        if have != u:
            z = bnd[u]
            for m in range(ncols + 1):
                e = edges[m]
                for c in range(k):
                    prev[c, m] = S[z, e, c]
        z = bnd[u + 1]
        for m in range(ncols + 1):
            e = edges[m]
            for c in range(k):
                cur[c, m] = S[z, e, c]
        have = u + 1
        nrm = CN[uu]
        for m in range(ncols):
            nrm[m] = 0.0
        for c in range(k):
            cc = cur[c]
            pc = prev[c]
            row = CT[uu, k - 1 - c if refl else c]
            for m in range(ncols):  # prev is not overwritten: the next selected cell row may need cur as its prev
                v = np.float32((cc[m + 1] - pc[m + 1]) - (cc[m] - pc[m]))
                row[m] = v
                nrm[m] += v * v
        for i in range(block + span):
            mm = i % ncols
            for c in range(k):
                CT[uu, c, ncols + i] = CT[uu, c, mm]
            nrm[ncols + i] = nrm[mm]


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def _cascade_row(S, edges, bnd, ncols, ncr, k, block, bstride, span, flip_r, refl, BB, CT, CN, need1, Wr, order_br,
                 n1, nbr, nba, blen, hys, cl, eps2, sc, q, R, b, t1, starts, out, cmark, bmark, pos):
    """One scan row with the cascade, scores into ``out`` (−inf for a window rejected at stage 1): the cells of
    the stage-1 block rows and their blocks at every column (:func:`_row_cells_sel`, :func:`_block_row_values`,
    :func:`_accumulate_block_row`); then, for the windows that pass ``t1``, the other cell rows only at the cell
    columns those windows cover and the other block rows only at their block columns, gathered into one compact
    matrix per block row (one matrix product each). Columns are extended (``ncols + i`` is column ``i`` again),
    so a window across θ = 0 needs no modulo. The same arithmetic as the full row, so the same scores up to
    float32 rounding."""
    nw = starts.shape[0]
    _row_cells_sel(S, edges, bnd, ncols, ncr, k, block, span, flip_r, refl, BB, CT, CN, need1)
    for m in range(ncols):
        R[m] = 0.0
    T = np.empty((blen, ncols), np.float32)
    D = np.empty((nba, ncols), np.float32)
    for pi in range(n1):
        br = order_br[pi]
        _block_row_values(CT, CN, br * bstride, ncols, block, k, hys, cl, eps2, sc, q, T)
        _accumulate_block_row(Wr[br], T, D, q, hys, ncols, nba, bstride, R)
    nx = ncols + span + block - 1
    for x in range(nx):
        bmark[x] = False
        cmark[x] = False
    npass = 0
    pass_ = np.zeros(nw, np.bool_)
    for n in range(nw):
        m0 = starts[n]
        if R[m0] + b >= t1:
            pass_[n] = True
            npass += 1
            for m in range(m0, m0 + span):
                bmark[m] = True
            for x in range(m0, m0 + span + block - 1):
                cmark[x] = True
    if npass == 0:
        for n in range(nw):
            out[n] = -np.inf
        return
    ncx = 0
    for x in range(nx):
        if cmark[x]:
            ncx += 1
    cidx = np.empty(ncx, np.int64)
    ncx = 0
    for x in range(nx):
        if cmark[x]:
            cidx[ncx] = x
            ncx += 1
    # the other cell rows at the marked cell columns (extended column x is cell x mod ncols)
    for u in range(ncr):
        uu = ncr - 1 - u if flip_r else u
        if need1[uu]:
            continue
        z0 = bnd[u]
        z1 = bnd[u + 1]
        for xi in range(ncx):
            x = cidx[xi]
            mc = x % ncols
            e0 = edges[mc]
            e1 = edges[mc + 1]
            nrm = np.float32(0.0)
            for c in range(k):
                v = np.float32((S[z1, e1, c] - S[z0, e1, c]) - (S[z1, e0, c] - S[z0, e0, c]))
                CT[uu, k - 1 - c if refl else c, x] = v
                nrm += v * v
            CN[uu, x] = nrm
    nn = 0
    for m in range(nx):
        if bmark[m]:
            pos[m] = nn
            nn += 1
    idx = np.empty(nn, np.int64)
    for m in range(nx):
        if bmark[m]:
            idx[pos[m]] = m
    Tc = np.empty((blen, nn), np.float32)
    Dc = np.empty((nba, nn), np.float32)
    for pi in range(n1, nbr):
        br = order_br[pi]
        u0 = br * bstride
        for t in range(nn):
            sc[t] = 0.0
        for du in range(block):
            nrm = CN[u0 + du]
            for dv in range(block):
                for t in range(nn):
                    sc[t] += nrm[idx[t] + dv]
        for t in range(nn):
            sc[t] = np.float32(1.0) / np.sqrt(sc[t] + eps2)
            q[t] = 0.0
        j = 0
        for du in range(block):
            for dv in range(block):
                for c in range(k):
                    src = CT[u0 + du, c]
                    dst = Tc[j]
                    if hys:
                        for t in range(nn):
                            v = min(src[idx[t] + dv] * sc[t], cl)
                            q[t] += v * v
                            dst[t] = v
                    else:
                        for t in range(nn):
                            dst[t] = src[idx[t] + dv] * sc[t]
                    j += 1
        if hys:
            for t in range(nn):
                q[t] = np.float32(1.0) / np.sqrt(q[t] + eps2)
        np.dot(Wr[br], Tc, Dc)
        for n in range(nw):
            if not pass_[n]:
                continue
            m0 = starts[n]
            acc = np.float32(0.0)
            for ba in range(nba):
                t = pos[m0 + ba * bstride]
                acc += Dc[ba, t] * q[t] if hys else Dc[ba, t]
            R[m0] += acc
    for n in range(nw):
        out[n] = R[starts[n]] + b if pass_[n] else -np.inf


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def _block_row_values(CT, CN, u0, ncols, block, k, hys, cl, eps2, sc, q, T):
    """The normalised blocks of one block row (cell rows ``u0 … u0 + block − 1``) at every block column ``m <
    ncols``, one row of ``T`` per block dimension ``j = (du·block + dv)·k + c`` (the weights' order): L2-scaled,
    and with ``hys`` clipped at ``cl``, with the inverse of the second norm (L2-Hys) left in ``q[m]`` for the caller
    to apply to the dot products. Every loop runs along the columns (vectorised)."""
    for m in range(ncols):
        sc[m] = 0.0
    for du in range(block):
        nrm = CN[u0 + du]
        for dv in range(block):
            for m in range(ncols):
                sc[m] += nrm[m + dv]
    for m in range(ncols):
        sc[m] = np.float32(1.0) / np.sqrt(sc[m] + eps2)
        q[m] = 0.0
    j = 0
    for du in range(block):
        for dv in range(block):
            for c in range(k):
                src = CT[u0 + du, c, dv:dv + ncols]
                dst = T[j]
                if hys:
                    for m in range(ncols):
                        t = min(src[m] * sc[m], cl)
                        dst[m] = t
                        q[m] += t * t
                else:
                    for m in range(ncols):
                        dst[m] = src[m] * sc[m]
                j += 1
    if hys:
        for m in range(ncols):
            q[m] = np.float32(1.0) / np.sqrt(q[m] + eps2)


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def _accumulate_block_row(Wb, T, D, q, hys, ncols, nba, bstride, R):
    """Adds one block row's share to the score of the window at every start column: ``D = Wb @ T`` (one matrix
    product: block column m's dot product with each of the ``nba`` weight blocks), scaled by ``q`` under L2-Hys,
    and ``R[m0] += Σ_ba D[ba, (m0 + ba·bstride) mod ncols]``."""
    np.dot(Wb, T, D)
    for ba in range(nba):
        d = D[ba]
        if hys:
            for m in range(ncols):
                d[m] *= q[m]
        off = ba * bstride
        lim = ncols - off if off < ncols else 0
        for m in range(lim):
            R[m] += d[m + off]
        for m in range(lim, ncols):
            R[m] += d[(m + off) % ncols]


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def scan_rows_into(S, rows, offsets, starts, ncr, nca, block, bstride, clip, eps, flip_r, orient, W, row_w, b,
                   stage1, t1, out):
    """Every row of a scan in one call: the scores of :func:`scan_row` for row ``r`` (``rows[r] = (i0, i1,
    ncols, ·)``, windows ``offsets[r]:offsets[r + 1]`` of ``starts`` / ``out``), up to float32 rounding.
    ``W (M, nbr, nba, blen)``: weight sets; row ``r`` is scored with ``W[row_w[r]]`` (one set for a plain model,
    a view-blended model's template at each row's viewing coordinate).

    Laid out for the vector unit: a row's cells are formed once, bin plane by bin plane with the columns
    contiguous (:func:`_row_cells_sel`); each block row's normalised blocks at every block column likewise
    (:func:`_block_row_values`); their dot products with the weights are one matrix product per block row, and a
    window's score is a sum of shifted rows of it (:func:`_accumulate_block_row`). So the work is per column,
    not per window: the window at every start column is scored, and ``out`` takes those at ``starts``.

    Cascade (``stage1`` not empty): the stage-1 block rows are summed first at every column and a window whose
    partial score + b is below ``t1`` scores −inf, as in :func:`scan_row`. The other cell rows and block rows are
    then formed only at the columns the surviving windows cover, packed into one compact matrix per block row
    (:func:`_cascade_row`), so the matrix products stay contiguous; a row with no survivor stops after stage 1.
    (About a quarter of the demo model's windows pass stage 1 and they cover ≈ 45 % of the block columns; this
    layout took the fused call from ≈ 21.6 to ≈ 15.4 ms per colour 640² frame in one A/B run, identical pass
    sets, scores equal to 3e-6.) Rows are visited in order of their inner ring."""
    k = S.shape[2]
    na = S.shape[1] - 1
    nr = S.shape[0] - 1
    refl = orient and flip_r
    nbr = W.shape[1]
    nba = W.shape[2]
    blen = W.shape[3]
    span = (nba - 1) * bstride + 1
    maxc = 1
    for r in range(rows.shape[0]):
        maxc = max(maxc, rows[r, 2])
    ext = maxc + span + block
    CT = np.zeros((ncr, k, ext), np.float32)
    CN = np.zeros((ncr, ext), np.float32)
    sc = np.empty(ext, np.float32)
    q = np.empty(ext, np.float32)
    R = np.empty(ext, np.float32)
    P1 = np.empty(ext, np.float32)
    edges = np.empty(maxc + 1, np.int64)
    BB = np.empty((2, k, maxc + 1), np.float64)
    bnd = np.empty(ncr + 1, np.int64)
    is1 = np.zeros(nbr, np.bool_)
    for t in range(stage1.shape[0]):
        is1[stage1[t]] = True
    cascade = stage1.shape[0] > 0
    order_br = np.empty(nbr, np.int64)  # stage-1 block rows first
    n1 = 0
    for br in range(nbr):
        if is1[br]:
            order_br[n1] = br
            n1 += 1
    p = n1
    for br in range(nbr):
        if not is1[br]:
            order_br[p] = br
            p += 1
    eps2 = np.float32(eps * eps)
    cl = np.float32(clip)
    hys = clip < 1.0
    need1 = np.zeros(ncr, np.bool_)  # the cell rows of the stage-1 block rows
    allrows = np.ones(ncr, np.bool_)
    for t in range(stage1.shape[0]):
        for du in range(block):
            need1[stage1[t] * bstride + du] = True
    cmark = np.zeros(ext, np.bool_)
    bmark = np.zeros(ext, np.bool_)
    pos = np.empty(ext, np.int64)
    order = np.argsort(rows[:, 0], kind="mergesort")
    for ri in range(rows.shape[0]):
        r = order[ri]
        i0 = rows[r, 0]
        i1 = rows[r, 1]
        ncols = rows[r, 2]
        o0 = offsets[r]
        nw = offsets[r + 1] - o0
        if nw == 0:
            continue
        Wr = W[row_w[r]]
        for m in range(ncols + 1):
            edges[m] = (2 * m * na + ncols) // (2 * ncols)
        for u in range(ncr + 1):
            bnd[u] = min(max(i0 + int(math.floor(u * (i1 - i0) / ncr + 0.5)), 0), nr)
        if cascade and n1 < nbr:  # stage 1 on every column, the other block rows on the survivors' columns only
            _cascade_row(S, edges, bnd, ncols, ncr, k, block, bstride, span, flip_r, refl, BB, CT, CN, need1, Wr,
                         order_br, n1, nbr, nba, blen, hys, cl, eps2, sc, q, R, b, t1, starts[o0:o0 + nw],
                         out[o0:o0 + nw], cmark, bmark, pos)
            continue
        _row_cells_sel(S, edges, bnd, ncols, ncr, k, block, span, flip_r, refl, BB, CT, CN, allrows)
        for m in range(ncols):
            R[m] = 0.0
        T = np.empty((blen, ncols), np.float32)
        D = np.empty((nba, ncols), np.float32)
        alive = True
        for pi in range(nbr):
            if cascade and pi == n1:  # stage 1 summed: keep the partial scores; stop if no window passes
                alive = False
                for m in range(ncols):
                    P1[m] = R[m]
                for n in range(nw):
                    if R[starts[o0 + n]] + b >= t1:
                        alive = True
                        break
                if not alive:
                    break
            br = order_br[pi]
            _block_row_values(CT, CN, br * bstride, ncols, block, k, hys, cl, eps2, sc, q, T)
            _accumulate_block_row(Wr[br], T, D, q, hys, ncols, nba, bstride, R)
        if cascade and n1 == nbr:
            for m in range(ncols):
                P1[m] = R[m]
        for n in range(nw):
            m0 = starts[o0 + n]
            if cascade and (not alive or P1[m0] + b < t1):
                out[o0 + n] = -np.inf
            else:
                out[o0 + n] = R[m0] + b


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def hog_scores(S, windows, ncr, nca, block, stride, clip, eps, w, b):
    """Linear scores ``hog_windows(S, windows, …) @ w + b`` (float64 ``(M,)``) without the descriptor matrix: each
    window's cells (:func:`_cells`), and per block its L2 norm from the cells' squared norms, the clipped values'
    dot product with the block's slice of ``w`` and their second norm in one pass, the block's term that dot
    product over the second norm (L2-Hys, ``clip`` < 1) or the L2-scaled dot product (``clip`` ≥ 1). The same
    values as the descriptor route up to float rounding (float64 throughout here)."""
    return hog_scores_rows(S, windows, ncr, nca, block, stride, clip, eps, w.reshape(1, w.shape[0]),
                           np.zeros(windows.shape[0], np.int64), b)


@nb.njit(cache=True, nogil=True, fastmath=FASTMATH)
def hog_scores_rows(S, windows, ncr, nca, block, stride, clip, eps, Wm, widx, b):
    """:func:`hog_scores` with a weight vector per window: window ``m`` is scored with ``Wm[widx[m]]`` (a
    view-blended model's template at each window's viewing coordinate)."""
    k = S.shape[2]
    nbr = (ncr - block) // stride + 1
    nba = (nca - block) // stride + 1
    blen = block * block * k
    out = np.empty(windows.shape[0], np.float64)
    cells = np.zeros((ncr, nca, k), np.float64)
    cn = np.zeros((ncr, nca), np.float64)
    e2 = eps * eps
    for m in range(windows.shape[0]):
        w = Wm[widx[m]]
        _cells(S, windows[m], ncr, nca, True, cells)
        for u in range(ncr):
            for v in range(nca):
                q = 0.0
                for c in range(k):
                    q += cells[u, v, c] * cells[u, v, c]
                cn[u, v] = q
        acc = 0.0
        o = 0
        for br in range(nbr):
            for ba in range(nba):
                s1 = 0.0
                for u in range(block):
                    for v in range(block):
                        s1 += cn[br * stride + u, ba * stride + v]
                sc = 1.0 / math.sqrt(s1 + e2)
                d = 0.0
                s2 = 0.0
                j = o
                for u in range(block):
                    for v in range(block):
                        cell = cells[br * stride + u, ba * stride + v]
                        if clip < 1.0:
                            for c in range(k):
                                t = min(cell[c] * sc, clip)
                                d += t * w[j + c]
                                s2 += t * t
                        else:
                            for c in range(k):
                                d += cell[c] * w[j + c]
                        j += k
                if clip < 1.0:
                    acc += d / math.sqrt(s2 + e2)
                else:
                    acc += d * sc
                o += blen
        out[m] = acc + b
    return out
