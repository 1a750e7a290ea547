"""The ``annulus`` camera: centre and valid ring only, no ray model (thesis Ch. 3, the non-parameterised RAM).

Its person-size rule is empirical: low-order robust polynomial fits, over the box's mid radius
``r0 = (r_in + r_out)/2``, of the radial extent ``H(r0) = r_out − r_in`` (px) and the angular width ``dtheta(r0)``
(rad), fitted from annotated polar boxes (thesis §4.4). Stored in camera.yaml as

    params:
      size_fit:                 # or null until fitted
        radial_extent: [h0, h1, ...]   # ascending coefficients of H(r0), r0 in pixels
        dtheta: [t0, t1, ...]          # ascending coefficients of dtheta(r0)
        r0_range: [lo, hi]             # radii the fit saw; person_size() is NaN outside
        n_boxes: N
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..errors import ArtefactError, InputDataError
from .base import CameraModel, _where, check_finite, check_keys

PARAM_KEYS = ("size_fit",)
SIZE_FIT_KEYS = ("radial_extent", "dtheta", "r0_range", "n_boxes")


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
        return {"size_fit": {"radial_extent": [float(v) for v in sf["radial_extent"]],
                             "dtheta": [float(v) for v in sf["dtheta"]],
                             "r0_range": [float(v) for v in sf["r0_range"]], "n_boxes": int(sf["n_boxes"])}}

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
            "r0_range": [float(r0.min()), float(r0.max())], "n_boxes": int(len(b))}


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
    return out
