"""The RAM polar scan (DESIGN §6): one integral histogram per frame, every window of the scan grid described by
O(1) cell look-ups and scored by the linear SVM, threshold on the Platt posterior, polar NMS that wraps at 2π."""

from __future__ import annotations

import math
import time

import numpy as np

from ..kernels import ram as K


def scales_of(scale_steps: int, scale_step: float) -> list[float]:
    return [float(scale_step) ** k for k in range(-int(scale_steps), int(scale_steps) + 1)]


def logit_threshold(p: float, A: float, B: float) -> float:
    """Decision value f at which the Platt posterior 1/(1+exp(A f + B)) equals p (A < 0 for a sane model)."""
    p = min(max(p, 1e-12), 1 - 1e-12)
    if A == 0:
        return -math.inf if 1 / (1 + math.exp(B)) >= p else math.inf
    return (math.log(1.0 / p - 1.0) - B) / A


def nms(boxes, scores, iou_max: float) -> np.ndarray:
    """Indices kept by greedy polar NMS (descending score; sector IoU with wrap)."""
    boxes = np.ascontiguousarray(boxes, dtype=np.float64).reshape(-1, 4)
    scores = np.asarray(scores, float)
    if len(boxes) == 0:
        return np.zeros(0, np.int64)
    order = np.argsort(-scores, kind="stable").astype(np.int64)
    return K.polar_nms(boxes, scores, order, float(iou_max))


class RamDetector:
    """A trained linear model scanning one camera's frames with a RAM descriptor.

    HOG-type descriptors (ram-hog, ram-gradcode) scan row by row: each row's normalised blocks are computed once
    for every cell column (the cell look-ups) and each window's score is the dot product of the weights with its
    blocks (the SVM) — bit-compatible with describing each window alone. ram-haar normalises over the whole
    window, so its windows are described one by one and scored in chunks."""

    def __init__(self, extractor, model, *, scale_steps: int, scale_step: float, radial_stride: float,
                 angular_stride: float, threshold: float, nms_iou: float, chunk: int = 2048):
        self.ex = extractor
        self.model = model
        sp = extractor.spec
        self.rows, self.windows, self.row_of, _ = extractor.scan_rows(
            scales_of(scale_steps, scale_step), radial_stride, angular_stride)
        # the person box a window stands for is the window without its context margin: the scale search fits the
        # window to the person, so its box follows the person better than the model-given size would
        self.boxes = sp.person_of(extractor.lattice.boxes(self.windows))
        self.threshold = float(threshold)
        self.nms_iou = float(nms_iou)
        self.chunk = int(chunk)
        self._w = np.ascontiguousarray(model.w, np.float32)
        self._b = np.float32(model.b)
        self.f_min = logit_threshold(self.threshold, model.A, model.B)
        if extractor.fast_scan:
            nbr = (sp.cells_radial - sp.block) // sp.block_stride + 1
            nba = (sp.cells_angular - sp.block) // sp.block_stride + 1
            self._W = np.ascontiguousarray(self._w.reshape(nbr, nba, -1))
            self._slices = []
            for r in range(len(self.rows)):
                idx = np.nonzero(self.row_of == r)[0]
                starts = (self.windows[idx, 2] // self.rows[r, 2]).astype(np.int64)
                self._slices.append((idx, starts))

    @property
    def n_windows(self) -> int:
        return len(self.windows)

    def scores(self, gray, timings: dict | None = None) -> np.ndarray:
        """SVM decision value of every scan window on one frame."""
        S = self.ex.integral(gray, timings)
        sp = self.ex.spec
        out = np.empty(len(self.windows), np.float32)
        t_look = t_svm = 0.0
        if self.ex.fast_scan:
            for (i0, i1, cw, _), (idx, starts) in zip(self.rows, self._slices):
                t0 = time.perf_counter()
                G = K.block_grid(S, int(i0), int(i1), int(cw), sp.cells_radial, sp.block, sp.block_stride,
                                 sp.clip, 1e-3, bool(self.ex.flip_r), True)
                t1 = time.perf_counter()
                out[idx] = K.score_row(G, self._W, self._b, starts, sp.block_stride)
                t_svm += time.perf_counter() - t1
                t_look += t1 - t0
        else:
            for s in range(0, len(self.windows), self.chunk):
                t0 = time.perf_counter()
                X = self.ex.describe_windows(S, self.windows[s:s + self.chunk])
                t1 = time.perf_counter()
                out[s:s + self.chunk] = X @ self._w + self._b
                t_svm += time.perf_counter() - t1
                t_look += t1 - t0
        if timings is not None:
            timings["lookups"] = timings.get("lookups", 0.0) + t_look
            timings["svm"] = timings.get("svm", 0.0) + t_svm
        return out

    def detect(self, gray, timings: dict | None = None):
        """``(boxes (K, 4), scores (K,), probs (K,))`` after threshold and polar NMS."""
        f = self.scores(gray, timings)
        t0 = time.perf_counter()
        sel = np.nonzero(f >= self.f_min)[0]
        keep = sel[nms(self.boxes[sel], f[sel], self.nms_iou)]
        if timings is not None:
            timings["nms"] = timings.get("nms", 0.0) + time.perf_counter() - t0
        fk = f[keep].astype(float)
        return self.boxes[keep], fk, self.model.prob(fk)
