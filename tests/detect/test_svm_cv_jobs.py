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


def _grouped(seed=0, G=12, n=30, d=40):
    """Samples in groups of near-duplicates (one person in neighbouring frames), each group separable along its
    own direction: window folds see every group in the fit and overstate what generalises to a new group."""
    rng = np.random.default_rng(seed)
    wtrue = rng.normal(size=d)
    wtrue /= np.linalg.norm(wtrue)
    X, y, g = [], [], []
    for k in range(G):
        c = rng.normal(size=d)
        for i in range(n):
            lab = 1 if i % 2 == 0 else -1
            X.append(c + 0.05 * rng.normal(size=d) + lab * (0.3 * (1 + k % 3) * wtrue + 0.8 * np.sin(k + np.arange(d))))
            y.append(lab)
            g.append(k)
    return np.array(X, np.float32), np.array(y, np.int8), np.array(g)


def test_group_folds_keep_groups_whole_and_do_not_overstate():
    from sklearn.metrics import average_precision_score
    from sklearn.model_selection import StratifiedGroupKFold
    from sklearn.svm import LinearSVC

    X, y, g = _grouped()
    grid = (0.001, 0.01, 0.1, 1.0)
    _, win = svm.choose_c(X, y, grid, 3, seed=0)
    _, grp = svm.choose_c(X, y, grid, 3, seed=0, groups=g)
    assert max(win.values()) > 0.99 and max(grp.values()) < 0.9  # the leak, and its absence
    assert all(grp[k] < win[k] for k in win)
    # the group folds are StratifiedGroupKFold's (each group whole on one side)
    C = 0.1
    aps = []
    for tr, te in StratifiedGroupKFold(3, shuffle=True, random_state=0).split(X, y, g):
        assert not set(g[tr]) & set(g[te])
        clf = LinearSVC(C=C, class_weight="balanced", tol=svm.SVC_TOL, max_iter=5000, random_state=0).fit(X[tr], y[tr])
        aps.append(average_precision_score(y[te] > 0, clf.decision_function(X[te])))
    assert grp[repr(C)] == pytest.approx(np.mean(aps), abs=1e-6)
    # fewer groups than folds: window folds
    _, few = svm.choose_c(X, y, grid, 3, seed=0, groups=np.minimum(g, 1))
    assert few == win


def test_train_with_groups_takes_the_mined_windows_groups():
    X, y, g = _grouped(1)
    rng = np.random.default_rng(3)
    calls = []

    def mine(w, b, cap):
        calls.append(cap)
        Xm = rng.normal(size=(cap, X.shape[1])).astype(np.float32)
        return Xm, rng.integers(0, 12, cap)

    model, rep = svm.train(X, y, c_grid=(0.01, 0.1), cv_folds=3, hard_negative_rounds=2, hard_negatives_per_round=50,
                           platt_holdout=0.2, seed=0, mine=mine, groups=g)
    assert calls == [50, 50] and rep["rounds"][-1]["hard_negatives"] == 50
    assert rep["rounds"][-1]["n_neg"] > rep["rounds"][0]["n_neg"]
    with pytest.raises((TypeError, ValueError)):  # a plain-X miner with groups on is a programming error
        svm.train(X, y, c_grid=(0.1,), cv_folds=3, hard_negative_rounds=1, hard_negatives_per_round=10,
                  platt_holdout=0.2, seed=0, mine=lambda w, b, cap: np.zeros((cap, X.shape[1]), np.float32), groups=g)
