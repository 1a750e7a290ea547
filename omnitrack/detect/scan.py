"""The RAM polar scan (DESIGN §6): one integral histogram per frame, every window of the scan grid described by
O(1) cell look-ups and scored by the linear SVM, threshold on the Platt posterior, polar NMS that wraps at 2π."""

from __future__ import annotations

import math
import time

import numpy as np

from ..errors import ConfigError
from ..kernels import ram as K


# Scan settings that belong in config/detect.py (requested from the lead); until they are there, the detect stage
# passes these values explicitly (``build(..., scan=...)``) and this is their only home.
SCAN_FIELDS = ("angular_factors", "refine_iou", "width_search", "shift_search", "cascade", "floor_prob",
               "contain_frac", "radial_dup_frac", "radial_search", "height_search", "radial_margin")


def scan_settings(dcfg) -> dict:
    """The scan settings of a detect config section (``omnitrack/config/detect.py`` holds their defaults)."""
    return {k: getattr(dcfg, k) for k in SCAN_FIELDS}


def cascade_rows(w, spec, share: float = 0.25) -> np.ndarray:
    """Stage-1 block rows of a HOG-type model: the ``ceil(share · nbr)`` block rows whose weights have the largest
    L2 norm (the rows that move the score most), sorted."""
    nbr = (spec.cells_radial - spec.block) // spec.block_stride + 1
    W = np.asarray(w, float).reshape(nbr, -1)
    n = max(1, int(math.ceil(share * nbr)))
    return np.sort(np.argsort(-np.linalg.norm(W, axis=1))[:n]).astype(np.int64)


def calibrate_cascade(w, b, spec, X_pos, quantile: float = 0.005, share: float = 0.25,
                      min_score: float | None = 0.0, X_neg=None, templates: int = 1) -> dict:
    """Cascade of a linear model: ``ceil(share · nbr)`` stage-1 block rows and the rejection threshold ``t1``, the
    ``quantile`` of held-out positives' stage-1 partial scores (so about that share of the people the full model
    finds is lost at stage 1); positives the full model scores below ``min_score`` (None: keep all) are left out.
    The rows: with negatives ``X_neg``, chosen greedily to reject the most negatives at that threshold; without,
    the rows of largest weight norm (:func:`cascade_rows`). Returns ``{"block_rows", "t1", ...}`` for the
    model's metadata. ``templates`` 2: a view-blended model (``w`` = two templates, ``X`` blended features,
    :func:`omnitrack.detect.svm.blend_features`); a block row's partial score sums both templates' shares, which
    is the partial score the scan forms with each row's blended template."""
    nbr = (spec.cells_radial - spec.block) // spec.block_stride + 1
    n_rows = max(1, int(math.ceil(share * nbr)))
    w32 = np.asarray(w, np.float32)
    X_pos = np.asarray(X_pos, np.float32)
    if min_score is not None:  # only people the full model finds matter: the cascade must not lose those
        X_pos = X_pos[X_pos @ w32 + np.float32(b) >= min_score]
    if len(X_pos) == 0:
        return {"block_rows": cascade_rows(w, spec, share).tolist(), "t1": -math.inf, "quantile": quantile,
                "share": share, "min_score": min_score, "n_pos": 0, "neg_rejected": 0.0}
    per = len(w) // (nbr * templates)

    def row_scores(X):  # (n, nbr) partial score of each block row (both templates' shares for a blended model)
        return (X.reshape(len(X), templates, nbr, per) * w32.reshape(templates, nbr, per)).sum(axis=(1, 3))

    Pp = row_scores(X_pos)
    if X_neg is not None and len(X_neg):
        Pn = row_scores(np.asarray(X_neg, np.float32))
        rows: list[int] = []
        for _ in range(n_rows):
            best, best_rej = -1, -1.0
            for r in range(nbr):
                if r in rows:
                    continue
                sel = rows + [r]
                t = np.quantile(Pp[:, sel].sum(axis=1) + b, quantile)
                rej = float(np.mean(Pn[:, sel].sum(axis=1) + b < t))
                if rej > best_rej:
                    best, best_rej = r, rej
            rows.append(best)
        rows_a = np.sort(np.asarray(rows, np.int64))
    else:
        rows_a = cascade_rows(w, spec, share)
    f1 = Pp[:, rows_a].sum(axis=1) + b
    t1 = float(np.quantile(f1, quantile))
    rej = float(np.mean(Pn[:, rows_a].sum(axis=1) + b < t1)) if X_neg is not None and len(X_neg) else float("nan")
    return {"block_rows": rows_a.tolist(), "t1": t1, "quantile": quantile, "share": share,
            "min_score": min_score, "n_pos": int(len(f1)), "neg_rejected": rej}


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


def refine(boxes, weights, keep, iou_min: float) -> np.ndarray:
    """Box refinement after NMS: each kept box becomes the ``weights``-weighted mean of the candidate boxes that
    overlap it with sector IoU ≥ ``iou_min`` (itself included; angles averaged as offsets from it, so the mean
    wraps at 2π). Returns the refined (K, 4) boxes."""
    from ..evaluate.matching import polar_iou

    boxes = np.asarray(boxes, float).reshape(-1, 4)
    keep = np.asarray(keep, np.int64)
    if len(keep) == 0:
        return np.zeros((0, 4))
    kb = boxes[keep]
    sim = polar_iou(kb, boxes)
    out = np.empty_like(kb)
    w = np.asarray(weights, float)
    for n in range(len(keep)):
        m = sim[n] >= iou_min
        m[keep[n]] = True
        ww = w[m] / w[m].sum() if w[m].sum() > 0 else np.full(int(m.sum()), 1.0 / m.sum())
        b = boxes[m]
        d = np.mod(b[:, 0] - kb[n, 0] + math.pi, 2 * math.pi) - math.pi
        out[n, 0] = np.mod(kb[n, 0] + ww @ d, 2 * math.pi)
        out[n, 1:] = ww @ b[:, 1:]
    return out


def suppress_duplicates(boxes, scores, iou_max: float, contain_frac: float, radial_frac: float = 0.0,
                        lengths=None) -> np.ndarray:
    """Indices kept (descending score) by greedy polar suppression of near-duplicates: a box is suppressed by a
    stronger kept box when their sector IoU exceeds ``iou_max`` (the NMS rule) or when its centre (mid-angle,
    mid-radius) lies inside the stronger box's sector and more than ``contain_frac`` of its own area lies in it
    (the containment rule, for a box beside or inside a person's box whose angular width differs so much that the
    IoU stays low). ``contain_frac`` ≥ 1 turns the containment rule off. A box is suppressed only by stronger
    ones, so dropping the boxes below any score before or after gives the same survivors above it.

    ``radial_frac`` > 0 adds the person-extent rule: ``j`` is a duplicate of a stronger ``i`` on the same azimuth
    (angular gap between their mid-angles below half the narrower width) whose mid-radius lies within
    ``radial_frac`` × ``lengths[i]`` of ``i``'s — one person found twice, shifted along the radius, with an IoU too
    low for the NMS rule. ``lengths`` (N,): the model-given radial length of a person at each box's mid-radius
    (default: the boxes' own radial lengths)."""
    from ..evaluate.matching import polar_area, polar_intersection

    boxes = np.asarray(boxes, float).reshape(-1, 4)
    scores = np.asarray(scores, float).reshape(-1)
    n = len(boxes)
    if n == 0:
        return np.zeros(0, np.int64)
    inter = polar_intersection(boxes, boxes)  # (i, j): area of i ∩ j
    area = polar_area(boxes)
    union = area[:, None] + area[None, :] - inter
    iou = np.where(union > 0, inter / np.maximum(union, 1e-300), 0.0)
    # centre of j inside the sector of i (angles wrap at 2π)
    d = np.abs(np.mod(boxes[None, :, 0] - boxes[:, None, 0] + math.pi, 2 * math.pi) - math.pi)
    rc = 0.5 * (boxes[:, 2] + boxes[:, 3])
    inside = ((d <= 0.5 * np.minimum(boxes[:, None, 1], 2 * math.pi))
              & (rc[None, :] >= boxes[:, None, 2]) & (rc[None, :] <= boxes[:, None, 3]))
    frac = np.where(area[None, :] > 0, inter / np.maximum(area[None, :], 1e-300), 0.0)  # share of j inside i
    sup = (iou > iou_max) | (inside & (frac > contain_frac))  # (i, j): i suppresses j when i is stronger
    if radial_frac > 0:
        L = (boxes[:, 3] - boxes[:, 2]) if lengths is None else np.asarray(lengths, float).reshape(-1)
        half = 0.5 * np.minimum(np.minimum(boxes[:, None, 1], boxes[None, :, 1]), 2 * math.pi)
        sup |= (d < half) & (np.abs(rc[None, :] - rc[:, None]) < radial_frac * L[:, None])
    order = np.argsort(-scores, kind="stable")
    dead = np.zeros(n, bool)
    keep = []
    for i in order:
        if dead[i]:
            continue
        keep.append(i)
        dead |= sup[i]
    return np.asarray(keep, np.int64)


class RamDetector:
    """A trained linear model scanning one camera's frames with a RAM descriptor.

    HOG-type descriptors (ram-hog, ram-gradcode) scan row by row, all rows in one kernel call
    (:func:`omnitrack.kernels.ram.scan_rows_into`, row by row :func:`omnitrack.kernels.ram.scan_row`): each
    row's cells are summed once, each normalised block is formed once and dotted with the weight blocks of
    every window position it takes — numerically the same as describing each window alone (float32 rounding).
    The local searches score their candidate windows with :func:`omnitrack.kernels.ram.hog_scores` (no
    descriptor matrix).
    ram-haar normalises over the whole window, so its windows are described one by one and scored in chunks.
    Detections: greedy polar NMS (wraps at 2π) of the candidates above a fixed internal floor ``floor_prob`` (or
    the threshold, when that is lower), each kept box the score-weighted mean of the candidates overlapping it
    (``refine_iou``; 0 or less turns it off), the local width / shift search, the gated radial / length search
    (``radial_search`` × ``height_search``, taken only above ``radial_margin``; empty = off), the box regression
    (``boxreg``, :mod:`omnitrack.detect.boxreg`: each box moved by the correction its own descriptor predicts, its
    score ``regressed_weight`` of the moved box's decision value and the rest of its own), a second suppression
    of the searched boxes by IoU, containment and person extent along the radius (``radial_dup_frac`` of the
    model-given radial length; :func:`suppress_duplicates`), and the posterior threshold last: the
    detections at posterior ≥ p do not depend on the threshold the scan ran with (for p ≥ ``floor_prob``)."""

    def __init__(self, extractor, model, *, scale_steps: int, scale_step: float, radial_stride: float,
                 angular_stride: float, threshold: float, nms_iou: float, chunk: int = 2048,
                 aspects=(1.0,), refine_iou: float = 0.0, cascade: bool = True, width_search=(),
                 shift_search=(), floor_prob: float = 0.01, contain_frac: float = 0.7,
                 radial_dup_frac: float = 0.3, radial_search=(-0.1, 0.0, 0.1), height_search=(),
                 radial_margin: float = 0.5, boxreg=None, regressed_weight: float = 0.5):
        self.ex = extractor
        self.boxreg = boxreg
        if not 0.0 <= float(regressed_weight) <= 1.0:
            raise ConfigError(f"detect regressed_weight: {regressed_weight} not in [0, 1]; give e.g. 0.5")
        self.regressed_weight = float(regressed_weight)
        self.model = model
        sp = extractor.spec
        self.rows, self.windows, self.row_of, _ = extractor.scan_rows(
            scales_of(scale_steps, scale_step), radial_stride, angular_stride, tuple(aspects))
        # the person box a window stands for is the window without its context margin: the scale search fits the
        # window to the person, so its box follows the person better than the model-given size would
        self.boxes = sp.person_of(extractor.lattice.boxes(self.windows))
        ann = getattr(extractor.sizes, "annulus", None)
        if ann is not None:  # partly visible people: the detections are the parts inside the annulus
            from ..features.sizes import clip_boxes

            self.boxes = clip_boxes(self.boxes, ann)
        self.threshold = float(threshold)
        self.nms_iou = float(nms_iou)
        self.refine_iou = float(refine_iou)
        self.width_search = tuple(float(v) for v in width_search)
        self.shift_search = tuple(float(v) for v in shift_search)
        self.chunk = int(chunk)
        self._w = np.ascontiguousarray(model.w, np.float32)
        self._b = np.float32(model.b)
        self.f_min = logit_threshold(self.threshold, model.A, model.B)
        # NMS and the local search run on the candidates above this floor, whatever the threshold (issue 5)
        if not 0.0 < float(floor_prob) < 1.0:
            raise ConfigError(f"detect floor_prob: {floor_prob} not in (0, 1); give e.g. 0.01")
        if not float(contain_frac) > 0.0:
            raise ConfigError(f"detect contain_frac: {contain_frac} must be > 0 (>= 1 turns containment off)")
        self.floor_prob = float(floor_prob)
        self.f_floor = min(logit_threshold(self.floor_prob, model.A, model.B), self.f_min)
        self.contain_frac = float(contain_frac)
        if float(radial_dup_frac) < 0 or float(radial_margin) < 0:
            raise ConfigError(f"detect radial_dup_frac / radial_margin: {radial_dup_frac} / {radial_margin} must be "
                              f">= 0 (0 turns the radial duplicate rule off / accepts any improvement)")
        if any(float(v) <= 0 for v in height_search):
            raise ConfigError(f"detect height_search: {list(height_search)} must be > 0; give e.g. [0.9, 1.0, 1.1]")
        self.radial_dup_frac = float(radial_dup_frac)
        self.radial_search = tuple(float(v) for v in radial_search)
        self.height_search = tuple(float(v) for v in height_search)
        self.radial_margin = float(radial_margin)
        self.blended = bool(getattr(model, "blended", False))  # a view-blended model (omnitrack.detect.svm)
        if extractor.fast_scan:
            nbr = (sp.cells_radial - sp.block) // sp.block_stride + 1
            nba = (sp.cells_angular - sp.block) // sp.block_stride + 1
            if self.blended:  # a row's windows share one box size, so one template per row
                from .svm import blend_coordinate

                first = np.minimum(np.searchsorted(self.row_of, np.arange(len(self.rows))), len(self.row_of) - 1)
                v = blend_coordinate(self.boxes[first])
                self._W = np.ascontiguousarray(model.weights_at(v).reshape(len(self.rows), nbr, nba, -1))
                self._row_w = np.arange(len(self.rows), dtype=np.int64)
            else:
                self._W = np.ascontiguousarray(self._w.reshape(1, nbr, nba, -1))
                self._row_w = np.zeros(len(self.rows), np.int64)
            cas = (model.meta or {}).get("cascade") if cascade else None
            self._stage1 = np.asarray(cas["block_rows"] if cas else [], np.int64)
            self._t1 = np.float32(cas["t1"] if cas else -np.inf)
            # the windows of row r are the slice offsets[r]:offsets[r + 1] (scan_rows lists them row by row)
            if np.any(np.diff(self.row_of) < 0):
                raise ValueError("scan windows are not grouped by row")
            self._offsets = np.searchsorted(self.row_of, np.arange(len(self.rows) + 1)).astype(np.int64)
            self._starts = (self.windows[:, 2] // extractor.lattice.na).astype(np.int64)
            self._rows_c = np.ascontiguousarray(self.rows, np.int64)

    @property
    def n_windows(self) -> int:
        return len(self.windows)

    def scores(self, gray, timings: dict | None = None) -> np.ndarray:
        """SVM decision value of every scan window on one frame."""
        S = self.ex.integral(gray, timings)
        sp = self.ex.spec
        out = np.empty(len(self.windows), np.float32)
        t0 = time.perf_counter()
        if self.ex.fast_scan:
            # every row in one kernel call (the row-by-row :func:`omnitrack.kernels.ram.scan_row`, fused)
            K.scan_rows_into(S, self._rows_c, self._offsets, self._starts, sp.cells_radial, sp.cells_angular,
                             sp.block, sp.block_stride, sp.clip, 1e-3, bool(self.ex.flip_r), True, self._W,
                             self._row_w, self._b, self._stage1, self._t1, out)
            if timings is not None:  # cell look-ups, block normalisation and dot products are one fused loop
                timings["lookups+svm"] = timings.get("lookups+svm", 0.0) + time.perf_counter() - t0
        else:
            t_look = t_svm = 0.0
            for s in range(0, len(self.windows), self.chunk):
                t0 = time.perf_counter()
                X = self.ex.describe_windows(S, self.windows[s:s + self.chunk])
                t1 = time.perf_counter()
                if self.blended:
                    out[s:s + self.chunk] = self.model.decision(X, self.boxes[s:s + self.chunk])
                else:
                    out[s:s + self.chunk] = X @ self._w + self._b
                t_svm += time.perf_counter() - t1
                t_look += t1 - t0
            if timings is not None:
                timings["lookups"] = timings.get("lookups", 0.0) + t_look
                timings["svm"] = timings.get("svm", 0.0) + t_svm
        return out

    def _rescore(self, S, cand):
        """Decision values (float64) of the windows around person boxes ``cand (N, 4)`` on integral ``S``: for
        HOG-type descriptors one fused kernel (cells → blocks → dot product, no descriptor matrix;
        :func:`omnitrack.kernels.ram.hog_scores`), otherwise the descriptors times the weights."""
        if self.ex.fast_scan:
            sp = self.ex.spec
            win = np.ascontiguousarray(self.ex.windows_of_people(cand), np.int64)
            args = (S, win, sp.cells_radial, sp.cells_angular, sp.block, sp.block_stride, sp.clip, 1e-3)
            if self.blended:  # each box with the template at its own viewing coordinate
                from .svm import blend_coordinate

                Wm = np.ascontiguousarray(self.model.weights_at(blend_coordinate(cand)), np.float32)
                return K.hog_scores_rows(*args, Wm, np.arange(len(cand), dtype=np.int64), float(self._b))
            return K.hog_scores(*args, self._w, float(self._b))
        if self.blended:
            return self.model.decision(self.ex.describe(S, cand), cand).astype(float)
        return (self.ex.describe(S, cand) @ self._w + self._b).astype(float)

    def local_search(self, S, boxes, scores):
        """Local refinement of detections: each box is re-described at every combination of its angular width
        times a factor of ``width_search`` and its centre shifted by a fraction of ``shift_search`` of its width
        (radii kept), and takes the best-scoring candidate (itself included). People's angular width varies with
        pose far more than their length, and the scan's angular stride leaves up to half a step of offset; the two
        interact, so the grid is joint (searching them one after the other lost 0.11 thermal AP on demo). A few
        windows per detection, described one by one; the score returned is the chosen window's own."""
        boxes = np.array(boxes, float).reshape(-1, 4)
        scores = np.asarray(scores, float)
        fac = np.asarray(self.width_search or (1.0,), float)
        sh = np.asarray(self.shift_search or (0.0,), float)
        if len(boxes) == 0 or (len(fac) == 1 and len(sh) == 1):
            return boxes, scores
        F, H = np.meshgrid(fac, sh, indexing="ij")
        F, H = F.ravel(), H.ravel()
        n = len(F)
        cand = np.repeat(boxes, n, axis=0)
        cand[:, 0] = np.mod(cand[:, 0] + np.tile(H, len(boxes)) * cand[:, 1], 2 * math.pi)
        cand[:, 1] = np.minimum(cand[:, 1] * np.tile(F, len(boxes)), 2 * math.pi)
        f = self._rescore(S, cand).reshape(len(boxes), n)
        best = np.argmax(f, axis=1)
        fb = f[np.arange(len(boxes)), best]
        better = fb > scores
        out = boxes.copy()
        out[better] = cand.reshape(len(boxes), n, 4)[better, best[better]]
        return out, np.where(better, fb, scores)

    def radial_local_search(self, S, boxes, scores):
        """Radial refinement after :meth:`local_search`: each box's mid-radius is shifted by the fractions
        ``radial_search`` of its radial length jointly with its length scaled by ``height_search`` (angles kept;
        boxes clipped to the annulus like the scan's), and the best-scoring candidate replaces the box only when
        it beats the box's score by ``radial_margin`` in Platt logit units (``|A| · Δf``) — a radial move must be
        clearly better, since a window sliding along a person onto the floor next to it often scores about the
        same. Returns the boxes and their scores (a moved box's score is its own window's)."""
        boxes = np.array(boxes, float).reshape(-1, 4)
        scores = np.asarray(scores, float)
        sh = np.asarray(self.radial_search or (0.0,), float)
        hf = np.asarray(self.height_search or (1.0,), float)
        if len(boxes) == 0 or (len(sh) == 1 and len(hf) == 1 and sh[0] == 0.0 and hf[0] == 1.0):
            return boxes, scores
        Hs, Fs = np.meshgrid(sh, hf, indexing="ij")
        Hs, Fs = Hs.ravel(), Fs.ravel()
        n = len(Hs)
        h = boxes[:, 3] - boxes[:, 2]
        rm = 0.5 * (boxes[:, 2] + boxes[:, 3])
        cand = np.repeat(boxes, n, axis=0)
        rmc = np.repeat(rm, n) + np.tile(Hs, len(boxes)) * np.repeat(h, n)
        hc = np.repeat(h, n) * np.tile(Fs, len(boxes))
        cand[:, 2] = np.maximum(rmc - 0.5 * hc, 0.0)
        cand[:, 3] = rmc + 0.5 * hc
        ann = getattr(self.ex.sizes, "annulus", None)
        if ann is not None:
            from ..features.sizes import clip_boxes

            cand = clip_boxes(cand, ann)
        ok = cand[:, 3] - cand[:, 2] > 0.25 * np.repeat(h, n)  # a candidate squeezed against the rim is no box
        f = np.full(len(cand), -np.inf)
        if ok.any():
            f[ok] = self._rescore(S, cand[ok])
        f = f.reshape(len(boxes), n)
        best = np.argmax(f, axis=1)
        fb = f[np.arange(len(boxes)), best]
        better = abs(float(self.model.A)) * (fb - scores) > self.radial_margin
        better &= fb > scores
        out = boxes.copy()
        out[better] = cand.reshape(len(boxes), n, 4)[better, best[better]]
        return out, np.where(better, fb, scores)

    def person_lengths(self, boxes) -> np.ndarray:
        """Model-given radial length of a person at each box's mid-radius (the scan's size model)."""
        boxes = np.asarray(boxes, float).reshape(-1, 4)
        return np.asarray(self.ex.sizes.at(0.5 * (boxes[:, 2] + boxes[:, 3]))[0], float)

    def detect(self, gray, timings: dict | None = None):
        """``(boxes (K, 4), scores (K,), probs (K,))``, descending score: polar NMS of the candidates above the
        internal floor, box refinement (score-weighted mean of overlapping candidates when ``refine_iou`` > 0),
        the local width / shift search, the radial search, duplicate suppression (IoU > ``nms_iou``, containment
        or the same person along the radius) and the posterior
        threshold last, so the set at posterior ≥ p is the same whatever threshold ≤ p the scan ran with."""
        return self.postprocess(self.scores(gray, timings), timings)

    def postprocess(self, f, timings: dict | None = None):
        """:meth:`detect` after the scan: the detections of the window scores ``f`` of the frame whose integral
        histogram the extractor holds (the last one :meth:`scores` ran on). ``timings`` gets ``nms`` (all of it)
        and its parts ``post.nms`` (floor + polar NMS + refinement), ``post.local`` (width / shift search),
        ``post.radial`` (radial search), ``post.boxreg`` (box regression) and ``post.suppress`` (threshold +
        duplicate suppression)."""
        t0 = time.perf_counter()
        sel = np.nonzero(f >= self.f_floor)[0]
        k = nms(self.boxes[sel], f[sel], self.nms_iou)
        fk = f[sel[k]].astype(float)
        if self.refine_iou > 0 and len(k):
            boxes = refine(self.boxes[sel], self.model.prob(f[sel].astype(float)), k, self.refine_iou)
        else:
            boxes = self.boxes[sel[k]]
        t1 = time.perf_counter()
        if (self.width_search or self.shift_search) and len(boxes):
            boxes, fk = self.local_search(self.ex._S, boxes, fk)
        t2 = time.perf_counter()
        if (self.radial_search or self.height_search) and len(boxes):
            boxes, fk = self.radial_local_search(self.ex._S, boxes, fk)
        t2b = time.perf_counter()
        if self.boxreg is not None and len(boxes):
            boxes = self.boxreg.refine(boxes, self.ex.describe(self.ex._S, boxes), bool(self.ex.flip_r))
            if self.regressed_weight > 0:
                fk = (1.0 - self.regressed_weight) * fk + self.regressed_weight * self._rescore(self.ex._S, boxes)
            ann = getattr(self.ex.sizes, "annulus", None)
            if ann is not None:
                from ..features.sizes import clip_boxes

                boxes = clip_boxes(boxes, ann)
        t3 = time.perf_counter()
        # the threshold first (suppression is by stronger boxes only, so this does not change the survivors)
        above = fk >= self.f_min
        boxes, fk = boxes[above], fk[above]
        keep = suppress_duplicates(boxes, fk, self.nms_iou, self.contain_frac, self.radial_dup_frac,
                                   self.person_lengths(boxes) if self.radial_dup_frac > 0 else None)
        boxes, fk = boxes[keep], fk[keep]
        if timings is not None:
            t4 = time.perf_counter()
            for key, dt in (("nms", t4 - t0), ("post.nms", t1 - t0), ("post.local", t2 - t1),
                            ("post.radial", t2b - t2), ("post.boxreg", t3 - t2b), ("post.suppress", t4 - t3)):
                timings[key] = timings.get(key, 0.0) + dt
        return boxes, fk, self.model.prob(fk)
