"""Linear SVM training (C by cross-validation, hard-negative mining) and the Platt posterior (thesis §4.5).

The model is plain arrays: ``w (D,) float32``, ``b``, Platt ``A, B`` with ``P(person | x) = 1 / (1 + exp(A·f + B))``,
``f = w·x + b``. Saved as ``svm.npz`` (format ``omnitrack-svm``) without pickle.

A **view-blended** model (metadata ``blend``) holds two templates, ``w = [w_top, w_side]`` (2·D): the score of a
person box is ``f = (1 − v)·w_top·x + v·w_side·x + b``, with ``v`` the box's viewing coordinate
(:func:`blend_coordinate`, from its own aspect). One linear template cannot be both a person seen from straight
above (a box about as long as wide: head and shoulders) and one seen from the side (3–4× longer than wide, the whole
body), and an omnidirectional frame holds both; the blend lets the template turn from one into the other along the
radius while every training sample still trains both (by its weight), unlike separate models per band.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import ArtefactError, InputDataError
from ..workspace import load_npz, save_npz

log = logging.getLogger("omnitrack.detect.svm")


# The viewing coordinate of a person box: its aspect, tangential width over radial length in pixels, on a log scale
# between these two (v = 0 at or above BLEND_ASPECT_TOP, 1 at or below BLEND_ASPECT_SIDE). A 1.7 × 0.5 m adult seen
# from the side has aspect 0.29; seen from straight above about 1 (shoulders as wide as head-to-toe is long).
BLEND_ASPECT_TOP = 1.0
BLEND_ASPECT_SIDE = 0.3
BLEND_META = {"coordinate": "log box aspect (arc width / radial length)", "aspect_top": BLEND_ASPECT_TOP,
              "aspect_side": BLEND_ASPECT_SIDE}


def blend_coordinate(boxes) -> np.ndarray:
    """Viewing coordinate ``v (N,)`` in [0, 1] of person polar boxes ``(θ, Δθ, r_in, r_out)``: 0 for a box as wide
    (arc length at mid-radius) as it is long (a person seen from above or below), 1 for one 3.3× longer than wide
    (seen from the side), linear in the log aspect between. A function of the box alone, so training samples, scan
    windows, local searches and the tracker's particles all get it the same way, on any camera."""
    b = np.asarray(boxes, float).reshape(-1, 4)
    length = np.maximum(b[:, 3] - b[:, 2], 1e-9)
    width = np.maximum(b[:, 1] * 0.5 * (b[:, 2] + b[:, 3]), 1e-9)
    v = np.log(BLEND_ASPECT_TOP * length / width) / math.log(BLEND_ASPECT_TOP / BLEND_ASPECT_SIDE)
    return np.clip(np.nan_to_num(v, nan=1.0), 0.0, 1.0)


def blend_features(X, v) -> np.ndarray:
    """The view-blended training features ``[(1 − v)·x, v·x]`` (N, 2D) float32: a linear model on them is the
    blended model's ``f`` (:class:`LinearModel`)."""
    X = np.asarray(X, np.float32)
    v = np.asarray(v, np.float32).reshape(-1, 1)
    return np.hstack([X * (np.float32(1.0) - v), X * v])


@dataclass
class LinearModel:
    w: np.ndarray
    b: float
    A: float
    B: float
    meta: dict = field(default_factory=dict)

    @property
    def blended(self) -> bool:
        """Whether this is a view-blended model (two templates, ``w = [w_top, w_side]``)."""
        return bool((self.meta or {}).get("blend"))

    @property
    def dim(self) -> int:
        """Descriptor dimension the model scores."""
        return len(self.w) // 2 if self.blended else len(self.w)

    def templates(self) -> tuple[np.ndarray, np.ndarray]:
        """``(w_top, w_side)`` float32 of a blended model (both ``w`` for a plain one)."""
        w = np.asarray(self.w, np.float32)
        if not self.blended:
            return w, w
        return w[:self.dim], w[self.dim:]

    def weights_at(self, v) -> np.ndarray:
        """Template(s) at viewing coordinate(s) ``v``: ``(D,)`` for a scalar, ``(N, D)`` for ``N`` values."""
        w1, w2 = self.templates()
        v = np.asarray(v, np.float32)
        if v.ndim == 0:
            return (np.float32(1.0) - v) * w1 + v * w2
        return (np.float32(1.0) - v)[:, None] * w1[None] + v[:, None] * w2[None]

    def decision(self, X, boxes=None) -> np.ndarray:
        """Decision values of descriptors ``X (N, D)``; a blended model needs the person ``boxes (N, 4)`` the
        descriptors are of (their viewing coordinate)."""
        X = np.asarray(X, np.float32)
        if not self.blended:
            return X @ self.w.astype(np.float32) + np.float32(self.b)
        if boxes is None:
            raise ValueError("a view-blended model scores descriptors together with their boxes")
        w1, w2 = self.templates()
        v = blend_coordinate(boxes).astype(np.float32)
        return (np.float32(1.0) - v) * (X @ w1) + v * (X @ w2) + np.float32(self.b)

    def prob(self, f) -> np.ndarray:
        return platt_prob(f, self.A, self.B)

    def save(self, path) -> Path:
        return save_npz(path, "omnitrack-svm", self.meta, w=self.w.astype(np.float32),
                        b=np.float64(self.b), A=np.float64(self.A), B=np.float64(self.B))

    @classmethod
    def load(cls, path) -> "LinearModel":
        meta, arr = load_npz(path, "omnitrack-svm")
        try:
            return cls(arr["w"].astype(np.float32), float(arr["b"]), float(arr["A"]), float(arr["B"]), meta)
        except KeyError as exc:
            raise ArtefactError(f"{path}: svm.npz lacks array {exc}; retrain with train-svm") from None


def platt_prob(f, A, B) -> np.ndarray:
    z = A * np.asarray(f, float) + B
    return np.where(z >= 0, np.exp(-np.abs(z)) / (1 + np.exp(-np.abs(z))), 1 / (1 + np.exp(-np.abs(z))))


def fit_platt(f, y) -> tuple[float, float]:
    """Platt (1999) sigmoid on held-out decision values with the regularised targets t₊ = (N₊+1)/(N₊+2),
    t₋ = 1/(N₋+2); Newton's method with backtracking (Lin, Lin & Weng 2007)."""
    f = np.asarray(f, float)
    y = np.asarray(y) > 0
    npos, nneg = int(y.sum()), int((~y).sum())
    if npos == 0 or nneg == 0:
        raise InputDataError(f"Platt fit needs held-out positives and negatives, got {npos} and {nneg}; "
                             f"extract more samples")
    t = np.where(y, (npos + 1.0) / (npos + 2.0), 1.0 / (nneg + 2.0))
    A, B = 0.0, math.log((nneg + 1.0) / (npos + 1.0))

    def loss(A, B):
        z = f * A + B
        return float(np.sum(np.where(z >= 0, t * z + np.log1p(np.exp(-z)), (t - 1) * z + np.log1p(np.exp(z)))))

    cur = loss(A, B)
    for _ in range(100):
        z = f * A + B
        p = np.where(z >= 0, np.exp(-z) / (1 + np.exp(-z)), 1 / (1 + np.exp(z)))
        q = 1 - p
        d2 = p * q
        h11 = float(np.sum(f * f * d2)) + 1e-12
        h22 = float(np.sum(d2)) + 1e-12
        h21 = float(np.sum(f * d2))
        d1 = t - p
        g1 = float(np.sum(f * d1))
        g2 = float(np.sum(d1))
        if abs(g1) < 1e-5 and abs(g2) < 1e-5:
            break
        det = h11 * h22 - h21 * h21
        dA = -(h22 * g1 - h21 * g2) / det
        dB = -(-h21 * g1 + h11 * g2) / det
        gd = g1 * dA + g2 * dB
        step = 1.0
        while step >= 1e-10:
            nA, nB = A + step * dA, B + step * dB
            new = loss(nA, nB)
            if new < cur + 1e-4 * step * gd:
                A, B, cur = nA, nB, new
                break
            step /= 2
        else:
            break
    return float(A), float(B)


# liblinear's stopping tolerance: 1e-3 instead of sklearn's 1e-4 halves the fits (C = 1 with mined negatives took
# ~3x the iterations) at the same held-out AP (demo features: 0.99755 / 0.99755 at C = 0.1, 0.9975 / 0.9974 at C = 1)
SVC_TOL = 1e-3


def _fit_svc(X, y, C, seed):
    from sklearn.svm import LinearSVC

    clf = LinearSVC(C=C, class_weight="balanced", dual="auto", tol=SVC_TOL, max_iter=5000, random_state=seed)
    with _quiet():
        clf.fit(X, y)
    return clf.coef_.ravel().astype(np.float32), float(clf.intercept_[0])


class _quiet:
    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        from sklearn.exceptions import ConvergenceWarning

        warnings.simplefilter("ignore", ConvergenceWarning)

    def __exit__(self, *a):
        self._w.__exit__(*a)


_CV_DATA: tuple | None = None  # (X, y) shared with forked cross-validation workers (copy-on-write, no pickling)


def _cv_fold(job):
    C, tr, te, seed = job
    from sklearn.metrics import average_precision_score

    X, y = _CV_DATA
    w, b = _fit_svc(X[tr], y[tr], C, seed)
    return average_precision_score(y[te] > 0, X[te] @ w + b)


def choose_c(X, y, c_grid, folds: int, seed: int, jobs: int = 1, groups=None) -> tuple[float, dict[str, float]]:
    """C with the best mean average precision over stratified folds; returns ``(C, {C: mean AP})``. ``jobs`` > 1
    fits the (C, fold) pairs in that many forked processes (the same fits, so the same result). ``groups`` (N,):
    folds that keep each group whole (``StratifiedGroupKFold``; e.g. the training sequence of each sample, so C
    is chosen for footage the fit has not seen — windows of one person in neighbouring frames otherwise sit in
    both the fit and the test fold); fewer groups than folds fall back to plain stratified folds."""
    global _CV_DATA
    from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold

    if groups is not None and len(np.unique(groups)) >= folds:
        splits = list(StratifiedGroupKFold(n_splits=folds, shuffle=True, random_state=seed).split(X, y, groups))
    else:
        splits = list(StratifiedKFold(n_splits=folds, shuffle=True, random_state=seed).split(X, y))
    work = [(float(C), tr, te, seed) for C in c_grid for tr, te in splits]
    _CV_DATA = (X, y)
    try:
        import multiprocessing as mp

        if jobs > 1 and len(work) > 1 and "fork" in mp.get_all_start_methods():
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=min(jobs, len(work)), mp_context=mp.get_context("fork")) as ex:
                aps = list(ex.map(_cv_fold, work))
        else:
            aps = [_cv_fold(j) for j in work]
    finally:
        _CV_DATA = None
    scores = {}
    for k, C in enumerate(c_grid):
        scores[repr(float(C))] = float(np.mean(aps[k * len(splits):(k + 1) * len(splits)]))
    best = max(scores, key=lambda k: (scores[k], -float(k)))
    return float(best), scores


def train(X, y, *, c_grid, cv_folds: int, hard_negative_rounds: int, hard_negatives_per_round: int,
          platt_holdout: float, seed: int, mine: Callable[[np.ndarray, float, int], np.ndarray] | None = None,
          jobs: int = 1, v=None, groups=None) -> tuple[LinearModel, dict]:
    """Train a linear SVM. ``mine(w, b, cap)`` returns descriptors of the highest-scoring windows that overlap no
    person in the training frames (hard negatives); it is called ``hard_negative_rounds`` times. The Platt sigmoid
    is fitted on a stratified held-out ``platt_holdout`` share of the samples, which the SVM never sees. C is
    chosen by cross-validation on the initial set (for the mining rounds) and again on the final training set
    (for the final SVM); intermediate rounds reuse the current C. Returns ``(model, report)``.

    ``v (N,)``: the samples' viewing coordinates (:func:`blend_coordinate`) — train a view-blended model on
    :func:`blend_features`, its two templates penalised each on its own (fitting a shared template plus a
    penalised deviation instead held the templates too close: the demo recipe's held-out AP50 0.819 → 0.795 / 0.805
    at deviation scales 1 / 2); ``mine`` gets the model's weights and must return blended features of the mined
    windows; the returned model has ``meta["blend"]`` set.

    ``groups (N,)`` (e.g. each sample's training sequence): C is cross-validated over folds that keep each group
    whole (:func:`choose_c`); ``mine`` must then return ``(X, groups)`` of the mined windows."""
    from sklearn.metrics import average_precision_score

    blend = v is not None
    X = blend_features(X, v) if blend else np.asarray(X, np.float32)
    y = np.where(np.asarray(y) > 0, 1, -1).astype(np.int8)
    npos, nneg = int((y > 0).sum()), int((y < 0).sum())
    if npos < cv_folds or nneg < cv_folds:
        raise InputDataError(f"features hold {npos} positives and {nneg} negatives; need at least {cv_folds} of "
                             f"each (train_svm.cv_folds) — extract features from a dataset with annotated people")
    rng = np.random.default_rng(seed)
    hold = np.zeros(len(y), bool)
    for cls in (-1, 1):
        idx = np.nonzero(y == cls)[0]
        k = max(1, int(round(platt_holdout * len(idx))))
        hold[rng.choice(idx, size=k, replace=False)] = True
    Xtr, ytr = X[~hold], y[~hold]
    Xho, yho = X[hold], y[hold]
    gtr = None if groups is None else np.asarray(groups)[~hold]
    rounds = []
    C, cv = choose_c(Xtr, ytr, c_grid, cv_folds, seed, jobs, gtr)
    w, b = _fit_svc(Xtr, ytr, C, seed)
    rounds.append({"round": 0, "C": C, "cv_ap": cv, "n_pos": int((ytr > 0).sum()), "n_neg": int((ytr < 0).sum())})
    log.info("round 0: C=%g, CV AP %s", C, cv)
    for rnd in range(1, hard_negative_rounds + 1):
        if mine is None:
            break
        got = mine(w, b, hard_negatives_per_round)
        gh = None
        if gtr is not None:
            got, gh = got
        Xh = np.asarray(got, np.float32).reshape(-1, X.shape[1])
        n_hard = len(Xh)
        if n_hard:
            # a share of the mined windows goes to the Platt hold-out so the posterior sees hard negatives too
            to_hold = rng.random(n_hard) < platt_holdout
            Xho = np.concatenate([Xho, Xh[to_hold]])
            yho = np.concatenate([yho, -np.ones(int(to_hold.sum()), np.int8)])
            Xtr = np.concatenate([Xtr, Xh[~to_hold]])
            ytr = np.concatenate([ytr, -np.ones(int((~to_hold).sum()), np.int8)])
            if gtr is not None:
                gtr = np.concatenate([gtr, np.asarray(gh).reshape(-1)[~to_hold]])
        final = rnd == hard_negative_rounds
        if final:  # C by cross-validation on the final training set
            C, cv = choose_c(Xtr, ytr, c_grid, cv_folds, seed, jobs, gtr)
        w, b = _fit_svc(Xtr, ytr, C, seed)
        rounds.append({"round": rnd, "C": C, "cv_ap": cv if final else None, "hard_negatives": n_hard,
                       "n_pos": int((ytr > 0).sum()), "n_neg": int((ytr < 0).sum())})
        if final:
            log.info("round %d: %d hard negatives, C=%g, CV AP %s", rnd, n_hard, C, cv)
        else:  # an intermediate round keeps the current C and is not cross-validated
            log.info("round %d: %d hard negatives, C=%g kept (no cross-validation in intermediate rounds)", rnd,
                     n_hard, C)
    f_ho = Xho @ w + b
    A, B = fit_platt(f_ho, yho)
    report = {"C": C, "rounds": rounds, "cv_ap": rounds[-1]["cv_ap"][repr(float(C))],
              "holdout_ap": float(average_precision_score(yho > 0, f_ho)),
              "holdout": {"n_pos": int((yho > 0).sum()), "n_neg": int((yho < 0).sum())},
              "platt": {"A": A, "B": B}, "holdout_mask": hold}
    return LinearModel(w, b, A, B, {"blend": dict(BLEND_META)} if blend else {}), report


# ----------------------------------------------------------------------------------------------------------------
# Frame-level posterior (issue 5): the window-sample fit sees the sample prior of the feature set, not the window
# prior of a whole-frame scan, and over-states the posterior of the scan's false positives.
# ----------------------------------------------------------------------------------------------------------------
MATCHED, FALSE, IGNORED = 1, 0, -1


def label_detections(boxes, scores, people, visibility=None, *, iou_min: float = 0.5,
                     min_visibility: float = 0.5) -> np.ndarray:
    """Labels (K,) int8 of one frame's post-NMS detections against its annotated people: greedy one-to-one
    matching in descending score, each detection taking the free person of highest sector IoU ≥ ``iou_min``
    (:func:`omnitrack.evaluate.matching.polar_iou`). ``MATCHED`` (1) for a match with a person of visibility ≥
    ``min_visibility``, ``IGNORED`` (−1) for one that matches only a less visible person (neither right nor wrong),
    ``FALSE`` (0) otherwise."""
    from ..evaluate.matching import polar_iou

    boxes = np.asarray(boxes, float).reshape(-1, 4)
    scores = np.asarray(scores, float).reshape(-1)
    people = np.asarray(people, float).reshape(-1, 4)
    if len(scores) != len(boxes):
        raise InputDataError(f"label_detections: {len(boxes)} boxes but {len(scores)} scores; give one score a box")
    vis = np.ones(len(people)) if visibility is None else np.asarray(visibility, float).reshape(-1)
    out = np.full(len(boxes), FALSE, np.int8)
    if len(boxes) == 0 or len(people) == 0:
        return out
    iou = polar_iou(boxes, people)
    free = np.ones(len(people), bool)
    for i in np.argsort(-scores, kind="stable"):
        cand = np.where(free & (iou[i] >= iou_min), iou[i], -1.0)
        j = int(np.argmax(cand))
        if cand[j] < 0:
            continue
        free[j] = False
        out[i] = MATCHED if vis[j] >= min_visibility else IGNORED
    return out


def operating_point(f, labels, A: float, B: float, n_people: int, p: float = 0.5) -> dict:
    """Frame-level precision / recall of detections (decision values ``f``, :func:`label_detections` labels;
    ignored ones left out) at posterior ≥ ``p`` under the sigmoid (A, B); ``n_people`` = the visible people."""
    f = np.asarray(f, float)
    lab = np.asarray(labels)
    keep = (lab != IGNORED) & (platt_prob(f, A, B) >= p)
    tp = int(np.sum(lab[keep] == MATCHED))
    n = int(keep.sum())
    return {"p": float(p), "detections": n, "true": tp, "precision": tp / n if n else float("nan"),
            "recall": tp / n_people if n_people else float("nan")}


def fit_platt_frames(f, labels) -> tuple[float, float]:
    """Platt sigmoid on whole-frame detections: decision values ``f`` and :func:`label_detections` labels
    (ignored ones left out). Raises InputDataError when the frames gave no true or no false detection."""
    f = np.asarray(f, float)
    lab = np.asarray(labels)
    keep = lab != IGNORED
    try:
        return fit_platt(f[keep], lab[keep] == MATCHED)
    except InputDataError:
        raise InputDataError(f"frame-level Platt fit needs true and false detections, got "
                             f"{int(np.sum(lab == MATCHED))} and {int(np.sum(lab == FALSE))}; scan more "
                             f"calibration frames") from None
