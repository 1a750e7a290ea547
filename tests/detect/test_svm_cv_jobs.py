"""train-svm's cross-validation in worker processes gives exactly the serial result; the liblinear tolerance."""

import numpy as np
import pytest

from omnitrack.detect import svm


def _data(seed=0, n=400, d=30):
    rng = np.random.default_rng(seed)
    y = np.where(rng.random(n) < 0.4, 1, -1).astype(np.int8)
    X = rng.normal(size=(n, d)).astype(np.float32)
    X[y > 0, :5] += 0.8  # separable in part: the C values give different held-out APs
    return X, y


def test_choose_c_jobs_same_as_serial():
    X, y = _data()
    c1, s1 = svm.choose_c(X, y, (0.001, 0.1, 10.0), 3, seed=4, jobs=1)
    c2, s2 = svm.choose_c(X, y, (0.001, 0.1, 10.0), 3, seed=4, jobs=2)
    assert c1 == c2
    assert s1 == s2  # the same fits on the same folds, in the same order
    assert len(set(s1.values())) > 1  # the grid really is compared
    assert svm._CV_DATA is None  # the shared data is released


def test_choose_c_matches_a_naive_cross_validation():
    from sklearn.metrics import average_precision_score
    from sklearn.model_selection import StratifiedKFold
    from sklearn.svm import LinearSVC

    X, y = _data(1)
    _, scores = svm.choose_c(X, y, (0.01, 1.0), 3, seed=2, jobs=2)
    for C in (0.01, 1.0):
        aps = []
        for tr, te in StratifiedKFold(3, shuffle=True, random_state=2).split(X, y):
            clf = LinearSVC(C=C, class_weight="balanced", tol=svm.SVC_TOL, max_iter=5000, random_state=2)
            clf.fit(X[tr], y[tr])
            aps.append(average_precision_score(y[te] > 0, clf.decision_function(X[te])))
        assert scores[repr(C)] == pytest.approx(np.mean(aps), abs=1e-6)


def test_train_with_jobs_same_model():
    X, y = _data(2)
    m1, r1 = svm.train(X, y, c_grid=(0.01, 1.0), cv_folds=3, hard_negative_rounds=0, hard_negatives_per_round=0,
                       platt_holdout=0.2, seed=0, jobs=1)
    m2, r2 = svm.train(X, y, c_grid=(0.01, 1.0), cv_folds=3, hard_negative_rounds=0, hard_negatives_per_round=0,
                       platt_holdout=0.2, seed=0, jobs=2)
    assert r1["C"] == r2["C"]
    np.testing.assert_array_equal(m1.w, m2.w)
    assert m1.b == m2.b and (m1.A, m1.B) == (m2.A, m2.B)
