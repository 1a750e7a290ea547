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


@dataclass(frozen=True)
class SizeModel:
    r_mid: np.ndarray  # (n,) increasing radii of the box centre
    height: np.ndarray  # (n,) radial length r_out - r_in in pixels
    dtheta: np.ndarray  # (n,) angular width in radians
    source: str  # "camera" (parametric) | "camera-fit" (annulus camera's fit)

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
        return np.stack([theta, dth, np.maximum(r_mid - 0.5 * h, 0.0), r_mid + 0.5 * h], axis=1)

    def scaled(self, height: float = 1.0, dtheta: float = 1.0) -> "SizeModel":
        """The same table with heights and angular widths multiplied (the learnt box correction)."""
        return SizeModel(self.r_mid, self.height * height, np.minimum(self.dtheta * dtheta, 2 * math.pi),
                         self.source)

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
                "dtheta": self.dtheta.tolist()}

    @classmethod
    def from_dict(cls, d) -> "SizeModel":
        return cls(np.asarray(d["r_mid"], float), np.asarray(d["height"], float), np.asarray(d["dtheta"], float),
                   str(d.get("source", "camera")))

    # --- construction ------------------------------------------------------------------------------------------
    @classmethod
    def from_camera(cls, cam, person_height_m: float, person_width_m: float, min_height_px: float,
                    n: int = 96) -> "SizeModel":
        """Tabulate the camera's neighbourhood mapping (``NeighbourhoodMap``): the parametric model for mei /
        scaramuzza cameras, the fitted ``size_fit`` for annulus cameras. Box centres range over the radii inside
        the annulus where a box is defined, its angular width is at most :data:`MAX_DTHETA` and its radial length at
        least ``min_height_px`` (people smaller than that are not searched for)."""
        from ..camera.neighbourhood import NeighbourhoodMap

        nm = NeighbourhoodMap(cam, person_height=person_height_m, person_width=person_width_m)
        lo, hi = nm.radius_range(full=False)
        lo = max(lo, cam.annulus[0])
        hi = min(hi, cam.annulus[1])
        if not hi > lo:
            raise ArtefactError(f"camera ({cam.model}, {cam.mount} mount) images no standing person inside the "
                                f"annulus {list(cam.annulus)}; check height_m, mount and annulus in camera.yaml")
        r = np.linspace(lo, hi, n)
        rin, rout, dth = (np.asarray(v, float) for v in nm.box_at_radius(r))
        ok = np.isfinite(rin) & np.isfinite(rout) & np.isfinite(dth) & (rout > rin + 1.0) & (dth > 0)
        ok &= (dth <= MAX_DTHETA) & (rout - rin >= min_height_px)
        if ok.sum() < 2:
            raise ArtefactError(f"camera ({cam.model}, {cam.mount} mount) images no upright person narrower than "
                                f"{math.degrees(MAX_DTHETA):.0f}° and longer than {min_height_px:g} px inside the "
                                f"annulus; check height_m and mount in camera.yaml")
        rm = 0.5 * (rin + rout)[ok]
        order = np.argsort(rm)
        return cls(rm[order], (rout - rin)[ok][order], dth[ok][order],
                   "camera" if cam.is_parametric else "camera-fit")

    @classmethod
    def for_training(cls, cam, boxes, person_height_m: float, person_width_m: float, min_height_px: float):
        """The size model used to train on a sequence of camera ``cam`` with annotated ``boxes``: the camera's own
        model when it has one, else (an annulus camera without a fit) a robust fit to the boxes. Returns
        ``(size_model, camera)`` — the camera with the fit attached when one was made."""
        if not cam.is_parametric and getattr(cam, "size_fit", None) is None:
            cam = cam.fit_person_size(np.asarray(boxes, float).reshape(-1, 4))
        return cls.from_camera(cam, person_height_m, person_width_m, min_height_px), cam
