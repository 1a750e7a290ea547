"""The ``annulus`` camera: centre and valid ring only, no ray model (thesis Ch. 3, the non-parameterised RAM).

Its person-size rule is empirical: low-order robust polynomial fits, over the box's mid radius
``r0 = (r_in + r_out)/2``, of the radial extent ``H(r0) = r_out − r_in`` (px) and the angular width ``dtheta(r0)``
(rad), fitted from annotated polar boxes (thesis §4.4). Stored in camera.yaml as

    params:
      size_fit:                 # or null until fitted
        radial_extent: [h0, h1, ...]   # ascending coefficients of H(r0), r0 in pixels
        dtheta: [t0, t1, ...]          # ascending coefficients of dtheta(r0)
        r0_range: [lo, hi]             # radii the fit saw; person_size() is NaN outside
        n_boxes: N                     # annotated boxes behind the fit (0 for a prior)
        source: annotations            # "annotations", or "prior: ..." (see size_prior)
        table: {r0: [...], radial_extent: [...], dtheta: [...]}   # optional: tabulated (a prior's), used instead
                                                                  # of the polynomials (linear interpolation)

Without annotations a rig still needs a person size to scan at: :func:`size_prior` tabulates the neighbourhood
mapping model of a generic proxy — an equidistant lens (``r = k·polar angle``) whose rim at ``r_max`` sees
``fov_deg / 2`` from the axis, mounted ``height_m`` above the floor — and fits the same polynomials to it. It is a
starting guess (overhead fisheye lenses are close to equidistant; a mirror's profile is not), to be replaced by a
fit to a few annotated frames (``omnitrack calibrate --model annulus FRAMES --annotations FILE``).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..errors import ArtefactError, InputDataError
from .base import CameraModel, _where, check_finite, check_keys

PARAM_KEYS = ("size_fit",)
SIZE_FIT_KEYS = ("radial_extent", "dtheta", "r0_range", "n_boxes", "source", "table")
TABLE_KEYS = ("r0", "radial_extent", "dtheta")


class AnnulusCamera(CameraModel):
    model = "annulus"
    is_parametric = False

    def __init__(self, *, image_size, centre, annulus, mount="ceiling", height_m=None, calibration=None,
                 size_fit: Mapping[str, Any] | None = None, where=None):
        super().__init__(image_size, centre, annulus, mount, height_m, calibration, where=where)
        self.size_fit = _check_size_fit(size_fit, where) if size_fit is not None else None

    def params_dict(self) -> dict[str, Any]:
        if self.size_fit is None:
            return {"size_fit": None}
        sf = self.size_fit
        return {"size_fit": {"source": str(sf.get("source", "annotations")),
                             "radial_extent": [float(v) for v in sf["radial_extent"]],
                             "dtheta": [float(v) for v in sf["dtheta"]],
                             "r0_range": [float(v) for v in sf["r0_range"]], "n_boxes": int(sf["n_boxes"]),
                             **({"table": {k: [float(v) for v in sf["table"][k]] for k in TABLE_KEYS}}
                                if sf.get("table") is not None else {})}}

    @classmethod
    def _from_params(cls, common, params, where=None):
        check_keys("params.", params or {}, PARAM_KEYS, where)
        return cls(**common, size_fit=(params or {}).get("size_fit"), where=where)

    # --- person size -------------------------------------------------------------------------------------------
    def person_size(self, r0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(r_in, r_out, dtheta)`` of a standing person whose box's mid radius is ``r0`` (vectorised); NaN outside
        the fitted radius range."""
        if self.size_fit is None:
            raise ArtefactError("annulus camera has no size_fit yet; fit it from annotated boxes "
                                "(AnnulusCamera.fit_person_size) or calibrate a parametric camera")
        r0 = np.asarray(r0, dtype=np.float64)
        tab = self.size_fit.get("table")
        if tab is not None:
            H = np.interp(r0, tab["r0"], tab["radial_extent"])
            dth = np.interp(r0, tab["r0"], tab["dtheta"])
        else:
            P = np.polynomial.polynomial
            H = np.maximum(P.polyval(r0, np.asarray(self.size_fit["radial_extent"])), 0.0)
            dth = np.clip(P.polyval(r0, np.asarray(self.size_fit["dtheta"])), 0.0, 2 * np.pi)
        lo, hi = self.size_fit["r0_range"]
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(r0) | (r0 < lo) | (r0 > hi)
        r_in = np.where(bad, np.nan, r0 - 0.5 * H)
        r_out = np.where(bad, np.nan, r0 + 0.5 * H)
        return r_in, r_out, np.where(bad, np.nan, dth)

    def fit_person_size(self, boxes, degree: int = 2) -> "AnnulusCamera":
        """A copy of this camera with ``size_fit`` fitted from polar boxes ``(N, 4) = (theta, dtheta, r_in,
        r_out)``: robust (Tukey-biweight IRLS) polynomials of degree ≤ ``degree`` in ``r0``."""
        fit = fit_size_polynomials(boxes, degree)
        common = self._common()
        return AnnulusCamera(**common, size_fit=fit)

    def with_size_prior(self, fov_deg: float = 180.0, height_m: float | None = None, **kw) -> "AnnulusCamera":
        """A copy of this camera with the generic :func:`size_prior` as its ``size_fit``."""
        return AnnulusCamera(**self._common(), size_fit=size_prior(self, fov_deg, height_m, **kw))


def fit_size_polynomials(boxes, degree: int = 2) -> dict[str, Any]:
    b = np.asarray(boxes, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != 4:
        raise InputDataError(f"person boxes must have shape (N, 4) = (theta, dtheta, r_in, r_out), got {b.shape}")
    b = b[np.all(np.isfinite(b), axis=1)]
    b = b[(b[:, 3] > b[:, 2]) & (b[:, 1] > 0)]
    if len(b) < 3:
        raise InputDataError(f"only {len(b)} usable person boxes (finite, r_out > r_in, dtheta > 0); need at least "
                             f"3 to fit the person size; annotate more people")
    r0 = 0.5 * (b[:, 2] + b[:, 3])
    H = b[:, 3] - b[:, 2]
    # degree limited by the data: at least 3 boxes per coefficient
    deg = int(max(0, min(degree, len(b) // 3 - 1)))
    return {"radial_extent": robust_polyfit(r0, H, deg).tolist(), "dtheta": robust_polyfit(r0, b[:, 1], deg).tolist(),
            "r0_range": [float(r0.min()), float(r0.max())], "n_boxes": int(len(b)), "source": "annotations"}


def robust_polyfit(x, y, degree: int, iters: int = 30, c: float = 4.685) -> np.ndarray:
    """Ascending polynomial coefficients fitted by IRLS with Tukey's biweight (scale = 1.4826·MAD of the
    residuals), starting from least squares; the fit is done on a normalised x for conditioning."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    P = np.polynomial.Polynomial
    w = np.ones_like(x)
    poly = P.fit(x, y, degree)
    for _ in range(iters):
        res = y - poly(x)
        mad = np.median(np.abs(res - np.median(res)))
        s = 1.4826 * mad
        if not s > 1e-12 * max(1.0, np.abs(y).max()):
            break
        u = res / (c * s)
        w_new = np.where(np.abs(u) < 1, (1 - u * u) ** 2, 0.0)
        if np.count_nonzero(w_new) <= degree + 1:
            break
        if np.allclose(w_new, w, atol=1e-10):
            break
        w = w_new
        poly = P.fit(x, y, degree, w=np.sqrt(w))
    return poly.convert().coef.astype(np.float64)


def _check_size_fit(sf, where) -> dict[str, Any]:
    check_keys("params.size_fit.", sf, SIZE_FIT_KEYS, where, required=("radial_extent", "dtheta", "r0_range"))
    out = {}
    for k in ("radial_extent", "dtheta"):
        a = check_finite(f"params.size_fit.{k}", sf[k], where, "refit the person size")
        if a.ndim != 1:
            raise ArtefactError(f"{_where(where)}params.size_fit.{k} must be a flat coefficient list; refit it")
        out[k] = a
    rr = check_finite("params.size_fit.r0_range", sf["r0_range"], where, "refit the person size")
    if rr.shape != (2,) or not rr[0] <= rr[1]:
        raise ArtefactError(f"{_where(where)}params.size_fit.r0_range = {sf['r0_range']!r} must be [lo, hi] with "
                            f"lo <= hi; refit the person size")
    out["r0_range"] = rr
    out["n_boxes"] = int(sf.get("n_boxes", 0))
    out["source"] = str(sf.get("source", "annotations"))
    tab = sf.get("table")
    if tab is not None:
        check_keys("params.size_fit.table.", tab, TABLE_KEYS, where, required=TABLE_KEYS)
        t = {k: check_finite(f"params.size_fit.table.{k}", tab[k], where, "refit the person size") for k in TABLE_KEYS}
        n = len(t["r0"])
        if any(a.ndim != 1 or len(a) != n for a in t.values()) or n < 2 or np.any(np.diff(t["r0"]) <= 0):
            raise ArtefactError(f"{_where(where)}params.size_fit.table needs equally long lists r0 (increasing, >= 2 "
                                f"values), radial_extent and dtheta; refit the person size")
        if np.any(t["radial_extent"] <= 0) or np.any(t["dtheta"] <= 0):
            raise ArtefactError(f"{_where(where)}params.size_fit.table: radial_extent and dtheta must be > 0; "
                                f"refit the person size")
        out["table"] = t
    return out


def equidistant_proxy(cam: "AnnulusCamera", fov_deg: float, height_m: float | None = None):
    """A Scaramuzza camera with ``cam``'s centre, annulus and mount whose image radius is proportional to the ray's
    angle from the optical axis and reaches ``fov_deg / 2`` at the rim ``r_max`` (an equidistant lens): OCamCalib's
    ``f(ρ) = −ρ·cot(kρ)``, ``k = (fov/2) / r_max``, as an even polynomial fitted over ``[0, r_max]``."""
    from .scaramuzza import ScaramuzzaCamera

    if not 20.0 <= float(fov_deg) <= 340.0:
        raise InputDataError(f"field of view {fov_deg!r}° is outside 20..340°; give the lens/mirror's full field of "
                             f"view across the rim, e.g. 180 for an overhead fisheye")
    r_max = float(cam.annulus[1])
    k = np.radians(float(fov_deg)) / 2.0 / r_max
    rho = np.linspace(0.0, r_max, 400)[1:]
    f = -rho / np.tan(k * rho)
    # even powers only (f is even in ρ); fitted on ρ / r_max for conditioning
    powers = np.arange(0, 13, 2)
    A = (rho[:, None] / r_max) ** powers[None, :]
    A = np.vstack([A, (np.zeros(1)[:, None] ** powers[None, :])])
    b = np.concatenate([f, [-1.0 / k]])
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    pol = np.zeros(powers[-1] + 1)
    pol[powers] = coef / r_max ** powers
    return ScaramuzzaCamera(pol=pol, image_size=cam.image_size, centre=cam.centre, annulus=cam.annulus,
                            mount=cam.mount, height_m=height_m if height_m is not None else cam.height_m)


def size_prior(cam: "AnnulusCamera", fov_deg: float = 180.0, height_m: float | None = None,
               person_height_m: float | None = None, person_width_m: float | None = None,
               degree: int = 4) -> dict[str, Any]:
    """A ``size_fit`` for ``cam`` from the neighbourhood mapping of :func:`equidistant_proxy` (a standing adult of
    ``person_height_m`` × ``person_width_m``, the camera ``height_m`` above the floor, ``cam.mount``): the proxy's
    person boxes over the radii where it images one, fitted with the robust polynomials annotations get."""
    from .neighbourhood import PERSON_HEIGHT_M, PERSON_WIDTH_M, NeighbourhoodMap

    proxy = equidistant_proxy(cam, fov_deg, height_m)
    nm = NeighbourhoodMap(proxy, person_height=person_height_m or PERSON_HEIGHT_M,
                          person_width=person_width_m or PERSON_WIDTH_M)
    lo, hi = nm.radius_range(full=False)
    lo, hi = max(lo, float(cam.annulus[0])), min(hi, float(cam.annulus[1]))
    if not hi > lo:
        raise InputDataError(f"an equidistant {fov_deg:g}° lens {proxy.height_m:g} m up ({cam.mount} mount) images "
                             f"no standing person inside the annulus {[round(float(v), 1) for v in cam.annulus]}; "
                             f"check --fov, height_m and mount, or fit the size from annotations")
    r0 = np.linspace(lo, hi, 256)
    r_in, r_out, dth = (np.asarray(v, float) for v in nm.box_at_radius(r0))
    ok = np.isfinite(r_in) & np.isfinite(r_out) & np.isfinite(dth) & (r_out > r_in) & (dth > 0)
    boxes = np.stack([np.zeros_like(r0), dth, r_in, r_out], axis=1)[ok]
    # the polynomials summarise it (angular width goes like 1/r near the centre, which no low-order polynomial
    # follows), the table is what person_size uses
    fit = fit_size_polynomials(boxes, degree)
    rm = 0.5 * (boxes[:, 2] + boxes[:, 3])
    order = np.argsort(rm)
    keep = np.concatenate([[True], np.diff(rm[order]) > 1e-9])
    idx = order[keep]
    fit["table"] = {"r0": rm[idx].tolist(), "radial_extent": (boxes[idx, 3] - boxes[idx, 2]).tolist(),
                    "dtheta": boxes[idx, 1].tolist()}
    fit["r0_range"] = [float(rm[idx][0]), float(rm[idx][-1])]
    fit["n_boxes"] = 0
    fit["source"] = (f"prior: equidistant {float(fov_deg):g} deg lens, {proxy.height_m:g} m, {cam.mount} mount, "
                     f"{nm.person_height:g} x {nm.person_width:g} m person")
    return fit
