"""Mirror-rim mode: the circular mirror boundary and the blind centre disc from ordinary frames (no board).

1. **Mean frame**: the temporal mean of up to ``MAX_FRAMES`` frames (moving people blur away, the fixed rim stays).
2. **Scene extent**: the mirrored scene has texture that is not rotationally symmetric; the mirror's outer zone
   (reflecting the black housing, or a featureless background beyond the room), a bevel ring and the housing are
   rings about the centre. The tangential gradient energy about the current centre (:func:`tangential_texture_map`)
   ignores rings; the scene's extent is the innermost of the strongest steps log(texture inside / texture outside)
   of its median-over-angles profile (in-frame samples only, so a rim that leaves the frame is judged on the arc
   that is visible; a floor keeps steps between textureless zones from counting).
3. **Concentric circular edges** from just inside the scene's extent to ``RIM_SEARCH[1]`` × it: per-ray radial
   intensity edges (several per ray), sequential RANSAC of one polarity each (:func:`rim_candidates`); each circle's
   support is the fraction of its in-frame rays that have an edge of its polarity on it.
4. **The rim**. (a) *Blank outside* (:func:`choose_blank_rim`): outside the mirror there is only the housing or a
   featureless background (often black); a plain thermal wall or the cold ceiling seen in the mirror's outer zone
   says nothing about where the mirror ends. Among the consistent circles from just inside the scene's extent (at
   most ``BLANK_SEARCH_LO`` of the frame) to the frame's limit, those whose whole in-frame outside is plain
   (:func:`outside_blank`: spread of the outside about a plane plus a smooth radial trend, against the circle's own
   step), the outermost; a fainter last step just outside it (a dark band between a bright wall and the black
   outside) replaces it (:func:`refine_blank_rim`). (b) Otherwise — a housing, bevel or textured surround shows
   (:func:`choose_rim`) — among the circles up to ``RIM_SEARCH[1]`` × the scene's extent nearly as consistent as the
   best, the innermost one whose inside band is textureless (beyond the scene: the mirror's edge outside a reflected
   band), else the innermost; (b) also wins over (a) when the zone between them is a bevel and housing in front of a
   blank surround (:func:`housing_rings`: a further circle between, rotationally uniform up to the noise). The
   centre is iterated (``RIM_ITERS`` rounds) and the fit's residual RMS is reported. A frame without scene texture
   (a plain disc) uses the isotropic texture step for (b).
5. **Blind disc**: the strongest radial edge inside ``INNER_MAX_FRAC`` of the rim radius, RANSAC circle with its
   centre constrained near the rim centre; no consistent circle → ``r_min = 0``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...errors import InputDataError

MAX_FRAMES = 60  # frames averaged from a video / folder
N_RAYS = 720  # rays cast from the provisional centre
EDGE_QUANTILE = 0.9  # blind disc: an edge must be in the top 10 % of its ray's gradient values ...
EDGE_GLOBAL_FRAC = 0.15  # ... and above this fraction of the strongest edge of the image
RANSAC_ITERS = 400
RANSAC_TOL_PX = 3.0
INNER_MAX_FRAC = 0.5  # the blind disc lies inside this fraction of the rim radius
INNER_MIN_INLIERS = 0.3  # fraction of the rays that must agree on the blind disc
TEXTURE_BOX = 9  # px, box of the local texture energy (mirrored scene vs housing / plain background)
STEP_BAND = 0.12  # texture bands each side of a candidate rim radius, as a fraction of the radius ...
STEP_GAP = 0.015  # ... leaving out this fraction each side (the rim edge itself)
RIM_SEARCH = (0.92, 1.3)  # the rim is searched between these fractions of the mirrored scene's extent
SCENE_FLOOR = 0.1  # floor of the scene's texture step (_profile_step), x the frame's median tangential texture
SCENE_TIE = 0.8  # scene steps within this fraction of the strongest: the innermost is the scene's extent
SCENE_MIN_CONTRAST = math.log(1.5)  # weaker tangential-texture step: no textured scene, use the isotropic texture
PEAKS_PER_RAY = 8  # edge points kept per ray (local maxima of |dI/dr| ...)
PEAK_REL = 0.2  # ... of at least this fraction of the ray's strongest)
BORDER_PX = 3.0  # edge points this close to the frame edge are not used
N_CIRCLES = 6  # concentric circles found by sequential RANSAC
CIRCLE_TIE = 0.85  # support >= this x the best circle's: as consistent; the innermost such circle is the rim
LINE_FRAC = 0.025  # opposite edges this close (x radius) are the two sides of one thin line at the rim
CENTRE_TOL = (0.2, 0.05)  # candidate circle centres within this x radius of the current centre (first, later rounds)
RIM_ITERS = 6  # centre re-estimation rounds
BLANK_SUPPORT = 0.6  # a circle supported on at least this fraction of its in-frame rays can be the edge of a blank
BLANK_RATIO = 0.25  # outside blank: spread of the outside (q90 |residual of a plane fit|) <= this x the circle's step
BLANK_PEAK_REL = 0.05  # edge points of the blank-outside search (a faint last step to the blank counts)
BLANK_STEP = (0.01, 0.03)  # the circle's step: bands of this width (x r, >= 5 px) this far (x r, >= 3 px) each side
BLANK_REFINE = (0.05, 0.02)  # a fainter last step to the blank: searched up to this x r outside (centre within x r)
BLANK_REFINE_SUPPORT = 0.4  # ... supported on this fraction of its rays (a faint step, partly lost in noise)
BLANK_REFINE_REL = 0.1  # ... its edge points at least this x the rim's median edge magnitude (noise on a blank is not)
BLANK_RADIAL = 2  # degree of the smooth radial trend allowed outside (a halo's recovery, a soft fall-off)
HOUSING_UNIFORM = 0.05  # bevel + housing between the mirror and a blank surround: circular spread <= this x the step
BLANK_SEARCH_LO = 0.5  # the blank-outside search starts at most at this x the frame's half short side
BLANK_SUB = 4  # px, subsampling of the frame for the outside statistics
BLANK_MIN_SAMPLES = 100  # fewer outside (or step band) samples: the outside cannot be judged


def _video_frames(path: Path, limit: int) -> list:
    """Up to ``limit`` grey frames (float32) spread evenly over one video."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InputDataError(f"{path}: cannot open as a video or image; give frames, an image or a video")
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    idx = set(np.linspace(0, max(n - 1, 0), min(limit, max(n, 1))).astype(int).tolist()) if n > 0 else None
    frames = []
    i = 0
    while True:
        ok, fr = cap.read()
        if not ok:
            break
        if idx is None or i in idx:
            g = fr if fr.ndim == 2 else cv2.cvtColor(fr, cv2.COLOR_BGR2GRAY)
            frames.append(g.astype(np.float32))
        i += 1
        if len(frames) >= limit:
            break
    cap.release()
    if not frames:
        raise InputDataError(f"{path}: the video has no readable frames")
    return frames


def mean_frame(path) -> np.ndarray:
    """Grey temporal mean (float32) of a video, an image, a folder of images, or a folder of videos of one camera
    (the nightly layout: frames spread over its videos; a folder with both reads its images)."""
    import cv2

    from ...io.frames import VIDEO_EXTS
    from .corners import IMAGE_EXTS, list_images

    path = Path(path)
    frames = []
    if path.is_dir():
        files = list_images(path)
        if not files:
            videos = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in VIDEO_EXTS)
            if not videos:
                raise InputDataError(f"{path}: no images ({', '.join(IMAGE_EXTS)}) or videos "
                                     f"({', '.join(VIDEO_EXTS)}) in the folder; give frames or a video")
            videos = videos[:: max(1, len(videos) // MAX_FRAMES)][:MAX_FRAMES]
            per = max(1, MAX_FRAMES // len(videos))
            for v in videos:
                frames.extend(_video_frames(v, per))
        else:
            step = max(1, len(files) // MAX_FRAMES)
            for p in files[::step][:MAX_FRAMES]:
                img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
                if img is None:
                    raise InputDataError(f"{p}: cannot read the image; remove or convert it")
                frames.append(img.astype(np.float32))
    elif path.suffix.lower() in IMAGE_EXTS:
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputDataError(f"{path}: cannot read the image")
        frames.append(img.astype(np.float32))
    else:
        frames = _video_frames(path, MAX_FRAMES)
    shapes = {f.shape for f in frames}
    if len(shapes) > 1:
        raise InputDataError(f"{path}: frames of different sizes {sorted(shapes)}; give frames of one camera")
    return np.mean(frames, axis=0)


def _radial_gradient(img: np.ndarray):
    import cv2

    sm = cv2.GaussianBlur(img, (0, 0), 2.0)
    gx = cv2.Sobel(sm, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(sm, cv2.CV_32F, 0, 1, ksize=3)
    return gx, gy


def _sample(img, xs, ys):
    import cv2

    return cv2.remap(img, xs.astype(np.float32), ys.astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)


def _ray_edges(gx, gy, centre, r_lo, r_hi, outermost: bool, gmax: float):
    """Per ray, the outermost (or strongest) radial edge between r_lo and r_hi → points (M, 2)."""
    th = np.linspace(0, 2 * math.pi, N_RAYS, endpoint=False)
    r = np.arange(max(1.0, r_lo), r_hi, 0.5)
    if r.size < 3:
        return np.zeros((0, 2))
    ct, st = np.cos(th)[:, None], np.sin(th)[:, None]
    xs = centre[0] + r[None] * ct
    ys = centre[1] + r[None] * st
    g = np.abs(_sample(gx, xs, ys) * ct + _sample(gy, xs, ys) * st)
    h, w = gx.shape
    inside = (xs >= 1) & (xs <= w - 2) & (ys >= 1) & (ys <= h - 2)
    g = np.where(inside, g, 0.0)
    pts = []
    for i in range(N_RAYS):
        gi = g[i]
        if not inside[i].any():
            continue
        thr = max(np.quantile(gi[inside[i]], EDGE_QUANTILE), EDGE_GLOBAL_FRAC * gmax)
        # local maxima above the threshold
        pk = np.nonzero((gi[1:-1] >= thr) & (gi[1:-1] >= gi[:-2]) & (gi[1:-1] >= gi[2:]))[0] + 1
        if pk.size == 0:
            continue
        k = pk[-1] if outermost else pk[np.argmax(gi[pk])]
        pts.append((xs[i, k], ys[i, k]))
    return np.array(pts).reshape(-1, 2)


def fit_circle_lsq(pts: np.ndarray) -> tuple[float, float, float]:
    """Algebraic (Kåsa) circle fit → (cx, cy, r)."""
    x, y = pts[:, 0], pts[:, 1]
    A = np.stack([x, y, np.ones_like(x)], axis=1)
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    cx, cy = sol[0] / 2, sol[1] / 2
    return float(cx), float(cy), float(math.sqrt(max(sol[2] + cx * cx + cy * cy, 0.0)))


def fit_circle_ransac(pts: np.ndarray, rng: np.random.Generator, tol: float = RANSAC_TOL_PX,
                      centre_near=None, centre_tol=None):
    """RANSAC circle (three-point hypotheses) then least squares on the inliers → ((cx, cy, r), inlier mask)."""
    n = len(pts)
    if n < 3:
        return None, np.zeros(n, bool)
    best_inl = None
    for _ in range(RANSAC_ITERS):
        i = rng.choice(n, 3, replace=False)
        try:
            cx, cy, r = fit_circle_lsq(pts[i])
        except np.linalg.LinAlgError:
            continue
        if not np.isfinite(r) or r <= 0:
            continue
        if centre_near is not None and math.hypot(cx - centre_near[0], cy - centre_near[1]) > centre_tol:
            continue
        inl = np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r) < tol
        if best_inl is None or inl.sum() > best_inl.sum():
            best_inl = inl
    if best_inl is None or best_inl.sum() < 3:
        return None, np.zeros(n, bool)
    c = fit_circle_lsq(pts[best_inl])
    for _ in range(3):  # re-select inliers around the refined circle
        inl = np.abs(np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1]) - c[2]) < tol
        if inl.sum() < 3:
            break
        c = fit_circle_lsq(pts[inl])
        best_inl = inl
    return c, best_inl


def texture_map(img: np.ndarray) -> np.ndarray:
    """Local texture energy: the gradient magnitude (σ = 1 px smoothing) box-averaged over ``TEXTURE_BOX`` px.
    High on the mirrored scene, low on the housing and on a plain background."""
    import cv2

    sm = cv2.GaussianBlur(np.asarray(img, np.float32), (0, 0), 1.0)
    gm = cv2.magnitude(cv2.Sobel(sm, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(sm, cv2.CV_32F, 0, 1, ksize=3))
    return cv2.blur(gm, (TEXTURE_BOX, TEXTURE_BOX))


def _polar(img, centre, r, n_rays=N_RAYS, margin: float = 1.0):
    """Samples of ``img`` on ``n_rays`` rays × radii ``r`` about ``centre`` → (values, inside-frame mask (``margin``
    px from the frame edge), xs, ys)."""
    th = np.linspace(0, 2 * math.pi, n_rays, endpoint=False)
    ct, st = np.cos(th)[:, None], np.sin(th)[:, None]
    xs = centre[0] + r[None] * ct
    ys = centre[1] + r[None] * st
    h, w = img.shape
    inside = (xs >= margin) & (xs <= w - 1 - margin) & (ys >= margin) & (ys <= h - 1 - margin)
    return _sample(img, xs, ys), inside, xs, ys


def _profile_step(r: np.ndarray, prof: np.ndarray, floor: float = 0.0, tie: float = 1.0) -> tuple[float, float]:
    """Step of a radial profile ``prof(r)`` (1 px spacing; both bands must lie on the grid): the radius of
    max log((mean inside + f) / (mean outside + f)), each side a band of ``STEP_BAND`` × r (a gap of ``STEP_GAP`` × r
    on each side skips the edge itself; NaN samples ignored, bands more than half NaN skipped), f = ``floor`` + 1e-3
    → (radius, log contrast). ``tie`` < 1: the innermost run of radii whose contrast is within ``tie`` of the best is
    taken, and its maximum."""
    floor = 1e-3 + float(floor)
    con = np.full(r.size, -np.inf)
    for i, rr in enumerate(r):
        a, g = max(6, int(STEP_BAND * rr)), max(2, int(STEP_GAP * rr))
        if i - a < 0 or i + a >= r.size:
            continue
        tin, tout = prof[i - a:i - g], prof[i + g:i + a]
        if np.isnan(tin).mean() > 0.5 or np.isnan(tout).mean() > 0.5:
            continue
        con[i] = math.log((np.nanmean(tin) + floor) / (np.nanmean(tout) + floor))
    if not np.isfinite(con).any():
        return float("nan"), -np.inf
    best = float(np.max(con))
    near = np.nonzero(con >= best - (1.0 - tie) * abs(best))[0]
    gaps = np.nonzero(np.diff(near) > 1)[0]
    run = near[:gaps[0] + 1] if gaps.size else near  # the innermost run
    i = run[np.argmax(con[run])]
    return float(r[i]), float(con[i])


def texture_step_radius(T: np.ndarray, centre, r_lo: float, r_hi: float, floor: float = 0.0,
                        tie: float = 1.0) -> tuple[float, float]:
    """Radius about ``centre`` of the step log((texture inside + f) / (texture outside + f)) of the
    median-over-angles profile of the texture map ``T`` (:func:`_profile_step`: f = ``floor`` + 1e-3, ``tie``) →
    (radius, log contrast); candidates lie a band's width inside ``r_lo``..``r_hi``. Only in-frame samples count,
    so a boundary that leaves the frame on some angles is judged on the others."""
    r = np.arange(max(2.0, r_lo), r_hi, 1.0)
    return _profile_step(r, _median_profile(T, centre, r), floor, tie)


def _median_profile(T: np.ndarray, centre, r: np.ndarray) -> np.ndarray:
    """Median over ``N_RAYS // 4`` angles (in-frame samples; NaN where fewer than 8) of ``T`` at radii ``r``."""
    vals, inside, _, _ = _polar(T, centre, r, N_RAYS // 4)
    vals = np.where(inside, vals, np.nan)
    ok = inside.sum(axis=0) >= 8
    prof = np.full(r.size, np.nan)
    prof[ok] = np.nanmedian(vals[:, ok], axis=0)
    return prof


def tangential_texture_map(gx: np.ndarray, gy: np.ndarray, centre) -> np.ndarray:
    """Texture that ignores rotationally symmetric structure: the gradient component along the circle about
    ``centre`` (|∂I/∂θ| / r), box-averaged over ``TEXTURE_BOX`` px. The mirrored scene has it; rings about the centre
    (the mirror's outer zone reflecting the housing or a featureless background, a bevel, the housing's edges) have
    almost none, and its median over angles ignores them even about a centre that is off."""
    import cv2

    h, w = gx.shape
    dx = np.arange(w, dtype=np.float32)[None, :] - np.float32(centre[0])
    dy = np.arange(h, dtype=np.float32)[:, None] - np.float32(centre[1])
    rr = np.sqrt(dx * dx + dy * dy) + np.float32(1e-3)
    return cv2.blur(np.abs(dx * gy - dy * gx) / rr, (TEXTURE_BOX, TEXTURE_BOX))


def _edge_points(img_sm, centre, r_lo: float, r_hi: float, peak_rel: float = PEAK_REL, abs_min: float = 0.0):
    """Candidate rim edge points on ``N_RAYS`` rays about ``centre`` between ``r_lo`` and ``r_hi``: per ray, up to
    ``PEAKS_PER_RAY`` local maxima of |∂I/∂r| of at least ``peak_rel`` × the ray's strongest and ``abs_min``, on the
    in-frame part of the ray (``BORDER_PX`` from the frame edge) → (ray index, points (M, 2), polarity ±1,
    magnitude)."""
    r = np.arange(max(2.0, r_lo), r_hi, 0.5)
    vals, inside, xs, ys = _polar(img_sm, centre, r, margin=BORDER_PX)
    d = np.gradient(vals, axis=1)  # ∂I/∂r along each ray
    a = np.abs(d)
    ok = inside.copy()
    ok[:, 1:-1] &= inside[:, :-2] & inside[:, 2:]
    ok[:, [0, -1]] = False
    loc = np.zeros_like(ok)
    # a local maximum between two valid samples (a window's or the frame's edge on a falling slope is none)
    loc[:, 1:-1] = (a[:, 1:-1] >= a[:, :-2]) & (a[:, 1:-1] > a[:, 2:]) & ok[:, 1:-1] & ok[:, :-2] & ok[:, 2:]
    a = np.where(ok, a, 0.0)
    loc &= a >= peak_rel * a.max(axis=1, keepdims=True)
    loc &= (a > 0) & (a >= abs_min)
    # keep the PEAKS_PER_RAY strongest maxima of each ray
    rank = np.argsort(np.argsort(-np.where(loc, a, -1.0), axis=1), axis=1)
    loc &= rank < PEAKS_PER_RAY
    ii, kk = np.nonzero(loc)
    return ii, np.stack([xs[ii, kk], ys[ii, kk]], axis=1), np.sign(d[ii, kk]), a[ii, kk]


def _visible_rays(circle, shape) -> int:
    """How many of ``N_RAYS`` equally spaced points on ``circle`` lie in the frame (``BORDER_PX`` from its edge)."""
    h, w = shape
    th = np.linspace(0, 2 * math.pi, N_RAYS, endpoint=False)
    x = circle[0] + circle[2] * np.cos(th)
    y = circle[1] + circle[2] * np.sin(th)
    return int(np.sum((x >= BORDER_PX) & (x <= w - 1 - BORDER_PX) & (y >= BORDER_PX) & (y <= h - 1 - BORDER_PX)))


def _circle_support(ray, pts, sign, mag, circle, tol=RANSAC_TOL_PX):
    """The circle's polarity (magnitude-weighted vote of the edge points within ``tol``) and, per supporting ray, the
    index of its strongest point of that polarity within ``tol`` → (polarity, point indices)."""
    res = np.abs(np.hypot(pts[:, 0] - circle[0], pts[:, 1] - circle[1]) - circle[2])
    band = res < tol
    pol = 1.0 if np.sum(sign[band] * mag[band]) >= 0 else -1.0
    idx = np.nonzero(band & (sign == pol))[0]
    if idx.size == 0:
        return pol, idx
    order = idx[np.lexsort((-mag[idx], ray[idx]))]  # by ray, strongest first
    first = np.ones(order.size, bool)
    first[1:] = ray[order[1:]] != ray[order[:-1]]
    return pol, order[first]


def _circles_3pt(p1, p2, p3):
    """Circles through point triples (arrays (M, 2) each) → (cx, cy, r), NaN where collinear."""
    (x1, y1), (x2, y2), (x3, y3) = p1.T, p2.T, p3.T
    d = 2.0 * (x1 * (y2 - y3) + x2 * (y3 - y1) + x3 * (y1 - y2))
    s1, s2, s3 = x1 * x1 + y1 * y1, x2 * x2 + y2 * y2, x3 * x3 + y3 * y3
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (s1 * (y2 - y3) + s2 * (y3 - y1) + s3 * (y1 - y2)) / d
        uy = (s1 * (x3 - x2) + s2 * (x1 - x3) + s3 * (x2 - x1)) / d
    return ux, uy, np.hypot(x1 - ux, y1 - uy)


def _best_circle(q, rho, sign, alive, centre_tol: float, rng: np.random.Generator):
    """One RANSAC circle on the alive points ``q`` (relative to the current centre): ``RANSAC_ITERS`` three-point
    hypotheses of one polarity, the second and third points drawn among the points of that polarity whose radius
    about the current centre is within ``centre_tol`` of the first's (a circle whose centre lies within
    ``centre_tol`` has all its points so), scored by the points of that polarity within ``RANSAC_TOL_PX``
    → (cx, cy, r) relative to the centre, or None."""
    idx = np.nonzero(alive)[0]
    if idx.size < 10:
        return None
    order = idx[np.lexsort((rho[idx], sign[idx]))]  # by polarity, then radius
    key = sign[order] * 1e7 + rho[order]
    n = RANSAC_ITERS
    a = rng.integers(0, order.size, n)
    lo = np.searchsorted(key, key[a] - centre_tol)
    hi = np.searchsorted(key, key[a] + centre_tol)
    span = np.maximum(hi - lo, 1)
    b = lo + (rng.random(n) * span).astype(int)
    c = lo + (rng.random(n) * span).astype(int)
    b, c = np.minimum(b, order.size - 1), np.minimum(c, order.size - 1)
    ia, ib, ic = order[a], order[b], order[c]
    ux, uy, r = _circles_3pt(q[ia], q[ib], q[ic])
    good = np.isfinite(r) & (np.hypot(ux, uy) <= centre_tol) & (ia != ib) & (ib != ic) & (ia != ic)
    if not good.any():
        return None
    ux, uy, r, pol = ux[good], uy[good], r[good], sign[ia[good]]
    qa, sa = q[idx], sign[idx]
    best, best_n = None, 0
    for k0 in range(0, ux.size, 64):  # score in chunks: hypotheses × points
        sl = slice(k0, k0 + 64)
        res = np.abs(np.hypot(qa[None, :, 0] - ux[sl, None], qa[None, :, 1] - uy[sl, None]) - r[sl, None])
        cnt = np.sum((res < RANSAC_TOL_PX) & (sa[None, :] == pol[sl, None]), axis=1)
        k = int(np.argmax(cnt))
        if cnt[k] > best_n:
            best_n, best = int(cnt[k]), (float(ux[sl][k]), float(uy[sl][k]), float(r[sl][k]))
    return best if best_n >= 3 else None


def rim_candidates(img_sm, centre, r_lo: float, r_hi: float, rng: np.random.Generator, centre_tol: float,
                   peak_rel: float = PEAK_REL, abs_min: float = 0.0):
    """Concentric circular edges between ``r_lo`` and ``r_hi`` about ``centre``: sequential RANSAC on the per-ray
    edge points (:func:`_best_circle`; each found circle's points removed before the next), each circle refitted on
    one point per ray of its own polarity → list of dict(circle, polarity, support = supporting rays / rays on which
    the circle is in the frame, n_rays, rms), innermost first. A physical edge (mirror rim, bevel, housing) is
    supported on nearly every ray with one polarity; the boundary of the mirrored scene against a reflected band
    varies in contrast and position and is supported on fewer."""
    ray, pts, sign, mag = _edge_points(img_sm, centre, r_lo, r_hi, peak_rel, abs_min)
    shape = img_sm.shape
    q = pts - np.asarray(centre, float)[None]
    rho = np.hypot(q[:, 0], q[:, 1])
    alive = np.ones(len(pts), bool)
    out = []
    for _ in range(N_CIRCLES):
        h = _best_circle(q, rho, sign, alive, centre_tol, rng)
        if h is None:
            break
        c = (h[0] + centre[0], h[1] + centre[1], h[2])
        band = np.abs(np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1]) - c[2]) < RANSAC_TOL_PX
        pol, sel = _circle_support(ray, pts, sign, mag, c)
        for _ in range(3):  # refit on one point per ray of the circle's polarity
            if sel.size < 3:
                break
            c = fit_circle_lsq(pts[sel])
            pol, sel = _circle_support(ray, pts, sign, mag, c)
        alive &= ~(band & (sign == pol))
        alive &= np.abs(np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1]) - c[2]) >= RANSAC_TOL_PX
        if sel.size < 3 or not (r_lo <= c[2] <= r_hi) or any(
                math.hypot(c[0] - o["circle"][0], c[1] - o["circle"][1]) + abs(c[2] - o["circle"][2]) < RANSAC_TOL_PX
                for o in out):
            continue
        n_vis = max(_visible_rays(c, shape), 1)
        rms = float(np.sqrt(np.mean((np.hypot(pts[sel, 0] - c[0], pts[sel, 1] - c[1]) - c[2]) ** 2)))
        out.append({"circle": c, "polarity": pol, "support": min(1.0, sel.size / n_vis), "n_rays": int(sel.size),
                    "rms": rms, "strength": float(np.median(mag[sel]))})
    return sorted(out, key=lambda o: o["circle"][2])


def band_texture(T: np.ndarray, centre, r_in: float, r_out: float) -> float:
    """Mean over radii ``r_in``..``r_out`` of the median-over-angles (in-frame samples) of the texture map ``T``."""
    v = _median_profile(T, centre, np.arange(max(1.0, r_in), max(r_out, r_in + 1.0), 1.0))
    return float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")


def _frame_samples(img_sm: np.ndarray) -> np.ndarray:
    """Every ``BLANK_SUB``-th pixel of the frame at least ``BORDER_PX`` from its edge → (N, 3) x, y, value."""
    h, w = img_sm.shape
    b = int(math.ceil(BORDER_PX))
    ys, xs = np.mgrid[b:h - b:BLANK_SUB, b:w - b:BLANK_SUB]
    return np.stack([xs.ravel(), ys.ravel(), img_sm[ys, xs].ravel()], axis=1).astype(np.float64)


def outside_blank(samples: np.ndarray, circle) -> tuple[float, float, float]:
    """How blank the frame is outside ``circle`` (``samples`` from :func:`_frame_samples` of the smoothed frame) →
    (step, spread, lift): the circle's own intensity step (median of a thin band just inside minus just outside,
    ``BLANK_STEP``) and the spread of the whole in-frame outside beyond the outer band's start (90th percentile of
    the absolute residual of a least-squares plane, so a smooth lighting gradient over a plain surround does not
    count, nor does a smooth radial trend of degree ``BLANK_RADIAL``: a halo's recovery, a soft fall-off). NaN when
    either side has fewer than ``BLANK_MIN_SAMPLES`` samples (nothing to judge). Third: the lift, median of the
    outside minus median of the whole disc inside (> 0: a surround brighter than the mirror's interior)."""
    cx, cy, r = circle
    x, y, v = samples[:, 0], samples[:, 1], samples[:, 2]
    rr = np.hypot(x - cx, y - cy)
    g, wd = max(3.0, BLANK_STEP[0] * r), max(5.0, BLANK_STEP[1] * r)
    ins = (rr >= r - g - wd) & (rr <= r - g)
    out = rr >= r + g
    near = out & (rr <= r + g + wd)
    if min(ins.sum(), near.sum(), out.sum()) < BLANK_MIN_SAMPLES:
        return float("nan"), float("nan"), float("nan")
    step = float(np.median(v[ins]) - np.median(v[near]))
    q = (rr[out] - r) / r
    A = np.stack([np.ones(int(out.sum())), (x[out] - cx) / r, (y[out] - cy) / r]
                 + [q ** k for k in range(1, BLANK_RADIAL + 1)], axis=1)
    coef, *_ = np.linalg.lstsq(A, v[out], rcond=None)
    spread = float(np.quantile(np.abs(v[out] - A @ coef), 0.9))
    lift = float(np.median(v[out]) - np.median(v[rr <= r - g]))
    return step, spread, lift


def choose_blank_rim(cands: list[dict], blank: list[tuple[float, float, float]],
                     min_support: float = BLANK_SUPPORT):
    """The rim as the mirror's boundary against a blank outside, or None: among the candidate circles (innermost
    first) supported on at least ``min_support`` of their rays, those whose outside is blank (``blank[i]`` =
    (step, spread, lift) from :func:`outside_blank`: spread <= ``BLANK_RATIO`` × |step|, the step's sign that of the
    edge, and the outside no brighter than the disc inside — a bright plain surround is a lit background beyond a
    housing, not the unlit housing or lens barrel just outside a mirror or image circle), the outermost. Outside the
    mirror there is only the housing or a featureless background (often black); inside it the scene — low-texture
    plain walls on thermal footage, a dark band where the mirror sees the ceiling, the wall top — so an inner scene
    edge has a blank-looking outside only up to the mirror's own (sometimes faint) last step, which lies further
    out. A rig whose housing, bevel or surround shows outside the mirror has no blank outside (None)."""
    ok = [o for o, (step, spread, lift) in zip(cands, blank) if o["support"] >= min_support and np.isfinite(step)
          and step * o["polarity"] < 0 and spread <= BLANK_RATIO * abs(step) and lift <= 0]
    return ok[-1] if ok else None


def circular_spread(img_sm: np.ndarray, centre, r_in: float, r_out: float) -> float:
    """How far an annulus is from rotationally uniform: the median over radii ``r_in``..``r_out`` of the spread
    (90th − 10th percentile) over ``N_RAYS // 4`` angles of the smoothed intensity (in-frame samples; radii with
    fewer than 8 are skipped); NaN when no radius qualifies."""
    r = np.arange(max(1.0, r_in), r_out, 1.0)
    if r.size == 0:
        return float("nan")
    vals, inside, _, _ = _polar(img_sm, centre, r, N_RAYS // 4)
    ok = inside.sum(axis=0) >= 8
    if not ok.any():
        return float("nan")
    v = np.where(inside, vals, np.nan)[:, ok]
    return float(np.median(np.nanquantile(v, 0.9, axis=0) - np.nanquantile(v, 0.1, axis=0)))


def housing_rings(img_sm: np.ndarray, inner: dict, blank: dict, cands: list[dict], step: float) -> bool:
    """True when the zone between the innermost consistent circle beyond the scene (``inner``, :func:`choose_rim`)
    and the circle against a blank outside (``blank``, :func:`choose_blank_rim`; ``step`` its intensity step) is a
    bevel and a housing: at least one more consistent circle (support >= ``BLANK_SUPPORT``) between them, and the
    zone rotationally uniform (:func:`circular_spread` <= ``HOUSING_UNIFORM`` × |step|) — manufactured rings, uniform
    up to the noise, not the mirrored room, whose plain walls and ceiling still differ from wall to wall. Then the
    mirror's edge is ``inner``, and the blank is only the surround beyond the housing."""
    r1, (bx, by, r2) = inner["circle"][2], blank["circle"]
    if r1 >= (1 - LINE_FRAC) * r2:
        return False
    between = [o for o in cands if o["support"] >= BLANK_SUPPORT
               and r1 + RANSAC_TOL_PX < o["circle"][2] < r2 - RANSAC_TOL_PX
               and math.hypot(o["circle"][0] - bx, o["circle"][1] - by) <= LINE_FRAC * r2]
    if not between:
        return False
    spread = circular_spread(img_sm, (bx, by), (1 + STEP_GAP) * r1, (1 - STEP_GAP) * r2)
    return bool(np.isfinite(spread) and spread <= HOUSING_UNIFORM * abs(step))


def refine_blank_rim(img_sm1, pick: dict, samples: np.ndarray, rng: np.random.Generator) -> dict:
    """A fainter last step just outside a rim chosen against a blank outside (:func:`choose_blank_rim`): a dark
    band where the mirror or lens sees the ceiling, between the brighter wall and the black outside, makes the
    wall's edge the strongest. Circles of the rim's polarity from just outside it to ``BLANK_REFINE[0]`` × r (edges
    of the lightly smoothed frame ``img_sm1`` of at least ``BLANK_REFINE_REL`` × the rim's median edge magnitude, so
    that the noise of a blank outside, on every ray, makes no circle; centre within ``BLANK_REFINE[1]`` × r): the
    outermost one supported on ``BLANK_REFINE_SUPPORT`` of its rays whose outside is blank replaces it."""
    cx, cy, r = pick["circle"]
    cands = rim_candidates(img_sm1, (cx, cy), r + RANSAC_TOL_PX, (1 + BLANK_REFINE[0]) * r, rng,
                           BLANK_REFINE[1] * r, BLANK_PEAK_REL, BLANK_REFINE_REL * pick["strength"])
    cands = [o for o in cands if o["polarity"] == pick["polarity"] and o["circle"][2] > r + RANSAC_TOL_PX]
    out = choose_blank_rim(cands, [outside_blank(samples, o["circle"]) for o in cands], BLANK_REFINE_SUPPORT)
    return out if out is not None else pick


def choose_rim(cands: list[dict], beyond=None):
    """The rim among the candidate circles (innermost first), or None. Eligible: support at least ``CIRCLE_TIE`` ×
    the best (the mirrored scene's ragged boundary against a reflected band is less consistent than the mirror's
    edge). ``beyond[i]`` true: the band just inside candidate i is textureless like the outside of the scene, i.e.
    the circle lies beyond the mirrored scene (the mirror's outer zone reflecting the housing or a featureless
    background lies inside the mirror's edge). The rim is the innermost eligible circle beyond the scene, else (the
    scene reaches the rim) the innermost eligible one. An eligible edge of the opposite polarity within
    ``LINE_FRAC`` × r outside it is the far side of a thin line on the mirror's edge (a glint), and is taken instead.
    Limitation: a housing lip just outside a rim that the scene reaches is taken for the rim when it lies within
    ``RIM_SEARCH``."""
    if not cands:
        return None
    best = max(o["support"] for o in cands)
    ok = [i for i, o in enumerate(cands) if o["support"] >= CIRCLE_TIE * best]
    out = [i for i in ok if beyond is not None and beyond[i]]
    pick = cands[(out or ok)[0]]
    cx, cy, r = pick["circle"]
    line = [cands[i] for i in ok if cands[i]["polarity"] != pick["polarity"]
            and r < cands[i]["circle"][2] <= (1 + LINE_FRAC) * r
            and math.hypot(cands[i]["circle"][0] - cx, cands[i]["circle"][1] - cy) <= LINE_FRAC * r]
    return line[0] if line else pick


def detect_rim(img: np.ndarray, seed: int = 0) -> dict:
    """Rim circle and blind disc of a mean frame → dict(centre, r_max, r_min, inlier fractions, rim fit RMS,
    ``disc_centre``: the blind disc's own circle centre, or None when no disc was found — the camera's reflection
    is centred on the mirror axis, so it is an independent check of the rim centre; ``scene_radius``: the extent of
    the mirrored scene from the tangential texture step; ``rim_rule``: "blank outside", "scene", "scene (housing
    rings outside)" or "texture", how the rim was chosen).

    The mirrored scene has texture that is not rotationally symmetric; the mirror's own outer zone (reflecting the
    housing), a bevel and the housing have rings but little tangential texture. About the current centre: the
    scene's extent from the tangential texture step; the outermost consistent circle whose outside is blank out to
    the frame (:func:`choose_blank_rim`, ``rim_rule`` "blank outside"), else (housing, bevel or surround outside,
    or such rings in front of a blank surround, :func:`housing_rings`) the innermost consistent circle beyond the
    scene up to ``RIM_SEARCH[1]`` × its extent (:func:`choose_rim`, "scene"); the centre is iterated.
    A frame without scene texture (a plain disc) falls back to the isotropic texture step."""
    import cv2

    img = np.asarray(img, dtype=np.float32)
    h, w = img.shape
    s1 = cv2.GaussianBlur(img, (0, 0), 1.0)
    gx1 = cv2.Sobel(s1, cv2.CV_32F, 1, 0, ksize=3)
    gy1 = cv2.Sobel(s1, cv2.CV_32F, 0, 1, ksize=3)
    T_iso = None
    sm = cv2.GaussianBlur(img, (0, 0), 2.0)
    rng = np.random.default_rng(seed)
    rng_blank = np.random.default_rng([seed, 1])
    samples = _frame_samples(sm)
    centre = ((w - 1) / 2.0, (h - 1) / 2.0)
    diag = math.hypot(w, h) / 2.0
    chosen, r_scene, chosen_rule = None, float("nan"), ""
    for it in range(RIM_ITERS):
        lo, hi = (0.15 * min(w, h) / 2.0, diag) if chosen is None else (0.7 * r_scene, min(1.3 * r_scene, diag))
        Tt = tangential_texture_map(gx1, gy1, centre)
        fl = SCENE_FLOOR * float(np.median(Tt[::4, ::4]))
        r_s, contrast = texture_step_radius(Tt, centre, lo, hi, fl, SCENE_TIE)
        textured = bool(np.isfinite(r_s) and contrast >= SCENE_MIN_CONTRAST)
        if not textured:  # no textured scene (a plain disc): the isotropic texture step, the rim's own edge counts
            if T_iso is None:
                T_iso = texture_map(img)
            r_s, contrast = texture_step_radius(T_iso, centre, lo, hi)
        if not np.isfinite(r_s):
            break
        ctol = (CENTRE_TOL[0] if chosen is None else CENTRE_TOL[1]) * r_s
        # the mirror's edge against a blank outside: any consistent circle from just inside the scene's extent (or
        # BLANK_SEARCH_LO of the frame, if less) out to the frame's limit (a plain thermal wall's extent says little
        # about where the mirror ends; a thermal camera's column noise, sharp on the blank while the scene is blurred,
        # can even put the texture step beyond the rim)
        bcands = rim_candidates(sm, centre, min(RIM_SEARCH[0] * r_s, BLANK_SEARCH_LO * min(w, h) / 2.0), diag,
                                rng_blank, ctol, BLANK_PEAK_REL)
        bstats = [outside_blank(samples, o["circle"]) for o in bcands]
        blank = choose_blank_rim(bcands, bstats)
        # the innermost consistent circle beyond the scene (the rim when a housing, bevel or surround shows outside)
        cands = rim_candidates(sm, centre, RIM_SEARCH[0] * r_s, min(RIM_SEARCH[1] * r_s, diag), rng, ctol)
        beyond = None
        if textured:  # inside band below the log-midpoint of the scene's texture and the texture outside it
            lvl = [band_texture(Tt, centre, a * r_s, b * r_s) for a, b in
                   ((1 - STEP_BAND, 1 - STEP_GAP), (1 + STEP_GAP, 1 + STEP_BAND))]
            mid = 0.5 * (math.log(lvl[0] + fl + 1e-3) + math.log(lvl[1] + fl + 1e-3))
            beyond = [math.log(band_texture(Tt, o["circle"][:2], (1 - STEP_BAND / 2) * o["circle"][2],
                                            (1 - STEP_GAP) * o["circle"][2]) + fl + 1e-3) < mid for o in cands]
        pick = choose_rim(cands, beyond)
        rule = "scene" if textured else "texture"
        if blank is not None:
            step = bstats[next(i for i, o in enumerate(bcands) if o is blank)][0]  # its intensity step
            if pick is not None and housing_rings(sm, pick, blank, bcands, step):
                rule = "scene (housing rings outside)"
            else:
                pick, rule = refine_blank_rim(s1, blank, samples, rng_blank), "blank outside"
        if pick is None:
            break
        chosen, r_scene, chosen_rule = pick, r_s, rule
        c = pick["circle"]
        moved = math.hypot(c[0] - centre[0], c[1] - centre[1])
        centre = (c[0], c[1])
        if moved < 0.2 and it >= 1:
            break
    if chosen is None:
        raise InputDataError("no circular mirror rim found in the frames (no consistent boundary edge); "
                             "check that the mirror/lens circle is visible, or write the annulus camera by hand")
    cx, cy, r_max = chosen["circle"]
    frac, fit_rms = chosen["n_rays"] / N_RAYS, chosen["rms"]
    gx, gy = _radial_gradient(img)
    gmax = float(np.quantile(np.hypot(gx, gy), 0.999))
    # blind disc
    pts = _ray_edges(gx, gy, (cx, cy), 3.0, INNER_MAX_FRAC * r_max, False, gmax)
    inner, inl = fit_circle_ransac(pts, rng, centre_near=(cx, cy), centre_tol=0.05 * r_max)
    r_min = 0.0
    frac_in = 0.0
    disc_centre = None
    if inner is not None and inl.sum() >= INNER_MIN_INLIERS * N_RAYS and inner[2] < r_max:
        r_min = inner[2]
        frac_in = float(inl.sum()) / N_RAYS
        disc_centre = (float(inner[0]), float(inner[1]))
    return {"centre": (float(cx), float(cy)), "r_max": float(r_max), "r_min": float(r_min),
            "rim_inlier_fraction": frac, "rim_fit_rms_px": fit_rms, "disc_inlier_fraction": frac_in,
            "disc_centre": disc_centre, "scene_radius": float(r_scene), "rim_rule": chosen_rule,
            "image_size": (w, h)}


def annulus_camera(path, mount="ceiling", height_m=None, seed: int = 0):
    """Detect the rim in frames/video ``path`` → (:class:`omnitrack.camera.AnnulusCamera`, detection dict)."""
    from ..annulus import AnnulusCamera

    img = mean_frame(path)
    det = detect_rim(img, seed)
    w, h = det["image_size"]
    cx, cy = det["centre"]
    if not (-0.5 <= cx <= w - 0.5 and -0.5 <= cy <= h - 0.5):
        raise InputDataError(f"the detected rim centre ({cx:.1f}, {cy:.1f}) lies outside the {w}x{h} image; "
                             f"the frames do not show a circular mirror boundary")
    cam = AnnulusCamera(image_size=(w, h), centre=(cx, cy), annulus=(det["r_min"], det["r_max"]), mount=mount,
                        height_m=height_m, calibration={"source": "rim", "frames": Path(path).name,
                                                        "rim_inlier_fraction": det["rim_inlier_fraction"],
                                                        "disc_inlier_fraction": det["disc_inlier_fraction"]})
    return cam, det


def profile_radius(img: np.ndarray, centre, r_lo: float, r_hi: float, kind: str = "intensity") -> float:
    """Independent reference for the rim radius about a known ``centre`` (used by the validation figures): the radius
    of the steepest step of the median-over-angles radial profile of the smoothed intensity (``kind="intensity"``),
    or of the steepest fall of the texture energy (``kind="texture"``, for a rim against a bright, shaded
    background where the intensity step is weak). Only in-frame samples count."""
    import cv2

    r = np.arange(r_lo, r_hi, 0.5)
    if kind == "texture":
        src = texture_map(img)
    elif kind == "intensity":
        src = cv2.GaussianBlur(np.asarray(img, np.float32), (0, 0), 2.0)
    else:
        raise ValueError(f"profile kind {kind!r} is not intensity or texture")
    vals, inside, _, _ = _polar(src, centre, r)
    vals = np.where(inside, vals, np.nan)
    ok = inside.sum(axis=0) >= 8
    prof = np.full(r.size, np.nan)
    prof[ok] = np.nanmedian(vals[:, ok], axis=0)
    d = np.gradient(prof)
    d = -d if kind == "texture" else np.abs(d)
    return float(r[int(np.nanargmax(d))])
