"""Person size against radius: the polar box a standing person occupies when its box centre is at radius r.

Parametric cameras: the neighbourhood mapping model (thesis §5.3, ``omnitrack.camera.neighbourhood``) from the
mirror model and the viewpoint height; ``annulus`` cameras (the non-parametric RAM, thesis §4.4): the camera's
robust fit to annotated boxes. Either way the result is a table ``r_mid → (height h = r_out − r_in, dtheta)``
interpolated linearly, stored with the model's spec so the scan is reproducible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ArtefactError

# People closer to the axis than this angular width are not upright sectors any more (a person straight under a
# ceiling camera is seen from the top of the head): the scan does not look for them. A geometric limit, not a knob.
MAX_DTHETA = math.pi / 3
# With ``near_axis`` the table goes on toward the axis (people under a ceiling camera, seen as head and far shoulder
# around the blind disc: ``person_surface_box``), to boxes this wide; their radial length still has to reach
# ``min_person_px``.
NEAR_AXIS_MAX_DTHETA = 2.0


@dataclass(frozen=True)
class SizeModel:
    r_mid: np.ndarray  # (n,) increasing radii of the box centre
    height: np.ndarray  # (n,) radial length r_out - r_in in pixels
    dtheta: np.ndarray  # (n,) angular width in radians
    source: str  # "camera" (parametric) | "camera-fit" (annulus camera's fit)
    annulus: tuple[float, float] | None = None  # boxes are clipped radially to it (partly visible people); None: not

    def at(self, r_mid) -> tuple[np.ndarray, np.ndarray]:
        r = np.asarray(r_mid, float)
        return np.interp(r, self.r_mid, self.height), np.interp(r, self.r_mid, self.dtheta)

    def box(self, theta, r_mid, scale=1.0) -> np.ndarray:
        """Polar boxes (N, 4) of a person centred at (theta, r_mid), scaled by ``scale`` about the box centre."""
        theta = np.atleast_1d(np.asarray(theta, float))
        r_mid = np.broadcast_to(np.asarray(r_mid, float), theta.shape)
        scale = np.broadcast_to(np.asarray(scale, float), theta.shape)
        h, dth = self.at(r_mid)
        h = h * scale
        dth = np.minimum(dth * scale, 2 * math.pi)
        out = np.stack([theta, dth, np.maximum(r_mid - 0.5 * h, 0.0), r_mid + 0.5 * h], axis=1)
        return clip_boxes(out, self.annulus) if self.annulus is not None else out

    def scaled(self, height=1.0, dtheta=1.0) -> "SizeModel":
        """The same table with heights and angular widths multiplied (the learnt box correction): scalars, or
        arrays with one factor per table row (a radius-dependent correction)."""
        return SizeModel(self.r_mid, self.height * np.asarray(height, float),
                         np.minimum(self.dtheta * np.asarray(dtheta, float), 2 * math.pi), self.source,
                         self.annulus)

    def corrected(self, correction: dict | None, cam) -> "SizeModel":
        """The table with a learnt box correction applied: ``{"height", "dtheta"}`` global factors (the old form) or
        a radius-dependent :class:`SizeCorrection` dict (``kind: "radial"``) for ``cam``'s mount. None → self."""
        if not correction:
            return self
        if correction.get("kind") == "radial":
            fh, fd = SizeCorrection.from_dict(correction).factors(cam, self.r_mid, self.source)
            return self.scaled(fh, fd)
        return self.scaled(float(correction["height"]), float(correction["dtheta"]))

    def ratios(self, boxes) -> np.ndarray:
        """(N, 2) ratios of annotated boxes' (height, dtheta) to this model's at their centre radius (NaN outside
        the table's radius range)."""
        b = np.asarray(boxes, float).reshape(-1, 4)
        rm = 0.5 * (b[:, 2] + b[:, 3])
        h, d = self.at(rm)
        ok = (rm >= self.r_mid[0]) & (rm <= self.r_mid[-1])
        out = np.stack([(b[:, 3] - b[:, 2]) / h, b[:, 1] / d], axis=1)
        out[~ok] = np.nan
        return out

    @property
    def r_range(self) -> tuple[float, float]:
        return float(self.r_mid[0]), float(self.r_mid[-1])

    def to_dict(self) -> dict:
        return {"source": self.source, "r_mid": self.r_mid.tolist(), "height": self.height.tolist(),
                "dtheta": self.dtheta.tolist(), "annulus": None if self.annulus is None else list(self.annulus)}

    @classmethod
    def from_dict(cls, d) -> "SizeModel":
        ann = d.get("annulus")
        return cls(np.asarray(d["r_mid"], float), np.asarray(d["height"], float), np.asarray(d["dtheta"], float),
                   str(d.get("source", "camera")), None if ann is None else (float(ann[0]), float(ann[1])))

    # --- construction ------------------------------------------------------------------------------------------
    @classmethod
    def from_camera(cls, cam, person_height_m: float, person_width_m: float, min_height_px: float,
                    n: int = 96, min_visible: float | None = None, near_axis: bool = False) -> "SizeModel":
        """Tabulate the camera's neighbourhood mapping (``NeighbourhoodMap``): the parametric model for mei /
        scaramuzza cameras, the fitted ``size_fit`` for annulus cameras. Box centres range over the radii inside
        the annulus where a box is defined, its angular width is at most :data:`MAX_DTHETA` and its radial length at
        least ``min_height_px`` (people smaller than that are not searched for). ``min_visible`` (parametric
        cameras): people with at least that share of their height inside the annulus count, as their
        annulus-clipped boxes (the table's and :meth:`box`'s boxes are clipped to the annulus); None: whole people
        only (the old behaviour). ``near_axis`` (with ``min_visible``): the table also covers people close to the
        mirror axis (``NeighbourhoodMap(near_axis=True)``), up to :data:`NEAR_AXIS_MAX_DTHETA` wide."""
        from ..camera.neighbourhood import NeighbourhoodMap

        clip = min_visible is not None and cam.is_parametric
        nm = NeighbourhoodMap(cam, person_height=person_height_m, person_width=person_width_m,
                              min_visible=min_visible if clip else None, near_axis=near_axis and clip)
        max_dth = NEAR_AXIS_MAX_DTHETA if nm.near_axis else MAX_DTHETA
        lo, hi = nm.radius_range(full=False)
        lo = max(lo, cam.annulus[0])
        hi = min(hi, cam.annulus[1])
        if not hi > lo:
            raise ArtefactError(f"camera ({cam.model}, {cam.mount} mount) images no standing person inside the "
                                f"annulus {list(cam.annulus)}; check height_m, mount and annulus in camera.yaml")
        r = np.linspace(lo, hi, n)
        rin, rout, dth = (np.asarray(v, float) for v in nm.box_at_radius(r))
        ok = np.isfinite(rin) & np.isfinite(rout) & np.isfinite(dth) & (rout > rin + 1.0) & (dth > 0)
        ok &= (dth <= max_dth) & (rout - rin >= min_height_px)
        if ok.sum() < 2:
            raise ArtefactError(f"camera ({cam.model}, {cam.mount} mount) images no upright person narrower than "
                                f"{math.degrees(max_dth):.0f}° and longer than {min_height_px:g} px inside the "
                                f"annulus; check height_m and mount in camera.yaml")
        rm = 0.5 * (rin + rout)[ok]
        order = np.argsort(rm)
        return cls(rm[order], (rout - rin)[ok][order], dth[ok][order],
                   "camera" if cam.is_parametric else "camera-fit",
                   (float(cam.annulus[0]), float(cam.annulus[1])) if clip else None)

    @classmethod
    def for_training(cls, cam, boxes, person_height_m: float, person_width_m: float, min_height_px: float,
                     min_visible: float | None = None, near_axis: bool = False):
        """The size model used to train on a sequence of camera ``cam`` with annotated ``boxes``: the camera's own
        model when it has one, else (an annulus camera without a fit) a robust fit to the boxes. Returns
        ``(size_model, camera)`` — the camera with the fit attached when one was made."""
        if not cam.is_parametric and getattr(cam, "size_fit", None) is None:
            cam = cam.fit_person_size(np.asarray(boxes, float).reshape(-1, 4))
        return (cls.from_camera(cam, person_height_m, person_width_m, min_height_px, min_visible=min_visible,
                                near_axis=near_axis), cam)


def clip_boxes(boxes, annulus) -> np.ndarray:
    """Polar boxes (N, 4) with their radial extent clipped to ``annulus = (r_min, r_max)`` (the part of a person
    the image can show; angles unchanged). A box wholly outside collapses onto the nearer edge (zero length)."""
    b = np.array(boxes, float).reshape(-1, 4)
    if annulus is None or len(b) == 0:
        return b
    lo, hi = float(annulus[0]), float(annulus[1])
    b[:, 2] = np.clip(b[:, 2], lo, hi)
    b[:, 3] = np.clip(b[:, 3], lo, hi)
    return b


def radial_coordinate(cam, r, source: str = "camera") -> np.ndarray:
    """The coordinate a radius-dependent size correction is a function of: the ray's angle from the mirror axis
    over π/2 for a parametric camera (the same physical viewing geometry whatever the lens or image size), the
    radius over the annulus's outer radius for an annulus camera (no ray model)."""
    r = np.asarray(r, float)
    if source == "camera" and getattr(cam, "is_parametric", False):
        return np.asarray(cam.ray_angle(r), float) / (0.5 * math.pi)
    return r / float(cam.annulus[1])


# Fitting the radius-dependent correction: polynomial degree in the coordinate, Huber scale of the IRLS (in log
# ratio), least annotated boxes per mount for a curve (fewer → the mount's median, fewer still → 1).
CORRECTION_DEGREE = 2
CORRECTION_HUBER = 0.1
CORRECTION_MIN_N = 30


def _robust_poly(u, y, degree: int, huber: float, iters: int = 30) -> np.ndarray:
    """Coefficients (highest power first) of a polynomial fit of ``y`` on ``u`` by iteratively reweighted least
    squares with Huber weights (scale ``huber``), started from the median."""
    A = np.vander(u, degree + 1)
    w = np.ones(len(u))
    c = np.zeros(degree + 1)
    c[-1] = np.median(y)
    for _ in range(iters):
        res = y - A @ c
        a = np.abs(res)
        w = np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-12))
        sw = np.sqrt(w)
        c_new = np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)[0]
        if np.allclose(c_new, c, atol=1e-9):
            c = c_new
            break
        c = c_new
    return c


@dataclass(frozen=True)
class SizeCorrection:
    """How annotated boxes relate to the person-size model, as a smooth function of the radial coordinate
    (:func:`radial_coordinate`), per mount: ``log(ratio) = poly(u)`` for the radial length and for the angular
    width, evaluated with ``u`` clamped to the range the fit saw. Learnt from the training annotations, stored in
    the model's parameters, applied at scan time (:meth:`SizeModel.corrected`). Size models fitted to annotations
    (annulus cameras, ``source`` "camera-fit") are left as they are."""

    mounts: dict  # mount -> {"height": coeffs, "dtheta": coeffs, "u_range": [lo, hi], "n": int}

    def to_dict(self) -> dict:
        return {"kind": "radial", "coordinate": "ray angle / (pi/2) | r / r_max", "mounts": self.mounts}

    @classmethod
    def from_dict(cls, d) -> "SizeCorrection":
        try:
            return cls({str(k): dict(v) for k, v in d["mounts"].items()})
        except (KeyError, AttributeError, TypeError) as exc:
            raise ArtefactError(f"size correction {d!r} is malformed ({exc}); retrain with extract-features") from None

    def factors(self, cam, r, source: str = "camera") -> tuple[np.ndarray, np.ndarray]:
        """``(height factor, dtheta factor)`` at radii ``r`` of camera ``cam``."""
        r = np.asarray(r, float)
        m = self.mounts.get(getattr(cam, "mount", "ceiling"))
        if m is None or source != "camera":
            return np.ones(r.shape), np.ones(r.shape)
        u = np.clip(radial_coordinate(cam, r, source), *m["u_range"])
        return np.exp(np.polyval(m["height"], u)), np.exp(np.polyval(m["dtheta"], u))

    @classmethod
    def fit(cls, samples: dict, degree: int = CORRECTION_DEGREE, huber: float = CORRECTION_HUBER,
            min_n: int = CORRECTION_MIN_N) -> "SizeCorrection":
        """Fit from ``samples``: mount -> ``(u (N,), ratios (N, 2))`` (annotated / model height and dtheta at the
        boxes' centres; non-finite rows ignored). A mount with fewer than ``min_n`` boxes gets no curve (factor 1);
        with fewer than ``3 · min_n`` a constant (its robust median)."""
        out = {}
        for mount, (u, rat) in samples.items():
            u = np.asarray(u, float).ravel()
            rat = np.asarray(rat, float).reshape(-1, 2)
            ok = np.isfinite(u) & np.all(np.isfinite(rat), axis=1) & np.all(rat > 0, axis=1)
            u, rat = u[ok], rat[ok]
            if len(u) < min_n:
                continue
            deg = degree if len(u) >= 3 * min_n else 0
            lo, hi = (float(v) for v in np.quantile(u, [0.02, 0.98]))
            if hi - lo < 1e-6:
                deg = 0
            # fit in the clamped coordinate: the curve is what factors() evaluates
            uc = np.clip(u, lo, hi)
            coeffs = [_robust_poly(uc, np.log(rat[:, k]), deg, huber).tolist() for k in range(2)]
            out[str(mount)] = {"height": coeffs[0], "dtheta": coeffs[1], "u_range": [lo, hi], "n": int(len(u))}
        return cls(out)
