"""The one camera interface every stage uses (DESIGN §4, ``camera.yaml``).

Frames and conventions (used by every model in this package):

- **Pixels**: x = column, y = row, (0, 0) is the centre of the top-left pixel (``omnitrack.geometry``).
- **Camera frame**: ``z`` runs along the optical / mirror axis *from the camera into the scene*, so the pixel at
  ``centre`` sees straight along ``+z``; ``x`` and ``y`` follow OpenCV omnidir: ``+x`` towards increasing image
  column, ``+y`` towards increasing image row. A ceiling rig's ``+z`` therefore points down at the floor, a floor
  (robot) rig's ``+z`` points up at the ceiling. For the undistorted axially symmetric models the polar angle of a
  pixel about ``centre`` equals the azimuth ``atan2(Y, X)`` of its ray, and the image radius grows monotonically
  with the ray's angle from ``+z`` (:meth:`CameraModel.ray_angle`).
- **Mount** — what it means for a standing person (camera/viewpoint at height ``height_m`` above the floor):

  * ``ceiling``: the camera looks down. The floor straight below is the image centre. A person at horizontal
    distance D has the feet at angle ``atan(D / H_c)`` from the axis and the head at ``atan2(D, H_c − h)``, which is
    larger, so the **head points outward** (feet at ``r_in``, head at ``r_out``).
  * ``floor``: the camera sits low and looks up. The ceiling is the image centre. The head, at ``atan2(D, h − H_c)``,
    is nearer the axis than the feet at ``atan2(D, −H_c)`` (> 90°), so the **head points inward** (head at
    ``r_in``, feet at ``r_out``).

- **Annulus** ``(r_min, r_max)``: the valid image ring in pixels about ``centre`` — the blind centre disc (the
  camera's own reflection for a catadioptric rig; ~0 for a fisheye) and the mirror rim / lens circle.
"""

from __future__ import annotations

import math
import os
from abc import ABC, abstractmethod
from typing import Any, Mapping

import numpy as np

from .. import geometry
from ..errors import ArtefactError
from ..workspace import digest_obj, header, write_yaml

FORMAT = "omnitrack-camera"
MODELS = ("mei", "scaramuzza", "annulus")
MOUNTS = ("ceiling", "floor")
TOP_KEYS = ("format", "version", "model", "image_size", "centre", "annulus", "mount", "height_m", "params",
            "calibration")


# --------------------------------------------------------------------------------------------------------------
# Validation helpers: every failure is a one-line ArtefactError naming the key, the value and the fix.
# --------------------------------------------------------------------------------------------------------------
def _where(where: str | os.PathLike | None) -> str:
    return f"{where}: " if where else ""


def check_finite(name: str, value: Any, where=None, fix: str = "recalibrate or correct the file") -> np.ndarray:
    """``value`` as a float64 array; raises ArtefactError if it is not numeric or holds NaN/inf."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ArtefactError(f"{_where(where)}{name} = {value!r} is not numeric; {fix}") from None
    if a.size == 0:
        raise ArtefactError(f"{_where(where)}{name} is empty; {fix}")
    if not np.all(np.isfinite(a)):
        raise ArtefactError(f"{_where(where)}{name} = {value!r} holds NaN or inf; {fix}")
    return a


def check_scalar(name: str, value: Any, where=None, *, gt: float | None = None, ge: float | None = None,
                 fix: str = "recalibrate or correct the file") -> float:
    if isinstance(value, bool) or np.ndim(value) != 0:
        raise ArtefactError(f"{_where(where)}{name} = {value!r} must be a single number; {fix}")
    v = float(check_finite(name, value, where, fix))
    if gt is not None and not v > gt:
        raise ArtefactError(f"{_where(where)}{name} = {v!r} must be > {gt:g}; {fix}")
    if ge is not None and not v >= ge:
        raise ArtefactError(f"{_where(where)}{name} = {v!r} must be >= {ge:g}; {fix}")
    return v


def check_keys(name: str, obj: Mapping, allowed, where=None, required=()) -> None:
    if not isinstance(obj, Mapping):
        raise ArtefactError(f"{_where(where)}{name} must be a mapping, got {type(obj).__name__}")
    for k in obj:
        if k not in allowed:
            import difflib

            close = difflib.get_close_matches(str(k), list(allowed), n=1, cutoff=0.5)
            hint = f"did you mean {close[0]!r}?" if close else f"known keys: {', '.join(allowed)}"
            raise ArtefactError(f"{_where(where)}unknown key {name}{k!r}; {hint} (remove or rename it)")
    for k in required:
        if k not in obj:
            raise ArtefactError(f"{_where(where)}missing key {name}{k!r}; add it (see omnitrack.camera docs)")


class CameraModel(ABC):
    """Abstract camera: geometry shared by all models plus the ray model of the parametric ones.

    Subclasses set ``model`` and ``is_parametric`` and implement ``params_dict``/``_from_params`` and, when
    parametric, ``project``/``unproject``/``radius_of_angle``/``_max_angle``.
    """

    model: str = ""
    is_parametric: bool = False

    def __init__(self, image_size, centre, annulus, mount: str = "ceiling", height_m: float | None = None,
                 calibration: Mapping[str, Any] | None = None, *, where=None):
        size = check_finite("image_size", image_size, where)
        if size.shape != (2,) or np.any(size != np.round(size)) or np.any(size < 1):
            raise ArtefactError(f"{_where(where)}image_size = {image_size!r} must be two positive integers "
                                f"[width, height]; fix image_size")
        self.image_size: tuple[int, int] = (int(size[0]), int(size[1]))
        c = check_finite("centre", centre, where)
        if c.shape != (2,):
            raise ArtefactError(f"{_where(where)}centre = {centre!r} must be [cx, cy] (column, row); fix centre")
        w, h = self.image_size
        if not (-0.5 <= c[0] <= w - 0.5 and -0.5 <= c[1] <= h - 0.5):
            raise ArtefactError(f"{_where(where)}centre = [{c[0]:g}, {c[1]:g}] lies outside the {w}x{h} image; "
                                f"give the centre as [column, row] inside the image (row/column swapped?)")
        self.centre: tuple[float, float] = (float(c[0]), float(c[1]))
        a = check_finite("annulus", annulus, where)
        if a.shape != (2,):
            raise ArtefactError(f"{_where(where)}annulus = {annulus!r} must be [r_min, r_max] in pixels; fix annulus")
        if a[0] < 0 or not a[0] < a[1]:
            raise ArtefactError(f"{_where(where)}annulus = [{a[0]:g}, {a[1]:g}] needs 0 <= r_min < r_max (pixels); "
                                f"fix the blind-disc and rim radii")
        self.annulus: tuple[float, float] = (float(a[0]), float(a[1]))
        if mount not in MOUNTS:
            raise ArtefactError(f"{_where(where)}mount = {mount!r} must be one of {', '.join(MOUNTS)}; fix mount")
        self.mount: str = mount
        if height_m is not None:
            height_m = check_scalar("height_m", height_m, where, gt=0.0,
                                    fix="give the viewpoint height above the floor in metres, or omit it")
        self.height_m: float | None = height_m
        if calibration is not None and not isinstance(calibration, Mapping):
            raise ArtefactError(f"{_where(where)}calibration must be a mapping, got {type(calibration).__name__}")
        self.calibration: dict[str, Any] | None = dict(calibration) if calibration is not None else None

    # --- serialisation -----------------------------------------------------------------------------------------
    @abstractmethod
    def params_dict(self) -> dict[str, Any]:
        """The model's own parameters (the ``params:`` mapping of camera.yaml), plain Python types."""

    @classmethod
    @abstractmethod
    def _from_params(cls, common: dict[str, Any], params: Mapping[str, Any], where=None) -> "CameraModel":
        """Build from the common fields and the validated-for-keys ``params`` mapping."""

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {**header(FORMAT), "model": self.model, "image_size": list(self.image_size),
                             "centre": list(self.centre), "annulus": list(self.annulus), "mount": self.mount}
        if self.height_m is not None:
            d["height_m"] = self.height_m
        d["params"] = self.params_dict()
        if self.calibration is not None:
            d["calibration"] = self.calibration
        return d

    def save(self, path: str | os.PathLike):
        """Write camera.yaml atomically (format ``omnitrack-camera``)."""
        return write_yaml(path, self.to_dict())

    def digest(self) -> str:
        """Digest of the geometry (everything but the free-form ``calibration`` report)."""
        d = self.to_dict()
        d.pop("calibration", None)
        return digest_obj(d)

    def _common(self) -> dict[str, Any]:
        return dict(image_size=self.image_size, centre=self.centre, annulus=self.annulus, mount=self.mount,
                    height_m=self.height_m, calibration=self.calibration)

    def replace(self, **changes) -> "CameraModel":
        """A copy with some common fields or params changed (validated again)."""
        common = self._common()
        params = self.params_dict()
        for k, v in changes.items():
            if k in common:
                common[k] = v
            elif k in params:
                params[k] = v
            else:
                raise KeyError(f"{self.model} camera has no field {k!r}")
        return type(self)._from_params(common, params)

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(self.digest())

    def __repr__(self) -> str:
        p = ", ".join(f"{k}={v}" for k, v in self.params_dict().items() if not isinstance(v, (list, dict)))
        return (f"{type(self).__name__}(image_size={self.image_size}, centre=({self.centre[0]:.3f}, "
                f"{self.centre[1]:.3f}), annulus=({self.annulus[0]:.1f}, {self.annulus[1]:.1f}), mount={self.mount!r}"
                f"{', ' + p if p else ''})")

    # --- polar helpers -----------------------------------------------------------------------------------------
    def to_polar(self, pixels) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) → ``(theta in [0, 2π), r)`` about ``centre``."""
        return geometry.to_polar(pixels, self.centre)

    def from_polar(self, theta, r) -> np.ndarray:
        """``(theta, r)`` about ``centre`` → pixels (N, 2)."""
        return geometry.from_polar(theta, r, self.centre)

    def in_annulus(self, pixels) -> np.ndarray:
        """Boolean (N,): the pixel lies in the valid ring ``r_min <= r <= r_max`` (NaN → False)."""
        _, r = self.to_polar(pixels)
        with np.errstate(invalid="ignore"):
            return (r >= self.annulus[0]) & (r <= self.annulus[1])

    def valid_mask(self) -> np.ndarray:
        """Boolean image (h, w): True on pixels inside the annulus."""
        w, h = self.image_size
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = (xx - self.centre[0]) ** 2 + (yy - self.centre[1]) ** 2
        return (r2 >= self.annulus[0] ** 2) & (r2 <= self.annulus[1] ** 2)

    def annulus_pixels(self) -> np.ndarray:
        """All integer pixel centres (N, 2) inside the annulus, row-major."""
        yy, xx = np.nonzero(self.valid_mask())
        return np.stack([xx, yy], axis=1).astype(np.float64)

    # --- ray model ---------------------------------------------------------------------------------------------
    def _no_rays(self, what: str):
        raise ArtefactError(f"camera model {self.model!r} has no ray model, so {what} is undefined; calibrate the "
                            f"camera (omnitrack calibrate) to get a mei or scaramuzza camera.yaml")

    def project(self, points) -> np.ndarray:
        """Camera-frame points (N, 3) → pixels (N, 2); NaN for points the model cannot image."""
        self._no_rays("project()")

    def unproject(self, pixels) -> np.ndarray:
        """Pixels (N, 2) → unit rays (N, 3) in the camera frame; NaN outside the model's valid domain."""
        self._no_rays("unproject()")

    def radius_of_angle(self, angle) -> np.ndarray:
        """Axially symmetric approximation: image radius (px) of a ray at ``angle`` (rad) from the axis; NaN
        beyond the model's valid angle."""
        self._no_rays("radius_of_angle()")

    def ray_angle(self, r) -> np.ndarray:
        """Inverse of :meth:`radius_of_angle`: angle (rad) between the optical axis and the ray of image radius
        ``r`` (px), about ``centre``; NaN beyond the model's valid radius."""
        if not self.is_parametric:
            self._no_rays("ray_angle()")
        r = np.asarray(r, dtype=np.float64)
        a_max = self._max_angle()
        r_max = float(self.radius_of_angle(a_max))
        flat = r.ravel()
        out = np.full(flat.shape, np.nan)
        ok = np.isfinite(flat) & (flat >= 0) & (flat <= r_max)
        if np.any(ok):
            out[ok] = _invert_monotone(self.radius_of_angle, flat[ok], 0.0, a_max)
        return out.reshape(r.shape)

    def _max_angle(self) -> float:
        """Largest ray angle (rad) of the symmetric profile on which ``radius_of_angle`` is increasing."""
        self._no_rays("the valid angle")

    def max_valid_radius(self) -> float:
        """Image radius (px) of :meth:`_max_angle` in the symmetric approximation."""
        return float(self.radius_of_angle(self._max_angle()))


def _invert_monotone(fun, y: np.ndarray, lo: float, hi: float, iters: int = 64) -> np.ndarray:
    """Solve ``fun(x) = y`` for an increasing ``fun`` on ``[lo, hi]`` by vectorised bisection (64 halvings reach
    machine precision on any bracket we use); ``y`` outside ``[fun(lo), fun(hi)]`` clips to the bracket ends."""
    y = np.asarray(y, dtype=np.float64)
    a = np.full(y.shape, float(lo))
    b = np.full(y.shape, float(hi))
    for _ in range(iters):
        m = 0.5 * (a + b)
        above = fun(m) > y
        b = np.where(above, m, b)
        a = np.where(above, a, m)
    return 0.5 * (a + b)


def _as_rows(values, n: int, what: str) -> np.ndarray:
    """``values`` as a float64 (N, n) array; a single row of length n is accepted."""
    p = np.asarray(values, dtype=np.float64)
    if p.ndim == 1 and p.shape[0] == n:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != n:
        raise ValueError(f"{what} must have shape (N, {n}), got {p.shape}")
    return p


def as_points(points, what: str = "points") -> np.ndarray:
    return _as_rows(points, 3, what)


def as_pixels(pixels, what: str = "pixels") -> np.ndarray:
    return _as_rows(pixels, 2, what)


def angle_from_axis(points: np.ndarray) -> np.ndarray:
    """Angle (rad) between camera-frame points and +z."""
    return np.arctan2(np.hypot(points[:, 0], points[:, 1]), points[:, 2])


DEG = math.pi / 180.0
