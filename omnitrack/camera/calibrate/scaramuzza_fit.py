"""Scaramuzza (OCamCalib) calibration: the toolbox's linear initialisation, centre search, then a full bundle
adjustment of every parameter as in Urban et al. 2015 (ImprovedOcamCalib).

Linear initialisation (Scaramuzza et al. 2006), in OCamCalib's frame (u = row offset, v = column offset from the
centre, ray ``(u, v, f(ρ))``), for board points ``(X, Y, 0)``, ``A = r11 X + r12 Y + t1``,
``B = r21 X + r22 Y + t2``, ``C = r31 X + r32 Y``:

1. per view, ``u B − v A = 0`` is linear and homogeneous in ``(r11, r12, r21, r22, t1, t2)`` → SVD; the overall
   sign makes ``(A, B)`` point along ``(u, v)``; ``r31, r32`` follow from the orthonormality of ``r1, r2`` (two
   mirror-image solutions, the one giving ``a0 < 0`` — OCamCalib's convention — is kept);
2. all views together, ``f(ρ) B − v t3 = v C`` and ``f(ρ) A − u t3 = u C`` are linear in the polynomial
   ``a0, a2, …, aN`` (a1 = 0) and the per-view ``t3`` → one least-squares solve.

The centre is searched coarse-to-fine on grids around the image centre (the toolbox's ``findcenter``), scoring the
reprojection RMS of the linear solution. Then :func:`bundle.adjust` refines centre, affine ``c, d, e``, the
polynomial and all poses. The degree N is chosen by k-fold validation over views (fit on the other views, fit the
held-out views' poses only, score their RMS). ``invpol`` is fitted by the camera class (``find_invpol``).

The polynomial is carried scaled, ``f(ρ) = S Σ b_k (ρ/S)^k`` with ``S`` = half the image diagonal, so every
parameter is O(1) for the optimiser. :func:`Model.project` follows :class:`omnitrack.camera.ScaramuzzaCamera`'s
equations (tests check they agree).
"""

from __future__ import annotations

import math

import numpy as np

from ...errors import InputDataError
from . import bundle
from .bundle import Data, Solution

M_OCAM = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # OCamCalib frame → omnitrack frame


NEWTON_ITERS = 12  # at most this many Newton steps for the image radius of a ray (from the observed radius: 3-5)
NEWTON_TOL = 1e-13  # relative radius change that ends them


def _horner(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Σ a_k x^k (ascending coefficients) by Horner's rule."""
    out = np.full_like(x, a[-1])
    for c in a[-2::-1]:
        out = out * x + c
    return out


class Model:
    """Layout and projection of the Scaramuzza intrinsic vector ``[cx, cy, c, d, e, b0, b2, …, bN]``
    (cx = column = OCamCalib yc, cy = row = xc)."""

    def __init__(self, degree: int, scale: float, free_a1: bool = False):
        self.degree = int(degree)
        self.S = float(scale)
        self.free_a1 = bool(free_a1)
        self.powers = [0] + list(range(1 if free_a1 else 2, self.degree + 1))
        self.n_intr = 5 + len(self.powers)

    def pol(self, intr: np.ndarray) -> np.ndarray:
        """Ascending OCamCalib coefficients a0, a1 (= 0 unless ``free_a1``), a2, …, aN in pixels."""
        a = np.zeros(self.degree + 1)
        for b, k in zip(intr[5:], self.powers):
            a[k] = b * self.S ** (1 - k)
        return a

    def intr_from(self, centre, cde, pol) -> np.ndarray:
        pol = np.asarray(pol, float)
        b = [(pol[k] if k < len(pol) else 0.0) * self.S ** (k - 1) for k in self.powers]
        return np.array([centre[0], centre[1], *cde, *b], float)

    def project(self, intr: np.ndarray, P: np.ndarray, obs: np.ndarray) -> np.ndarray:
        cx, cy, c, d, e = intr[:5]
        a = self.pol(intr)
        da = np.polynomial.polynomial.polyder(a)
        Xo, Yo, Zo = P[:, 1], P[:, 0], -P[:, 2]
        n = np.hypot(Xo, Yo)
        # start Newton at the observed radius (any fixed start gives the same converged root)
        det = c - d * e
        m_row, m_col = obs[:, 1] - cy, obs[:, 0] - cx
        rho = np.hypot((m_row - d * m_col) / det, (-e * m_row + c * m_col) / det)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for _ in range(NEWTON_ITERS):
                h = Zo * rho - n * _horner(rho, a)
                dh = Zo - n * _horner(rho, da)
                new = np.abs(rho - h / dh)
                done = not np.any(np.abs(new - rho) > NEWTON_TOL * (1.0 + rho))  # NaN counts as done
                rho = new
                if done:
                    break
            h = Zo * rho - n * _horner(rho, a)
            ok = np.abs(h) <= 1e-6 * np.maximum(1.0, np.abs(Zo) * rho) + 1e-9
            # the root must be a forward ray: (u, v, f) has the direction of (Xo, Yo, Zo)
            ok &= _horner(rho, a) * Zo > 0
            sx = np.where(n > 0, Xo / n, 0.0)
            sy = np.where(n > 0, Yo / n, 0.0)
        u, v = sx * rho, sy * rho
        out = np.stack([e * u + v + cx, c * u + d * v + cy], axis=1)
        out[~ok] = np.nan
        return out


# ------------------------------------------------------------------------------------------------ linear init
def _linear(data: Data, centre, degree: int, S: float):
    """OCamCalib's linear solution at a given centre → (pol (N+1,), poses (V, 6) in omnitrack's frame) or None."""
    u_all = (data.obs[:, 1] - centre[1]) / S  # row offset
    v_all = (data.obs[:, 0] - centre[0]) / S  # column offset
    sb = float(np.ptp(data.obj[:, :2])) or 1.0
    Xb, Yb = data.obj[:, 0] / sb, data.obj[:, 1] / sb
    per_view = []
    for j in range(data.n_views):
        m = data.view == j
        u, v, X, Y = u_all[m], v_all[m], Xb[m], Yb[m]
        M = np.stack([v * X, v * Y, -u * X, -u * Y, v, -u], axis=1)
        _, _, Vt = np.linalg.svd(M, full_matrices=False)
        r11, r12, r21, r22, t1, t2 = Vt[-1]
        A = r11 * X + r12 * Y + t1
        B = r21 * X + r22 * Y + t2
        if np.sum(A * u + B * v) < 0:
            r11, r12, r21, r22, t1, t2 = -r11, -r12, -r21, -r22, -t1, -t2
        AA = r11 * r12 + r21 * r22
        BB = r11 ** 2 + r21 ** 2
        CC = r12 ** 2 + r22 ** 2
        r32_2 = 0.5 * ((BB - CC) + math.sqrt((BB - CC) ** 2 + 4 * AA ** 2))
        r32 = math.sqrt(max(r32_2, 0.0))
        r31 = -AA / r32 if r32 > 1e-12 else math.sqrt(max(CC - BB, 0.0))
        lam = 1.0 / math.sqrt(BB + r31 ** 2)
        cands = []
        for sgn in (1.0, -1.0):
            r1 = lam * np.array([r11, r21, sgn * r31])
            r2 = lam * np.array([r12, r22, sgn * r32])
            cands.append((r1, r2, lam * t1, lam * t2))
        per_view.append((m, cands))

    def system(choice):
        rows_A, rows_b = [], []
        nv = data.n_views
        for j, (m, cands) in enumerate(per_view):
            r1, r2, t1, t2 = cands[choice[j]]
            u, v, X, Y = u_all[m], v_all[m], Xb[m], Yb[m]
            rho = np.hypot(u, v)
            A = r1[0] * X + r2[0] * Y + t1
            B = r1[1] * X + r2[1] * Y + t2
            C = r1[2] * X + r2[2] * Y
            powers = np.stack([rho ** 0] + [rho ** k for k in range(2, degree + 1)], axis=1)
            T = np.zeros((len(u), nv))
            blk1 = np.concatenate([powers * B[:, None], T], axis=1)
            blk1[:, degree + j] = -v
            blk2 = np.concatenate([powers * A[:, None], T], axis=1)
            blk2[:, degree + j] = -u
            rows_A += [blk1, blk2]
            rows_b += [v * C, u * C]
        return np.concatenate(rows_A), np.concatenate(rows_b)

    # choose each view's mirror solution by the sign of a0 of its own single-view fit
    choice = []
    for j, (m, cands) in enumerate(per_view):
        ok = None
        for ci in (0, 1):
            r1, r2, t1, t2 = cands[ci]
            u, v, X, Y = u_all[m], v_all[m], Xb[m], Yb[m]
            rho = np.hypot(u, v)
            A = r1[0] * X + r2[0] * Y + t1
            B = r1[1] * X + r2[1] * Y + t2
            C = r1[2] * X + r2[2] * Y
            P = np.stack([rho ** 0, rho ** 2], axis=1)  # a low-order fit is enough for the sign
            Mx = np.concatenate([np.concatenate([P * B[:, None], -v[:, None]], 1),
                                 np.concatenate([P * A[:, None], -u[:, None]], 1)])
            rhs = np.concatenate([v * C, u * C])
            try:
                sol = np.linalg.solve(Mx.T @ Mx, Mx.T @ rhs)  # 3 unknowns: normal equations are fine
            except np.linalg.LinAlgError:
                continue
            if sol[0] < 0:
                ok = ci
        choice.append(ok if ok is not None else 0)
    Amat, bvec = system(choice)
    if not np.all(np.isfinite(Amat)):
        return None
    sol, *_ = np.linalg.lstsq(Amat, bvec, rcond=None)
    b = sol[:degree]
    t3 = sol[degree:]
    pol = np.zeros(degree + 1)
    pol[0] = b[0] * S
    for i, k in enumerate(range(2, degree + 1)):
        pol[k] = b[1 + i] * S ** (1 - k)
    if not pol[0] < 0:
        return None
    poses = []
    for j, (m, cands) in enumerate(per_view):
        r1, r2, t1, t2 = cands[choice[j]]
        R = bundle.nearest_rotation(np.stack([r1, r2, np.cross(r1, r2)], axis=1))
        t = np.array([t1, t2, t3[j]]) * sb
        poses.append(np.concatenate([bundle.rotvec(M_OCAM @ R), M_OCAM @ t]))
    return pol, np.array(poses)


def _rms(model: Model, intr, poses, data: Data) -> float:
    p = model.project(intr, bundle.camera_points(poses, data), data.obs)
    e = np.sum((p - data.obs) ** 2, axis=1)
    e = np.where(np.isfinite(e), e, 1e8)
    return float(np.sqrt(np.mean(e)))


def find_centre(data: Data, image_size, degree: int = 4, levels: int = 4, grid: int = 5):
    """Coarse-to-fine grid search of the centre minimising the linear solution's RMS → (centre, pol, poses, rms)."""
    w, h = image_size
    S = 0.5 * math.hypot(w, h)
    model = Model(degree, S)
    best = None
    c0 = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    span = min(w, h) / 6.0
    for _ in range(levels):
        offs = np.linspace(-span, span, grid)
        for dx in offs:
            for dy in offs:
                c = c0 + (dx, dy)
                lin = _linear(data, c, degree, S)
                if lin is None:
                    continue
                pol, poses = lin
                intr = model.intr_from(c, (1.0, 0.0, 0.0), pol)
                r = _rms(model, intr, poses, data)
                if best is None or r < best[3]:
                    best = (c, pol, poses, r)
        if best is not None:
            c0 = best[0]
        span /= (grid - 1) / 2.0
    if best is None:
        raise InputDataError("scaramuzza linear initialisation failed at every centre tried; check the pattern "
                             "size and the corners (see the overlays)")
    return best


def fit_degree(data: Data, image_size, degree: int, robust: "bundle.Robust | None", centre_init=None,
               init=None) -> tuple[Model, Solution]:
    """Linear init at ``centre_init`` (or a fresh centre search) for ``degree``, then the full bundle adjustment."""
    w, h = image_size
    model = Model(degree, 0.5 * math.hypot(w, h))
    if init is not None:
        intr0, poses0 = init
    else:
        if centre_init is None:
            centre_init = find_centre(data, image_size, degree)[0]
        lin = _linear(data, centre_init, degree, model.S)
        if lin is None:
            raise InputDataError(f"scaramuzza linear initialisation failed for degree {degree}; check the corners")
        pol, poses0 = lin
        intr0 = model.intr_from(centre_init, (1.0, 0.0, 0.0), pol)
    sol = bundle.adjust(model.project, intr0, poses0, data, None, robust)
    return model, sol


def cv_rms(model: Model, sol: Solution, data: Data, folds: list[list[int]]) -> float:
    return bundle.heldout(model.project, sol, data, folds)[0]


make_folds = bundle.make_folds


def fit(data: Data, image_size, robust: "bundle.Robust | None", degrees, n_folds: int):
    """Full Scaramuzza calibration → ``(model, solution, {degree: held-out RMS})``; the candidate ``degrees`` are
    scored by ``n_folds``-fold validation over views and the lowest held-out RMS wins (the lower degree on a tie
    within 0.5 %)."""
    centre, *_ = find_centre(data, image_size, 4)
    folds = make_folds(data.n_views, n_folds)
    results = {}
    for deg in degrees:
        try:
            model, sol = fit_degree(data, image_size, deg, robust, centre_init=centre)
        except InputDataError:
            continue
        if not np.all(np.isfinite(sol.residuals)):
            continue
        cv = cv_rms(model, sol, data, folds) if len(degrees) > 1 else sol.rms
        results[deg] = (cv, model, sol)
    if not results:
        raise InputDataError("scaramuzza calibration did not converge for any polynomial degree; check the corners")
    best_cv = min(r[0] for r in results.values())
    deg = min(d for d, r in results.items() if r[0] <= best_cv * 1.005)
    _, model, sol = results[deg]
    return model, sol, {d: r[0] for d, r in results.items()}


def to_camera(model: Model, sol: Solution, image_size, mount="ceiling", height_m=None, calibration=None):
    """The fitted intrinsics as a :class:`omnitrack.camera.ScaramuzzaCamera` (``invpol`` fitted by the class)."""
    from ..scaramuzza import ScaramuzzaCamera

    cx, cy, c, d, e = (float(v) for v in sol.intr[:5])
    return ScaramuzzaCamera(pol=model.pol(sol.intr), c=c, d=d, e=e, image_size=image_size, centre=(cx, cy),
                            mount=mount, height_m=height_m, calibration=calibration)
