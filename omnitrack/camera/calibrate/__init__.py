"""Camera calibration: Mei and Scaramuzza models from planar checkerboards, and mirror-rim detection.

- :mod:`.corners` — board detection on distorted images, the ``omnitrack-corners`` file and converters;
- :mod:`.bundle` — the shared bundle adjustment (grouped-difference Jacobian, robust pass, held-out errors);
- :mod:`.mei_fit` — Mei: ξ = 1 / γ-grid initialisation, full refinement;
- :mod:`.scaramuzza_fit` — OCamCalib linear init + centre search, Urban-style bundle adjustment, degree by validation;
- :mod:`.rim` — mirror boundary and blind centre disc from ordinary frames → ``annulus`` camera;
- :mod:`.report` — report.json, overlays and the per-view error plot.

Entry point for board calibration: :func:`calibrate_corners`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import InputDataError, UsageError
from .bundle import Data, Solution
from .corners import CornerSet, View

MIN_VIEWS = 3
VIEW_OUTLIER_SHARE = 0.25  # a view with more of its corners outliers of a first robust fit is set aside (screen_views) ...
VIEW_MEDIAN_FACTOR = 4.0  # ... as is one whose median corner error exceeds this × the views' median ...
VIEW_MEDIAN_MIN_PX = 0.75  # ... and this many pixels
CORNER_GROSS_PX = 5.0  # a corner off by more than this after the first fit ...
CORNER_GROSS_FACTOR = 20.0  # ... and this × the median error is no measurement of the board (screen_views)


@dataclass
class FitResult:
    """One fitted model: the camera, the bundle solution, the data it was fitted on, optional held-out errors."""

    model: str
    camera: Any
    solution: Solution
    data: Data
    views: list[View]
    param_names: list[str]
    param_values: np.ndarray
    param_std: np.ndarray
    heldout_rms: float | None = None
    heldout_per_view: np.ndarray | None = None
    extra: dict = field(default_factory=dict)

    @property
    def rms(self) -> float:
        return self.solution.rms

    def per_view(self) -> list[dict]:
        e = self.solution.err
        out = []
        for v, view in enumerate(self.views):
            m = self.data.view == v
            d = {"image": view.image, "n_points": int(m.sum()),
                 "rms_px": float(np.sqrt(np.mean(e[m] ** 2))), "mean_px": float(np.mean(e[m])),
                 "max_px": float(np.max(e[m])), "n_outliers": int((~self.solution.inliers[m]).sum())}
            if self.heldout_per_view is not None:
                d["heldout_rms_px"] = float(self.heldout_per_view[v])
            out.append(d)
        return out

    def project_view(self, v: int) -> np.ndarray:
        """Reprojected board points of view ``v`` with the model class itself (for overlays and cross-checks)."""
        from .bundle import rodrigues

        R = rodrigues(self.solution.poses[v, :3])[0]
        P = self.views[v].object_points @ R.T + self.solution.poses[v, 3:]
        return self.camera.project(P)


def _limit_threads():
    """BLAS threads fight over the few cores for these small dense problems (10× slower on a loaded machine)."""
    from ...threads import single_thread_blas

    return single_thread_blas()


def _folds(n_views: int, heldout_folds: int | None) -> list[list[int]]:
    from . import bundle

    k = n_views if not heldout_folds else min(int(heldout_folds), n_views)
    return bundle.make_folds(n_views, k)


def _protocol(heldout: bool, n_views: int, heldout_folds: int | None) -> dict:
    if not heldout:
        return {}
    k = len(_folds(n_views, heldout_folds))
    return {"heldout_protocol": "leave-one-view-out" if k == n_views else f"{k}-fold over views"}


def fit_mei(cs: CornerSet, cfg, fit_skew: bool, heldout: bool = False, init: "FitResult | None" = None,
            heldout_folds: int | None = None) -> FitResult:
    """Mei fit of ``cs`` with the ``calibrate`` config section ``cfg`` (robust settings, mount, height); the skew is
    free when ``fit_skew``. ``heldout`` adds held-out errors (``heldout_folds``-fold over views; None or 0 =
    leave-one-view-out). ``init``: a Mei fit of the same corners to
    start from (the skew-free fit as the start of the skew-estimating one: the same robust refinement, fewer steps)."""
    from . import bundle, mei_fit

    data = Data.from_views(cs.views)
    start = None if init is None else (init.solution.intr.copy(), init.solution.poses.copy())
    with _limit_threads():
        sol = mei_fit.fit(data, cs.image_size, bundle.Robust.from_config(cfg), bool(fit_skew), init=start)
        ho = bundle.heldout(mei_fit.project, sol, data, _folds(data.n_views, heldout_folds)) \
            if heldout else (None, None)
    cam = mei_fit.to_camera(sol, cs.image_size, mount=cfg.mount, height_m=cfg.height_m)
    return FitResult("mei", cam, sol, data, list(cs.views), list(mei_fit.NAMES), sol.intr.copy(), sol.intr_std(),
                     ho[0], ho[1], {"fit_skew": bool(fit_skew), **_protocol(heldout, data.n_views, heldout_folds)})


def fit_scaramuzza(cs: CornerSet, cfg, heldout: bool = False, heldout_folds: int | None = None) -> FitResult:
    """Scaramuzza fit of ``cs`` with the ``calibrate`` config section ``cfg`` (robust settings, candidate
    ``degrees``, ``cv_folds``); ``heldout`` adds held-out errors (``heldout_folds``-fold over views; None or 0 =
    leave-one-view-out)."""
    from . import bundle, scaramuzza_fit

    data = Data.from_views(cs.views)
    with _limit_threads():
        model, sol, cv = scaramuzza_fit.fit(data, cs.image_size, bundle.Robust.from_config(cfg),
                                            tuple(int(d) for d in cfg.degrees), int(cfg.cv_folds))
        ho = bundle.heldout(model.project, sol, data, _folds(data.n_views, heldout_folds)) \
            if heldout else (None, None)
    cam = scaramuzza_fit.to_camera(model, sol, cs.image_size, mount=cfg.mount, height_m=cfg.height_m)
    names = ["cx", "cy", "c", "d", "e"] + [f"a{k}" for k in model.powers]
    # report the polynomial in pixels: a_k = b_k S^(1-k), so std scales the same way
    scale = np.ones(len(sol.intr))
    for i, k in enumerate(model.powers):
        scale[5 + i] = model.S ** (1 - k)
    return FitResult("scaramuzza", cam, sol, data, list(cs.views), names, sol.intr * scale, sol.intr_std() * scale,
                     ho[0], ho[1], {"degree": model.degree,
                                    "degree_validation_rms_px": {str(k): v for k, v in cv.items()},
                                    **_protocol(heldout, data.n_views, heldout_folds)})


def screen_views(cs: CornerSet, cfg, max_rounds: int = 5) -> tuple[CornerSet, FitResult]:
    """Set aside what the other views contradict, after a skew-free Mei fit with the robust loss:

    - a view more than ``VIEW_OUTLIER_SHARE`` of whose corners the robust pass marks as outliers, or whose median
      corner error exceeds ``VIEW_MEDIAN_FACTOR`` × the views' median and ``VIEW_MEDIAN_MIN_PX`` — its labels are
      wrong (a part of a board with a skipped column of junctions fits half its corners and misses the rest by
      tens of pixels) — moves to ``failed`` with the reason and the fit is repeated (worst view first, at most
      ``max_rounds`` views, never below ``MIN_VIEWS``);
    - then a single corner that misses by more than ``CORNER_GROSS_PX`` (and ``CORNER_GROSS_FACTOR`` × the median
      error) is no measurement of the board (a junction of the background the detector took for a board corner):
      it is removed from its view, the view's detector note says how many, and the fit is repeated once.

    Sets without such views and corners (every reference set here) are unchanged. Returns the screened corner set
    and its fit."""
    from dataclasses import replace

    from .corners import View

    fit = fit_mei(cs, cfg, False)
    for _ in range(max_rounds):
        if len(cs.views) <= MIN_VIEWS:
            break
        e, v_of = fit.solution.err, fit.data.view
        out_share = np.array([float(np.mean(~fit.solution.inliers[v_of == v])) for v in range(len(cs.views))])
        med = np.array([float(np.median(e[v_of == v])) for v in range(len(cs.views))])
        lim = max(VIEW_MEDIAN_MIN_PX, VIEW_MEDIAN_FACTOR * float(np.median(med)))
        badness = np.maximum(out_share / VIEW_OUTLIER_SHARE, med / lim)
        w = int(np.argmax(badness))
        if badness[w] <= 1.0:
            break
        name = cs.views[w].image
        why = (f"corners inconsistent with the other views after a first fit: {out_share[w]:.0%} of them outliers, "
               f"median error {med[w]:.2f} px against {np.median(med):.2f} px over the views (mislabelled corners?); "
               f"check its overlay")
        cs = replace(cs, views=[v for i, v in enumerate(cs.views) if i != w], failed={**cs.failed, name: why})
        fit = fit_mei(cs, cfg, False)
    e, v_of = fit.solution.err, fit.data.view
    gross = (e > max(CORNER_GROSS_PX, CORNER_GROSS_FACTOR * float(np.median(e)))) & ~fit.solution.inliers
    if gross.any():
        views, method = [], dict(cs.method)
        for v, view in enumerate(cs.views):
            g = gross[v_of == v]
            if g.any() and (~g).sum() >= 6:
                views.append(View(view.image, view.image_points[~g], view.object_points[~g]))
                method[view.image] = f"{method.get(view.image, 'corners file')}; {int(g.sum())} corner(s) set aside " \
                                     f"after the fit (off by > {CORNER_GROSS_PX:g} px)"
            else:
                views.append(view)
        cs = replace(cs, views=views, method=method)
        fit = fit_mei(cs, cfg, False)
    return cs, fit


def calibrate_corners(cs: CornerSet, cfg, heldout_folds: int | None = None) -> tuple[FitResult, dict[str, FitResult]]:
    """Calibrate from detected corners with the ``calibrate`` config section ``cfg`` → (the chosen fit, every fit
    made by name).

    ``cfg.model = "mei"`` fits Mei (skew free iff ``cfg.fit_skew``), ``"scaramuzza"`` the polynomial model;
    ``"auto"`` fits Mei with s = 0, Mei with the skew free and Scaramuzza, each with held-out errors,
    and keeps the lowest held-out RMS (so the skew is only kept when it generalises to unseen views).
    ``heldout_folds``: folds over views of that comparison (None or 0 = leave-one-view-out; k folds need k refits
    per model instead of one per view). The skew-free Mei fit seeds the fit with the skew free. Views the others
    contradict are set aside first (:func:`screen_views`); they are added to ``cs.failed`` with the reason.
    """
    if len(cs.views) < MIN_VIEWS:
        raise InputDataError(f"only {len(cs.views)} usable board view(s); calibration needs at least {MIN_VIEWS} — "
                             f"add images where the board (or most of it) is visible")
    for v in cs.views:
        if len(v.image_points) < 6:
            raise InputDataError(f"view {v.image} has {len(v.image_points)} corners; a view needs at least 6")
    try:
        screened, first = screen_views(cs, cfg)
    except InputDataError:  # no Mei fit to screen with (the Scaramuzza fit may still succeed): calibrate unscreened
        screened, first = cs, None
    for name, why in screened.failed.items():  # the caller's corner set learns what was set aside
        cs.failed.setdefault(name, why)
    cs.method.update(screened.method)
    cs = screened
    model = cfg.model
    if model == "mei":
        r = first if first is not None and not cfg.fit_skew else fit_mei(cs, cfg, bool(cfg.fit_skew), init=first)
        return r, {"mei": r}
    if model == "scaramuzza":
        r = fit_scaramuzza(cs, cfg)
        return r, {"scaramuzza": r}
    if model == "auto":
        mei = fit_mei(cs, cfg, False, heldout=True, init=first, heldout_folds=heldout_folds)
        fits = {"mei": mei,
                "mei+skew": fit_mei(cs, cfg, True, heldout=True, init=mei, heldout_folds=heldout_folds),
                "scaramuzza": fit_scaramuzza(cs, cfg, heldout=True, heldout_folds=heldout_folds)}
        best = min(fits.values(), key=lambda f: (f.heldout_rms if np.isfinite(f.heldout_rms) else np.inf))
        return best, fits
    raise UsageError(f"--model {model!r} is not a board model; use mei, scaramuzza or auto (annulus needs frames)")


__all__ = ["CornerSet", "View", "FitResult", "calibrate_corners", "fit_mei", "fit_scaramuzza", "MIN_VIEWS"]
