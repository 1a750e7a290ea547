"""Per-sequence look (modality, lighting, sensor) and the image finish: from kernel radiance to 8-bit frames.

Visible: white balance, exposure, gamma, vignetting, contrast, noise (shot-like + read), optional blur.
Thermal: temperature radiance → 8-bit through a fixed per-sequence window (AGC-like, chosen from the scene's
temperature range), so **polarity** is physical: a "switched" sequence has a background warmer than the people
(hot day), which renders people darker. Noise includes column fixed-pattern noise, blur is stronger (thermal optics).
Both: the blind centre disc shows the camera's dark reflection and the area outside the mirror rim is near black,
as real catadioptric rigs show them (a fisheye has no blind disc, only the dark outside of the lens circle).

Optional real-camera degradations (:class:`Degrade`, drawn per sequence from its own generator when the preset asks
for them, so the other draws of a sequence do not change): a lighting gradient across the image, low resolution
(render → downscale → upscale, the thermal cores of 160–384 px), thermal halo (the dark/bright ring an AGC /
sharpening stage leaves around warm bodies: an unsharp mask with a wide kernel; on visible cameras a narrow one, the
over-sharpening of cheap cameras), JPEG compression blocks, motion blur (a line kernel: camera shake / long
exposure), over / under exposure (a display-space gain with clipping), colour casts (per-channel gains: bad white
balance, tinted light), lateral chromatic aberration (red and blue scaled about the centre in opposite senses) and
high-gain sensor noise (the noise std multiplied).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Look:
    modality: str  # visible | thermal
    polarity: str  # white-hot | switched (thermal: background warmer than people); visible: n/a
    t_bg: float  # background temperature (°C)
    t_window: tuple  # temperatures mapped to 0 and 255
    ambient: float
    k_view: float
    falloff: float
    blob: float  # contact shadow strength
    white_balance: tuple
    exposure: float
    gamma: float
    contrast: float
    noise: float  # std of additive noise, fraction of full scale
    fpn: float  # column fixed-pattern noise (thermal)
    blur: float  # gaussian sigma in pixels (0 = none)
    vignetting: float  # fractional darkening at the rim
    rim_level: float  # brightness outside the rim (0..1)
    disc_level: float  # brightness of the blind centre disc


@dataclass(frozen=True)
class Degrade:
    """Per-sequence real-camera degradations applied in :func:`finish` (all off = the plain render)."""

    gradient: tuple = (0.0, 0.0)  # multiplicative lighting gradient: (amplitude 0..1, direction in rad)
    lowres: float = 1.0  # render scale before the upscale back to full size (1 = full resolution)
    halo: float = 0.0  # unsharp-mask strength of the thermal halo (0 = none)
    halo_sigma: float = 0.0  # its kernel sigma in pixels
    jpeg: int = 0  # JPEG quality of the compression round trip (0 = lossless)
    motion: tuple = (0.0, 0.0)  # motion blur: (length in pixels, direction in rad); length < 1 = none
    exposure: float = 1.0  # display-space gain (> 1 over-exposed and clipped, < 1 under-exposed)
    cast: tuple = (1.0, 1.0, 1.0)  # per-channel (r, g, b) gains: colour cast
    chroma_ab: float = 0.0  # lateral chromatic aberration: red/blue shift in pixels at the rim
    noise_gain: float = 1.0  # multiplies the sensor noise std (high gain / low light)


NO_DEGRADE = Degrade()


def random_degrade(rng: np.random.Generator, modality: str, size: int) -> Degrade:
    """Draw a sequence's degradations (used by presets with ``degrade``)."""
    amp = float(rng.uniform(0.0, 0.5)) if rng.random() < 0.6 else 0.0
    direction = float(rng.uniform(0.0, 2 * np.pi))
    lowres = 1.0
    halo = sigma = 0.0
    thermal = modality == "thermal"
    if thermal:
        if rng.random() < 0.6:
            lowres = float(min(1.0, rng.uniform(160.0, 384.0) / size))
        if rng.random() < 0.6:
            halo, sigma = float(rng.uniform(0.3, 1.2)), float(rng.uniform(0.02, 0.06) * size)
    else:
        if rng.random() < 0.3:
            lowres = float(rng.uniform(0.5, 0.8))
        if rng.random() < 0.3:
            halo, sigma = float(rng.uniform(0.3, 1.0)), float(rng.uniform(0.8, 2.0))
    jpeg = int(rng.integers(30, 90)) if rng.random() < 0.7 else 0
    motion = (float(rng.uniform(2.0, 9.0)), float(rng.uniform(0.0, np.pi))) if rng.random() < 0.25 else (0.0, 0.0)
    exposure = float(np.exp(rng.uniform(np.log(0.55), np.log(1.7)))) if rng.random() < 0.45 else 1.0
    cast = (1.0, 1.0, 1.0)
    ca = 0.0
    if not thermal:
        if rng.random() < 0.5:
            g = rng.uniform(0.8, 1.2, 3)
            cast = tuple(float(v) for v in g / g.mean())
        if rng.random() < 0.3:
            ca = float(rng.uniform(0.5, 2.5) * size / 640.0)
    gain = float(rng.uniform(1.5, 3.0)) if rng.random() < 0.3 else 1.0
    return Degrade((amp, direction), lowres, halo, sigma, jpeg, motion, exposure, cast, ca, gain)


def random_look(rng: np.random.Generator, modality: str, switched: bool, cfg) -> Look:
    """Draw a sequence look; ranges come from the SynthConfig ``cfg``."""
    noise = float(rng.uniform(*cfg.noise))
    blur = float(rng.uniform(*cfg.blur)) if rng.random() < cfg.blur_probability else 0.0
    contrast = float(rng.uniform(*cfg.contrast))
    vign = float(rng.uniform(*cfg.vignetting))
    if modality == "thermal":
        if switched:
            t_bg = float(rng.uniform(37.0, 42.0))
            window = (float(rng.uniform(24.0, 29.0)), float(t_bg + rng.uniform(2.0, 6.0)))
        else:
            t_bg = float(rng.uniform(15.0, 24.0))
            window = (float(t_bg - rng.uniform(2.0, 6.0)), float(rng.uniform(34.0, 40.0)))
        return Look("thermal", "switched" if switched else "white-hot", t_bg, window, 0.85, 0.15, 1.0, 0.0,
                    (1.0, 1.0, 1.0), 1.0, 1.0, contrast, noise * 1.3, float(rng.uniform(0.0, 0.008)),
                    max(blur, float(rng.uniform(0.4, 1.2))), vign * 0.5, float(rng.uniform(0.0, 0.06)),
                    float(rng.uniform(0.05, 0.25)))
    wb = tuple(float(v) for v in rng.uniform(0.85, 1.15, 3))
    return Look("visible", "n/a", 20.0, (0.0, 1.0), float(rng.uniform(0.2, 0.5)), float(rng.uniform(0.05, 0.25)),
                float(rng.uniform(2.0, 4.0)), float(rng.uniform(0.2, 0.55)), wb, float(rng.uniform(0.75, 1.3)),
                float(rng.uniform(1.8, 2.4)), contrast, noise, 0.0, blur, vign, float(rng.uniform(0.0, 0.05)),
                float(rng.uniform(0.02, 0.2)))


def motion_kernel(length: float, angle: float) -> np.ndarray:
    """A normalised line kernel of ``length`` pixels at ``angle`` (rad) for motion blur (anti-aliased ends)."""
    n = int(np.ceil(length)) | 1
    n = max(n, 3)
    k = np.zeros((n, n), np.float32)
    c = (n - 1) / 2.0
    for t in np.linspace(-length / 2, length / 2, 4 * n):
        x, y = c + t * np.cos(angle), c + t * np.sin(angle)
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        fx, fy = x - x0, y - y0
        for dx, dy, wgt in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy),
                            (1, 1, fx * fy)):
            if 0 <= x0 + dx < n and 0 <= y0 + dy < n:
                k[y0 + dy, x0 + dx] += wgt
    return k / k.sum()


def shade_params(look: Look) -> np.ndarray:
    return np.array([look.ambient, look.k_view, look.falloff, look.blob])


_CACHE: dict = {}


def _rmap(camera, shape):
    key = (tuple(camera.centre), shape)
    if key not in _CACHE:
        h, w = shape
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        _CACHE.clear()
        _CACHE[key] = np.hypot(xx - np.float32(camera.centre[0]), yy - np.float32(camera.centre[1]))
    return _CACHE[key]


def finish(img: np.ndarray, valid: np.ndarray, look: Look, camera, rng: np.random.Generator,
           degrade: Degrade = NO_DEGRADE) -> np.ndarray:
    """Kernel radiance (H, W, 3) float → uint8 BGR frame (thermal: three equal channels)."""
    from ..kernels.render import quantize, tone_map

    h, w = valid.shape
    rr = _rmap(camera, (h, w))
    thermal = look.modality == "thermal"
    lut = np.linspace(0.0, 1.0, 4097) ** (1.0 / look.gamma)
    lo, hi = look.t_window
    val = np.empty((h, w, 3), np.float32)
    tone_map(img, valid, rr, thermal, float(lo), float(hi), float(look.contrast),
             np.asarray(look.white_balance, np.float64), float(look.exposure), lut, float(look.vignetting),
             float(camera.annulus[0]), float(camera.annulus[1]), float(look.disc_level), float(look.rim_level), val)
    import cv2

    if degrade.exposure != 1.0 or degrade.cast != (1.0, 1.0, 1.0):
        val *= (np.float32(degrade.exposure) * np.asarray(degrade.cast, np.float32))[None, None, :]
        np.clip(val, 0.0, 1.0, out=val)
    if degrade.gradient[0] > 0:
        amp, ang = degrade.gradient
        u = ((np.arange(w, dtype=np.float32) - camera.centre[0])[None, :] * np.float32(np.cos(ang))
             + (np.arange(h, dtype=np.float32) - camera.centre[1])[:, None] * np.float32(np.sin(ang)))
        g = np.float32(1.0) + np.float32(amp) * u / np.float32(max(camera.annulus[1], 1.0))
        val *= np.clip(g, 0.2, 2.0)[:, :, None]
    if degrade.halo > 0 and degrade.halo_sigma > 0:
        val = val + np.float32(degrade.halo) * (val - cv2.GaussianBlur(val, (0, 0), degrade.halo_sigma))
        np.clip(val, 0.0, 1.0, out=val)
    if look.blur > 0:
        val = cv2.GaussianBlur(val, (0, 0), look.blur)
    if degrade.motion[0] >= 1.0:
        val = cv2.filter2D(val, -1, motion_kernel(*degrade.motion), borderType=cv2.BORDER_REFLECT)
    if degrade.chroma_ab > 0 and not thermal:
        cx, cy = float(camera.centre[0]), float(camera.centre[1])
        k = float(degrade.chroma_ab) / max(float(camera.annulus[1]), 1.0)
        for c, sc in ((0, 1.0 + k), (2, 1.0 - k)):  # val is RGB: red out, blue in
            m = np.array([[sc, 0.0, cx * (1 - sc)], [0.0, sc, cy * (1 - sc)]], np.float32)
            val[:, :, c] = cv2.warpAffine(np.ascontiguousarray(val[:, :, c]), m, (w, h), flags=cv2.INTER_LINEAR,
                                          borderMode=cv2.BORDER_REPLICATE)
    if degrade.lowres < 1.0:
        sw, sh = max(8, int(round(w * degrade.lowres))), max(8, int(round(h * degrade.lowres)))
        val = cv2.resize(cv2.resize(val, (sw, sh), interpolation=cv2.INTER_AREA), (w, h),
                         interpolation=cv2.INTER_LINEAR)
    seed = int(rng.integers(0, 2 ** 62))
    if thermal:
        col = rng.standard_normal(w) * look.fpn
        chroma = 0.0
    else:
        col = np.zeros(w)
        chroma = look.noise * 0.5
    out = np.empty((h, w, 3), np.uint8)
    quantize(val, seed, float(look.noise * degrade.noise_gain), col, float(chroma * degrade.noise_gain), out)
    if degrade.jpeg:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(degrade.jpeg)])
        if ok:
            out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    return out
