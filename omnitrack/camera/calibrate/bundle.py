"""The bundle adjustment shared by the Mei and Scaramuzza fits: intrinsics + one pose per view, minimised over
the image reprojection residuals with scipy ``least_squares``.

The Jacobian has the usual block structure — the intrinsics touch every residual, the six pose parameters of view
``v`` only the residuals of view ``v`` — and is computed by *grouped* central differences that exploit it: one
column group per intrinsic and one per pose coordinate shared by all views (the views' blocks do not overlap), so a
Jacobian costs ``2 (n_intrinsics + 6)`` residual evaluations whatever the number of views. The result is a dense
matrix (a few thousand rows × ~10 + 6V columns) handed to MINPACK's Levenberg–Marquardt (``method="lm"``), which
solves each step exactly; scipy's ``jac_sparsity`` would instead force the inexact LSMR trust-region solver.

Passes (settings in :class:`Robust`, from the ``calibrate`` config section): (1) robust loss
(``soft_l1``/``huber``/``cauchy``, scale ``robust_scale_px``, solved by iteratively reweighted Levenberg–Marquardt)
so a few bad corners do not bend the model; (2) points whose residual exceeds
``max(outlier_min_px, outlier_sigmas · 1.4826 · median)`` are set aside and the inliers are polished by plain least
squares (Levenberg–Marquardt), which is what the reprojection RMS measures. With ``loss = "linear"`` (or no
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


def _grouped_jac(fun, x, n_intr_free, n_views, f0=None):
    """Central-difference Jacobian exploiting the block structure (see the module docstring)."""
    m = f0.size if f0 is not None else fun(x).size
    n = x.size
    J = np.zeros((m, n))
    rows_per_view = None
    h = 1e-6 * np.maximum(1.0, np.abs(x))
    for k in range(n_intr_free):
        xp = x.copy()
        xm = x.copy()
        xp[k] += h[k]
        xm[k] -= h[k]
        J[:, k] = (fun(xp) - fun(xm)) / (2 * h[k])
    if n_views:
        rows_per_view = fun.rows_of_view  # (m,) view index of each residual row
        for j in range(6):
            cols = n_intr_free + 6 * np.arange(n_views) + j
            xp = x.copy()
            xm = x.copy()
            xp[cols] += h[cols]
            xm[cols] -= h[cols]
            d = fun(xp) - fun(xm)
            col_of_row = cols[rows_per_view]
            J[np.arange(m), col_of_row] = d / (2 * h[col_of_row])
    return J


def adjust(project: Project, intr0: np.ndarray, poses0: np.ndarray, data: Data, free, robust: Robust | None,
           fit_poses: bool = True, max_nfev: int = 200, tol: float = 1e-12) -> Solution:
    """Bundle-adjust ``intr0`` (entries where ``free``; None = all) and all ``poses0`` on ``data``; see the module
    docstring. ``robust = None`` is plain least squares on every point. ``tol`` is the final pass's ftol/xtol/gtol
    (a looser value suffices for warm-started refits whose only use is a held-out error)."""
    from scipy.optimize import least_squares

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
        jac = lambda x_: _grouped_jac(fun, x_, nf, nv)  # noqa: E731
        for _ in range(IRLS_ROUNDS):
            r = fun(x).reshape(-1, 2)
            z = np.sum(r * r, axis=1) / robust.scale_px ** 2
            wr = np.repeat(np.sqrt(_rho_prime(loss, z)), 2)
            res = least_squares(lambda x_: fun(x_) * wr, x, jac=lambda x_: jac(x_) * wr[:, None], method="lm",
                                x_scale="jac", max_nfev=max_nfev, ftol=1e-8, xtol=1e-8)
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
    jac = lambda x_: _grouped_jac(fun, x_, nf, nv)  # noqa: E731
    if d_in.obs.size >= x.size:
        res = least_squares(fun, x, jac=jac, method="lm", x_scale="jac", max_nfev=max_nfev * 5,
                            ftol=tol, xtol=tol, gtol=tol)
        x = res.x
        nfev += res.nfev
    J = jac(x)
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
