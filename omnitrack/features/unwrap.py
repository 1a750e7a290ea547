"""The unwrapping baseline (thesis §10.1, DESIGN §6 ``--method unwrap-hog``): ``cv2.remap`` the annulus to a
panorama, then OpenCV's ``HOGDescriptor`` — trained on the same positives and negatives (warped the same way), with
the same linear SVM recipe — and ``detectMultiScale`` with ``setSVMDetector``; detections are mapped back to polar
boxes and go through the same polar NMS.

Panorama: one row per lattice ring (equal steps in ray angle for parametric cameras, as in RAM) times
``scale``, head up (row 0 is the outer rim for a ceiling mount, the inner for a floor mount), columns equal in θ,
``2π · r_mid`` columns at scale 1, and a wrap-around margin on the right so nobody is split at θ = 0. ``scale`` is
chosen so the smallest scanned window is the HOG window; ``nlevels`` so the largest is covered.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .descriptors import DescriptorSpec, presmooth
from .lattice import PolarLattice
from .sizes import SizeModel

TWO_PI = 2.0 * math.pi
WIN = (32, 64)  # HOG window (w, h): people in 640×640 omni frames are ~40–150 px long
ASPECT = WIN[0] / WIN[1]


def make_hog(nlevels: int = 64):
    """Dalal–Triggs HOG on the 32×64 window: 16×16 blocks, 8×8 cells, 9 unsigned bins, L2-Hys 0.2, gamma off."""
    import cv2

    return cv2.HOGDescriptor(WIN, (16, 16), (8, 8), (8, 8), 9, 1, -1.0, 0, 0.2, False, int(nlevels), False)


class UnwrapHog:
    """Panorama + OpenCV HOG on one camera. Same interface as RamExtractor: ``integral`` (→ the panorama) and
    ``describe``."""

    def __init__(self, spec: DescriptorSpec, cam, sizes: SizeModel, scale_steps: int, scale_step: float):
        import cv2

        self.spec = spec
        self.cam = cam
        self.sizes = sizes
        self.lattice = PolarLattice.from_camera(cam, spec.ring_px, spec.angle_px)
        self.floor = getattr(cam, "mount", "ceiling") == "floor"
        lat = self.lattice
        r_mid = 0.5 * (cam.annulus[0] + cam.annulus[1])
        # window heights (rows at scale 1) over the scan
        lo, hi = sizes.r_range
        r = np.linspace(lo, hi, 64)
        h, _ = sizes.at(r)
        smin = scale_step ** (-scale_steps)
        smax = scale_step ** scale_steps
        rows_lo = lat.ring_index(r + 0.5 * h * smin * (1 + 2 * spec.context_radial)) - \
            lat.ring_index(r - 0.5 * h * smin * (1 + 2 * spec.context_radial))
        rows_hi = lat.ring_index(r + 0.5 * h * smax * (1 + 2 * spec.context_radial)) - \
            lat.ring_index(r - 0.5 * h * smax * (1 + 2 * spec.context_radial))
        self.scale = float(WIN[1] / max(float(rows_lo.min()), 1.0))
        self.nlevels = int(math.ceil(math.log(max(float(rows_hi.max()) * self.scale / WIN[1], 1.0001))
                                     / math.log(scale_step))) + 2
        self.n_rows = int(math.ceil(lat.nr * self.scale))
        self.n_cols = int(math.ceil(TWO_PI * r_mid * self.scale / spec.angle_px))
        pad_cols = int(math.ceil(float(rows_hi.max()) * self.scale * ASPECT)) + 8
        self.pad = min(pad_cols, self.n_cols)
        cols = np.arange(self.n_cols + self.pad)
        theta = (cols + 0.5) * (TWO_PI / self.n_cols)
        ring = (np.arange(self.n_rows) + 0.5) / self.scale
        if not self.floor:
            ring = lat.nr - ring
        rad = lat.ring_radius(ring)
        cx, cy = cam.centre
        self.map_x = (cx + rad[:, None] * np.cos(theta)[None, :]).astype(np.float32)
        self.map_y = (cy + rad[:, None] * np.sin(theta)[None, :]).astype(np.float32)
        self.hog = make_hog(self.nlevels)
        self._cv2 = cv2

    # --- polar <-> panorama ------------------------------------------------------------------------------------
    def _row_of_radius(self, r):
        i = self.lattice.ring_index(r)
        return (i if self.floor else self.lattice.nr - i) * self.scale

    def _radius_of_row(self, y):
        i = np.asarray(y, float) / self.scale
        return self.lattice.ring_radius(i if self.floor else self.lattice.nr - i)

    def rects_of_people(self, boxes) -> np.ndarray:
        """Person polar boxes (N, 4) → HOG-window rects (N, 4) ``x, y, w, h`` (aspect of the HOG window)."""
        b = np.asarray(boxes, float).reshape(-1, 4)
        y0 = self._row_of_radius(b[:, 2])
        y1 = self._row_of_radius(b[:, 3])
        top, bot = np.minimum(y0, y1), np.maximum(y0, y1)
        ph = bot - top
        h = ph * (1 + 2 * self.spec.context_radial)
        w = h * ASPECT
        xc = np.mod(b[:, 0], TWO_PI) / TWO_PI * self.n_cols
        return np.stack([xc - 0.5 * w, top - self.spec.context_radial * ph, w, h], axis=1)

    def people_of_rects(self, rects) -> np.ndarray:
        """Inverse of :meth:`rects_of_people`; the angular width comes from the size model at the box's radius,
        scaled like its radial length."""
        r = np.asarray(rects, float).reshape(-1, 4)
        f = self.spec.context_radial
        ph = r[:, 3] / (1 + 2 * f)
        top = r[:, 1] + f * ph
        ra = self._radius_of_row(top)
        rb = self._radius_of_row(top + ph)
        rin, rout = np.minimum(ra, rb), np.maximum(ra, rb)
        rm = 0.5 * (rin + rout)
        h_exp, dth = self.sizes.at(rm)
        s = (rout - rin) / np.maximum(h_exp, 1e-9)
        th = np.mod((r[:, 0] + 0.5 * r[:, 2]) / self.n_cols * TWO_PI, TWO_PI)
        return np.stack([th, np.minimum(dth * s, TWO_PI), rin, rout], axis=1)

    # --- features ----------------------------------------------------------------------------------------------
    def integral(self, gray, timings: dict | None = None) -> np.ndarray:
        """The panorama (uint8) of one frame, with the wrap-around margin."""
        cv2 = self._cv2
        t0 = time.perf_counter()
        g = presmooth(np.asarray(gray), self.spec.smooth)  # the same pre-smoothing as the RAM descriptors
        if g.dtype != np.uint8:
            g = np.clip(g, 0, 255).astype(np.uint8)
        pano = cv2.remap(g, self.map_x, self.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        if timings is not None:
            timings["remap"] = timings.get("remap", 0.0) + time.perf_counter() - t0
        return pano

    def describe_rects(self, pano, rects, mirror=False) -> np.ndarray:
        cv2 = self._cv2
        rects = np.asarray(rects, float).reshape(-1, 4)
        mirror = np.broadcast_to(np.asarray(mirror, bool), (len(rects),))
        out = np.zeros((len(rects), self.hog.getDescriptorSize()), np.float32)
        H, W = pano.shape[:2]
        for n, (x, y, w, h) in enumerate(rects):
            # crop with wrap in x (the panorama's margin covers one window), zero outside in y
            x = x % self.n_cols
            x0, y0 = int(math.floor(x)), int(math.floor(y))
            x1, y1 = int(math.ceil(x + w)), int(math.ceil(y + h))
            crop = np.zeros((max(1, y1 - y0), max(1, x1 - x0)), np.uint8)
            sy0, sy1 = max(0, y0), min(H, y1)
            sx0, sx1 = max(0, x0), min(W, x1)
            if sy1 > sy0 and sx1 > sx0:
                crop[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = pano[sy0:sy1, sx0:sx1]
            crop = cv2.resize(crop, WIN, interpolation=cv2.INTER_AREA if h > WIN[1] else cv2.INTER_LINEAR)
            if mirror[n]:
                crop = cv2.flip(crop, 1)
            out[n] = self.hog.compute(crop).ravel()
        return out

    def describe(self, pano, boxes, mirror=False) -> np.ndarray:
        return self.describe_rects(pano, self.rects_of_people(boxes), mirror)


class UnwrapDetector:
    """``detectMultiScale`` on the panorama with the trained linear SVM as the HOG detector."""

    def __init__(self, unwrap: UnwrapHog, model, *, scale_step: float, threshold: float, nms_iou: float,
                 win_stride: int = 8):
        from ..detect.scan import logit_threshold

        self.u = unwrap
        self.model = model
        self.scale_step = float(scale_step)
        self.nms_iou = float(nms_iou)
        self.threshold = float(threshold)
        self.f_min = logit_threshold(self.threshold, model.A, model.B)
        self.win_stride = int(win_stride)
        det = np.append(model.w.astype(np.float32), np.float32(model.b)).astype(np.float32)
        self.u.hog.setSVMDetector(det)

    def raw(self, pano, f_min: float):
        rects, weights = self.u.hog.detectMultiScale(pano, hitThreshold=float(f_min),
                                                     winStride=(self.win_stride, self.win_stride),
                                                     padding=(0, 0), scale=self.scale_step, groupThreshold=0)
        rects = np.asarray(rects, float).reshape(-1, 4)
        weights = np.asarray(weights, float).ravel()
        return rects, weights

    def detect(self, gray, timings: dict | None = None):
        from ..detect.scan import nms

        pano = self.u.integral(gray, timings)
        t0 = time.perf_counter()
        rects, f = self.raw(pano, self.f_min)
        t1 = time.perf_counter()
        boxes = self.u.people_of_rects(rects)
        keep = nms(boxes, f, self.nms_iou)
        if timings is not None:
            timings["hog+svm"] = timings.get("hog+svm", 0.0) + t1 - t0
            timings["nms"] = timings.get("nms", 0.0) + time.perf_counter() - t1
        return boxes[keep], f[keep], self.model.prob(f[keep])
