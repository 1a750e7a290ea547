"""Box regression: a linear map from a detection's RAM descriptor to the correction of its polar box.

The scan's windows sit on a grid (angular stride, radial stride, a few widths and scales) and the local searches
move a box only in steps, so a detection often overlaps its person well but not well enough: on ``make demo``'s
test split 4.4 % of the people had a final detection at sector IoU 0.4–0.5 with them, lost to AP50 and to the
tracker. As in DPM and R-CNN ("bounding-box regression"), a ridge regression from the window's descriptor predicts
where the person is relative to the window, in the window's own frame, so it is the same map at every radius and
angle:

- ``shift`` = angular offset of the person's mid-angle over the box's angular width (wraps at 2π),
- ``log_width`` = log of the person's angular width over the box's,
- ``r_in``, ``r_out`` = offsets of the person's inner and outer radius over the box's radial length (on a floor
  mount, whose windows the descriptors read reversed along the radius, those of the outer and inner radius with
  the sign turned: the same body ends as on a ceiling mount, so one map serves both).

Training samples (:func:`jitter_boxes`, called by ``train-svm``): the annotated people of training frames with
their boxes perturbed at random (about the spread of the scan's own localisation errors), plus the scanner's own
post-NMS detections of those frames that overlap a person; the ridge penalty is chosen by the held-out mean IoU over
folds of whole sequences. Predictions are clamped to :data:`LIMITS`, so a window the regression does not understand
cannot be thrown across the frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ArtefactError
from ..workspace import load_npz, save_npz

FORMAT = "omnitrack-boxreg"
TARGETS = ("shift", "log_width", "r_in", "r_out")
LIMITS = np.array([0.5, 0.7, 0.5, 0.5])  # largest |correction| applied, per target
JITTER_SD = (0.15, 0.3, 0.12, 0.12)  # spread of the training perturbations, per target (cf. the scan's errors)
MIN_IOU = 0.3  # training boxes overlap their person at least this much (sector IoU)


def _flips(flip_r, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(flip_r, bool), (n,))


def targets(boxes, people, flip_r=False) -> np.ndarray:
    """Regression targets (N, 4) of polar boxes ``boxes`` towards ``people`` (both (N, 4), row by row).
    ``flip_r`` (bool or (N,)): the box is read head→feet along the radius (a floor mount, as the descriptor reads
    it): the radial targets are then those of the feet end and the head end, so they mean the same body ends
    whatever the mount."""
    b = np.asarray(boxes, float).reshape(-1, 4)
    g = np.asarray(people, float).reshape(-1, 4)
    h = b[:, 3] - b[:, 2]
    t_in, t_out = (g[:, 2] - b[:, 2]) / h, (g[:, 3] - b[:, 3]) / h
    f = _flips(flip_r, len(b))
    return np.stack([(np.mod(g[:, 0] - b[:, 0] + math.pi, 2 * math.pi) - math.pi) / b[:, 1],
                     np.log(g[:, 1] / b[:, 1]), np.where(f, -t_out, t_in), np.where(f, -t_in, t_out)],
                    axis=1)


def apply(boxes, t, flip_r=False) -> np.ndarray:
    """The boxes (N, 4) moved by corrections ``t`` (N, 4) (the inverse of :func:`targets`)."""
    b = np.asarray(boxes, float).reshape(-1, 4)
    t = np.asarray(t, float).reshape(-1, 4).copy()
    f = _flips(flip_r, len(b))
    t[:, 2], t[:, 3] = np.where(f, -t[:, 3], t[:, 2]), np.where(f, -t[:, 2], t[:, 3])
    h = b[:, 3] - b[:, 2]
    out = b.copy()
    out[:, 0] = np.mod(b[:, 0] + t[:, 0] * b[:, 1], 2 * math.pi)
    out[:, 1] = np.minimum(b[:, 1] * np.exp(t[:, 1]), 2 * math.pi)
    out[:, 2] = np.maximum(b[:, 2] + t[:, 2] * h, 0.0)
    out[:, 3] = np.maximum(b[:, 3] + t[:, 3] * h, out[:, 2])
    return out


def jitter_boxes(people, n: int, rng: np.random.Generator, sd=JITTER_SD, min_iou: float = MIN_IOU):
    """``n`` random perturbations of each polar box of ``people`` (M, 4) → ``(boxes, source people)``, both (K, 4):
    width × exp(N(0, sd₁)), mid-angle shifted by N(0, sd₀) widths, inner / outer radius moved by N(0, sd₂ / sd₃)
    radial lengths; perturbations that overlap their person less than ``min_iou`` or lose half its length are
    dropped."""
    from ..evaluate.matching import polar_iou_elem

    g = np.repeat(np.asarray(people, float).reshape(-1, 4), int(n), axis=0)
    if len(g) == 0:
        return np.zeros((0, 4)), np.zeros((0, 4))
    h = g[:, 3] - g[:, 2]
    e = rng.normal(0.0, 1.0, (len(g), 4)) * np.asarray(sd, float)
    b = g.copy()
    b[:, 1] = np.minimum(g[:, 1] * np.exp(e[:, 1]), 2 * math.pi)
    b[:, 0] = np.mod(g[:, 0] + e[:, 0] * b[:, 1], 2 * math.pi)
    b[:, 2] = np.maximum(g[:, 2] + e[:, 2] * h, 0.0)
    b[:, 3] = g[:, 3] + e[:, 3] * h
    ok = (b[:, 3] - b[:, 2] > 0.5 * h) & (polar_iou_elem(b, g) >= min_iou)
    return b[ok], g[ok]


@dataclass
class BoxRegressor:
    """``t = clip(X · Wᵀ + b)``: corrections (:data:`TARGETS`) of the boxes whose window descriptors are ``X``."""

    W: np.ndarray  # (4, D) float32
    b: np.ndarray  # (4,)
    spec_digest: str  # the feature spec the descriptors follow (the SVM's)
    meta: dict = field(default_factory=dict)

    @property
    def dim(self) -> int:
        return int(self.W.shape[1])

    def predict(self, X) -> np.ndarray:
        X = np.asarray(X, np.float32).reshape(-1, self.dim)
        t = X @ self.W.T + self.b
        return np.clip(t.astype(float), -LIMITS, LIMITS)

    def refine(self, boxes, X, flip_r=False) -> np.ndarray:
        """The boxes (N, 4) corrected by the predictions for their descriptors ``X`` (N, D); ``flip_r``: the
        camera is floor-mounted (its windows are read reversed along the radius, see :func:`targets`)."""
        boxes = np.asarray(boxes, float).reshape(-1, 4)
        if len(boxes) == 0:
            return boxes.copy()
        return apply(boxes, self.predict(X), flip_r)

    def save(self, path) -> Path:
        return save_npz(path, FORMAT, dict(self.meta, spec_digest=self.spec_digest, targets=list(TARGETS)),
                        W=np.asarray(self.W, np.float32), b=np.asarray(self.b, np.float64))

    @classmethod
    def load(cls, path) -> "BoxRegressor":
        meta, a = load_npz(path, FORMAT)
        W, b = a.get("W"), a.get("b")
        if (W is None or b is None or W.ndim != 2 or W.shape[0] != len(TARGETS) or b.shape != (len(TARGETS),)
                or not np.all(np.isfinite(W)) or not np.all(np.isfinite(b))):
            raise ArtefactError(f"{path}: box regression arrays W {None if W is None else W.shape} / b "
                                f"{None if b is None else b.shape} are not (4, D) / (4,) finite; retrain with "
                                f"omnitrack train-svm")
        if meta.get("targets") != list(TARGETS):
            raise ArtefactError(f"{path}: box regression targets {meta.get('targets')} are not {list(TARGETS)}; "
                                f"retrain with omnitrack train-svm")
        digest = str(meta.pop("spec_digest", ""))
        meta.pop("targets", None)
        return cls(W.astype(np.float32), b.astype(np.float64), digest, meta)


def mean_iou(boxes, people) -> float:
    from ..evaluate.matching import polar_iou_elem

    return float(np.mean(polar_iou_elem(np.asarray(boxes, float), np.asarray(people, float)))) if len(boxes) else 0.0


def _ridge_stats(X, T):
    """Sufficient statistics (n, Σx, Σx xᵀ, Σx tᵀ, Σt) of rows ``X`` (N, D), targets ``T`` (N, 4)."""
    return len(X), X.sum(axis=0), X.T @ X, X.T @ T, T.sum(axis=0)


def _ridge_solve(stats, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Ridge with an unpenalised intercept from sufficient statistics → (coef (4, D), intercept (4,))."""
    from scipy.linalg import cho_factor, cho_solve

    n, sx, G, XT, st = stats
    Gc = G - np.outer(sx, sx) / n
    XTc = XT - np.outer(sx, st) / n
    Gc[np.diag_indices_from(Gc)] += float(alpha)
    coef = cho_solve(cho_factor(Gc, check_finite=False), XTc, check_finite=False)  # (D, 4)
    return coef.T, (st - coef.T @ sx) / n


def fit(X, boxes, people, groups, alphas=(100.0, 300.0, 1000.0, 3000.0, 10000.0), folds: int = 3,
        spec_digest: str = "", flip_r=False) -> tuple[BoxRegressor, dict]:
    """Ridge regression of the corrections of ``boxes`` towards ``people`` (both (N, 4)) on descriptors ``X``
    (N, D); the penalty from ``alphas`` by the mean held-out IoU of the corrected boxes over ``folds`` folds of
    whole ``groups`` (sequences; window folds when there are fewer groups than folds). Returns the regressor refit
    on everything and a report (per-alpha held-out mean IoU, the uncorrected boxes' mean IoU). The folds share one
    set of per-fold sufficient statistics, so each penalty costs one Cholesky solve per fold."""
    X = np.asarray(X, np.float64)
    boxes = np.asarray(boxes, float).reshape(-1, 4)
    people = np.asarray(people, float).reshape(-1, 4)
    flip = np.array(_flips(flip_r, len(boxes)))
    T = targets(boxes, people, flip)
    groups = np.asarray(groups).reshape(-1)
    if len(X) < 10 * len(TARGETS):
        raise ValueError(f"{len(X)} box-regression samples are too few")
    uniq = np.unique(groups)
    if len(uniq) >= folds:  # whole groups per fold, balanced by size (largest first into the smallest fold)
        sizes = {g: int(np.sum(groups == g)) for g in uniq}
        load = [0] * folds
        fold_of = {}
        for g in sorted(uniq, key=lambda g: (-sizes[g], g)):
            k = int(np.argmin(load))
            fold_of[g] = k
            load[k] += sizes[g]
        fold = np.array([fold_of[g] for g in groups])
    else:
        fold = np.random.default_rng(0).permutation(len(X)) % folds
    parts = [_ridge_stats(X[fold == k], T[fold == k]) for k in range(folds)]
    total = tuple(sum(p[i] for p in parts) for i in range(5))
    cv = {}
    for a in alphas:
        ious = []
        for k in range(folds):
            train = tuple(total[i] - parts[k][i] for i in range(5))
            coef, icpt = _ridge_solve(train, a)
            te = fold == k
            t = np.clip(X[te] @ coef.T + icpt, -LIMITS, LIMITS)
            ious.append(mean_iou(apply(boxes[te], t, flip[te]), people[te]))
        cv[float(a)] = float(np.mean(ious))
    best = max(cv, key=cv.get)
    coef, icpt = _ridge_solve(total, best)
    base = float(np.mean([mean_iou(boxes[fold == k], people[fold == k]) for k in range(folds)]))
    model = BoxRegressor(np.asarray(coef, np.float32), np.asarray(icpt, float), spec_digest,
                         {"alpha": best, "n_samples": int(len(X)), "cv_folds": int(folds)})
    return model, {"alpha": best, "cv_mean_iou": {f"{k:g}": v for k, v in cv.items()}, "uncorrected_mean_iou": base,
                   "n_samples": int(len(X)), "n_groups": int(len(uniq))}
