"""Mirror-rim mode: the circular mirror boundary and the blind centre disc from ordinary frames (no board).

1. **Mean frame**: the temporal mean of up to ``MAX_FRAMES`` frames (moving people blur away, the fixed rim stays).
2. **Texture step**: the mirrored scene has high local texture (box-averaged gradient energy), the housing or a
   plain background low texture. About the current centre, the coarse rim radius maximises log(texture inside /
   texture outside) of the median-over-angles profile (in-frame samples only, so a rim that leaves the frame is
   judged on the arc that is visible). This skips stronger edges further out (the housing's outer edge).
3. **Edge points + robust circle**: on ``N_RAYS`` rays whose search window (``RIM_WINDOW`` about the coarse radius)
   is entirely in the frame, the strongest radial intensity edge of the image's dominant polarity; RANSAC on
   three-point circles (inlier band ``RANSAC_TOL_PX``), Kåsa least squares on the inliers; the centre is iterated
   (``RIM_ITERS`` rounds) and the fit's inlier residual RMS is reported.
4. **Blind disc**: the same on the strongest radial edge inside ``INNER_MAX_FRAC`` of the rim radius, the circle's
   centre constrained near the rim centre; no consistent circle → ``r_min = 0``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...errors import InputDataError

MAX_FRAMES = 60  # frames averaged from a video / folder
N_RAYS = 720  # rays cast from the provisional centre
EDGE_QUANTILE = 0.9  # an edge must be in the top 10 % of its ray's gradient values ...
EDGE_GLOBAL_FRAC = 0.15  # ... and above this fraction of the strongest edge of the image
RANSAC_ITERS = 400
RANSAC_TOL_PX = 3.0
INNER_MAX_FRAC = 0.5  # the blind disc lies inside this fraction of the rim radius
INNER_MIN_INLIERS = 0.3  # fraction of the rays that must agree on the blind disc
TEXTURE_BOX = 9  # px, box of the local texture energy (mirrored scene vs housing / plain background)
STEP_BAND = 0.12  # texture bands each side of a candidate rim radius, as a fraction of the radius ...
STEP_GAP = 0.015  # ... leaving out this fraction each side (the rim edge itself)
RIM_WINDOW = (0.85, 1.12)  # per-ray edge search window about the coarse texture-step radius
RIM_ITERS = 5  # centre re-estimation rounds


def mean_frame(path) -> np.ndarray:
    """Grey temporal mean (float32) of a video, an image, or a folder of images."""
    import cv2

    from .corners import IMAGE_EXTS, list_images

    path = Path(path)
    frames = []
    if path.is_dir():
        files = list_images(path)
        if not files:
            raise InputDataError(f"{path}: no images ({', '.join(IMAGE_EXTS)}) in the folder; give frames or a video")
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
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise InputDataError(f"{path}: cannot open as a video or image; give frames, an image or a video")
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        idx = set(np.linspace(0, max(n - 1, 0), min(MAX_FRAMES, max(n, 1))).astype(int).tolist()) if n > 0 else None
        i = 0
        while True:
            ok, fr = cap.read()
            if not ok:
                break
            if idx is None or i in idx:
                frames.append(cv2.cvtColor(fr, cv2.COLOR_BGR2GRAY).astype(np.float32))
            i += 1
            if idx is None and len(frames) >= MAX_FRAMES:
                break
        cap.release()
        if not frames:
            raise InputDataError(f"{path}: the video has no readable frames")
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


def _polar(img, centre, r, n_rays=N_RAYS):
    """Samples of ``img`` on ``n_rays`` rays × radii ``r`` about ``centre`` → (values, inside-frame mask, xs, ys)."""
    th = np.linspace(0, 2 * math.pi, n_rays, endpoint=False)
    ct, st = np.cos(th)[:, None], np.sin(th)[:, None]
    xs = centre[0] + r[None] * ct
    ys = centre[1] + r[None] * st
    h, w = img.shape
    inside = (xs >= 1) & (xs <= w - 2) & (ys >= 1) & (ys <= h - 2)
    return _sample(img, xs, ys), inside, xs, ys


def texture_step_radius(T: np.ndarray, centre, r_lo: float, r_hi: float) -> tuple[float, float]:
    """Coarse rim radius about ``centre``: the radius that maximises log(texture inside / texture outside) of the
    median-over-angles texture profile, each side a band of ``STEP_BAND`` × r (a gap of ``STEP_GAP`` × r on each side
    of the candidate skips the edge itself) → (radius, log contrast). Only in-frame samples count, so a rim that
    leaves the frame on some angles is judged on the others."""
    r = np.arange(max(2.0, r_lo), r_hi, 1.0)
    vals, inside, _, _ = _polar(T, centre, r, N_RAYS // 4)
    vals = np.where(inside, vals, np.nan)
    ok = inside.sum(axis=0) >= 8
    prof = np.full(r.size, np.nan)
    prof[ok] = np.nanmedian(vals[:, ok], axis=0)
    best = (float("nan"), -np.inf)
    for i, rr in enumerate(r):
        a, g = max(6, int(STEP_BAND * rr)), max(2, int(STEP_GAP * rr))
        if i - a < 0 or i + a >= r.size:
            continue
        tin, tout = prof[i - a:i - g], prof[i + g:i + a]
        if np.isnan(tin).mean() > 0.5 or np.isnan(tout).mean() > 0.5:
            continue
        c = math.log((np.nanmean(tin) + 1e-3) / (np.nanmean(tout) + 1e-3))
        if c > best[1]:
            best = (float(rr), c)
    return best


def _rim_edges(img_sm, centre, r0: float):
    """Per ray, the strongest radial intensity edge within ``RIM_WINDOW`` of the coarse radius ``r0``, with one
    polarity for the whole image (the sign that wins the median over rays) → edge points (M, 2)."""
    r = np.arange(RIM_WINDOW[0] * r0, RIM_WINDOW[1] * r0, 0.5)
    vals, inside, xs, ys = _polar(img_sm, centre, r)
    d = np.gradient(vals, axis=1)  # ∂I/∂r along each ray
    full = inside.all(axis=1)  # only rays whose window is entirely in the frame
    if full.sum() < 8:
        return np.zeros((0, 2))
    d, xs, ys = d[full], xs[full], ys[full]
    k_abs = np.argmax(np.abs(d), axis=1)
    sign = np.sign(np.median(d[np.arange(len(d)), k_abs]))
    k = np.argmax(sign * d, axis=1)
    strong = (sign * d)[np.arange(len(d)), k] > 0
    idx = np.nonzero(strong)[0]
    return np.stack([xs[idx, k[idx]], ys[idx, k[idx]]], axis=1)


def detect_rim(img: np.ndarray, seed: int = 0) -> dict:
    """Rim circle and blind disc of a mean frame → dict(centre, r_max, r_min, inlier fractions, rim fit RMS,
    ``disc_centre``: the blind disc's own circle centre, or None when no disc was found — the camera's reflection
    is centred on the mirror axis, so it is an independent check of the rim centre).

    The mirror boundary is where the mirrored scene (high local texture) gives way to the housing or a plain
    background (low texture): a coarse radius from the texture step about the current centre, then per-ray edges
    near it with one polarity per image, then a RANSAC circle on the in-frame arc; the centre is iterated."""
    import cv2

    img = np.asarray(img, dtype=np.float32)
    h, w = img.shape
    T = texture_map(img)
    sm = cv2.GaussianBlur(img, (0, 0), 2.0)
    rng = np.random.default_rng(seed)
    centre = ((w - 1) / 2.0, (h - 1) / 2.0)
    diag = math.hypot(w, h) / 2.0
    circ, frac, fit_rms = None, 0.0, float("nan")
    for it in range(RIM_ITERS):
        lo, hi = (0.15 * min(w, h) / 2.0, diag) if circ is None else (0.7 * circ[2], min(1.3 * circ[2], diag))
        r0, contrast = texture_step_radius(T, centre, lo, hi)
        if not np.isfinite(r0):
            break
        pts = _rim_edges(sm, centre, r0)
        c_new, inl = fit_circle_ransac(pts, rng)
        if c_new is None:
            break
        circ, frac = c_new, float(inl.sum()) / N_RAYS
        fit_rms = float(np.sqrt(np.mean((np.hypot(pts[inl, 0] - circ[0], pts[inl, 1] - circ[1]) - circ[2]) ** 2)))
        moved = math.hypot(circ[0] - centre[0], circ[1] - centre[1])
        centre = (circ[0], circ[1])
        if moved < 0.2 and it >= 1:
            break
    if circ is None:
        raise InputDataError("no circular mirror rim found in the frames (no consistent boundary edge); "
                             "check that the mirror/lens circle is visible, or write the annulus camera by hand")
    cx, cy, r_max = circ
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
            "disc_centre": disc_centre, "image_size": (w, h)}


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
