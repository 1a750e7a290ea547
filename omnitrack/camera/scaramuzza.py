"""Scaramuzza's Taylor-polynomial model (OCamCalib), thesis §3.2, mapped into omnitrack's camera frame.

OCamCalib works in (row, column) order: a sensor offset ``(u, v)`` (u along rows, v along columns) with
``ρ = |(u, v)|`` sees along ``(u, v, f(ρ))``, ``f(ρ) = a0 + a1 ρ + … + aN ρᴺ`` (``pol``, ascending, a1 = 0), and the
affine part is ``[row, col] = [[c, d], [e, 1]]·[u, v] + [xc, yc]``. With the usual ``a0 < 0`` the centre pixel
looks along OCamCalib's ``−z'``.

**Frame mapping** (a proper rotation, det +1): an OCamCalib ray ``(x', y', z')`` = (row-ward, column-ward, axis) is
our camera-frame ray ``(X, Y, Z) = (y', x', −z')`` — X along columns, Y along rows, Z along the optical axis into the
scene, as for every omnitrack camera. So ``unproject`` returns ``(v, u, −f(ρ))/norm`` and ``project`` maps
``(X, Y, Z)`` to OCamCalib's ``(Y, X, −Z)`` before the classic world2cam.

**Centre**: omnitrack's ``centre`` is ``(cx, cy) = (yc, xc)`` (column, row), 0-based. OCamCalib's MATLAB structures
(``ocam_model.xc/yc``, the corner arrays) are 1-based; its ``calib_results.txt`` export writes ``xc − 1, yc − 1``
("starting from 0 (C convention)", as the header line of the file says). :func:`load_ocamcalib_txt` therefore reads
the centre as 0-based, :func:`from_ocam_matlab` subtracts 1.

**Projection**: ``invpol`` (OCamCalib's fitted inverse polynomial, ~0.01 px) is only the first guess; ``project``
solves ``angle(ρ) = angle of the point`` exactly by safeguarded Newton on the monotone branch ``[0, rho_max]``, where
``rho_max`` is the first ρ at which the ray angle stops increasing (or the image diagonal). Rays beyond it give NaN.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ArtefactError, InputDataError, MissingArtefactError
from .base import CameraModel, _where, as_pixels, as_points, check_finite, check_keys, check_scalar

PARAM_KEYS = ("pol", "invpol", "c", "d", "e")


class ScaramuzzaCamera(CameraModel):
    """OCamCalib camera. ``pol`` ascending (a0 < 0, a1 = 0 by convention, not enforced), ``invpol`` ascending
    (fitted with :func:`find_invpol` when not given), affine ``c, d, e``; ``centre = (yc, xc)`` 0-based."""

    model = "scaramuzza"
    is_parametric = True

    def __init__(self, pol, invpol=None, c=1.0, d=0.0, e=0.0, *, image_size, centre, annulus=None, mount="ceiling",
                 height_m=None, calibration=None, where=None):
        fix = "recalibrate or correct the OCamCalib polynomial"
        pol = check_finite("params.pol", pol, where, fix)
        if pol.ndim != 1 or pol.size < 2:
            raise ArtefactError(f"{_where(where)}params.pol = {pol.tolist()} needs at least 2 ascending coefficients "
                                f"a0, a1, ...; {fix}")
        if not pol[0] < 0:
            raise ArtefactError(f"{_where(where)}params.pol[0] = a0 = {float(pol[0])!r} must be < 0 (OCamCalib's centre ray "
                                f"points along -z'); negate the whole polynomial if your tool uses the opposite axis")
        self.pol = pol.copy()
        self.c = check_scalar("params.c", c, where)
        self.d = check_scalar("params.d", d, where)
        self.e = check_scalar("params.e", e, where)
        det = self.c - self.d * self.e
        if not abs(det) > 1e-9:
            raise ArtefactError(f"{_where(where)}params c, d, e = {self.c}, {self.d}, {self.e} give a singular affine "
                                f"matrix (c - d*e = {det:g}); {fix}")
        if annulus is None:
            from .mei import _default_annulus

            annulus = _default_annulus(image_size, centre)
        super().__init__(image_size, centre, annulus, mount, height_m, calibration, where=where)
        w, h = self.image_size
        self.rho_max = _monotone_limit(self.pol, math.hypot(w, h))
        if invpol is None:
            invpol = find_invpol(self.pol, math.hypot(w / 2.0, h / 2.0))
        invpol = check_finite("params.invpol", invpol, where, fix)
        if invpol.ndim != 1:
            raise ArtefactError(f"{_where(where)}params.invpol must be a flat list of coefficients; {fix}")
        self.invpol = invpol.copy()
        self._dpol = np.polynomial.polynomial.polyder(self.pol)

    # --- serialisation -----------------------------------------------------------------------------------------
    def params_dict(self) -> dict[str, Any]:
        return {"pol": [float(v) for v in self.pol], "invpol": [float(v) for v in self.invpol],
                "c": float(self.c), "d": float(self.d), "e": float(self.e)}

    @classmethod
    def _from_params(cls, common, params, where=None):
        check_keys("params.", params, PARAM_KEYS, where, required=("pol",))
        return cls(pol=params["pol"], invpol=params.get("invpol"), c=params.get("c", 1.0), d=params.get("d", 0.0),
                   e=params.get("e", 0.0), **common, where=where)

    def replace(self, **changes) -> "ScaramuzzaCamera":
        """As :meth:`CameraModel.replace`; a new ``pol`` without a new ``invpol`` refits ``invpol``."""
        if "pol" in changes and "invpol" not in changes:
            changes["invpol"] = None
        return super().replace(**changes)

    @property
    def xc(self) -> float:
        """OCamCalib's centre row, 0-based."""
        return self.centre[1]

    @property
    def yc(self) -> float:
        """OCamCalib's centre column, 0-based."""
        return self.centre[0]

    # --- polynomial helpers ------------------------------------------------------------------------------------
    def f(self, rho):
        return np.polynomial.polynomial.polyval(rho, self.pol)

    def _angle(self, rho):
        """Angle from our +z of the ray at sensor radius ρ: atan2(ρ, −f(ρ))."""
        return np.arctan2(rho, -self.f(rho))

    # --- rays --------------------------------------------------------------------------------------------------
    def unproject(self, pixels) -> np.ndarray:
        q = as_pixels(pixels)
        m_row = q[:, 1] - self.xc
        m_col = q[:, 0] - self.yc
        det = self.c - self.d * self.e
        u = (m_row - self.d * m_col) / det
        v = (-self.e * m_row + self.c * m_col) / det
        rho = np.hypot(u, v)
        zp = self.f(rho)
        rays = np.stack([v, u, -zp], axis=1)
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(rho) | (rho > self.rho_max)
        rays[bad] = np.nan
        return rays

    def project(self, points, exact: bool = True) -> np.ndarray:
        """Camera-frame points (N, 3) → pixels (N, 2). ``exact`` (default) solves the polynomial to machine
        precision; ``exact=False`` is OCamCalib's fast world2cam with ``invpol`` only (~0.01 px)."""
        p = as_points(points)
        # to OCamCalib's frame: (row-ward, column-ward, axis) = (Y, X, -Z)
        Xo, Yo, Zo = p[:, 1], p[:, 0], -p[:, 2]
        n = np.hypot(Xo, Yo)
        alpha = np.arctan2(n, -Zo)  # our angle from +z, in [0, π]
        finite = np.all(np.isfinite(p), axis=1) & (np.linalg.norm(p, axis=1) > 0)
        theta = np.arctan2(Zo, n)  # OCamCalib's angle w.r.t. the sensor plane = alpha - π/2
        rho0 = np.polynomial.polynomial.polyval(theta, self.invpol)
        if exact:
            rho, ok = self._solve_rho(alpha, rho0)
        else:
            rho, ok = rho0, np.ones(len(p), bool)
        ok &= finite
        with np.errstate(invalid="ignore", divide="ignore"):
            sx = np.where(n > 0, Xo / n, 0.0)
            sy = np.where(n > 0, Yo / n, 0.0)
        x = sx * rho
        y = sy * rho
        row = self.c * x + self.d * y + self.xc
        col = self.e * x + y + self.yc
        out = np.stack([col, row], axis=1)
        out[~ok] = np.nan
        return out

    def _solve_rho(self, alpha, rho0):
        """ρ in [0, rho_max] with angle(ρ) = alpha (angle increasing there); safeguarded Newton, vectorised."""
        a_max = float(self._angle(self.rho_max))
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(alpha) & (alpha <= a_max)
        lo = np.zeros(alpha.shape)
        hi = np.full(alpha.shape, self.rho_max)
        rho = np.where(np.isfinite(rho0) & (rho0 > 0) & (rho0 < self.rho_max), rho0, 0.5 * self.rho_max)
        act = np.nonzero(ok)[0]
        for _ in range(100):
            if act.size == 0:
                break
            r, la, ha, al = rho[act], lo[act], hi[act], alpha[act]
            fr = self.f(r)
            g = np.arctan2(r, -fr) - al
            dfr = np.polynomial.polynomial.polyval(r, self._dpol)
            dg = (r * dfr - fr) / (r * r + fr * fr)  # d/dρ atan2(ρ, −f) ; > 0 on the branch
            la = np.where(g < 0, r, la)
            ha = np.where(g > 0, r, ha)
            with np.errstate(divide="ignore", invalid="ignore"):
                rn = r - g / dg
            bad = ~np.isfinite(rn) | (rn < la) | (rn > ha)
            rn = np.where(bad, 0.5 * (la + ha), rn)
            rho[act], lo[act], hi[act] = rn, la, ha
            going = (np.abs(rn - r) > 1e-13 * np.maximum(1.0, r)) & (ha - la > 1e-13 * np.maximum(1.0, r))
            act = act[going]
        return rho, ok

    # --- symmetric profile -------------------------------------------------------------------------------------
    def radius_of_angle(self, angle) -> np.ndarray:
        """Sensor radius ρ (≈ pixels, ignoring the affine c, d, e) of a ray at ``angle`` from the axis."""
        a = np.asarray(angle, dtype=np.float64)
        flat = a.ravel()
        rho, ok = self._solve_rho(flat.copy(), np.full(flat.shape, np.nan))
        ok &= flat >= 0
        return np.where(ok, rho, np.nan).reshape(a.shape)

    def ray_angle(self, r) -> np.ndarray:
        r = np.asarray(r, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            return np.where((r >= 0) & (r <= self.rho_max), self._angle(r), np.nan)

    def _max_angle(self) -> float:
        return float(self._angle(self.rho_max))


def _monotone_limit(pol: np.ndarray, rho_cap: float) -> float:
    """First ρ > 0 where d/dρ atan2(ρ, −f(ρ)) ≤ 0, i.e. ρ f'(ρ) − f(ρ) ≤ 0 (capped at ``rho_cap``), or where the
    ray angle would pass π."""
    P = np.polynomial.polynomial
    q = P.polysub(P.polymulx(P.polyder(pol)), pol)  # ρ f' − f
    roots = P.polyroots(q) if np.any(q[1:] != 0) else np.array([])
    real = [float(z.real) for z in np.atleast_1d(roots) if abs(z.imag) < 1e-9 * max(1.0, abs(z)) and z.real > 0]
    lim = min([rho_cap] + real)
    return lim


def find_invpol(pol, radius: float, max_err: float = 0.01, max_degree: int = 30) -> np.ndarray:
    """OCamCalib's ``findinvpoly``: sample θ = −π/2 : 0.01 : 1.20 (angle w.r.t. the sensor plane), keep the θ for
    which ``f(ρ) − tan(θ)·ρ = 0`` has exactly one real root with 0 < ρ < radius, fit ρ(θ) by polyfit, growing the
    degree from 2 until the max error < ``max_err`` px. Returns the coefficients ascending (as in the C files)."""
    pol = np.asarray(pol, dtype=np.float64)
    theta = np.arange(-math.pi / 2, 1.20 + 1e-12, 0.01)
    rho = np.full(theta.shape, np.inf)
    for i, m in enumerate(np.tan(theta)):
        coef = pol.copy()
        coef[1] -= m
        rt = np.roots(coef[::-1])
        res = rt[(rt.imag == 0) & (rt.real > 0) & (rt.real < radius)].real
        if res.size == 1:
            rho[i] = res[0]
    keep = np.isfinite(rho)
    theta, rho = theta[keep], rho[keep]
    if theta.size < 4:
        raise ArtefactError(f"params.pol = {pol.tolist()}: fewer than 4 angles have a single root inside radius "
                            f"{radius:g}; the polynomial is not a usable OCamCalib model")
    for deg in range(2, max_degree + 1):
        c = np.polyfit(theta, rho, deg)
        err = np.abs(rho - np.polyval(c, theta))
        if err.max() < max_err:
            return c[::-1].copy()
    raise ArtefactError(f"params.pol = {pol.tolist()}: no inverse polynomial up to degree {max_degree} reaches "
                        f"{max_err} px; give params.invpol explicitly")


# --------------------------------------------------------------------------------------------------------------
# OCamCalib calib_results.txt and the MATLAB structure
# --------------------------------------------------------------------------------------------------------------
_TXT_COMMENTS = (
    "#polynomial coefficients for the DIRECT mapping function (ocam_model.ss in MATLAB). These are used by cam2world",
    "#polynomial coefficients for the inverse mapping function (ocam_model.invpol in MATLAB). These are used by "
    "world2cam",
    '#center: "row" and "column", starting from 0 (C convention)',
    '#affine parameters "c", "d", "e"',
    '#image size: "height" and "width"',
)


def _fmt(fmt: str, v: float) -> str:
    return fmt % v


def load_ocamcalib_txt(path, annulus=None, mount: str = "ceiling", height_m=None) -> ScaramuzzaCamera:
    """Read OCamCalib's ``calib_results.txt`` (C export: centre 0-based row, column; ``height width``).

    Lines after the five standard sections (e.g. pyomniunwarp's ``#ROI max min radius`` / ``#left right cropped
    pixel``) are kept verbatim in ``calibration['ocamcalib_tail']`` so :func:`save_ocamcalib_txt` reproduces the
    file byte for byte; a ``ROI max min radius`` section also sets the annulus when none is given.
    """
    path = Path(path)
    if not path.exists():
        raise MissingArtefactError(f"{path}: file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputDataError(f"{path}: cannot read ({exc})") from None
    lines = text.split("\n")
    values: list[tuple[int, list[str]]] = []  # (line index, tokens) of the value lines
    for i, ln in enumerate(lines):
        s = ln.strip()
        if s and not s.startswith("#"):
            values.append((i, s.split()))
        if len(values) == 5:
            break
    if len(values) < 5:
        raise InputDataError(f"{path}: found {len(values)} of the 5 value lines of an OCamCalib calib_results.txt "
                             f"(pol, invpol, centre, c d e, height width); is this the right file?")
    try:
        pol_tok = values[0][1]
        n = int(pol_tok[0])
        pol = [float(t) for t in pol_tok[1:]]
        inv_tok = values[1][1]
        ni = int(inv_tok[0])
        invpol = [float(t) for t in inv_tok[1:]]
        xc, yc = (float(t) for t in values[2][1][:2])
        c, d, e = (float(t) for t in values[3][1][:3])
        height, width = (int(t) for t in values[4][1][:2])
    except (ValueError, IndexError) as exc:
        raise InputDataError(f"{path}: malformed OCamCalib value line ({exc}); fix or re-export the file") from None
    if n != len(pol) or ni != len(invpol):
        raise InputDataError(f"{path}: coefficient counts {n}/{ni} do not match the {len(pol)}/{len(invpol)} values "
                             f"given; fix or re-export the file")
    last = values[4][0]
    tail = "\n".join(lines[last + 1:])
    # exact reproduction needs the value lines to be what save_ocamcalib_txt writes; keep the original lines if not
    calib: dict[str, Any] = {"source": "ocamcalib-txt", "file": path.name}
    std = _render_values(pol, invpol, xc, yc, c, d, e, height, width)
    head = "\n".join(lines[:last + 1])
    if head != std:
        calib["ocamcalib_head"] = head
    calib["ocamcalib_tail"] = tail
    if annulus is None:
        m = re.search(r"#ROI max min radius\s*\n\s*\n?\s*([-+0-9.eE]+)\s+([-+0-9.eE]+)", tail)
        if m:
            r_max, r_min = float(m.group(1)), float(m.group(2))
            annulus = (min(r_min, r_max), max(r_min, r_max))
    return ScaramuzzaCamera(pol=pol, invpol=invpol, c=c, d=d, e=e, image_size=(width, height), centre=(yc, xc),
                            annulus=annulus, mount=mount, height_m=height_m, calibration=calib, where=str(path))


def _render_values(pol, invpol, xc, yc, c, d, e, height, width, full: bool = False) -> str:
    fe = "%.17g" if full else "%e"
    ff = "%.17g" if full else "%f"
    out = [_TXT_COMMENTS[0], "", f"{len(pol)} " + "".join(_fmt(fe, v) + " " for v in pol), "",
           _TXT_COMMENTS[1], "", f"{len(invpol)} " + "".join(_fmt(ff, v) + " " for v in invpol), "",
           _TXT_COMMENTS[2], "", f"{_fmt(ff, xc)} {_fmt(ff, yc)}", "",
           _TXT_COMMENTS[3], "", f"{_fmt(ff, c)} {_fmt(ff, d)} {_fmt(ff, e)}", "",
           _TXT_COMMENTS[4], "", f"{int(height)} {int(width)}"]
    return "\n".join(out)


def save_ocamcalib_txt(cam: ScaramuzzaCamera, path, full_precision: bool = False) -> Path:
    """Write ``calib_results.txt`` in OCamCalib's C export layout (``%e`` pol, ``%f`` the rest, centre 0-based
    row/column). A camera loaded with :func:`load_ocamcalib_txt` is written back byte for byte. ``full_precision``
    writes ``%.17g`` instead (lossless for any camera; OCamCalib's C reader uses ``%lf`` and accepts it)."""
    from ..workspace import atomic_write_text

    if not isinstance(cam, ScaramuzzaCamera):
        raise ArtefactError(f"calib_results.txt holds a scaramuzza camera, not {cam.model!r}; use save_opencv_yaml "
                            f"for mei cameras")
    calib = cam.calibration or {}
    w, h = cam.image_size
    head = _render_values(cam.pol, cam.invpol, cam.xc, cam.yc, cam.c, cam.d, cam.e, h, w, full=full_precision)
    orig_head = calib.get("ocamcalib_head")
    if orig_head is not None and not full_precision:
        # the original lines are kept only if they still say the same numbers
        try:
            if load_ocamcalib_txt_text(orig_head) == load_ocamcalib_txt_text(head):
                head = orig_head
        except InputDataError:
            pass
    tail = calib.get("ocamcalib_tail")
    text = head + ("\n" + tail if tail is not None else "\n\n")
    return atomic_write_text(path, text)


def load_ocamcalib_txt_text(text: str) -> tuple:
    """The numbers of the five value lines of a calib_results.txt text (for comparisons)."""
    vals = [ln.split() for ln in text.split("\n") if ln.strip() and not ln.strip().startswith("#")][:5]
    if len(vals) < 5:
        raise InputDataError("not an OCamCalib calib_results.txt text")
    return tuple(tuple(float(t) for t in v) for v in vals)


def from_ocam_matlab(ss, xc, yc, c, d, e, width, height, invpol=None, **kw) -> ScaramuzzaCamera:
    """Build from a MATLAB ``ocam_model`` (``ss`` ascending, ``xc`` row / ``yc`` column **1-based**)."""
    ss = np.asarray(ss, dtype=np.float64).ravel()
    return ScaramuzzaCamera(pol=ss, invpol=invpol, c=c, d=d, e=e, image_size=(int(width), int(height)),
                            centre=(float(yc) - 1.0, float(xc) - 1.0), **kw)


def load_ocamcalib_yaml(path, annulus=None, mount: str = "ceiling", height_m=None) -> ScaramuzzaCamera:
    """pyomniunwarp's ``scara.yaml`` flavour: ``ss``/``invpol`` with a leading count, ``xy`` (row, col, 0-based),
    ``cde``, ``shape`` (height, width)."""
    import yaml

    path = Path(path)
    if not path.exists():
        raise MissingArtefactError(f"{path}: file not found")
    try:
        obj = yaml.safe_load(path.read_text(encoding="utf-8"))
        ss, inv = obj["ss"], obj["invpol"]
        pol, invpol = ss[1:1 + int(ss[0])], inv[1:1 + int(inv[0])]
        xc, yc = obj["xy"]
        c, d, e = obj["cde"]
        h, w = obj["shape"]
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise InputDataError(f"{path}: not an OCamCalib YAML with ss, invpol, xy, cde, shape ({exc})") from None
    return ScaramuzzaCamera(pol=pol, invpol=invpol, c=c, d=d, e=e, image_size=(int(w), int(h)), centre=(yc, xc),
                            annulus=annulus, mount=mount, height_m=height_m,
                            calibration={"source": "ocamcalib-yaml", "file": os.path.basename(path)}, where=str(path))
