"""Training-time photometric augmentation of whole frames (``extract_features.augment``).

The detector is trained on rendered frames only and scored on footage from cameras, mirrors and scenes it never
saw. RAM-HOG is normalised per block, so it is invariant to a global gain and offset, but not to what changes the
*shape* of the gradient field: a tone curve (gamma, clipping), white balance and saturation (the colour-gradient
path takes each pixel's strongest channel), optical blur, sensor noise, JPEG blocks, uneven lighting and a
textured floor. Each augmented copy of a training frame draws one random photometric transform from those
(:func:`draw`) and applies it to the whole frame (:func:`apply`) before the polar integral histogram is built,
so the RAM descriptor is read through the camera's lookup exactly as on an unaugmented frame, and the
positives *and* a share of the negatives of that frame are described from it (the classifier must not learn
"augmented = person").

Gray frames (thermal, or visible stored as three equal channels) stay gray: the colour transforms apply to
colour frames only, so thermal training data never looks like colour. Everything is seeded by the caller's
numpy Generator; 8-bit in, 8-bit out (the extractor's fast colour path needs uint8)."""

from __future__ import annotations

import math

import numpy as np

# ranges of the draw (documented behaviour: the tests check the transforms, not these numbers)
GAMMA_LOG = 0.45  # gamma = exp(U(-g, g)): ~0.64 … 1.57
CONTRAST_LOG = (-0.6, 0.35)  # contrast factor about the frame mean = exp(U(lo, hi))
BRIGHTNESS = 35.0  # offset U(-b, b) grey levels
GAIN_LOG = 0.3  # white balance: per-channel gain exp(U(-g, g))
SATURATION = (0.25, 1.8)  # colour saturation factor (0 = gray, 1 = unchanged); log-uniform
P_GRAY = 0.15  # share of colour copies turned fully gray (grey-world camera / monochrome sensor)
P_BLUR, BLUR_SIGMA = 0.4, (0.5, 1.6)
P_NOISE, NOISE_SIGMA = 0.5, (1.0, 7.0)
P_JPEG, JPEG_QUALITY = 0.35, (25, 85)
P_SHADING, SHADING_DEPTH = 0.4, 0.45  # smooth multiplicative lighting field 1 ± depth
P_TEXTURE, TEXTURE_AMP = 0.35, (6.0, 22.0)  # band-limited floor texture (wood grain / tiles / carpet), grey levels


def is_colour(img) -> bool:
    """Whether ``img`` is an (h, w, 3) frame whose channels differ (a gray frame stored as three equal channels,
    e.g. thermal video, is not)."""
    a = np.asarray(img)
    if a.ndim != 3 or a.shape[2] != 3:
        return False
    return not (np.array_equal(a[:, :, 0], a[:, :, 1]) and np.array_equal(a[:, :, 0], a[:, :, 2]))


def draw(rng: np.random.Generator, colour: bool) -> dict:
    """One random photometric transform (a plain dict of its parameters; ``None`` = step not applied). ``colour``:
    whether the frame it is for is a colour frame (the colour steps are drawn for colour frames only)."""
    t: dict = {"gamma": float(math.exp(rng.uniform(-GAMMA_LOG, GAMMA_LOG))),
               "contrast": float(math.exp(rng.uniform(*CONTRAST_LOG))),
               "brightness": float(rng.uniform(-BRIGHTNESS, BRIGHTNESS)),
               "gains": None, "saturation": None, "blur": None, "noise": None, "jpeg": None, "shading": None,
               "texture": None}
    if colour:
        t["gains"] = [float(g) for g in np.exp(rng.uniform(-GAIN_LOG, GAIN_LOG, 3))]
        t["saturation"] = 0.0 if rng.random() < P_GRAY else float(math.exp(rng.uniform(*np.log(SATURATION))))
    if rng.random() < P_SHADING:
        # a linear ramp plus one broad blob, relative to the frame: cx, cy, direction, depth, blob centre / size
        t["shading"] = {"angle": float(rng.uniform(0, 2 * math.pi)), "ramp": float(rng.uniform(-1, 1) * SHADING_DEPTH),
                        "blob": [float(v) for v in rng.uniform(0.15, 0.85, 2)],
                        "blob_size": float(rng.uniform(0.15, 0.5)),
                        "blob_depth": float(rng.uniform(-1, 1) * SHADING_DEPTH)}
    if rng.random() < P_TEXTURE:
        t["texture"] = {"amp": float(rng.uniform(*TEXTURE_AMP)), "angle": float(rng.uniform(0, math.pi)),
                        "period": float(math.exp(rng.uniform(math.log(3.0), math.log(14.0)))),
                        "aniso": float(rng.uniform(0.0, 1.0)),  # 0 = isotropic blotches, 1 = pure grain
                        "seed": int(rng.integers(0, 2**31 - 1))}
    if rng.random() < P_BLUR:
        t["blur"] = float(rng.uniform(*BLUR_SIGMA))
    if rng.random() < P_NOISE:
        t["noise"] = {"sigma": float(rng.uniform(*NOISE_SIGMA)), "seed": int(rng.integers(0, 2**31 - 1))}
    if rng.random() < P_JPEG:
        t["jpeg"] = int(rng.integers(JPEG_QUALITY[0], JPEG_QUALITY[1] + 1))
    return t


# --- the individual transforms (each documented by its test) -----------------------------------------------------
def tone_lut(gamma: float = 1.0, contrast: float = 1.0, brightness: float = 0.0, mean: float | None = None) -> np.ndarray:
    """The 256-entry uint8 tone curve: gamma on [0, 1], then ``contrast`` about ``mean`` (the gamma-mapped frame's
    mean; 127.5 when None) plus ``brightness``, rounded and clipped to [0, 255]."""
    v = 255.0 * (np.arange(256) / 255.0) ** gamma
    m = 127.5 if mean is None else float(mean)
    return np.clip(np.rint((v - m) * contrast + m + brightness), 0, 255).astype(np.uint8)


def tone(img: np.ndarray, gamma: float = 1.0, contrast: float = 1.0, brightness: float = 0.0) -> np.ndarray:
    """uint8 frame under the tone curve :func:`tone_lut`, contrast about the gamma-mapped frame's mean."""
    import cv2

    u = np.ascontiguousarray(img, np.uint8)
    g = 255.0 * (np.arange(256) / 255.0) ** gamma
    hist = np.bincount(u.ravel(), minlength=256)
    m = float(hist @ g) / max(1, u.size)
    return cv2.LUT(u, tone_lut(gamma, contrast, brightness, m)).reshape(u.shape)


def colour_matrix(gains=(1.0, 1.0, 1.0), saturation: float = 1.0) -> np.ndarray:
    """3 × 3 matrix of per-channel ``gains`` (white balance) followed by ``saturation`` about each pixel's channel
    mean (0 = gray, 1 = unchanged)."""
    s = float(saturation)
    mix = s * np.eye(3) + (1.0 - s) / 3.0 * np.ones((3, 3))
    return (mix @ np.diag(np.asarray(gains, float))).astype(np.float32)


def colour_balance(img: np.ndarray, gains=(1.0, 1.0, 1.0), saturation: float = 1.0) -> np.ndarray:
    """(h, w, 3) float32 frame under :func:`colour_matrix`, clipped to [0, 255]."""
    import cv2

    x = cv2.transform(np.ascontiguousarray(img, np.float32), colour_matrix(gains, saturation))
    return np.clip(x, 0, 255, out=x)


def _low_res(h: int, w: int, step: int = 8) -> tuple[int, int]:
    return max(2, int(math.ceil(h / step))), max(2, int(math.ceil(w / step)))


def shading_field(shape, angle: float, ramp: float, blob, blob_size: float, blob_depth: float) -> np.ndarray:
    """A smooth multiplicative lighting field (h, w) float32 ≥ 0.05: a linear ramp ``1 + ramp·u`` (u ∈ [-1, 1]
    along ``angle`` across the frame) times ``1 + blob_depth·exp(-d²/2σ²)`` around the relative point ``blob``,
    σ = ``blob_size`` · frame size; computed on a coarse grid and interpolated (it is smooth)."""
    import cv2

    h, w = shape
    lh, lw = _low_res(h, w)
    yy, xx = np.mgrid[0:lh, 0:lw].astype(np.float32)
    xx, yy = (xx + 0.5) * (w / lw) - 0.5, (yy + 0.5) * (h / lh) - 0.5  # the full-size pixels cv2.resize maps them to
    u = ((xx / max(w - 1, 1) - 0.5) * math.cos(angle) + (yy / max(h - 1, 1) - 0.5) * math.sin(angle)) * 2.0
    sg = max(h, w) * blob_size
    d2 = (xx - blob[0] * w) ** 2 + (yy - blob[1] * h) ** 2
    f = np.clip((1.0 + ramp * u) * (1.0 + blob_depth * np.exp(-d2 / (2 * sg * sg))), 0.05, None).astype(np.float32)
    return cv2.resize(f, (w, h), interpolation=cv2.INTER_LINEAR)


def texture_field(shape, amp: float, angle: float, period: float, aniso: float, seed: int) -> np.ndarray:
    """A band-limited zero-mean texture (h, w) float32 of standard deviation ``amp`` grey levels: white noise
    blurred to the scale ``period`` pixels across and up to 9× that along ``angle`` (``aniso`` 1 = wood-grain
    streaks, 0 = isotropic blotches); made on a grid coarser by ~period/4 and interpolated."""
    import cv2

    h, w = shape
    ds = max(1, int(period // 4))
    lh, lw = max(2, -(-h // ds)), max(2, -(-w // ds))
    n = np.random.default_rng(seed).standard_normal((lh, lw), dtype=np.float32)
    s_across = max(0.5, 0.35 * period / ds)
    s_along = s_across * (1.0 + 8.0 * aniso)
    k = int(2 * math.ceil(3 * s_along) + 1)
    kern = cv2.getGaussianKernel(k, s_across).astype(np.float32) @ cv2.getGaussianKernel(k, s_along).astype(np.float32).T
    rot = cv2.getRotationMatrix2D(((k - 1) / 2.0, (k - 1) / 2.0), -math.degrees(angle), 1.0)
    kern = cv2.warpAffine(kern, rot, (k, k), flags=cv2.INTER_LINEAR)
    t = cv2.filter2D(n, -1, kern / max(float(kern.sum()), 1e-12), borderType=cv2.BORDER_REFLECT)
    if ds > 1:
        t = cv2.resize(t, (lw * ds, lh * ds), interpolation=cv2.INTER_LINEAR)[:h, :w]
    sd = float(t.std())
    return np.ascontiguousarray(t * np.float32(amp / sd) if sd > 0 else t, np.float32)


def blur(img: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of standard deviation ``sigma`` pixels (dtype kept)."""
    import cv2

    return cv2.GaussianBlur(np.ascontiguousarray(img), (0, 0), sigma, borderType=cv2.BORDER_REFLECT)


def noise(img: np.ndarray, sigma: float, seed: int) -> np.ndarray:
    """uint8 frame plus Gaussian sensor noise of ``sigma`` grey levels (independent per pixel and channel),
    rounded and clipped."""
    x = np.random.default_rng(seed).standard_normal(np.shape(img), dtype=np.float32)
    x *= np.float32(sigma)
    x += np.asarray(img, np.float32)
    return _to_u8(x)


def jpeg(img: np.ndarray, quality: int) -> np.ndarray:
    """JPEG re-compression at ``quality`` (uint8 in and out; 3-channel frames as BGR)."""
    import cv2

    a = np.ascontiguousarray(img, np.uint8)
    ok, buf = cv2.imencode(".jpg", a, [int(cv2.IMWRITE_JPEG_QUALITY), int(quality)])
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        return a
    out = cv2.imdecode(buf, cv2.IMREAD_COLOR if a.ndim == 3 else cv2.IMREAD_GRAYSCALE)
    return out.reshape(a.shape)


def _to_u8(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, np.float32)
    x = np.clip(x, 0, 255) + np.float32(0.5)
    return x.astype(np.uint8)


def apply(img, t: dict, people_mask: np.ndarray | None = None) -> np.ndarray:
    """Frame ``img`` ((h, w) or (h, w, 3), 8-bit values) under transform ``t`` from :func:`draw` → uint8 of the
    same shape. Order: floor texture (not where ``people_mask`` (h, w) is True), lighting field, white balance and
    saturation (colour frames), tone curve, blur, sensor noise, JPEG — scene, optics, sensor, codec. A gray frame
    stored as three equal channels is transformed as one plane and comes back with three equal channels."""
    a = np.asarray(img)
    if a.dtype != np.uint8:
        a = np.clip(np.rint(a), 0, 255).astype(np.uint8)
    gray3 = a.ndim == 3 and not is_colour(a)
    colour = a.ndim == 3 and not gray3 and t.get("gains") is not None  # white balance / saturation to apply
    u = a[:, :, 0] if gray3 else a
    h, w = u.shape[:2]
    if t.get("texture") or t.get("shading") or colour:
        x = u.astype(np.float32)
        if t.get("texture"):
            f = texture_field((h, w), **t["texture"])
            if people_mask is not None:
                f[people_mask] = 0
            x += f[:, :, None] if x.ndim == 3 else f
        if t.get("shading"):
            f = shading_field((h, w), **t["shading"])
            x *= f[:, :, None] if x.ndim == 3 else f
        if colour:
            x = colour_balance(x, t["gains"], t["saturation"] if t["saturation"] is not None else 1.0)
        u = _to_u8(x)
    u = tone(u, t["gamma"], t["contrast"], t["brightness"])
    if t.get("blur"):
        u = blur(u, t["blur"])
    if t.get("noise"):
        u = noise(u, t["noise"]["sigma"], t["noise"]["seed"])
    if t.get("jpeg"):
        u = jpeg(u, t["jpeg"])
    return np.repeat(u[:, :, None], 3, axis=2) if gray3 else u


def people_mask(image_size, centre, boxes, n_arc: int = 24) -> np.ndarray:
    """(h, w) bool: True inside any polar box ``(theta, dtheta, r_in, r_out)`` (N, 4) about ``centre`` (each
    filled as a polygon of its two arcs, ``n_arc`` points each)."""
    import cv2

    w, h = image_size
    m = np.zeros((h, w), np.uint8)
    polys = []
    for tc, dt, r0, r1 in np.asarray(boxes, float).reshape(-1, 4):
        a = tc + np.linspace(-0.5 * dt, 0.5 * dt, n_arc)
        r0 = max(r0, 0.0)
        pts = np.concatenate([np.stack([centre[0] + r1 * np.cos(a), centre[1] + r1 * np.sin(a)], 1),
                              np.stack([centre[0] + r0 * np.cos(a[::-1]), centre[1] + r0 * np.sin(a[::-1])], 1)])
        polys.append(np.round(pts * 16).astype(np.int32))  # 4 fractional bits
    if polys:
        cv2.fillPoly(m, polys, 1, lineType=cv2.LINE_8, shift=4)
    return m.astype(bool)
