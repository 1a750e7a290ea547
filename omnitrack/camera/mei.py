"""The unified sphere model (Geyer–Daniilidis / Mei & Rives) with OpenCV omnidir's exact conventions.

Forward (thesis §3.1, ``cv::omnidir::projectPoints``), camera-frame point ``X``:

    Xs = X / |X|;   x = Xs_x / (Xs_z + ξ),  y = Xs_y / (Xs_z + ξ);   r² = x² + y²
    xd = x (1 + k1 r² + k2 r⁴) + 2 p1 x y + p2 (r² + 2x²)
    yd = y (1 + k1 r² + k2 r⁴) + p1 (r² + 2y²) + 2 p2 x y
    u = fx xd + s yd + cx;   v = fy yd + cy

Inverse: undo K, invert the distortion by Newton's method to machine precision (OpenCV stops after 20 fixed-point
steps, which leaves up to ~1e-3 px with strong distortion), then lift to the sphere with
``η = (ξ + sqrt(1 + (1 − ξ²) r²)) / (1 + r²)``, ``Xs = (η x, η y, η − ξ)``.

Validity domain (both directions agree on it, so project ∘ unproject is the identity wherever both are finite):

- the point must be in front of the second projection centre: ``Xs_z + ξ > 0``;
- for ξ > 1 the sphere folds: only rays with ``Xs_z > −1/ξ`` are imaged (the others would land on top of them);
  equivalently the lift needs ``1 + (1 − ξ²) r² >= 0``;
- the distortion must be locally invertible and the radial part monotone: ``1 + 3 k1 r² + 5 k2 r⁴ > 0`` and the
  Jacobian determinant of (x, y) → (xd, yd) positive.

Outside it ``project`` and ``unproject`` return NaN.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..errors import ArtefactError
from .base import CameraModel, _where, as_pixels, as_points, check_keys, check_scalar

PARAM_KEYS = ("xi", "fx", "fy", "s", "k1", "k2", "p1", "p2")


class MeiCamera(CameraModel):
    """Mei / OpenCV omnidir camera. Parameters: ``xi, fx, fy, s`` (skew, K[0, 1]), ``k1, k2, p1, p2``; the
    principal point ``(cx, cy)`` is the common ``centre``."""

    model = "mei"
    is_parametric = True

    def __init__(self, xi, fx, fy, s=0.0, k1=0.0, k2=0.0, p1=0.0, p2=0.0, *, image_size, centre, annulus=None,
                 mount="ceiling", height_m=None, calibration=None, where=None):
        pre = "params."
        fix_f = "the focal lengths fx, fy are positive pixels; recalibrate or fix the sign"
        self.xi = check_scalar(pre + "xi", xi, where, ge=0.0,
                               fix="ξ is the mirror parameter, >= 0 (0 perspective, 1 parabolic); recalibrate")
        self.fx = check_scalar(pre + "fx", fx, where, gt=0.0, fix=fix_f)
        self.fy = check_scalar(pre + "fy", fy, where, gt=0.0, fix=fix_f)
        self.s = check_scalar(pre + "s", s, where)
        self.k1 = check_scalar(pre + "k1", k1, where)
        self.k2 = check_scalar(pre + "k2", k2, where)
        self.p1 = check_scalar(pre + "p1", p1, where)
        self.p2 = check_scalar(pre + "p2", p2, where)
        if annulus is None:
            annulus = _default_annulus(image_size, centre)
        super().__init__(image_size, centre, annulus, mount, height_m, calibration, where=where)
        # largest undistorted r² on which the radial distortion is monotone: smallest positive root of
        # 1 + 3 k1 t + 5 k2 t² = 0
        self._r2_fold = _smallest_positive_root(5.0 * self.k2, 3.0 * self.k1, 1.0)
        self._r2_xi = 1.0 / (self.xi ** 2 - 1.0) if self.xi > 1.0 else math.inf

    # --- serialisation -----------------------------------------------------------------------------------------
    def params_dict(self) -> dict[str, Any]:
        return {k: float(getattr(self, k)) for k in PARAM_KEYS}

    @classmethod
    def _from_params(cls, common, params, where=None):
        check_keys("params.", params, PARAM_KEYS, where, required=("xi", "fx", "fy"))
        return cls(**{k: params.get(k, 0.0) for k in PARAM_KEYS}, **common, where=where)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, self.s, self.centre[0]], [0.0, self.fy, self.centre[1]], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        return np.array([self.k1, self.k2, self.p1, self.p2])

    # --- distortion --------------------------------------------------------------------------------------------
    def _distort(self, x, y):
        r2 = x * x + y * y
        rad = 1.0 + r2 * (self.k1 + self.k2 * r2)
        xd = x * rad + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * rad + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return xd, yd

    def _jacobian(self, x, y):
        r2 = x * x + y * y
        rad = 1.0 + r2 * (self.k1 + self.k2 * r2)
        g = 2.0 * (self.k1 + 2.0 * self.k2 * r2)
        j11 = rad + g * x * x + 2.0 * self.p1 * y + 6.0 * self.p2 * x
        j12 = g * x * y + 2.0 * self.p1 * x + 2.0 * self.p2 * y
        j22 = rad + g * y * y + 6.0 * self.p1 * y + 2.0 * self.p2 * x
        return j11, j12, j22  # symmetric: j21 == j12

    def _valid_undistorted(self, x, y) -> np.ndarray:
        r2 = x * x + y * y
        j11, j12, j22 = self._jacobian(x, y)
        with np.errstate(invalid="ignore"):
            return (r2 < self._r2_fold) & (r2 <= self._r2_xi) & (j11 * j22 - j12 * j12 > 0)

    def _radial_guess(self, xd, yd):
        """Invert the radial part only, ``r (1 + k1 r² + k2 r⁴) = |d|`` on its monotone branch (safeguarded
        Newton), and scale ``(xd, yd)`` by ``r/|d|``: the starting point for the full 2-D Newton solve."""
        if self.k1 == 0.0 and self.k2 == 0.0:
            return xd.copy(), yd.copy()
        rd = np.hypot(xd, yd)
        r_cap = math.sqrt(self._r2_fold) if math.isfinite(self._r2_fold) else np.inf
        r = np.minimum(rd, r_cap)
        lo = np.zeros(rd.shape)
        hi = np.full(rd.shape, r_cap)
        act = np.arange(rd.size)
        for _ in range(40):
            ra, la, ha, da = r[act], lo[act], hi[act], rd[act]
            r2 = ra * ra
            with np.errstate(over="ignore", invalid="ignore"):
                g = ra * (1.0 + r2 * (self.k1 + self.k2 * r2)) - da
                dg = 1.0 + r2 * (3.0 * self.k1 + 5.0 * self.k2 * r2)
            la = np.where(g < 0, ra, la)
            ha = np.where(g > 0, ra, ha)
            with np.errstate(divide="ignore", invalid="ignore"):
                rn = ra - g / dg
            bad = ~np.isfinite(rn) | (rn <= la) | (rn >= ha)
            rn = np.where(bad, np.where(np.isfinite(ha), 0.5 * (la + ha), 2.0 * ra + 1e-3), rn)
            r[act], lo[act], hi[act] = rn, la, ha
            going = (np.abs(rn - ra) > 1e-15 * np.maximum(1.0, ra)) & (ha - la > 1e-15 * np.maximum(1.0, ra))
            act = act[going]
            if act.size == 0:
                break
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(rd > 0, r / rd, 1.0)
        return xd * f, yd * f

    def _undistort(self, xd, yd, max_iter: int = 60):
        """Newton's method with step halving on (x, y) → (xd, yd); returns (x, y, converged)."""
        x, y = self._radial_guess(xd, yd)
        scale = np.maximum(1.0, np.hypot(xd, yd))
        tol = 1e-15 * scale
        fx_, fy_ = self._distort(x, y)
        ex, ey = fx_ - xd, fy_ - yd
        res = np.hypot(ex, ey)
        active = np.isfinite(res) & (res > tol)
        for it in range(max_iter):
            if not np.any(active):
                break
            idx = np.nonzero(active)[0]
            xa, ya, exa, eya, ra = x[idx], y[idx], ex[idx], ey[idx], res[idx]
            j11, j12, j22 = self._jacobian(xa, ya)
            det = j11 * j22 - j12 * j12
            if it >= 2:
                # a solution in the valid domain has det > 0 and Newton from the radial guess stays there; iterates
                # stuck on a folded branch belong to pixels outside the domain: stop them (NaN later)
                lost = ~(det > 0)
                if np.any(lost):
                    active[idx[lost]] = False
                    keep = ~lost
                    idx, xa, ya, exa, eya, ra = idx[keep], xa[keep], ya[keep], exa[keep], eya[keep], ra[keep]
                    j11, j12, j22, det = j11[keep], j12[keep], j22[keep], det[keep]
            with np.errstate(divide="ignore", invalid="ignore"):
                dx = (j22 * exa - j12 * eya) / det
                dy = (j11 * eya - j12 * exa) / det
            step = np.ones_like(xa)
            nx, ny = xa - dx, ya - dy
            for _h in range(12):  # backtrack until the residual decreases
                dxn, dyn = self._distort(nx, ny)
                nres = np.hypot(dxn - xd[idx], dyn - yd[idx])
                worse = ~(nres < ra) & (nres > tol[idx])
                if not np.any(worse):
                    break
                step = np.where(worse, 0.5 * step, step)
                nx = np.where(worse, xa - step * dx, nx)
                ny = np.where(worse, ya - step * dy, ny)
            dxn, dyn = self._distort(nx, ny)
            x[idx], y[idx] = nx, ny
            ex[idx], ey[idx] = dxn - xd[idx], dyn - yd[idx]
            res[idx] = np.hypot(ex[idx], ey[idx])
            moved = (np.hypot(nx - xa, ny - ya) > 1e-17 * scale[idx]) & (step > 2.0 ** -11)
            inside = (nx * nx + ny * ny) < 4.0 * min(self._r2_fold, 4.0 * self._r2_xi, 1e12)
            active[idx] = np.isfinite(res[idx]) & (res[idx] > tol[idx]) & moved & inside
        conv = np.isfinite(res) & (res <= 1e-11 * scale)
        return x, y, conv

    # --- rays --------------------------------------------------------------------------------------------------
    def project(self, points) -> np.ndarray:
        p = as_points(points)
        n = np.linalg.norm(p, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            xs = p / n[:, None]
            den = xs[:, 2] + self.xi
            ok = (n > 0) & (den > 0)
            if self.xi > 1.0:
                ok &= xs[:, 2] >= -1.0 / self.xi
            x = xs[:, 0] / den
            y = xs[:, 1] / den
        ok &= self._valid_undistorted(x, y)
        xd, yd = self._distort(x, y)
        u = self.fx * xd + self.s * yd + self.centre[0]
        v = self.fy * yd + self.centre[1]
        out = np.stack([u, v], axis=1)
        out[~ok] = np.nan
        return out

    def unproject(self, pixels) -> np.ndarray:
        q = as_pixels(pixels)
        yd = (q[:, 1] - self.centre[1]) / self.fy
        xd = (q[:, 0] - self.centre[0] - self.s * yd) / self.fx
        finite = np.isfinite(xd) & np.isfinite(yd)
        xd = np.where(finite, xd, 0.0)
        yd = np.where(finite, yd, 0.0)
        # pixels beyond the largest distorted radius of the valid domain cannot converge to a valid point: skip them
        r2f = self._r2_fold
        if math.isfinite(r2f):
            rf = math.sqrt(r2f)
            rd_max = rf * (1.0 + r2f * (self.k1 + self.k2 * r2f)) + 3.0 * (abs(self.p1) + abs(self.p2)) * r2f
            finite &= np.hypot(xd, yd) <= abs(rd_max) + 1e-9
        x, y, conv = self._undistort(np.where(finite, xd, 0.0), np.where(finite, yd, 0.0))
        r2 = x * x + y * y
        arg = 1.0 + (1.0 - self.xi ** 2) * r2
        ok = finite & conv & self._valid_undistorted(x, y) & (arg >= 0)
        with np.errstate(invalid="ignore"):
            eta = (self.xi + np.sqrt(np.maximum(arg, 0.0))) / (1.0 + r2)
        rays = np.stack([eta * x, eta * y, eta - self.xi], axis=1)
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        rays[~ok] = np.nan
        return rays

    # --- symmetric profile -------------------------------------------------------------------------------------
    @property
    def gamma(self) -> float:
        """Mean focal (fx + fy)/2 used by the axially symmetric approximation."""
        return 0.5 * (self.fx + self.fy)

    def radius_of_angle(self, angle) -> np.ndarray:
        """Symmetric approximation (mean focal, radial distortion only, no skew/tangential):
        ``r = γ·r_n·(1 + k1 r_n² + k2 r_n⁴)``, ``r_n = sin θ / (cos θ + ξ)``; NaN beyond :meth:`_max_angle`."""
        a = np.asarray(angle, dtype=np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            rn = np.sin(a) / (np.cos(a) + self.xi)
            r2 = rn * rn
            r = self.gamma * rn * (1.0 + r2 * (self.k1 + self.k2 * r2))
        bad = ~np.isfinite(a) | (a < 0) | (a > self._max_angle() * (1 + 1e-12))
        return np.where(bad, np.nan, r)

    def _theta_of_rn(self, rn: float) -> float:
        r2 = rn * rn
        eta = (self.xi + math.sqrt(max(0.0, 1.0 + (1.0 - self.xi ** 2) * r2))) / (1.0 + r2)
        return math.atan2(eta * rn, eta - self.xi)

    def _max_angle(self) -> float:
        w, h = self.image_size
        rn_cap = 2.0 * math.hypot(w, h) / min(self.fx, self.fy)  # far beyond any pixel of the image
        r2 = min(self._r2_fold, self._r2_xi, rn_cap ** 2)
        return self._theta_of_rn(math.sqrt(r2))


def _smallest_positive_root(a: float, b: float, c: float) -> float:
    """Smallest positive root of a t² + b t + c (c > 0), or inf."""
    if a == 0.0:
        return -c / b if b < 0 else math.inf
    disc = b * b - 4.0 * a * c
    if disc < 0:
        return math.inf
    sq = math.sqrt(disc)
    # cancellation-free form (a may be tiny, e.g. k2 = 1e-75): q = -(b + sign(b)·sq)/2, roots q/a and c/q
    q = -0.5 * (b + math.copysign(sq, b))
    roots = [q / a if q != 0 else math.inf, c / q if q != 0 else math.inf]
    pos = [t for t in roots if t > 0]
    return min(pos) if pos else math.inf


def _default_annulus(image_size, centre) -> tuple[float, float]:
    """[0, distance from the centre to the nearest image border]: the largest full circle in the image."""
    try:
        w, h = float(image_size[0]), float(image_size[1])
        cx, cy = float(centre[0]), float(centre[1])
    except (TypeError, ValueError, IndexError):
        return (0.0, 1.0)  # the base class reports the real problem
    r = min(cx + 0.5, cy + 0.5, w - 0.5 - cx, h - 0.5 - cy)
    return (0.0, r if r > 0 else 1.0)


# --------------------------------------------------------------------------------------------------------------
# OpenCV FileStorage YAML (K, D, xi)
# --------------------------------------------------------------------------------------------------------------
def save_opencv_yaml(cam: MeiCamera, path) -> None:
    """Write an OpenCV FileStorage YAML readable by ``cv2.FileStorage``: ``K`` (3x3), ``D`` (1x4: k1, k2, p1, p2),
    ``xi`` (1x1), ``image_width``/``image_height``, plus omnitrack's ``centre``-free extras ``annulus`` (1x2),
    ``mount`` and optionally ``height_m`` so the round trip is complete."""
    import cv2

    from ..workspace import atomic_path

    if not isinstance(cam, MeiCamera):
        raise ArtefactError(f"OpenCV omnidir YAML holds a mei camera, not {cam.model!r}; use save_ocamcalib_txt "
                            f"for scaramuzza cameras")
    with atomic_path(path, suffix=".yaml") as tmp:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        try:
            fs.write("image_width", int(cam.image_size[0]))
            fs.write("image_height", int(cam.image_size[1]))
            fs.write("K", cam.K)
            fs.write("D", cam.D.reshape(1, 4))
            fs.write("xi", np.array([[cam.xi]]))
            fs.write("annulus", np.array([cam.annulus], dtype=np.float64))
            fs.write("mount", cam.mount)
            if cam.height_m is not None:
                fs.write("height_m", float(cam.height_m))
        finally:
            fs.release()


def load_opencv_yaml(path, image_size=None, annulus=None, mount=None, height_m=None) -> MeiCamera:
    """Read a Mei camera from OpenCV FileStorage YAML/XML (``K``/``camera_matrix``, ``D``/
    ``distortion_coefficients``, ``xi``/``Xi``, image size from ``image_width``/``image_height`` or ``imageSize``).

    Also reads the plain-YAML flavour some tools write (pyomniunwarp's ``mei.yaml``: flat ``K`` list, ``D``,
    ``Xi``, no ``%YAML:1.0`` directive), which ``cv2.FileStorage`` rejects. ``image_size`` (w, h) is required when
    the file does not hold it. Without ``annulus`` the largest centred circle inside the image is used.
    """
    from pathlib import Path

    path = Path(path)
    if not path.exists():
        from ..errors import MissingArtefactError

        raise MissingArtefactError(f"{path}: file not found")
    vals = _read_filestorage(path)
    if vals is None:
        vals = _read_plain_yaml(path)
    where = str(path)

    def get(*names):
        for n in names:
            if n in vals and vals[n] is not None:
                return vals[n]
        return None

    K = get("K", "camera_matrix", "cameraMatrix")
    D = get("D", "distortion_coefficients", "distCoeffs")
    xi = get("xi", "Xi")
    for name, v in (("K", K), ("D", D), ("xi", xi)):
        if v is None:
            raise ArtefactError(f"{_where(where)}no {name!r} entry; an OpenCV omnidir camera file needs K, D and xi")
    K = np.asarray(K, dtype=np.float64).reshape(-1)
    if K.size != 9:
        raise ArtefactError(f"{_where(where)}K has {K.size} values, expected a 3x3 matrix; fix K")
    K = K.reshape(3, 3)
    D = np.asarray(D, dtype=np.float64).reshape(-1)
    if D.size != 4:
        raise ArtefactError(f"{_where(where)}D has {D.size} values, expected 4 (k1, k2, p1, p2); fix D")
    xi = np.asarray(xi, dtype=np.float64).reshape(-1)
    if xi.size != 1:
        raise ArtefactError(f"{_where(where)}xi has {xi.size} values, expected 1; fix xi")
    if abs(K[1, 0]) > 0 or abs(K[2, 0]) > 0 or abs(K[2, 1]) > 0 or K[2, 2] != 1.0:
        raise ArtefactError(f"{_where(where)}K = {K.tolist()} is not of the form [[fx, s, cx], [0, fy, cy], "
                            f"[0, 0, 1]]; fix K")
    if image_size is None:
        w, h = get("image_width"), get("image_height")
        if w is not None and h is not None:
            image_size = (int(w), int(h))
        elif get("imageSize") is not None:
            image_size = tuple(int(v) for v in np.asarray(get("imageSize")).reshape(-1)[:2])
        else:
            raise ArtefactError(f"{_where(where)}no image size in the file; pass image_size=(width, height)")
    if annulus is None and get("annulus") is not None:
        annulus = np.asarray(get("annulus"), dtype=np.float64).reshape(-1).tolist()
    mount = mount or get("mount") or "ceiling"
    if height_m is None and get("height_m") is not None:
        height_m = float(get("height_m"))
    return MeiCamera(xi=float(xi[0]), fx=K[0, 0], fy=K[1, 1], s=K[0, 1], k1=D[0], k2=D[1], p1=D[2], p2=D[3],
                     image_size=image_size, centre=(K[0, 2], K[1, 2]), annulus=annulus, mount=mount,
                     height_m=height_m, calibration={"source": "opencv-yaml", "file": path.name}, where=where)


_FS_KEYS = ("K", "camera_matrix", "cameraMatrix", "D", "distortion_coefficients", "distCoeffs", "xi", "Xi",
            "image_width", "image_height", "imageSize", "annulus", "mount", "height_m")


def _read_filestorage(path) -> dict[str, Any] | None:
    import cv2

    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError):
        return None
    try:
        if not fs.isOpened():
            return None
        out: dict[str, Any] = {}
        for k in _FS_KEYS:
            node = fs.getNode(k)
            if node.empty() or node.isNone():
                continue
            if node.isString():
                out[k] = node.string()
            elif node.isReal() or node.isInt():
                out[k] = node.real()
            elif node.isSeq():
                out[k] = [node.at(i).real() for i in range(node.size())]
            else:
                out[k] = node.mat()
        return out
    finally:
        fs.release()


def _read_plain_yaml(path) -> dict[str, Any]:
    import yaml

    try:
        obj = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        msg = str(exc).replace("\n", " ")
        raise ArtefactError(f"{path}: neither OpenCV FileStorage nor YAML ({msg})") from None
    if not isinstance(obj, Mapping):
        raise ArtefactError(f"{path}: expected a mapping with K, D and xi")
    return dict(obj)
