"""The spatial-contour GMM (thesis §7): contour fragments of people, matched by normalised oriented chamfer matching
in each candidate's own polar box, and per fragment a Gaussian mixture over (where it matched, how well) for people
and for background. It re-scores the linear SVM's detections so that a person with part of the outline hidden
(a neighbour, clutter, the annulus edge) keeps the evidence of the fragments that are visible.

- **Fragments** are distortion-invariant: their points live in box coordinates ``(s, t)`` (radial and angular
  fraction of the person's polar box) with gradient directions relative to the local radial direction, so one
  fragment is warped to the local mirror geometry by the box itself (thesis §7.2); nothing is unwarped.
- **Learning** (:func:`fit_contour_model`, called by ``train-svm``): candidate fragments are sub-windows of the
  edge maps of well-visible training people; each is matched at other people's boxes and at the SVM's false
  detections, and the most discriminative ones (AUC of the chamfer score) are kept, avoiding near-copies. Per
  fragment two 3-component GMMs over ``f_k = (Δs, Δt, score)``, people and background, give the log-likelihood
  ratio; ``S(x) = Σ_k w_k · log p_k(f_k | person) / p_k(f_k | bg)`` with ``w_k ∝ AUC_k − 0.5``.
- **Combination**: a logistic regression of (SVM decision value, S) on the post-NMS detections of held-out training
  frames replaces the Platt posterior of the detections (:class:`ContourVerifier`).

Edge maps: Canny on the gray frame with thresholds from the frame's own gradient-magnitude distribution (so a dark
thermal frame and a bright visible one get comparable edge density), gradients unsigned (thermal polarity does not
matter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ArtefactError, InputDataError
from ..workspace import load_npz, save_npz

FORMAT = "omnitrack-contour"


@dataclass(frozen=True)
class ContourParams:
    """The matching and learning settings (thesis §7 defaults where it gives them)."""

    n_fragments: int = 30  # kept fragments (thesis: 20-50)
    n_candidates: int = 360  # candidate fragments drawn before selection
    frag_size: float = 0.4  # a candidate's sub-window, as a fraction of the box on each axis
    min_points: int = 8  # fewest edge points a candidate holds
    max_points: int = 24  # points kept per fragment (a random subset of its edge points)
    tau: float = 0.1  # truncation distance, a fraction of the box's radial length (thesis: 0.1 window height)
    lam: float = 0.3  # orientation weight λ of d_OCM (thesis 0.5; 0.3 with edge_quantile 0.95 was best on make demo)
    search: float = 0.1  # search offsets: −search … +search of the box on each axis
    search_steps: int = 5  # offsets per axis
    components: int = 3  # GMM components per fragment and class
    edge_quantile: float = 0.95  # Canny's high threshold: this quantile of the gradient magnitude in the frame
    edge_low: float = 0.4  # the low threshold as a fraction of the high one
    max_corr: float = 0.85  # a fragment whose scores correlate more than this with a kept one is a near-copy
    frame_centre: bool = False  # S minus the frame's median S over its detections (shrunk to the training median
    # for frames with few detections), against a room's edge density moving every box's S together. Measured on
    # make demo: no effect (AP50 0.811 / 0.810, precision at p >= 0.5 0.813 / 0.814), so off
    centre_prior: float = 5.0  # detections' worth of weight the training median gets in that shrinkage

    def offsets(self) -> np.ndarray:
        return np.linspace(-self.search, self.search, max(1, int(self.search_steps)))


def _to_u8_gray(img) -> np.ndarray:
    import cv2

    a = np.asarray(img)
    if a.ndim == 3:
        a = cv2.cvtColor(a.astype(np.uint8) if a.dtype != np.uint8 else a,
                         cv2.COLOR_BGRA2GRAY if a.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    if a.dtype != np.uint8:
        a = np.clip(np.asarray(a, np.float32), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(a)


@dataclass
class EdgeFrame:
    """One frame's edge map, its distance transform and the orientation of each pixel's nearest edge."""

    edges: np.ndarray  # (H, W) uint8, 255 on edges
    dist: np.ndarray  # (H, W) float32, distance to the nearest edge pixel
    nearest: np.ndarray  # (H, W) int32, its linear index (-1: no edge at all)
    ori: np.ndarray  # (H, W) float32, gradient direction mod π at the edge pixels
    gx: np.ndarray
    gy: np.ndarray


def _magnitude_quantile(gx, gy, q: float) -> float:
    """The ``q`` quantile of the L1 gradient magnitude over the nonzero pixels (every 2nd row and column), by
    histogram: Canny's high threshold adapted to the frame's contrast."""
    mag = (np.abs(gx[::2, ::2]).astype(np.int32) + np.abs(gy[::2, ::2])).ravel()
    h = np.bincount(mag, minlength=2)
    h[0] = 0
    tot = h.sum()
    if tot == 0:
        return 0.0
    return float(np.searchsorted(np.cumsum(h), q * tot))


def edge_frame(img, params: ContourParams = ContourParams()) -> EdgeFrame:
    """Canny edges (adaptive thresholds), their exact Euclidean distance transform and orientation channel."""
    import cv2

    g = _to_u8_gray(img)
    gx = cv2.Sobel(g, cv2.CV_16S, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_16S, 0, 1, ksize=3)
    hi = _magnitude_quantile(gx, gy, params.edge_quantile)
    if hi <= 0:
        edges = np.zeros(g.shape, np.uint8)
    else:
        edges = cv2.Canny(gx, gy, params.edge_low * hi, hi, L2gradient=False)
    return edge_frame_of(edges, gx, gy)


def edge_frame_of(edges, gx, gy) -> EdgeFrame:
    """The :class:`EdgeFrame` of a given edge map and its frame's Sobel gradients."""
    from ..kernels import chamfer as KC

    edges = np.ascontiguousarray(edges, np.uint8)
    dist, nearest = KC.edt(edges)
    return EdgeFrame(edges, dist, nearest, KC.edge_orientation(gx, gy, edges), gx, gy)


def box_points(ef: EdgeFrame, box, centre, flip: bool) -> np.ndarray:
    """The edge pixels inside polar box ``box`` as fragment points ``(s, t, alpha)`` (``omnitrack.kernels.chamfer``
    conventions)."""
    th, dth, r0, r1 = (float(v) for v in box)
    cx, cy = float(centre[0]), float(centre[1])
    h, w = ef.edges.shape
    # the sector's bounding square, clipped to the image
    x0, x1 = int(max(0, math.floor(cx - r1))), int(min(w, math.ceil(cx + r1) + 1))
    y0, y1 = int(max(0, math.floor(cy - r1))), int(min(h, math.ceil(cy + r1) + 1))
    if x1 <= x0 or y1 <= y0 or r1 <= r0 or dth <= 0:
        return np.zeros((0, 3))
    ys, xs = np.nonzero(ef.edges[y0:y1, x0:x1])
    xs = xs + x0
    ys = ys + y0
    r = np.hypot(xs - cx, ys - cy)
    phi = np.arctan2(ys - cy, xs - cx)
    dphi = (phi - th + np.pi) % (2 * np.pi) - np.pi
    s = (r - r0) / (r1 - r0)
    t = dphi / dth + 0.5
    keep = (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
    xs, ys, s, t, dphi = xs[keep], ys[keep], s[keep], t[keep], dphi[keep]
    if flip:
        s = 1.0 - s
    grad = np.arctan2(ef.gy[ys, xs].astype(float), ef.gx[ys, xs].astype(float))
    ph = th + dphi
    alpha = (ph - grad) if flip else (grad - ph)
    return np.stack([s, t, np.mod(alpha, np.pi)], axis=1)


@dataclass
class _GMM:
    """A fitted Gaussian mixture, kept as plain arrays (weights (M,), means (M, D), covariances (M, D, D))."""

    weights: np.ndarray
    means: np.ndarray
    covs: np.ndarray
    _prec: np.ndarray = field(default=None, repr=False)
    _logdet: np.ndarray = field(default=None, repr=False)

    def __post_init__(self):
        self.weights = np.asarray(self.weights, float)
        self.means = np.asarray(self.means, float)
        self.covs = np.asarray(self.covs, float)
        try:
            self._prec = np.linalg.inv(self.covs)
            sign, self._logdet = np.linalg.slogdet(self.covs)
        except np.linalg.LinAlgError:
            raise ArtefactError("contour model: a GMM covariance is singular; retrain with omnitrack train-svm") \
                from None
        if np.any(sign <= 0):
            raise ArtefactError("contour model: a GMM covariance is not positive definite; retrain")

    def logpdf(self, X) -> np.ndarray:
        X = np.asarray(X, float)
        d = X[:, None, :] - self.means[None]
        m = np.einsum("nmi,mij,nmj->nm", d, self._prec, d)
        D = X.shape[1]
        lp = -0.5 * (m + self._logdet[None] + D * math.log(2 * math.pi)) + np.log(np.maximum(self.weights, 1e-300))
        top = lp.max(axis=1, keepdims=True)
        return (top + np.log(np.exp(lp - top).sum(axis=1, keepdims=True)))[:, 0]


def _fit_gmm(X, components: int, seed: int) -> _GMM:
    from sklearn.mixture import GaussianMixture

    X = np.asarray(X, float)
    k = int(max(1, min(components, len(X) // 5)))
    g = GaussianMixture(n_components=k, covariance_type="full", reg_covar=1e-3, random_state=seed, max_iter=200)
    g.fit(X)
    return _GMM(g.weights_, g.means_, g.covariances_)


@dataclass
class ContourModel:
    """Fragments, their GMMs and weights, and the logistic combination with the SVM decision value."""

    params: ContourParams
    points: np.ndarray  # (P, 3) all fragments' points
    starts: np.ndarray  # (K + 1,) fragment k = points[starts[k]:starts[k + 1]]
    weights: np.ndarray  # (K,)
    gmm_pos: list
    gmm_neg: list
    combine: np.ndarray  # (3,): logit = combine[0]·f_svm + combine[1]·S + combine[2]
    meta: dict = field(default_factory=dict)
    s_ref: float = 0.0  # the median S of the calibration detections (the frame centring's prior)

    @property
    def n_fragments(self) -> int:
        return len(self.starts) - 1

    # --- matching -----------------------------------------------------------------------------------------------
    def features(self, ef: EdgeFrame, boxes, centre, flip: bool) -> np.ndarray:
        """``(N, K, 3)`` joint features ``(Δs, Δt, score)`` of every fragment at every box."""
        return match_fragments(ef, boxes, centre, flip, self.points, self.starts, self.params)

    def llr(self, F) -> np.ndarray:
        """``S (N,)``: the weighted sum over fragments of the person / background log-likelihood ratio."""
        F = np.asarray(F, float)
        S = np.zeros(len(F))
        for k in range(self.n_fragments):
            S += self.weights[k] * (self.gmm_pos[k].logpdf(F[:, k]) - self.gmm_neg[k].logpdf(F[:, k]))
        return S

    def frame_llr(self, F) -> np.ndarray:
        """:meth:`llr` of one frame's detections, centred on the frame (``params.frame_centre``)."""
        S = self.llr(F)
        if not self.params.frame_centre or not len(S):
            return S
        n = len(S)
        w = n / (n + self.params.centre_prior)
        return S - (w * float(np.median(S)) + (1 - w) * self.s_ref)

    def logit(self, f_svm, S) -> np.ndarray:
        a, c, d = self.combine
        return a * np.asarray(f_svm, float) + c * np.asarray(S, float) + d

    def prob(self, f_svm, S) -> np.ndarray:
        z = self.logit(f_svm, S)
        return 1.0 / (1.0 + np.exp(-np.clip(z, -50, 50)))

    # --- artefact -----------------------------------------------------------------------------------------------
    def save(self, path) -> Path:
        K = self.n_fragments
        M = max(g.means.shape[0] for g in self.gmm_pos + self.gmm_neg)

        def pack(gs):
            w = np.zeros((K, M))
            mu = np.zeros((K, M, 3))
            cv = np.tile(np.eye(3), (K, M, 1, 1))
            for k, g in enumerate(gs):
                m = len(g.weights)
                w[k, :m], mu[k, :m], cv[k, :m] = g.weights, g.means, g.covs
            return w, mu, cv

        wp, mp, cp = pack(self.gmm_pos)
        wn, mn, cn = pack(self.gmm_neg)
        meta = dict(self.meta, params=self.params.__dict__)
        return save_npz(path, FORMAT, meta, points=self.points, starts=self.starts, weights=self.weights,
                        combine=self.combine, s_ref=np.float64(self.s_ref), pos_w=wp, pos_mu=mp, pos_cov=cp, neg_w=wn, neg_mu=mn, neg_cov=cn)

    @classmethod
    def load(cls, path) -> "ContourModel":
        meta, a = load_npz(path, FORMAT)
        try:
            params = ContourParams(**meta.pop("params"))
            starts = a["starts"].astype(np.int64)
            pts = a["points"].astype(np.float64)
            K = len(starts) - 1
            if (pts.ndim != 2 or pts.shape[1] != 3 or K < 1 or starts[0] != 0 or starts[-1] != len(pts)
                    or np.any(np.diff(starts) < 0) or a["weights"].shape != (K,) or a["combine"].shape != (3,)):
                raise ArtefactError(f"{path}: inconsistent fragment arrays; retrain with omnitrack train-svm")

            def unpack(p):
                gs = []
                for k in range(K):
                    m = a[p + "_w"][k] > 0
                    gs.append(_GMM(a[p + "_w"][k][m], a[p + "_mu"][k][m], a[p + "_cov"][k][m]))
                return gs

            return cls(params, pts, starts, a["weights"].astype(float), unpack("pos"), unpack("neg"),
                       a["combine"].astype(float), meta, float(a["s_ref"]))
        except (KeyError, TypeError) as exc:
            raise ArtefactError(f"{path}: not a complete contour model ({exc}); retrain with omnitrack "
                                f"train-svm") from None


def match_fragments(ef: EdgeFrame, boxes, centre, flip: bool, points, starts, params: ContourParams) -> np.ndarray:
    from ..kernels import chamfer as KC

    boxes = np.ascontiguousarray(np.asarray(boxes, np.float64).reshape(-1, 4))
    n, K = len(boxes), len(starts) - 1
    sc = np.empty((n, K))
    ds = np.empty((n, K))
    dt = np.empty((n, K))
    off = params.offsets().astype(np.float64)
    flips = np.full(n, bool(flip))
    KC.fragment_scores(ef.dist, ef.nearest, ef.ori, float(centre[0]), float(centre[1]), boxes, flips,
                       np.ascontiguousarray(points, np.float64), np.ascontiguousarray(starts, np.int64), off, off,
                       float(params.tau), float(params.lam), sc, ds, dt)
    return np.stack([ds, dt, sc], axis=2)


def _auc(pos, neg) -> float:
    """Area under the ROC curve of scores ``pos`` against ``neg`` (ties count half)."""
    pos, neg = np.asarray(pos, float), np.asarray(neg, float)
    if not len(pos) or not len(neg):
        return 0.5
    allv = np.concatenate([pos, neg])
    order = np.argsort(allv, kind="mergesort")
    ranks = np.empty(len(allv))
    sv = allv[order]
    i = 0
    while i < len(sv):  # average ranks over ties
        j = i
        while j + 1 < len(sv) and sv[j + 1] == sv[i]:
            j += 1
        ranks[order[i:j + 1]] = 0.5 * (i + j) + 1
        i = j + 1
    return float((ranks[:len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))


def draw_candidates(exemplars: list[np.ndarray], params: ContourParams, rng: np.random.Generator) -> list[np.ndarray]:
    """Candidate fragments: sub-windows (``frag_size`` of the box per axis) of random exemplars' edge points."""
    out = []
    usable = [e for e in exemplars if len(e) >= params.min_points]
    if not usable:
        return out
    half = params.frag_size / 2
    tries = 0
    while len(out) < params.n_candidates and tries < params.n_candidates * 20:
        tries += 1
        e = usable[int(rng.integers(len(usable)))]
        sc, tc = rng.uniform(half, 1 - half, size=2)
        sel = e[(np.abs(e[:, 0] - sc) <= half) & (np.abs(e[:, 1] - tc) <= half)]
        if len(sel) < params.min_points:
            continue
        if len(sel) > params.max_points:
            sel = sel[rng.choice(len(sel), params.max_points, replace=False)]
        out.append(np.array(sel, float))
    return out


def select_fragments(Fp: np.ndarray, Fn: np.ndarray, params: ContourParams) -> tuple[np.ndarray, np.ndarray]:
    """The kept candidate indices (most discriminative first) and their AUCs, from the joint features of the
    candidates at person boxes ``Fp (Np, C, 3)`` and background boxes ``Fn (Nn, C, 3)``: by the AUC of the chamfer
    score, skipping a candidate whose scores correlate above ``max_corr`` with an already kept one."""
    C = Fp.shape[1]
    auc = np.array([_auc(Fp[:, c, 2], Fn[:, c, 2]) for c in range(C)])
    allsc = np.concatenate([Fp[:, :, 2], Fn[:, :, 2]], axis=0)
    z = (allsc - allsc.mean(0)) / np.maximum(allsc.std(0), 1e-9)
    kept: list[int] = []
    for c in np.argsort(-auc, kind="mergesort"):
        if auc[c] <= 0.5 or len(kept) >= params.n_fragments:
            break
        if kept:
            corr = (z[:, kept] * z[:, [c]]).mean(0)
            if np.max(corr) > params.max_corr:
                continue
        kept.append(int(c))
    return np.asarray(kept, np.int64), auc[kept]


def fit_contour_model(exemplars: list[np.ndarray], pos_frames, neg_frames, params: ContourParams, seed: int = 0,
                      log=None) -> ContourModel:
    """Learn fragments and their GMMs.

    ``exemplars``: edge points (:func:`box_points`) of well-visible training people, the fragment source.
    ``pos_frames`` / ``neg_frames``: callables ``match(points, starts) -> (N, K, 3)`` over the person boxes and the
    background boxes of the fit frames (each evaluates the given fragments on every frame's own edge map), so the
    edge maps need not be held in memory. The combination weights are fitted later (:func:`fit_combination`)."""
    rng = np.random.default_rng(seed)
    cands = draw_candidates(exemplars, params, rng)
    if len(cands) < 2:
        raise InputDataError(f"contour model: only {len(cands)} candidate fragments from {len(exemplars)} training "
                             f"people (each needs >= {params.min_points} edge points); annotate more people or "
                             f"set train_svm.contour: false")
    pts = np.concatenate(cands)
    starts = np.concatenate([[0], np.cumsum([len(c) for c in cands])]).astype(np.int64)
    Fp, Fn = pos_frames(pts, starts), neg_frames(pts, starts)
    if len(Fp) < 10 or len(Fn) < 10:
        raise InputDataError(f"contour model: {len(Fp)} person and {len(Fn)} background boxes; need >= 10 of each")
    kept, auc = select_fragments(Fp, Fn, params)
    if len(kept) == 0:
        raise InputDataError("contour model: no fragment separates people from background (every AUC <= 0.5)")
    frags = [cands[c] for c in kept]
    fpts = np.concatenate(frags)
    fstarts = np.concatenate([[0], np.cumsum([len(c) for c in frags])]).astype(np.int64)
    w = auc - 0.5
    w = w / w.sum()
    gp = [_fit_gmm(Fp[:, c], params.components, seed) for c in kept]
    gn = [_fit_gmm(Fn[:, c], params.components, seed) for c in kept]
    if log:
        log.info("contour model: %d of %d candidate fragments kept (AUC %.3f-%.3f) on %d person / %d background "
                 "boxes", len(kept), len(cands), auc.min(), auc.max(), len(Fp), len(Fn))
    meta = {"n_candidates": len(cands), "n_person_boxes": int(len(Fp)), "n_background_boxes": int(len(Fn)),
            "auc": [float(a) for a in auc], "seed": int(seed)}
    return ContourModel(params, fpts, fstarts, w, gp, gn, np.array([1.0, 0.0, 0.0]), meta)


def fit_combination(f_svm, S, y) -> np.ndarray:
    """Logistic regression of ``y`` (bool) on (SVM decision value, contour S): ``(a, c, d)``."""
    from sklearn.linear_model import LogisticRegression

    X = np.stack([np.asarray(f_svm, float), np.asarray(S, float)], axis=1)
    y = np.asarray(y, bool)
    if y.all() or not y.any():
        raise InputDataError(f"contour combination needs true and false detections, got {int(y.sum())} and "
                             f"{int((~y).sum())}")
    lr = LogisticRegression(C=1.0, max_iter=1000).fit(X, y)
    return np.array([lr.coef_[0, 0], lr.coef_[0, 1], lr.intercept_[0]], float)


class ContourVerifier:
    """A scanner whose detections are re-scored by a contour model: the wrapped scanner runs with its threshold
    at its floor, each detection's posterior becomes the logistic combination of its SVM decision value and its
    contour log-likelihood ratio, and the threshold applies to that posterior. ``detect`` returns ``(boxes,
    scores, probs)`` like every scanner; ``scores`` are the combination's logits (the decision value of the final
    stage, so a ranking by score is the ranking by posterior), the SVM's own decision values of the last frame
    stay in ``last_svm``."""

    def __init__(self, scanner, contour: ContourModel, centre, flip: bool, threshold: float):
        self.scanner = scanner
        self.contour = contour
        self.centre = (float(centre[0]), float(centre[1]))
        self.flip = bool(flip)
        self.threshold = float(threshold)
        self.last_contour = None  # S of the last frame's detections
        self.last_svm = None  # and their SVM decision values

    def __getattr__(self, name):  # everything else (ex, n_windows, boxes, ...) is the wrapped scanner's
        return getattr(self.scanner, name)

    def detect(self, gray, timings: dict | None = None):
        import time

        boxes, f, _ = self.scanner.detect(gray, timings)
        t0 = time.perf_counter()
        if len(boxes):
            ef = edge_frame(gray, self.contour.params)
            S = self.contour.frame_llr(self.contour.features(ef, boxes, self.centre, self.flip))
        else:
            S = np.zeros(0)
        z = self.contour.logit(f, S)
        p = self.contour.prob(f, S)
        keep = p >= self.threshold
        order = np.argsort(-z[keep], kind="mergesort")
        self.last_contour = S[keep][order]
        self.last_svm = np.asarray(f, float)[keep][order]
        if timings is not None:
            timings["contour"] = timings.get("contour", 0.0) + time.perf_counter() - t0
        return boxes[keep][order], z[keep][order], p[keep][order]
