"""The block (Schur-complement) Levenberg–Marquardt of the bundle adjustment against scipy's dense MINPACK
``least_squares(method="lm")`` with a naive per-column Jacobian: same optimum on small synthetic problems with
known truth, badly scaled / badly conditioned parametrisations, the non-finite penalty, the robust pass, edge cases
(one view, no free intrinsics, no poses) and the stopping rules."""

import math

import numpy as np
import pytest
from scipy.optimize import least_squares

from omnitrack.camera import MeiCamera
from omnitrack.camera.calibrate import bundle, mei_fit, synthetic

TRUE = MeiCamera(xi=1.1, fx=280.0, fy=279.0, k1=0.05, k2=0.01, image_size=(1024, 768), centre=(515.3, 384.7),
                 annulus=(60, 370))
NO_SKEW = np.arange(mei_fit.N_INTR) != mei_fit.NAMES.index("s")


def _boards(seed, n_views, sigma=0.2, angles=None, pattern=(7, 5)):
    if angles is None:
        angles = tuple(float(v) for v in TRUE.ray_angle(np.array([63.0, 367.0])))
    cs, poses = synthetic.board_views(TRUE, n_views, pattern, 30.0, sigma, np.random.default_rng(seed),
                                      distance=(135.0, 324.0), angle_range=angles, max_tilt_deg=50)
    return bundle.Data.from_views(cs.views), poses


def _start(poses, seed, di=(0.03, 6.0, 6.0, 4.0, -4.0, 0.02, -0.005, 1e-3, -1e-3, 0.0), dp=(0.02, 2.0)):
    rng = np.random.default_rng(seed)
    intr = mei_fit.from_camera(TRUE) + np.asarray(di)
    p = poses.copy()
    p[:, :3] += rng.normal(scale=dp[0], size=(len(p), 3))
    p[:, 3:] += rng.normal(scale=dp[1], size=(len(p), 3))
    return intr, p


def _residual_fn(project, intr0, free, data, poses0=None):
    """The bundle residual written out independently of bundle.adjust (same parameter layout and penalty)."""
    nf = int(free.sum())

    def fun(x):
        intr = intr0.copy()
        intr[free] = x[:nf]
        poses = x[nf:].reshape(-1, 6) if poses0 is None else poses0
        r = (project(intr, bundle.camera_points(poses, data), data.obs) - data.obs).ravel()
        return np.where(np.isfinite(r), r, 1e3)

    return fun


def _naive_jac(fun, x):
    """One central difference per column (no block structure used)."""
    h = 1e-6 * np.maximum(1.0, np.abs(x))
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = h[k]
        cols.append((fun(x + e) - fun(x - e)) / (2 * h[k]))
    return np.stack(cols, axis=1)


def _reference(project, intr0, poses0, data, free, tol=1e-12, fit_poses=True):
    """Dense MINPACK LM (what bundle.adjust used before the block solver) → (x, residual vector)."""
    fun = _residual_fn(project, intr0, free, data, None if fit_poses else poses0)
    x0 = np.concatenate([intr0[free], poses0.ravel() if fit_poses else []])
    res = least_squares(fun, x0, jac=lambda x: _naive_jac(fun, x), method="lm", x_scale="jac", ftol=tol, xtol=tol,
                        gtol=tol, max_nfev=2000)
    return res.x, res.fun


def _rms(rvec):
    r = rvec.reshape(-1, 2)
    return math.sqrt(np.mean(np.sum(r * r, axis=1)))


def _x(sol, fit_poses=True):
    return np.concatenate([sol.intr[sol.free], sol.poses.ravel() if fit_poses else []])


def test_noise_free_boards_recover_the_truth():
    data, poses = _boards(1, 4, sigma=0.0)
    intr0, p0 = _start(poses, 1)
    sol = bundle.adjust(mei_fit.project, intr0, p0, data, NO_SKEW, None)
    assert sol.rms < 1e-6
    truth = mei_fit.from_camera(TRUE)
    assert np.allclose(sol.intr, truth, rtol=1e-6, atol=1e-7)
    assert np.allclose(sol.poses, poses, atol=1e-6)


@pytest.mark.parametrize("seed", [2, 3])
def test_same_optimum_as_dense_minpack(seed):
    data, poses = _boards(seed, 4)
    intr0, p0 = _start(poses, seed)
    sol = bundle.adjust(mei_fit.project, intr0, p0, data, NO_SKEW, None)
    x_ref, r_ref = _reference(mei_fit.project, intr0, p0, data, NO_SKEW)
    assert abs(sol.rms - _rms(r_ref)) < 1e-9
    # parameters: the same point to a tiny fraction of their formal standard deviation
    std = sol.intr_std()[NO_SKEW]
    assert np.all(np.abs(sol.intr[NO_SKEW] - x_ref[:9]) < 1e-4 * std)
    # the reported Jacobian is the full one (block assembly = naive per-column differences at the solution)
    J = _naive_jac(_residual_fn(mei_fit.project, sol.intr, NO_SKEW, data), _x(sol))
    assert sol.jac.shape == J.shape == (data.obs.size, 9 + 6 * 4)
    assert np.max(np.abs(sol.jac - J)) < 1e-6 * np.max(np.abs(J))


def test_badly_scaled_parametrisation_reaches_the_same_optimum():
    """Intrinsics carried in units spanning 10 orders of magnitude: the column scaling makes the iteration
    (nearly) invariant, the optimum is the unscaled problem's."""
    data, poses = _boards(4, 5)
    intr0, p0 = _start(poses, 4)
    unit = np.array([1e-4, 1e3, 1e3, 1e2, 1e2, 1e-6, 1e-5, 1e-3, 1e-3, 1.0])

    def project_scaled(q, P, obs):
        return mei_fit.project(q * unit, P, obs)

    plain = bundle.adjust(mei_fit.project, intr0, p0, data, NO_SKEW, None)
    scaled = bundle.adjust(project_scaled, intr0 / unit, p0, data, NO_SKEW, None)
    assert abs(scaled.rms - plain.rms) < 1e-9
    assert abs(scaled.nfev - plain.nfev) <= 2  # unscaled damping: 21 vs 42 evaluations on this problem
    std = plain.intr_std()[NO_SKEW]
    assert np.all(np.abs(scaled.intr[NO_SKEW] * unit[NO_SKEW] - plain.intr[NO_SKEW]) < 1e-3 * std)
    x_ref, r_ref = _reference(project_scaled, intr0 / unit, p0, data, NO_SKEW)
    assert abs(scaled.rms - _rms(r_ref)) < 1e-9


def test_badly_conditioned_xi_f_k1_valley():
    """Boards only near the axis: ξ, f and k1 barely separate (the scaled normal matrix is ill-conditioned), yet
    the block solver reaches MINPACK's cost."""
    data, poses = _boards(5, 4, angles=(0.25, 0.75))
    intr0, p0 = _start(poses, 5)
    sol = bundle.adjust(mei_fit.project, intr0, p0, data, NO_SKEW, None)
    Js = sol.jac / np.linalg.norm(sol.jac, axis=0)
    assert np.linalg.cond(Js) > 1e3  # really badly conditioned
    x_ref, r_ref = _reference(mei_fit.project, intr0, p0, data, NO_SKEW)
    assert abs(sol.rms - _rms(r_ref)) < 1e-9
    assert sol.rms ** 2 <= _rms(r_ref) ** 2 * (1 + 1e-10)


def test_non_finite_points_get_the_flat_penalty():
    """Points the model cannot image (NaN) cost a constant 1e3 per coordinate and pull on nothing: the fit equals
    the fit without them, a view that is entirely unimageable keeps its pose, and the reported residuals are NaN."""
    data, poses = _boards(6, 7)
    intr0, p0 = _start(poses, 6)
    blind = (data.view == 6) | ((data.view == 1) & (data.obs[:, 0] > np.median(data.obs[data.view == 1, 0])))
    obs_blind = data.obs[blind]

    def project_blind(intr, P, obs):
        out = mei_fit.project(intr, P, obs)
        hit = (obs[:, None, :] == obs_blind[None, :, :]).all(axis=2).any(axis=1)
        out[hit] = np.nan
        return out

    sol = bundle.adjust(project_blind, intr0, p0, data, NO_SKEW, None)
    assert np.all(np.isnan(sol.residuals[blind])) and np.all(np.isfinite(sol.residuals[~blind]))
    assert np.array_equal(sol.poses[6], p0[6])
    seen = data.subset(range(6)).point_subset(~blind[data.view != 6])
    ref = bundle.adjust(mei_fit.project, intr0, p0[:6], seen, NO_SKEW, None)
    e = sol.err[~blind]
    # (ftol is relative to the whole sum of squares, which the constant penalty dominates, so the penalised fit
    # stops a little earlier along the flat ξ-f direction)
    assert abs(math.sqrt(np.mean(e ** 2)) - ref.rms) < 1e-9
    assert np.all(np.abs(sol.intr - ref.intr)[NO_SKEW] < 0.01 * ref.intr_std()[NO_SKEW])
    _, r_ref = _reference(project_blind, intr0, p0, data, NO_SKEW)
    assert np.all(r_ref.reshape(-1, 2)[blind] == 1e3)
    assert abs(math.sqrt(np.mean(np.sum(r_ref.reshape(-1, 2)[~blind] ** 2, axis=1))) - ref.rms) < 1e-8


def test_steps_into_the_unimageable_region_are_rejected():
    """A Gauss-Newton step that would land where part of the data cannot be imaged costs the penalty and is
    rejected; the damped steps then converge to MINPACK's optimum (direct use of :func:`bundle.lm_blocks`)."""
    rng = np.random.default_rng(7)
    m = 40
    t = rng.uniform(0.5, 1.5, m)
    phi = rng.normal(size=(m, 6))
    b_true = rng.normal(size=6) * 0.1
    y = 1.0 * t + phi @ b_true + rng.normal(scale=1e-3, size=m)
    far = t > 1.0
    calls = {"penalised": 0}

    def fun(x):
        a, b = x[0], x[1:]
        r = a * a * t + phi @ b - y
        if a > 1.5:  # the "model" cannot image the far half of the data beyond a = 1.5
            r = np.where(far, np.nan, r)
            calls["penalised"] += 1
        return np.where(np.isfinite(r), r, 1e3)

    def jac_blocks(x):
        return (2 * x[0] * t)[:, None], phi.copy()

    x0 = np.concatenate([[0.3], np.zeros(6)])
    res = bundle.lm_blocks(fun, jac_blocks, x0, 1, 1, np.zeros(m, int), ftol=1e-14, xtol=1e-14, gtol=1e-14,
                           tau=1e-12)
    assert calls["penalised"] >= 1
    ref = least_squares(fun, x0, jac=lambda x: np.hstack(jac_blocks(x)), method="lm", x_scale="jac", ftol=1e-14,
                        xtol=1e-14, gtol=1e-14)
    assert abs(res.x[0] - 1.0) < 0.01
    assert np.allclose(res.x, ref.x, atol=1e-9)
    assert abs(res.cost - ref.cost) < 1e-12 * max(ref.cost, 1.0)


def test_robust_pass_same_inliers_and_optimum_as_dense_irls():
    """The IRLS robust pass + outlier rule + final least squares, done with least_squares, keeps the same corners
    and reaches the same final RMS."""
    data, poses = _boards(8, 4)
    rng = np.random.default_rng(8)
    bad = rng.choice(len(data.obs), 6, replace=False)
    data.obs[bad] += rng.normal(scale=8.0, size=(6, 2))
    intr0, p0 = _start(poses, 8)
    rob = bundle.Robust("soft_l1", 1.0, 5.0, 2.0)
    sol = bundle.adjust(mei_fit.project, intr0, p0, data, NO_SKEW, rob)

    fun = _residual_fn(mei_fit.project, intr0, NO_SKEW, data)
    x = np.concatenate([intr0[NO_SKEW], p0.ravel()])
    for _ in range(bundle.IRLS_ROUNDS):
        r = fun(x).reshape(-1, 2)
        wr = np.repeat(np.sqrt(bundle._rho_prime("soft_l1", np.sum(r * r, axis=1))), 2)
        x = least_squares(lambda x_: fun(x_) * wr, x, jac=lambda x_: _naive_jac(fun, x_) * wr[:, None],
                          method="lm", x_scale="jac", ftol=1e-8, xtol=1e-8).x
    e = np.hypot(*fun(x).reshape(-1, 2).T)
    inl = e <= max(2.0, 5.0 * 1.4826 * np.median(e))
    assert np.array_equal(sol.inliers, inl)
    assert not inl[bad].any()
    intr1 = intr0.copy()
    intr1[NO_SKEW] = x[:9]
    _, r_ref = _reference(mei_fit.project, intr1, x[9:].reshape(-1, 6), data.point_subset(inl), NO_SKEW)
    assert abs(math.sqrt(np.mean(sol.err[inl] ** 2)) - _rms(r_ref)) < 1e-9


def test_single_view_and_no_free_intrinsics():
    data, poses = _boards(9, 1, pattern=(9, 6))
    intr0, p0 = _start(poses, 9, di=(0.01, 2.0, 2.0, 1.0, -1.0, 0.005, 0, 0, 0, 0))
    # one view, intrinsics free: the Schur complement of a single 6×6 block
    free = NO_SKEW & (np.arange(mei_fit.N_INTR) < 5)  # ξ, fx, fy, cx, cy (distortion is not separable here)
    sol = bundle.adjust(mei_fit.project, intr0, p0, data, free, None)
    _, r_ref = _reference(mei_fit.project, intr0, p0, data, free)
    assert abs(sol.rms - _rms(r_ref)) < 1e-9
    # nf = 0: only the pose (fit_pose), no Schur complement at all
    truth = mei_fit.from_camera(TRUE)
    pose, r = bundle.fit_pose(mei_fit.project, truth, p0[0], data)
    x_ref, r_ref = _reference(mei_fit.project, truth, p0, data, np.zeros(mei_fit.N_INTR, bool))
    assert np.allclose(pose, x_ref, atol=1e-8)
    assert abs(_rms(r.ravel()) - _rms(r_ref)) < 1e-10
    assert _rms(r.ravel()) < 0.4  # σ = 0.2 px per coordinate


def test_fixed_poses_fit_only_intrinsics():
    data, poses = _boards(10, 3)
    intr0, _ = _start(poses, 10)
    sol = bundle.adjust(mei_fit.project, intr0, poses, data, NO_SKEW, None, fit_poses=False)
    assert np.array_equal(sol.poses, poses) and sol.jac.shape == (data.obs.size, 9)
    x_ref, r_ref = _reference(mei_fit.project, intr0, poses, data, NO_SKEW, fit_poses=False)
    assert abs(sol.rms - _rms(r_ref)) < 1e-9
    assert np.all(np.abs(sol.intr[NO_SKEW] - x_ref) < 1e-4 * sol.intr_std()[NO_SKEW])


def test_stopping_rules():
    data, poses = _boards(11, 3)
    intr0, p0 = _start(poses, 11)
    fun = _residual_fn(mei_fit.project, intr0, NO_SKEW, data)
    fun.rows_of_view = np.repeat(data.view, 2)
    jac = lambda x_: bundle._grouped_jac_blocks(fun, x_, 9, 3)  # noqa: E731
    x0 = np.concatenate([intr0[NO_SKEW], p0.ravel()])
    # the evaluation budget
    res = bundle.lm_blocks(fun, jac, x0, 9, 3, fun.rows_of_view, ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=3)
    assert res.status == 5 and res.nfev == 3
    # converged: the cost no longer moves (ftol) or the step vanishes (xtol)
    res = bundle.lm_blocks(fun, jac, x0, 9, 3, fun.rows_of_view, ftol=1e-12, xtol=1e-12, gtol=1e-12)
    assert res.status in (1, 2, 3)
    assert np.allclose(res.fun, fun(res.x)) and res.cost == pytest.approx(0.5 * float(res.fun @ res.fun))
    # started at the optimum with a loose gtol: stops before any step, its Jacobian is the one at x
    again = bundle.lm_blocks(fun, jac, res.x, 9, 3, fun.rows_of_view, ftol=1e-12, xtol=1e-12, gtol=1e-4)
    assert again.status == 4 and again.nfev == 1 and np.array_equal(again.x, res.x)
    Ja, Jp = jac(res.x)
    assert np.array_equal(again.blocks[0], Ja) and np.array_equal(again.blocks[1], Jp)


def test_schur_step_equals_the_dense_damped_solve(rng):
    """The Schur-complement step = the dense solve of ``[J; √λ I] p = [−r; 0]`` (QR, no normal equations), with
    and without iterative refinement, on a random block-structured Jacobian with badly scaled intrinsic columns."""
    nf, nv, per = 4, 5, 14
    views = np.repeat(np.arange(nv), per)
    Ja = rng.normal(size=(nv * per, nf)) * np.array([1e-3, 1.0, 1e3, 1.0])
    Ja[:, 3] = Ja[:, 1] + 1e-3 * rng.normal(size=nv * per)  # two nearly collinear columns
    Jp = rng.normal(size=(nv * per, 6))
    r = rng.normal(size=nv * per)
    J = bundle._dense_jac(Ja, Jp, views, nv)
    D = np.linalg.norm(J, axis=0)
    Js, Da, Db = J / D, D[:nf], D[nf:].reshape(nv, 6)
    E = (views[None, :] == np.arange(nv)[:, None]).astype(float)
    U = Ja.T @ Ja / np.outer(Da, Da)
    V = (E @ (Jp[:, :, None] * Jp[:, None, :]).reshape(-1, 36)).reshape(nv, 6, 6) / (Db[:, :, None] * Db[:, None, :])
    W = (E @ (Ja[:, :, None] * Jp[:, None, :]).reshape(-1, nf * 6)).reshape(nv, nf, 6) / (Da[None, :, None] *
                                                                                             Db[:, None, :])
    ga, gb = Ja.T @ r / Da, (E @ (Jp * r[:, None])) / Db
    for lam in (1e-9, 1e-3, 10.0):
        A = np.vstack([Js, math.sqrt(lam) * np.eye(Js.shape[1])])
        ref = np.linalg.lstsq(A, np.concatenate([-r, np.zeros(Js.shape[1])]), rcond=None)[0]
        for refine in (0, 1):
            pa, pb = bundle.damped_step(U, V, W, ga, gb, lam, refine=refine)
            p = np.concatenate([pa, pb.ravel()])
            assert np.linalg.norm(p - ref) <= 1e-7 * np.linalg.norm(ref)
    # no intrinsics (nf = 0) and no poses (nv = 0)
    pa, pb = bundle.damped_step(np.zeros((0, 0)), V, np.zeros((nv, 0, 6)), np.zeros(0), gb, 1e-3)
    assert pa.shape == (0,) and np.allclose(pb, -np.linalg.solve(V + 1e-3 * np.eye(6), gb[:, :, None])[:, :, 0])
    pa, pb = bundle.damped_step(U, np.zeros((0, 6, 6)), np.zeros((0, nf, 6)), ga, np.zeros((0, 6)), 1e-3)
    assert pb.shape == (0, 6) and np.allclose(pa, -np.linalg.solve(U + 1e-3 * np.eye(nf), ga))


def test_spd_solve_falls_back_on_a_singular_matrix(rng):
    """Cholesky fails on a rank-deficient (or slightly indefinite, by rounding) matrix: the eigen fallback floors the
    spectrum and still returns the solution on the matrix's range."""
    Q = np.linalg.qr(rng.normal(size=(5, 5)))[0]
    w = np.array([3.0, 1.0, 0.5, 0.0, -1e-17])
    A = (Q * w) @ Q.T
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(A)
    b = Q[:, :3] @ np.array([1.0, -2.0, 0.5])
    x = bundle._spd_solve(A, b, 1e-12)
    assert np.all(np.isfinite(x)) and np.allclose(A @ x, b, atol=1e-9)
    X = bundle._batched_spd_solve(np.stack([A, np.eye(5)]), np.stack([b, b])[:, :, None], 1e-12)
    assert np.allclose(A @ X[0, :, 0], b, atol=1e-9) and np.allclose(X[1, :, 0], b)
