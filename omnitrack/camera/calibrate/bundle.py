"""The bundle adjustment shared by the Mei and Scaramuzza fits: intrinsics + one pose per view, minimised over
the image reprojection residuals by a block-structured Levenberg–Marquardt (:func:`lm_blocks`).

The Jacobian has the usual block structure — the intrinsics touch every residual, the six pose parameters of view
``v`` only the residuals of view ``v`` — and is computed by *grouped* central differences that exploit it: one
column group per intrinsic and one per pose coordinate shared by all views (the views' blocks do not overlap), so a
Jacobian costs ``2 (n_intrinsics + 6)`` residual evaluations whatever the number of views. It is kept as blocks
(``Ja`` intrinsic columns, ``Jp`` each row's own-view pose columns); the solver forms the normal equations
blockwise, eliminates the poses by the Schur complement and solves an n_intrinsics-sized system per damped step
(:func:`damped_step`), with MINPACK's column scaling and stopping rules — the optimum of scipy's
``least_squares(method="lm", x_scale="jac")``, which this replaces, at O(m (nf + 6)²) instead of O(m n²) per
iteration. The dense Jacobian is only assembled once, for :attr:`Solution.jac`.

Passes (settings in :class:`Robust`, from the ``calibrate`` config section): (1) robust loss
(``soft_l1``/``huber``/``cauchy``, scale ``robust_scale_px``, solved by iteratively reweighted Levenberg–Marquardt)
so a few bad corners do not bend the model; (2) points whose residual exceeds
``max(outlier_min_px, outlier_sigmas · 1.4826 · median)`` are set aside and the inliers are polished by plain least
squares, which is what the reprojection RMS measures. With ``loss = "linear"`` (or no
``Robust`` at all) pass 1 and the outlier step are skipped.
"""

from __future__ import annotations

import math

from dataclasses import dataclass
from typing import Callable

import numpy as np

IRLS_ROUNDS = 3  # reweighting rounds of the robust pass (an algorithm constant, not a user knob)


@dataclass(frozen=True)
class Robust:
    """Robust-pass settings of :func:`adjust` (the fields of the ``calibrate`` config section of the same names)."""

    loss: str  # linear | soft_l1 | huber | cauchy
    scale_px: float  # residual scale of the robust loss
    outlier_sigmas: float  # outliers lie beyond this many robust sigmas ...
    outlier_min_px: float  # ... and above this many pixels

    @classmethod
    def from_config(cls, cfg) -> "Robust":
        return cls(cfg.robust_loss, float(cfg.robust_scale_px), float(cfg.outlier_sigmas), float(cfg.outlier_min_px))


def _rho_prime(loss: str, z: np.ndarray) -> np.ndarray:
    """dρ/dz of scipy's robust losses (z = squared scaled residual)."""
    if loss == "soft_l1":
        return 1.0 / np.sqrt(1.0 + z)
    if loss == "huber":
        return np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1e-300)))
    if loss == "cauchy":
        return 1.0 / (1.0 + z)
    if loss == "arctan":
        return 1.0 / (1.0 + z * z)
    return np.ones_like(z)


def rodrigues(rvec: np.ndarray) -> np.ndarray:
    """Rotation vectors (V, 3) → matrices (V, 3, 3) (vectorised Rodrigues formula)."""
    r = np.asarray(rvec, dtype=np.float64).reshape(-1, 3)
    th = np.linalg.norm(r, axis=1)
    small = th < 1e-12
    ths = np.where(small, 1.0, th)
    k = r / ths[:, None]
    K = np.zeros((len(r), 3, 3))
    K[:, 0, 1], K[:, 0, 2] = -k[:, 2], k[:, 1]
    K[:, 1, 0], K[:, 1, 2] = k[:, 2], -k[:, 0]
    K[:, 2, 0], K[:, 2, 1] = -k[:, 1], k[:, 0]
    s = np.where(small, 0.0, np.sin(th))[:, None, None]
    c = np.where(small, 0.0, 1.0 - np.cos(th))[:, None, None]
    R = np.eye(3)[None] + s * K + c * (K @ K)
    return R


def rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) → rotation vector (3,)."""
    import cv2

    v, _ = cv2.Rodrigues(np.asarray(R, dtype=np.float64))
    return v.ravel()


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(M)
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    return R


@dataclass
class Data:
    """All board points of a calibration, stacked: ``obs`` (N, 2) pixels, ``obj`` (N, 3) board points,
    ``view`` (N,) view index, ``n_views``."""

    obs: np.ndarray
    obj: np.ndarray
    view: np.ndarray
    n_views: int

    @classmethod
    def from_views(cls, views) -> "Data":
        obs = np.concatenate([v.image_points for v in views])
        obj = np.concatenate([v.object_points for v in views])
        idx = np.concatenate([np.full(len(v.image_points), i) for i, v in enumerate(views)])
        return cls(obs, obj, idx, len(views))

    def subset(self, keep_views) -> "Data":
        keep_views = list(keep_views)
        remap = -np.ones(self.n_views, int)
        remap[keep_views] = np.arange(len(keep_views))
        m = remap[self.view] >= 0
        return Data(self.obs[m], self.obj[m], remap[self.view[m]], len(keep_views))

    def point_subset(self, mask) -> "Data":
        return Data(self.obs[mask], self.obj[mask], self.view[mask], self.n_views)


def camera_points(poses: np.ndarray, data: Data) -> np.ndarray:
    """Board points in the camera frame: ``R_v X + t_v`` for each point's view; poses (V, 6) = rvec, t."""
    R = rodrigues(poses[:, :3])
    return np.einsum("nij,nj->ni", R[data.view], data.obj) + poses[data.view, 3:]


@dataclass
class Solution:
    intr: np.ndarray  # full intrinsic vector (model-specific layout)
    poses: np.ndarray  # (V, 6)
    residuals: np.ndarray  # (N, 2) on all points
    inliers: np.ndarray  # (N,) bool
    jac: np.ndarray | None  # Jacobian of the final pass (inliers) w.r.t. the free parameters
    free: np.ndarray  # (n_intr,) bool: which intrinsics were estimated
    nfev: int = 0

    @property
    def err(self) -> np.ndarray:
        return np.hypot(self.residuals[:, 0], self.residuals[:, 1])

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(np.sum(self.residuals ** 2, axis=1))))

    def intr_std(self) -> np.ndarray:
        """Standard deviations of the intrinsics (NaN for fixed ones) from σ²(JᵀJ)⁻¹ of the final pass."""
        out = np.full(len(self.intr), np.nan)
        if self.jac is None:
            return out
        r = self.residuals[self.inliers].ravel()
        m, n = self.jac.shape
        dof = max(1, m - n)
        s2 = float(r @ r) / dof
        try:
            cov = np.linalg.pinv(self.jac.T @ self.jac) * s2
        except np.linalg.LinAlgError:
            return out
        nf = int(self.free.sum())
        out[self.free] = np.sqrt(np.maximum(np.diag(cov)[:nf], 0.0))
        return out


Project = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``project(intr, camera_points (N, 3), observed (N, 2)) → pixels (N, 2)`` (the observation may seed an
iterative solve; it must not change the result)."""


def _grouped_jac_blocks(fun, x, n_intr_free, n_views):
    """Central-difference Jacobian exploiting the block structure (see the module docstring), as blocks:
    ``(Ja (m, n_intr_free), Jp (m, 6))`` — ``Ja`` the intrinsic columns, ``Jp[i]`` the derivatives of residual
    ``i`` w.r.t. the six pose parameters of *its own* view (``fun.rows_of_view[i]``; all other pose derivatives of
    that row are zero). ``Jp`` has no columns when ``n_views = 0``."""
    h = 1e-6 * np.maximum(1.0, np.abs(x))
    cols_a = []
    for k in range(n_intr_free):
        xp = x.copy()
        xm = x.copy()
        xp[k] += h[k]
        xm[k] -= h[k]
        cols_a.append((fun(xp) - fun(xm)) / (2 * h[k]))
    cols_p = []
    if n_views:
        rows_per_view = fun.rows_of_view  # (m,) view index of each residual row
        for j in range(6):
            cols = n_intr_free + 6 * np.arange(n_views) + j
            xp = x.copy()
            xm = x.copy()
            xp[cols] += h[cols]
            xm[cols] -= h[cols]
            cols_p.append((fun(xp) - fun(xm)) / (2 * h[cols[rows_per_view]]))
    m = (cols_a or cols_p)[0].size if (cols_a or cols_p) else fun(x).size
    Ja = np.stack(cols_a, axis=1) if cols_a else np.zeros((m, 0))
    Jp = np.stack(cols_p, axis=1) if cols_p else np.zeros((m, 0))
    return Ja, Jp


def _dense_jac(Ja: np.ndarray, Jp: np.ndarray, rows_of_view: np.ndarray, n_views: int) -> np.ndarray:
    """The (m, n_intr_free + 6 n_views) Jacobian from its blocks."""
    m, nf = Ja.shape
    J = np.zeros((m, nf + 6 * n_views))
    J[:, :nf] = Ja
    if n_views:
        cols = nf + 6 * rows_of_view[:, None] + np.arange(6)[None, :]
        J[np.arange(m)[:, None], cols] = Jp
    return J


def _grouped_jac(fun, x, n_intr_free, n_views, f0=None):
    """Central-difference Jacobian exploiting the block structure, as one dense matrix."""
    Ja, Jp = _grouped_jac_blocks(fun, x, n_intr_free, n_views)
    return _dense_jac(Ja, Jp, fun.rows_of_view if n_views else np.zeros(len(Ja), int), n_views)


# ---------------------------------------------------------------------------------------- block Levenberg-Marquardt
_EPS = float(np.finfo(float).eps)


@dataclass
class LMResult:
    """Outcome of :func:`lm_blocks`. ``status`` follows MINPACK's ``info``: 1 ftol, 2 xtol, 3 both, 4 gtol,
    5 evaluation budget spent, 6/7/8 ftol/xtol/gtol below machine precision (no further progress possible)."""

    x: np.ndarray
    fun: np.ndarray
    cost: float  # ½ Σ r²
    nfev: int  # residual evaluations of the steps (Jacobian evaluations not counted, as in least_squares)
    njev: int
    status: int
    blocks: tuple[np.ndarray, np.ndarray] | None  # (Ja, Jp) at the last Jacobian point (= x unless status 5)


def _spd_solve(A: np.ndarray, B: np.ndarray, floor: float) -> np.ndarray:
    """Solve ``A X = B`` for a symmetric positive (semi)definite ``A``: Cholesky, or — when that fails (rounding
    in a nearly singular Schur complement) — the eigen-decomposition with eigenvalues floored at ``floor``."""
    if A.shape[0] == 0:
        return np.zeros_like(B)
    try:
        L = np.linalg.cholesky(A)
        from scipy.linalg import solve_triangular

        return solve_triangular(L.T, solve_triangular(L, B, lower=True, check_finite=False), lower=False,
                                check_finite=False)
    except np.linalg.LinAlgError:
        w, Q = np.linalg.eigh(0.5 * (A + A.T))
        w = np.maximum(w, max(floor, _EPS * max(float(w.max()), 0.0) * len(w)))
        return Q @ ((Q.T @ B) / (w[:, None] if B.ndim == 2 else w))


def _batched_spd_solve(A: np.ndarray, B: np.ndarray, floor: float) -> np.ndarray:
    """``A[v] X[v] = B[v]`` for a stack of small symmetric positive definite blocks (LU with partial pivoting is
    backward stable on them; a singular or non-finite block falls back to :func:`_spd_solve`)."""
    try:
        X = np.linalg.solve(A, B)
        if np.all(np.isfinite(X)):
            return X
    except np.linalg.LinAlgError:
        pass
    return np.stack([_spd_solve(a, b, floor) for a, b in zip(A, B)])


def damped_step(U: np.ndarray, V: np.ndarray, W: np.ndarray, ga: np.ndarray, gb: np.ndarray, lam: float,
                refine: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Solve the damped block normal equations ``[[U + λI, W], [Wᵀ, V + λI]] [pa; pb] = −[ga; gb]`` with
    ``U`` (nf, nf), ``V`` (nv, 6, 6) the diagonal pose blocks, ``W`` (nv, nf, 6) the cross blocks (``W[v]`` =
    ``Ja_vᵀ Jp_v``), ``ga`` (nf,), ``gb`` (nv, 6), by eliminating the poses (Schur complement
    ``S = U + λI − Σ_v W_v (V_v + λI)⁻¹ W_vᵀ``), optionally with ``refine`` rounds of iterative refinement on the
    full system. → (pa (nf,), pb (nv, 6)).

    Accuracy: in column-scaled variables the step's relative error is ~cond(J)² · ε — measured 1e-8 on the OCamCalib
    Fisheye1_ Mei problem (cond 4e4), 1e-10 on VMRImage, against a QR solve of the augmented ``[J; √λ I]`` — ample
    for Levenberg–Marquardt (the gradient, which fixes the optimum, is exact); refinement does not lower it (the
    limit is the normal equations' conditioning, not the elimination), so it is off by default."""
    nf, nv = len(ga), len(gb)
    Ul = U + lam * np.eye(nf)
    Vl = V + lam * np.eye(6)[None]
    if nv:
        sol = _batched_spd_solve(Vl, np.concatenate([np.swapaxes(W, 1, 2), gb[:, :, None]], axis=2), lam)
        VinvWt, Vinvg = sol[:, :, :nf], sol[:, :, nf]  # (V_v + λI)⁻¹ W_vᵀ, (V_v + λI)⁻¹ g_v
        S = Ul - np.einsum("vai,vib->ab", W, VinvWt)
        ra = -ga + np.einsum("vai,vi->a", W, Vinvg)
    else:
        S, ra = Ul, -ga

    def solve(ra_, rb_):
        # [[Ul, W], [Wᵀ, Vl]] [pa; pb] = [·; rb_] given the already reduced intrinsic right-hand side ra_
        pa_ = _spd_solve(S, ra_, lam)
        pb_ = _batched_spd_solve(Vl, (rb_ - np.einsum("vai,a->vi", W, pa_))[:, :, None], lam)[:, :, 0] if nv \
            else np.zeros((0, 6))
        return pa_, pb_

    pa, pb = solve(ra, -gb)
    for _ in range(refine):
        res_a = -ga - (Ul @ pa + np.einsum("vai,vi->a", W, pb))
        res_b = -gb - (np.einsum("vai,a->vi", W, pa) + np.einsum("vij,vj->vi", Vl, pb))
        ra2 = res_a - np.einsum("vai,vi->a", W, _batched_spd_solve(Vl, res_b[:, :, None], lam)[:, :, 0]) if nv \
            else res_a
        da, db = solve(ra2, res_b)
        pa, pb = pa + da, pb + db
    return pa, pb


def lm_blocks(fun, jac_blocks, x0: np.ndarray, nf: int, nv: int, rows_of_view: np.ndarray | None,
              ftol: float = 1e-8, xtol: float = 1e-8, gtol: float = 1e-8, max_nfev: int | None = None,
              tau: float = 1e-6) -> LMResult:
    """Levenberg–Marquardt for ``min ½‖fun(x)‖²`` with ``x = [a (nf), b_0 (6), …, b_{nv-1} (6)]`` where residual
    ``i`` depends only on ``a`` and ``b_{rows_of_view[i]}`` (the bundle adjustment's structure).

    ``jac_blocks(x) → (Ja (m, nf), Jp (m, 6))`` as :func:`_grouped_jac_blocks`. Each iteration forms the normal
    equations blockwise — ``U = JaᵀJa`` (nf×nf), ``V_v`` (6×6), ``W_v`` (nf×6), gradients — in variables scaled by
    the Jacobian's column norms (MINPACK's ``diag``, mode 1: the running maximum of the norms, scipy's
    ``x_scale="jac"``), damps them by ``λ I`` (Marquardt), eliminates the poses by the Schur complement
    ``S = U + λI − Σ_v W_v (V_v + λI)⁻¹ W_vᵀ``, solves ``S δa = −g_a + Σ_v W_v (V_v + λI)⁻¹ g_v`` (Cholesky, eigen
    fallback), then back-substitutes ``δb_v = −(V_v + λI)⁻¹ (g_v + W_vᵀ δa)`` (:func:`damped_step`). Cost
    O(m (nf + 6)² + nv·6³ + nf³) per iteration instead of the dense solver's O(m n²). Non-finite residuals are the
    caller's business (``adjust`` maps them to a flat 1e3 penalty, whose rows then have zero derivatives); a
    non-finite step counts as a failed one.

    λ follows Nielsen's gain-ratio rule (start ``tau`` × the largest scaled diagonal; on a gain ratio ρ > 1e-4 the
    step is taken and λ ×= max(1/3, 1 − (2ρ − 1)³), otherwise λ ×= ν, ν ×= 2). Stopping as MINPACK ``lmder``
    (scipy ``least_squares(method="lm")``): ``ftol`` — actual and predicted relative reductions of the sum of
    squares both ≤ ftol (and ρ ≤ 2); ``xtol`` — the scaled step ‖D δ‖ ≤ xtol ‖D x‖; ``gtol`` — the largest cosine
    between the residual and a Jacobian column ≤ gtol; ``max_nfev`` residual evaluations (default 100 n).
    """
    x = np.asarray(x0, dtype=np.float64).copy()
    n = x.size
    if max_nfev is None:
        max_nfev = 100 * max(n, 1)
    r = fun(x)
    nfev, njev = 1, 0
    m = r.size
    F = float(r @ r)  # sum of squares
    if nv:
        E = (rows_of_view[None, :] == np.arange(nv)[:, None]).astype(np.float64)  # (nv, m) view membership
    lam = None
    nu = 2.0
    Da = Db = None
    status = 0
    blocks = None
    while status == 0:
        Ja, Jp = jac_blocks(x)
        njev += 1
        blocks = (Ja, Jp)  # valid while x does not move
        # ---- blockwise normal equations
        U = Ja.T @ Ja
        ga = Ja.T @ r
        if nv:
            V = (E @ (Jp[:, :, None] * Jp[:, None, :]).reshape(m, 36)).reshape(nv, 6, 6)
            W = (E @ (Ja[:, :, None] * Jp[:, None, :]).reshape(m, nf * 6)).reshape(nv, nf, 6)
            gb = E @ (Jp * r[:, None])
            cb = np.sqrt(np.maximum(np.einsum("vii->vi", V), 0.0))
        else:
            V = np.zeros((0, 6, 6))
            W = np.zeros((0, nf, 6))
            gb = np.zeros((0, 6))
            cb = np.zeros((0, 6))
        ca = np.sqrt(np.maximum(np.diag(U), 0.0))
        # ---- gtol: the largest cosine between r and a Jacobian column
        rn = math.sqrt(F)
        gnorm = 0.0
        if rn > 0:
            for c, g in ((ca, ga), (cb.ravel(), gb.ravel())):
                ok = c > 0
                if ok.any():
                    gnorm = max(gnorm, float(np.max(np.abs(g[ok]) / (c[ok] * rn))))
        if gnorm <= gtol:
            status = 4
            break
        if gnorm <= _EPS:
            status = 8
            break
        # ---- scaling D (MINPACK mode 1)
        if Da is None:
            Da = np.where(ca > 0, ca, 1.0)
            Db = np.where(cb > 0, cb, 1.0)
        else:
            Da = np.maximum(Da, ca)
            Db = np.maximum(Db, cb)
        Us = U / (Da[:, None] * Da[None, :])
        gas = ga / Da
        Vs = V / (Db[:, :, None] * Db[:, None, :])
        Ws = W / (Da[None, :, None] * Db[:, None, :])
        gbs = gb / Db
        xnorm = math.sqrt(float(np.sum((x[:nf] * Da) ** 2) + np.sum((x[nf:].reshape(-1, 6) * Db) ** 2)))
        if lam is None:
            dmax = max(float(np.max(np.diag(Us), initial=0.0)), float(np.max(np.einsum("vii->vi", Vs), initial=0.0)))
            lam = tau * (dmax if dmax > 0 else 1.0)

        # ---- inner loop: damped steps until one reduces the cost
        while True:
            pa, pb = damped_step(Us, Vs, Ws, gas, gbs, lam)
            ps = np.concatenate([pa, pb.ravel()])  # scaled step D δ
            step = np.concatenate([pa / Da, (pb / Db).ravel()])
            pnorm = float(np.linalg.norm(ps))
            if not np.all(np.isfinite(step)):
                lam *= nu
                nu *= 2.0
                if not np.isfinite(lam) or lam > 1e300:
                    status = 7
                    break
                continue
            xn = x + step
            rnew = fun(xn)
            nfev += 1
            Fn = float(rnew @ rnew)
            # predicted reduction: ‖J δ‖² + 2 λ ‖D δ‖² (relative to F), as MINPACK
            Jd = Ja @ (pa / Da)
            if nv:
                Jd = Jd + np.sum(Jp * (pb / Db)[rows_of_view], axis=1)
            if F > 0:
                prered = (float(Jd @ Jd) + 2.0 * lam * pnorm * pnorm) / F
                actred = 1.0 - Fn / F if np.isfinite(Fn) else -1.0
            else:
                prered, actred = 0.0, 0.0
            rho = actred / prered if prered > 0 else 0.0
            accepted = rho > 1e-4
            if accepted:
                x, r, F = xn, rnew, Fn
                blocks = None
                xnorm = math.sqrt(float(np.sum((x[:nf] * Da) ** 2) + np.sum((x[nf:].reshape(-1, 6) * Db) ** 2)))
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
            else:
                lam *= nu
                nu *= 2.0
            # ---- MINPACK's tests
            if abs(actred) <= ftol and prered <= ftol and 0.5 * rho <= 1.0:
                status = 1
            if pnorm <= xtol * xnorm:
                status = 3 if status == 1 else 2
            if status == 0:
                if nfev >= max_nfev:
                    status = 5
                elif abs(actred) <= _EPS and prered <= _EPS and 0.5 * rho <= 1.0:
                    status = 6
                elif pnorm <= _EPS * xnorm:
                    status = 7
            if status or accepted:
                break
    return LMResult(x, r, 0.5 * F, nfev, njev, status, blocks)


def adjust(project: Project, intr0: np.ndarray, poses0: np.ndarray, data: Data, free, robust: Robust | None,
           fit_poses: bool = True, max_nfev: int = 200, tol: float = 1e-12) -> Solution:
    """Bundle-adjust ``intr0`` (entries where ``free``; None = all) and all ``poses0`` on ``data``; see the module
    docstring. ``robust = None`` is plain least squares on every point. ``tol`` is the final pass's ftol/xtol/gtol
    (a looser value suffices for warm-started refits whose only use is a held-out error)."""
    intr0 = np.asarray(intr0, dtype=np.float64)
    free = np.ones(len(intr0), bool) if free is None else np.asarray(free, bool)
    nf = int(free.sum())
    poses0 = np.asarray(poses0, dtype=np.float64).reshape(-1, 6)
    nv = data.n_views if fit_poses else 0

    def unpack(x):
        intr = intr0.copy()
        intr[free] = x[:nf]
        poses = x[nf:].reshape(-1, 6) if fit_poses else poses0
        return intr, poses

    def make(d: Data):
        def fun(x):
            intr, poses = unpack(x)
            p = project(intr, camera_points(poses, d), d.obs)
            r = (p - d.obs).ravel()
            return np.where(np.isfinite(r), r, 1e3)  # points the model cannot image: a large, flat penalty

        fun.rows_of_view = np.repeat(d.view, 2)
        return fun

    x0 = np.concatenate([intr0[free], poses0.ravel() if fit_poses else []])
    nfev = 0
    inl = np.ones(len(data.obs), bool)
    x = x0
    if robust is not None and robust.loss != "linear":
        loss = robust.loss
        # robust pass by iteratively reweighted least squares: the weights are the robust loss's ρ'(z) at the
        # point's Euclidean error (z = (e / scale)²), so each point keeps its two residuals together
        fun = make(data)
        for _ in range(IRLS_ROUNDS):
            r = fun(x).reshape(-1, 2)
            z = np.sum(r * r, axis=1) / robust.scale_px ** 2
            wr = np.repeat(np.sqrt(_rho_prime(loss, z)), 2)

            def jac_w(x_, wr=wr):
                Ja, Jp = _grouped_jac_blocks(fun, x_, nf, nv)
                return Ja * wr[:, None], Jp * wr[:, None]

            res = lm_blocks(lambda x_, wr=wr: fun(x_) * wr, jac_w, x, nf, nv, fun.rows_of_view,
                            ftol=1e-8, xtol=1e-8, gtol=1e-8, max_nfev=max_nfev)
            nfev += res.nfev
            x = res.x
        r = fun(x).reshape(-1, 2)
        e = np.hypot(r[:, 0], r[:, 1])
        thr = max(robust.outlier_min_px, robust.outlier_sigmas * 1.4826 * float(np.median(e)))
        inl = e <= thr
        # never drop a whole view: keep at least its best half
        for v in range(data.n_views):
            m = data.view == v
            if m.any() and inl[m].sum() < max(4, m.sum() // 2):
                inl[m] = e[m] <= np.quantile(e[m], 0.5)
    d_in = data.point_subset(inl)
    fun = make(d_in)
    blocks = None
    if d_in.obs.size >= x.size:
        res = lm_blocks(fun, lambda x_: _grouped_jac_blocks(fun, x_, nf, nv), x, nf, nv, fun.rows_of_view,
                        ftol=tol, xtol=tol, gtol=tol, max_nfev=max_nfev * 5)
        x = res.x
        nfev += res.nfev
        blocks = res.blocks
    if blocks is None:
        blocks = _grouped_jac_blocks(fun, x, nf, nv)
    J = _dense_jac(*blocks, fun.rows_of_view, nv)
    intr, poses = unpack(x)
    rall = (project(intr, camera_points(poses, data), data.obs) - data.obs)
    return Solution(intr, poses.copy(), rall, inl, J, free, nfev)


def fit_pose(project: Project, intr: np.ndarray, pose0: np.ndarray, data: Data,
             tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Only the pose of a single-view ``data`` (intrinsics fixed, plain least squares) → (pose (6,), residuals)."""
    sol = adjust(project, intr, pose0.reshape(1, 6), data, free=np.zeros(len(intr), bool), robust=None, tol=tol)
    return sol.poses[0], sol.residuals


def pose_from_rays(rays: np.ndarray, obj: np.ndarray) -> np.ndarray | None:
    """Pose (6,) of a planar board (Z = 0) from unit rays by a DLT on ``ray × H (X, Y, 1) = 0``.

    ``H = [r1 r2 t]`` up to scale; the sign puts the points in front of the rays.
    """
    s = float(np.ptp(obj[:, :2]) or 1.0)
    m = obj[:, :2].mean(axis=0)
    X = (obj[:, 0] - m[0]) / s
    Y = (obj[:, 1] - m[1]) / s
    q = np.stack([X, Y, np.ones_like(X)], axis=1)  # (N, 3)
    ok = np.all(np.isfinite(rays), axis=1)
    if ok.sum() < 4:
        return None
    r, q = rays[ok], q[ok]
    z = np.zeros_like(q)
    # rows of [r]_x H q = 0 with h = vec(H) row-major: (r_y h3 - r_z h2)·q, (r_z h1 - r_x h3)·q
    a1 = np.concatenate([z, -r[:, 2:3] * q, r[:, 1:2] * q], axis=1)
    a2 = np.concatenate([r[:, 2:3] * q, z, -r[:, 0:1] * q], axis=1)
    a3 = np.concatenate([-r[:, 1:2] * q, r[:, 0:1] * q, z], axis=1)
    A = np.concatenate([a1, a2, a3])
    _, _, Vt = np.linalg.svd(A, full_matrices=False)
    H = Vt[-1].reshape(3, 3)
    if np.sum(np.einsum("ij,nj->ni", H, q) * r) < 0:
        H = -H
    lam = 2.0 / (np.linalg.norm(H[:, 0]) + np.linalg.norm(H[:, 1]))
    r1, r2, t = H[:, 0] * lam, H[:, 1] * lam, H[:, 2] * lam
    R = nearest_rotation(np.stack([r1, r2, np.cross(r1, r2)], axis=1))
    # undo the normalisation: X_n = (X - m)/s  →  R X_n + t = R X / s + (t - R [m, 0]/s)
    # i.e. in the original board units the pose is (R, (t - R m/s) · s) with distances scaled by s
    t_orig = (t - R @ np.array([m[0], m[1], 0.0]) / s) * s
    return np.concatenate([rotvec(R), t_orig])


def make_folds(n_views: int, k: int) -> list[list[int]]:
    """``k`` interleaved folds of view indices (k = n_views: leave-one-view-out)."""
    k = max(2, min(k, n_views))
    return [list(range(i, n_views, k)) for i in range(k)]


HELDOUT_TOL = 1e-9  # ftol/xtol/gtol of the warm-started held-out refits (the error is reported to 1e-4 px)
POSE_ITERS = 10  # at most this many damped Gauss-Newton steps of a single-view pose fit (well conditioned: 3-4)


def refine(project: Project, intr0: np.ndarray, poses0: np.ndarray, data: Data, free,
           iters: int = POSE_ITERS, tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plain least squares of ``intr0`` (entries where ``free``) and ``poses0`` on ``data`` by damped Gauss-Newton
    on the column-scaled Jacobian, from a *warm* start; stops when the relative cost decrease falls below ``tol``.
    Cheap for well-conditioned problems (a single view's pose with fixed intrinsics); the joint intrinsics problem
    has a curved ξ-f-k1 valley and is left to :func:`adjust`. → (intr, poses, residuals (N, 2))."""
    intr0 = np.asarray(intr0, dtype=np.float64)
    free = np.asarray(free, bool)
    nf = int(free.sum())
    poses0 = np.asarray(poses0, dtype=np.float64).reshape(-1, 6)
    nv = len(poses0)

    def unpack(x):
        intr = intr0.copy()
        intr[free] = x[:nf]
        return intr, x[nf:].reshape(-1, 6)

    def fun(x):
        intr, poses = unpack(x)
        r = (project(intr, camera_points(poses, data), data.obs) - data.obs).ravel()
        return np.where(np.isfinite(r), r, 1e3)

    fun.rows_of_view = np.repeat(data.view, 2)
    x = np.concatenate([intr0[free], poses0.ravel()])
    r = fun(x)
    cost = float(r @ r)
    lam = 0.0
    for _ in range(iters):
        J = _grouped_jac(fun, x, nf, nv, f0=r)
        sc = np.linalg.norm(J, axis=0)
        sc = np.where(sc > 0, sc, 1.0)
        Js = J / sc  # column-scaled: the coupled intrinsics (ξ, f, k1) make the raw system badly conditioned
        improved = False
        for _ in range(8):
            # damped step as an augmented least-squares problem (no squared condition number)
            A = Js if lam == 0.0 else np.vstack([Js, math.sqrt(lam) * np.eye(Js.shape[1])])
            b = -r if lam == 0.0 else np.concatenate([-r, np.zeros(Js.shape[1])])
            step = np.linalg.lstsq(A, b, rcond=None)[0] / sc
            xn = x + step
            rn = fun(xn)
            cn = float(rn @ rn)
            if cn <= cost:
                improved = True
                break
            lam = 1e-4 if lam == 0.0 else lam * 10.0
        if not improved:
            break
        rel = (cost - cn) / max(cost, 1e-300)
        x, r, cost = xn, rn, cn
        lam = 0.0 if lam <= 1e-4 else lam / 10.0
        if rel < tol:
            break
    intr, poses = unpack(x)
    return intr, poses.copy(), r.reshape(-1, 2)


def heldout(project: Project, sol: Solution, data: Data, folds: list[list[int]],
            tol: float = HELDOUT_TOL) -> tuple[float, np.ndarray]:
    """Held-out reprojection error: for each fold, refit intrinsics + the other views' poses (warm-started from
    ``sol``, least squares on ``sol``'s inliers), then fit only the held-out views' poses with those intrinsics
    (:func:`refine`) and measure them. Returns (Euclidean RMS over all held-out points, per-view held-out RMS (V,))."""
    per_view = np.full(data.n_views, np.nan)
    sq, n = 0.0, 0
    no_intr = np.zeros(len(sol.intr), bool)
    for hold in folds:
        keep = [v for v in range(data.n_views) if v not in hold]
        if len(keep) < 2:
            continue
        inl_keep = sol.inliers[np.isin(data.view, keep)]
        d_keep = data.subset(keep).point_subset(inl_keep)
        intr_k = adjust(project, sol.intr, sol.poses[keep], d_keep, free=sol.free, robust=None, tol=tol).intr
        for v in hold:
            d1 = data.subset([v])
            _, _, r = refine(project, intr_k, sol.poses[v:v + 1], d1, no_intr)
            e2 = np.sum(np.where(np.isfinite(r), r, 1e3) ** 2, axis=1)
            per_view[v] = float(np.sqrt(np.mean(e2)))
            sq += float(np.sum(e2))
            n += len(e2)
    return (float(np.sqrt(sq / n)) if n else float("nan")), per_view
