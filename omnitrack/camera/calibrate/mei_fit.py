"""Mei (unified sphere) calibration from planar boards.

Initialisation (after Mei & Rives 2007): ξ = 1 and no distortion, so a pixel lifts to the sphere in closed form
for a trial generalised focal γ (fx = fy = γ, centre = image centre). For each γ of a geometric grid every view's
pose is solved linearly from the lifted rays (a DLT of the board homography, :func:`bundle.pose_from_rays`) and
the median per-view reprojection RMS is scored; the best few γ are refined, the best result wins. No image gate
of any kind: all arithmetic is in pixels of the image as given.

Refinement: all intrinsics (ξ, fx, fy, cx, cy, k1, k2, p1, p2; skew s fixed at 0 unless ``fit_skew``) and every
view's pose by :func:`bundle.adjust` (robust pass, then least squares on the inliers).

The projection used in the loop (:func:`project`) follows :class:`omnitrack.camera.MeiCamera` exactly (the tests
check that they agree); the result is returned as a ``MeiCamera``.
"""

from __future__ import annotations

import numpy as np

from . import bundle
from .bundle import Data, Solution

NAMES = ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "s")
N_INTR = len(NAMES)


def project(intr: np.ndarray, P: np.ndarray, obs=None) -> np.ndarray:
    """Camera-frame points (N, 3) → pixels with the intrinsic vector ``intr`` (layout ``NAMES``)."""
    xi, fx, fy, cx, cy, k1, k2, p1, p2, s = intr
    n = np.sqrt(np.sum(P * P, axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        den = P[:, 2] / n + xi
        x = P[:, 0] / n / den
        y = P[:, 1] / n / den
    r2 = x * x + y * y
    rad = 1.0 + r2 * (k1 + k2 * r2)
    xd = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    out = np.stack([fx * xd + s * yd + cx, fy * yd + cy], axis=1)
    out[~(den > 0)] = np.nan
    return out


def _lift_xi1(obs: np.ndarray, gamma: float, centre) -> np.ndarray:
    """Pixels → unit rays for ξ = 1, no distortion, focal γ (closed form)."""
    x = (obs[:, 0] - centre[0]) / gamma
    y = (obs[:, 1] - centre[1]) / gamma
    r2 = x * x + y * y
    eta = 2.0 / (1.0 + r2)
    rays = np.stack([eta * x, eta * y, eta - 1.0], axis=1)
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def _score(intr, poses, data: Data) -> float:
    p = project(intr, bundle.camera_points(poses, data), data.obs)
    e = np.sum((p - data.obs) ** 2, axis=1)
    per_view = np.array([np.mean(e[data.view == v]) for v in range(data.n_views)])
    per_view = np.where(np.isfinite(per_view), per_view, 1e12)
    return float(np.sqrt(np.median(per_view)))


def initialise(data: Data, image_size, n_gamma: int = 40, keep: int = 2) -> list[tuple[np.ndarray, np.ndarray]]:
    """Candidate ``(intr, poses)`` starts, best first (see the module docstring)."""
    w, h = image_size
    centre = ((w - 1) / 2.0, (h - 1) / 2.0)
    half = 0.5 * min(w, h)
    gammas = half * np.geomspace(0.05, 4.0, n_gamma)
    scored = []
    for g in gammas:
        intr = np.array([1.0, g, g, centre[0], centre[1], 0, 0, 0, 0, 0], float)
        poses = []
        for v in range(data.n_views):
            m = data.view == v
            pose = bundle.pose_from_rays(_lift_xi1(data.obs[m], g, centre), data.obj[m])
            poses.append(pose if pose is not None else np.array([0, 0, 0, 0, 0, 1.0]))
        poses = np.array(poses)
        scored.append((_score(intr, poses, data), intr, poses))
    scored.sort(key=lambda t: t[0])
    return [(i, p) for _, i, p in scored[:keep]]


SCREEN_NFEV = 30  # function evaluations of the plain least-squares pass that screens the starts


def fit(data: Data, image_size, robust: "bundle.Robust | None", fit_skew: bool,
        init: tuple[np.ndarray, np.ndarray] | None = None) -> Solution:
    """Full Mei calibration of ``data``; returns the best :class:`bundle.Solution` (intrinsics layout ``NAMES``)."""
    free = np.ones(N_INTR, bool)
    free[NAMES.index("s")] = bool(fit_skew)
    starts = [init] if init is not None else initialise(data, image_size)
    prepared = []
    for intr0, poses0 in starts:
        # per-view poses first with the start intrinsics (cheap, makes the joint problem well started)
        intr0 = np.asarray(intr0, float)
        poses0 = np.asarray(poses0, float).copy()
        if init is None:
            for v in range(data.n_views):
                d1 = data.subset([v])
                poses0[v], _ = bundle.fit_pose(project, intr0, poses0[v], d1, tol=1e-6)
        prepared.append((intr0, poses0))
    if len(prepared) > 1:
        # screen the starts with a short plain least-squares pass; only the best gets the full robust refinement
        screened = []
        for intr0, poses0 in prepared:
            s0 = bundle.adjust(project, intr0, poses0, data, free, None, max_nfev=SCREEN_NFEV, tol=1e-6)
            e = np.where(np.isfinite(s0.residuals), s0.residuals, 1e3)
            screened.append((float(np.median(np.hypot(e[:, 0], e[:, 1]))), s0.intr, s0.poses))
        screened.sort(key=lambda t: t[0])
        prepared = [(i, p) for _, i, p in screened[:1]]
    best = None
    for intr0, poses0 in prepared:
        sol = bundle.adjust(project, intr0, poses0, data, free, robust)
        if not np.all(np.isfinite(sol.residuals)):
            continue
        if best is None or sol.rms < best.rms:
            best = sol
    if best is None:
        from ...errors import InputDataError

        raise InputDataError("mei calibration did not converge from any start; check the pattern size and the "
                             "corners (see the overlays)")
    return best


def to_camera(sol: Solution, image_size, mount="ceiling", height_m=None, calibration=None):
    """The fitted intrinsics as a :class:`omnitrack.camera.MeiCamera`."""
    from ..mei import MeiCamera

    xi, fx, fy, cx, cy, k1, k2, p1, p2, s = (float(v) for v in sol.intr)
    return MeiCamera(xi=xi, fx=fx, fy=fy, s=s, k1=k1, k2=k2, p1=p1, p2=p2, image_size=image_size,
                     centre=(cx, cy), mount=mount, height_m=height_m, calibration=calibration)


def from_camera(cam) -> np.ndarray:
    return np.array([cam.xi, cam.fx, cam.fy, cam.centre[0], cam.centre[1], cam.k1, cam.k2, cam.p1, cam.p2, cam.s])
