"""Who is who: a colour (or, on gray / thermal frames, intensity) signature of each detected person, used to keep
identities apart where the motion model cannot (people crossing, walking side by side, splitting after an
occlusion).

The SVM posterior of the appearance term is high on *any* person, so it cannot tell two people apart; this is the
adaptive template of thesis §6.2 ("d a feature distance to an adaptive template"), made identity-specific with the
classic colour-histogram observation of colour particle filters (Pérez et al. 2002; Nummiaro et al. 2003).

Signature of a polar box ``(theta, dtheta, r_in, r_out)``: the pixels inside the box shrunk by ``margin`` of its
width and length on each side (less background), in two radial parts (the inner and outer half of the person:
head / torso and legs, whichever way the mirror turns them), each a histogram of
- colour frames: hue × saturation (8 × 3 bins) for chromatic pixels (S, V ≥ 40 of 255) and 8 value bins for the
  others (the HSV binning of Pérez et al., which is stable under the brightness changes across an omni image);
- gray frames: 16 intensity bins.
The histogram is normalised to sum 1 and its square root stored, so the Bhattacharyya coefficient of two
signatures is their dot product and the Hellinger distance ``sqrt(1 − a·b)`` lies in [0, 1].

:class:`DetectionSignatures` computes the signatures of each frame's detections as the tracker steps forward; the
tracker adds ``identity_weight`` × the Hellinger distance between a track's template and a detection's signature
to the association cost (:class:`~omnitrack.track.tracker.PolarTracker`), and the offline crossing test
(:func:`~omnitrack.track.offline.resolve_crossings`) weighs the signatures before and after two people meet.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import TWO_PI, angle_diff, polar_to_aabb

HUE_BINS, SAT_BINS, VAL_BINS, GRAY_BINS = 8, 3, 8, 16
CHROMA_MIN = 40  # S and V (of 255) a pixel needs for its hue to count


def frame_kind(image) -> tuple[bool, bool]:
    """(gray, unit) of a frame: ``gray`` unless it has three channels that differ (a thermal frame stored as BGR has
    equal ones); ``unit`` for a float gray frame in 0–1 (maximum at most 1.5) rather than 0–255."""
    img = np.asarray(image)
    gray = not (img.ndim == 3 and img.shape[2] >= 3)
    if not gray:
        step = max(1, img.shape[0] // 64)
        sm = img[::step, ::step, :3].astype(np.int32)
        gray = bool(np.all(sm[..., 0] == sm[..., 1]) and np.all(sm[..., 1] == sm[..., 2]))
    g = img[..., 0] if img.ndim == 3 else img
    unit = bool(gray and g.dtype != np.uint8 and g.size > 0 and float(np.nanmax(g[::8, ::8])) <= 1.5)
    return gray, unit


def colour_bin_image(image: np.ndarray, gray: bool | None = None, unit: bool | None = None) -> tuple[np.ndarray, int]:
    """(H, W) uint8 bin index of every pixel and the number of bins of one part. ``image``: BGR uint8 (H, W, 3),
    or a gray image (H, W) of any dtype; ``gray`` / ``unit`` as :func:`frame_kind` gives them (tested on the image
    itself when not given: pass the whole frame's for a crop of it)."""
    img = np.asarray(image)
    if gray is None or unit is None:
        gray, unit = frame_kind(img)
    if not gray:
        import cv2

        bgr = img[..., :3] if img.dtype == np.uint8 else np.clip(img[..., :3], 0, 255).astype(np.uint8)
        hsv = cv2.cvtColor(np.ascontiguousarray(bgr), cv2.COLOR_BGR2HSV)
        h = hsv[..., 0].astype(np.int32)  # 0..179
        s = hsv[..., 1].astype(np.int32)
        v = hsv[..., 2].astype(np.int32)
        chroma = (s >= CHROMA_MIN) & (v >= CHROMA_MIN)
        hb = np.minimum(h * HUE_BINS // 180, HUE_BINS - 1)
        sb = np.minimum((s - CHROMA_MIN) * SAT_BINS // (256 - CHROMA_MIN), SAT_BINS - 1)
        vb = np.minimum(v * VAL_BINS // 256, VAL_BINS - 1)
        out = np.where(chroma, hb * SAT_BINS + sb, HUE_BINS * SAT_BINS + vb)
        return out.astype(np.uint8), HUE_BINS * SAT_BINS + VAL_BINS
    g = (img[..., 0] if img.ndim == 3 else img).astype(np.float32)
    if unit:
        g = g * 255.0
    out = np.clip(g * (GRAY_BINS / 256.0), 0, GRAY_BINS - 1).astype(np.uint8)
    return out, GRAY_BINS


class FrameSignatures:
    """Signatures of polar boxes on one camera geometry (``centre``, ``image_size`` (w, h)); per frame,
    :meth:`of` takes the frame and the boxes."""

    def __init__(self, centre, image_size, margin: float = 0.15):
        self.centre = (float(centre[0]), float(centre[1]))
        self.w, self.h = int(image_size[0]), int(image_size[1])
        self.margin = float(margin)

    def of(self, image, boxes) -> np.ndarray:
        """(M, D) signatures (rows of zeros where a box holds no pixel) of polar boxes ``boxes`` (M, 4)."""
        b = np.asarray(boxes, dtype=float).reshape(-1, 4)
        img = np.asarray(image)
        if img.shape[:2] != (self.h, self.w):
            raise ValueError(f"frame is {img.shape[1]}x{img.shape[0]}, signatures were set up for {self.w}x{self.h}")
        gray, unit = frame_kind(img)  # decided on the whole frame; each box bins only its own bounding rectangle
        nb = GRAY_BINS if gray else HUE_BINS * SAT_BINS + VAL_BINS
        out = np.zeros((len(b), 2 * nb), np.float32)
        m = self.margin
        cx, cy = self.centre
        for k, (th, dth, r0, r1) in enumerate(b):
            if not np.all(np.isfinite((th, dth, r0, r1))) or r1 <= r0:
                continue
            half = 0.5 * min(float(dth), TWO_PI) * (1.0 - 2.0 * m)
            length = r1 - r0
            ri, ro = r0 + m * length, r1 - m * length
            left, top, bw, bh = polar_to_aabb((th, 2.0 * half, ri, ro), self.centre)[0]
            x0, y0 = max(0, int(math.floor(left))), max(0, int(math.floor(top)))
            x1, y1 = min(self.w, int(math.ceil(left + bw)) + 1), min(self.h, int(math.ceil(top + bh)) + 1)
            if x1 <= x0 or y1 <= y0:
                continue
            dy, dx = np.mgrid[y0:y1, x0:x1]
            dx, dy = dx - cx, dy - cy
            rr = np.hypot(dx, dy)
            inside = (rr >= ri) & (rr <= ro) & (np.abs(angle_diff(np.arctan2(dy, dx), th)) <= half)
            if not inside.any():
                continue
            part = (rr[inside] > 0.5 * (ri + ro)).astype(np.int64)
            bins, _ = colour_bin_image(img[y0:y1, x0:x1], gray=gray, unit=unit)
            h = np.bincount(bins[inside].astype(np.int64) + nb * part, minlength=2 * nb)
            out[k] = np.sqrt(h / h.sum())
        return out


def hellinger(a, b) -> np.ndarray:
    """Hellinger distances (A, B) between signature rows ``a`` (A, D) and ``b`` (B, D) (square-rooted histograms);
    NaN where either row is empty (all zeros)."""
    a = np.asarray(a, dtype=float).reshape(-1, np.shape(a)[-1])
    b = np.asarray(b, dtype=float).reshape(-1, np.shape(b)[-1])
    bc = a @ b.T
    d = np.sqrt(np.clip(1.0 - bc, 0.0, 1.0))
    empty = (np.abs(a).sum(1) == 0)[:, None] | (np.abs(b).sum(1) == 0)[None, :]
    return np.where(empty, np.nan, d)


def mean_signature(rows) -> np.ndarray:
    """The normalised mean of signature rows (N, D), ignoring empty rows; a zero row when none is usable."""
    s = np.asarray(rows, dtype=float)
    ok = s.sum(axis=1) > 0
    if not ok.any():
        return np.zeros(s.shape[1])
    m = (s[ok] ** 2).mean(axis=0)  # mean of the histograms, then back to the square-root form
    return np.sqrt(m / m.sum())


class DetectionSignatures:
    """The signatures of every frame's detections, computed as the tracker steps forward (``frames``: a callable
    ``frame_index → image`` (None for a frame it cannot give), read forward only), and kept so the offline crossing
    test can look up the signature of any output row (:meth:`rows`: the detection it lies on)."""

    def __init__(self, frames, centre, image_size, margin: float = 0.15):
        self._frames = frames
        self.sig = FrameSignatures(centre, image_size, margin)
        self.n_frames = 0  # frames whose detections got signatures
        self._by_frame: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def detections(self, frame: int, boxes) -> np.ndarray | None:
        """(M, D) signatures of the frame's detection boxes (M, 4); None when the frame cannot be read."""
        b = np.asarray(boxes, dtype=float).reshape(-1, 4)
        img = self._frames(int(frame)) if len(b) else None
        if img is None:
            return None
        self.n_frames += 1
        s = self.sig.of(img, b)
        self._by_frame[int(frame)] = (b, s)
        return s

    def rows(self, rows, min_iou: float = 0.5) -> np.ndarray:
        """(N, D) signatures of track rows (structured, TRACK_DTYPE): the signature of the frame's detection the
        row's box overlaps most (polar IoU >= ``min_iou``), zeros where there is none."""
        from ..evaluate.matching import polar_iou

        n = len(rows)
        d = None
        for f in np.unique(rows["frame"]) if n else []:
            got = self._by_frame.get(int(f))
            if got is None:
                continue
            if d is None:
                d = np.zeros((n, got[1].shape[1]), np.float32)
            sel = np.flatnonzero(rows["frame"] == f)
            rb = np.stack([rows["theta"][sel], rows["dtheta"][sel], rows["r_in"][sel], rows["r_out"][sel]], axis=1)
            iou = polar_iou(rb, got[0])
            best = iou.argmax(axis=1)
            ok = iou[np.arange(len(sel)), best] >= min_iou
            d[sel[ok]] = got[1][best[ok]]
        return d if d is not None else np.zeros((n, 1), np.float32)


__all__ = ["DetectionSignatures", "FrameSignatures", "colour_bin_image", "frame_kind", "hellinger", "mean_signature"]
