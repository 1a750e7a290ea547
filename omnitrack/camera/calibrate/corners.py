"""Checkerboard corners: detection on strongly distorted images, and the ``omnitrack-corners`` file.

File format (``calibration/corners.json``)::

    {"format": "omnitrack-corners", "version": 1, "image_size": [w, h],
     "views": [{"image": NAME, "image_points": [[u, v], ...], "object_points": [[X, Y, Z], ...]}, ...]}

Pixels are 0-based, ``u`` = column, ``v`` = row (``omnitrack.geometry``). Object points are in the board's own
frame (Z = 0 for a planar board) in the unit of the square size.

Detection (:func:`detect_corners`) tries, in order, until one succeeds:

1. ``cv2.findChessboardCornersSB`` (sector-based, sub-pixel by construction) on the grey image with
   ``NORMALIZE_IMAGE | EXHAUSTIVE | ACCURACY``;
2. the same on a contrast-normalised (CLAHE) image;
3. ``cv2.findChessboardCorners`` (adaptive threshold, quad filter; fast, ~20 ms) followed by ``cornerSubPix``
   with a window sized from the local square spacing (a fixed 11×11 window straddles several squares near the
   rim of an omni image and drags corners);
4. SB on an image upscaled ×2 (small, heavily compressed squares near a mirror rim) — only for images of at most
   ``UPSCALE_MAX_PIXELS`` (it costs 3–5 s per failed image of ~1 MP, and larger images do not need it).

Every accepted detection is refined by ``cornerSubPix`` with that adaptive window and checked for a sane grid
(no duplicate corners, no fold); a failure records the reason.

Corner check: both detectors occasionally put one corner of a strongly distorted board on a square's edge,
10–20 px from the true X-junction (seen on OCamCalib's Fisheye1_ set). An X-junction is point-symmetric — the
patch around it correlates with its own 180° rotation (≈ +1; an edge gives ≈ −1), and this survives the local
affine distortion of the board. A corner whose symmetry score is below ``MIN_SYMMETRY`` is searched for again
around its position (the best-scoring point within ``0.45`` of the local square spacing, then ``cornerSubPix``);
if it still fails, or lands on another corner, it is dropped from the view (the view keeps its other corners;
the object points stay paired). Then the grid check (:func:`grid_outliers`): every X-junction can still carry the
wrong grid index — SB sometimes shifts part of a row by one junction on a close, strongly distorted board — so a
corner more than ``GRID_TOL`` squares from the quadratic map through its grid neighbours is dropped too, one at a
time (of the worst few, the one whose removal leaves the grid most consistent). A view losing more than
``MAX_DROPPED_FRACTION`` of its corners is rejected as an inconsistent grid.

Partial boards (:func:`detect_partial`, used by :func:`detect_folder` when an image holds no whole board): the
visible part of a board that leaves the image or the mirror annulus, in a board frame of its own, through the same
checks. Labels of a part can be wrong in ways no local check sees; the calibration screens its views afterwards
(:func:`omnitrack.camera.calibrate.screen_views`).
"""


from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ...errors import ArtefactError, InputDataError
from ...workspace import header, read_json, write_json

FORMAT = "omnitrack-corners"
UPSCALE_MAX_PIXELS = 1_000_000  # the ×2 upscaled SB attempt only runs on images up to this many pixels
MIN_SYMMETRY = 0.8  # a corner patch must correlate at least this well with its 180° rotation
MAX_DROPPED_FRACTION = 0.1  # a view that loses more corners than this to the corner check is rejected
PARTIAL_MIN_FRACTION = 0.3  # a partial view must keep at least this share of the board's corners ...
PARTIAL_MIN_CORNERS = 12  # ... and at least this many
PARTIAL_MAX_DROPPED = 0.25  # a part may lose this share to the checks (its corners near the rim are often blurred)
GRID_TOL = 0.4  # squares: a corner further than this from the smooth map through its grid neighbours is mislabelled (correct corners: at most 0.32 over the real VMRImage, Fisheye1_, Fisheye2_, mei and opencv-omnidir views, 0.31 on the closest synthetic boards; a corner shifted by one junction misses by 0.5–1.9)
IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


@dataclass
class View:
    """One board view: its image name, (N, 2) image points (u = column, v = row) and (N, 3) board points."""

    image: str
    image_points: np.ndarray
    object_points: np.ndarray

    def __post_init__(self):
        self.image_points = np.asarray(self.image_points, dtype=np.float64).reshape(-1, 2)
        self.object_points = np.asarray(self.object_points, dtype=np.float64).reshape(-1, 3)


@dataclass
class CornerSet:
    """All views of one calibration, plus the views whose board was not found (name → reason)."""

    image_size: tuple[int, int]
    views: list[View]
    failed: dict[str, str] = field(default_factory=dict)
    method: dict[str, str] = field(default_factory=dict)  # image → detector that found it

    def to_dict(self) -> dict:
        return {**header(FORMAT), "image_size": [int(self.image_size[0]), int(self.image_size[1])],
                "views": [{"image": v.image, "image_points": v.image_points.tolist(),
                           "object_points": v.object_points.tolist()} for v in self.views]}

    def save(self, path) -> Path:
        return write_json(path, self.to_dict())


def board_points(pattern: tuple[int, int], square: float) -> np.ndarray:
    """Board corners (cols·rows, 3) in OpenCV's detection order: row-major, ``cols`` corners per row."""
    cols, rows = int(pattern[0]), int(pattern[1])
    j, i = np.mgrid[0:rows, 0:cols]
    return np.stack([i.ravel() * square, j.ravel() * square, np.zeros(cols * rows)], axis=1).astype(np.float64)


# ------------------------------------------------------------------------------------------------ corners file
def load_corners(path) -> CornerSet:
    """Read and validate an ``omnitrack-corners`` JSON file."""
    path = Path(path)
    obj = read_json(path, FORMAT)
    where = f"{path}: "
    size = obj.get("image_size")
    try:
        w, h = (int(size[0]), int(size[1]))
        if len(size) != 2 or w < 1 or h < 1:
            raise ValueError
    except (TypeError, ValueError, IndexError):
        raise ArtefactError(f"{where}image_size = {size!r} must be [width, height] in pixels; fix image_size") \
            from None
    views_in = obj.get("views")
    if not isinstance(views_in, list):
        raise ArtefactError(f"{where}'views' must be a list of {{image, image_points, object_points}}; fix views")
    views = []
    for k, v in enumerate(views_in):
        if not isinstance(v, dict) or not {"image_points", "object_points"} <= set(v):
            raise ArtefactError(f"{where}views[{k}] needs image_points and object_points; fix that view")
        name = str(v.get("image", f"view{k}"))
        try:
            ip = np.asarray(v["image_points"], dtype=np.float64)
            op = np.asarray(v["object_points"], dtype=np.float64)
        except (TypeError, ValueError):
            raise ArtefactError(f"{where}views[{k}] ({name}) has non-numeric points; fix that view") from None
        if ip.ndim != 2 or ip.shape[1] != 2:
            raise ArtefactError(f"{where}views[{k}] ({name}) image_points has shape {ip.shape}, expected (N, 2)")
        if op.ndim != 2 or op.shape[1] != 3:
            raise ArtefactError(f"{where}views[{k}] ({name}) object_points has shape {op.shape}, expected (N, 3)")
        if len(ip) != len(op):
            raise ArtefactError(f"{where}views[{k}] ({name}) has {len(ip)} image points but {len(op)} object "
                                f"points; they must pair up")
        if not (np.all(np.isfinite(ip)) and np.all(np.isfinite(op))):
            raise ArtefactError(f"{where}views[{k}] ({name}) holds NaN or inf; fix that view")
        if np.ptp(op[:, 2]) > 1e-9 * max(1.0, np.ptp(op[:, :2])):
            raise ArtefactError(f"{where}views[{k}] ({name}) object points are not planar (Z varies); "
                                f"only planar boards are supported")
        views.append(View(name, ip, op))
    return CornerSet((w, h), views)


# ------------------------------------------------------------------------------------------------ detection
def list_images(folder) -> list[Path]:
    folder = Path(folder)
    if folder.is_file():
        return [folder]
    return sorted((p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTS),
                  key=lambda p: _natural_key(p.name))


def _natural_key(s: str):
    import re

    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", s)]


def read_grey(path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InputDataError(f"{path}: cannot read the image (unsupported or corrupt file); remove or convert it")
    return img


def _subpix_window(pts: np.ndarray, pattern: tuple[int, int]) -> int:
    """Half-window for cornerSubPix: ~0.4 of the smallest distance between grid neighbours, in [2, 10] px."""
    cols, rows = pattern
    g = pts.reshape(rows, cols, 2)
    d = []
    if cols > 1:
        d.append(np.linalg.norm(np.diff(g, axis=1), axis=2).ravel())
    if rows > 1:
        d.append(np.linalg.norm(np.diff(g, axis=0), axis=2).ravel())
    dmin = float(np.min(np.concatenate(d)))
    return int(np.clip(np.floor(0.4 * dmin), 2, 10))


def _refine(grey: np.ndarray, pts: np.ndarray, pattern) -> np.ndarray:
    import cv2

    win = _subpix_window(pts, pattern)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 60, 1e-4)
    out = cv2.cornerSubPix(grey, pts.reshape(-1, 1, 2).astype(np.float32).copy(), (win, win), (-1, -1), crit)
    return out.reshape(-1, 2).astype(np.float64)


def _grid_ok(pts: np.ndarray, pattern) -> str | None:
    """None if the grid is plausible, else why not (duplicates, folded rows)."""
    cols, rows = pattern
    g = pts.reshape(rows, cols, 2)
    dh = np.linalg.norm(np.diff(g, axis=1), axis=2) if cols > 1 else np.ones((1, 1))
    dv = np.linalg.norm(np.diff(g, axis=0), axis=2) if rows > 1 else np.ones((1, 1))
    if min(dh.min(), dv.min()) < 1.0:
        return "corners collapse onto each other (< 1 px apart)"
    # consecutive steps along a row/column must not reverse direction (a fold)
    for steps in (np.diff(g, axis=1), np.diff(g, axis=0).transpose(1, 0, 2)):
        if steps.shape[1] < 2:
            continue
        dots = np.sum(steps[:, 1:] * steps[:, :-1], axis=2)
        if np.any(dots <= 0):
            return "the detected grid folds back on itself"
    return None


def corner_symmetry(grey: np.ndarray, pts: np.ndarray, half: int) -> np.ndarray:
    """Correlation of each corner's (2·half+1)² patch with its own 180° rotation (X-junctions ≈ +1, edges ≈ −1,
    flat patches 0)."""
    import cv2

    k = np.arange(-half, half + 1, dtype=np.float32)
    dx, dy = np.meshgrid(k, k)
    img = grey.astype(np.float32)
    out = np.full(len(pts), -1.0)
    for i, (x, y) in enumerate(np.asarray(pts, dtype=np.float64)):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        P = cv2.remap(img, dx + np.float32(x), dy + np.float32(y), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        a = P - P.mean()
        b = a[::-1, ::-1]
        den = float(np.sqrt(np.sum(a * a) * np.sum(b * b)))
        out[i] = float(np.sum(a * b) / den) if den > 1e-9 else 0.0
    return out


def _local_spacing(pts: np.ndarray, pattern) -> np.ndarray:
    """Per corner: the smallest distance to a 4-connected grid neighbour."""
    cols, rows = pattern
    g = pts.reshape(rows, cols, 2)
    sp = np.full((rows, cols), np.inf)
    if cols > 1:
        dh = np.linalg.norm(np.diff(g, axis=1), axis=2)
        sp[:, 1:] = np.minimum(sp[:, 1:], dh)
        sp[:, :-1] = np.minimum(sp[:, :-1], dh)
    if rows > 1:
        dv = np.linalg.norm(np.diff(g, axis=0), axis=2)
        sp[1:] = np.minimum(sp[1:], dv)
        sp[:-1] = np.minimum(sp[:-1], dv)
    return sp.ravel()


def _neighbourhood_residuals(pts: np.ndarray, pattern, reach: int = 2) -> np.ndarray:
    """Leave-one-out miss of each finite corner, in squares: its distance from the prediction of a quadratic map
    grid index → pixel, ``u, v = poly2(i, j)`` (6 coefficients each), fitted to the finite corners within ``reach``
    grid steps of it (itself left out; NaN with fewer than 7), over the shorter of the map's two grid steps at the
    corner. Over a few squares a quadratic follows the bend and the changing spacing of a strongly distorted board;
    a corner the detector put on the neighbouring junction misses by about one square."""
    cols, rows = pattern
    g = np.asarray(pts, dtype=np.float64).reshape(rows, cols, 2)
    out = np.full((rows, cols), np.nan)
    fin = np.all(np.isfinite(g), axis=2)
    for r in range(rows):
        for c in range(cols):
            if not fin[r, c]:
                continue
            r0, r1, c0, c1 = max(0, r - reach), min(rows, r + reach + 1), max(0, c - reach), min(cols, c + reach + 1)
            jj, ii = np.mgrid[r0:r1, c0:c1]
            m = fin[r0:r1, c0:c1].copy()
            m[r - r0, c - c0] = False
            if m.sum() < 7:
                continue
            x, y = ii[m] - c, jj[m] - r  # grid offsets from the corner under test
            V = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=1).astype(float)
            coef, *_ = np.linalg.lstsq(V, g[r0:r1, c0:c1][m], rcond=None)
            # the miss in units of the fitted square spacing at the corner (the shorter of the map's two steps)
            step = min(float(np.linalg.norm(coef[1])), float(np.linalg.norm(coef[2])))
            out[r, c] = float(np.linalg.norm(coef[0] - g[r, c])) / max(step, 1e-9)
    return out.ravel()


def grid_outliers(pts: np.ndarray, pattern, tol: float = GRID_TOL) -> np.ndarray:
    """Mislabelled corners → NaN. The detectors occasionally shift part of a row by one junction on a strongly
    distorted board (seen on close synthetic boards: accurate X-junctions with the wrong grid index, 25–37 px view
    errors after calibration). The symmetry check cannot see it — every point is a junction — but the grid can:
    each corner must lie within ``tol`` squares of the smooth map through its grid neighbours
    (:func:`_neighbourhood_residuals`). One corner at a time is set to NaN — of the worst few, the one whose removal
    leaves the grid most consistent — and the test repeated, so one bad corner does not condemn its neighbours."""
    pts = np.asarray(pts, dtype=np.float64).copy()
    for _ in range(len(pts)):
        score = np.nan_to_num(_neighbourhood_residuals(pts, pattern), nan=0.0)
        over = np.flatnonzero(score > tol)
        if not len(over):
            break
        # a bad corner also pulls its neighbours' fits off: of the (up to 5) worst, drop the one whose removal
        # leaves the smallest worst score (near the grid's edge the culprit is not always the worst itself)
        best, best_rest = -1, np.inf
        for i in over[np.argsort(-score[over], kind="stable")][:5]:
            trial = pts.copy()
            trial[i] = np.nan
            rest = float(np.nanmax(np.nan_to_num(_neighbourhood_residuals(trial, pattern), nan=0.0)))
            if rest < best_rest - 1e-12:
                best, best_rest = int(i), rest
        pts[best] = np.nan
    return pts


def check_corners(grey: np.ndarray, pts: np.ndarray, pattern) -> np.ndarray:
    """The corner check of the module docstring: returns the points with repaired corners moved and unrepairable
    ones set to NaN."""
    import cv2

    pts = np.asarray(pts, dtype=np.float64).copy()
    win = _subpix_window(pts, pattern)
    score = corner_symmetry(grey, pts, win)
    bad = np.flatnonzero(score < MIN_SYMMETRY)
    if not len(bad):
        return pts
    spacing = _local_spacing(pts, pattern)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 60, 1e-4)
    h, w = grey.shape[:2]
    for i in bad:
        x0, y0 = pts[i]
        rad = max(2.0, 0.45 * float(spacing[i]))
        step = max(1.0, rad / 12.0)
        o = np.arange(-rad, rad + 1e-9, step)
        gx, gy = np.meshgrid(o, o)
        inside = gx ** 2 + gy ** 2 <= rad ** 2
        cand = np.stack([x0 + gx[inside], y0 + gy[inside]], axis=1)
        cand = cand[(cand[:, 0] >= win) & (cand[:, 0] < w - win) & (cand[:, 1] >= win) & (cand[:, 1] < h - win)]
        if not len(cand):
            pts[i] = np.nan
            continue
        c = cand[int(np.argmax(corner_symmetry(grey, cand, win)))]
        c = cv2.cornerSubPix(grey, c.reshape(1, 1, 2).astype(np.float32), (win, win), (-1, -1), crit)
        c = c.reshape(2).astype(np.float64)
        others = np.delete(pts, i, axis=0)
        near = np.nanmin(np.linalg.norm(others - c, axis=1)) if len(others) else np.inf
        if corner_symmetry(grey, c[None], win)[0] >= MIN_SYMMETRY and near > 0.5 * float(spacing[i]):
            pts[i] = c
        else:
            pts[i] = np.nan
    return pts


def detect_corners(grey: np.ndarray, pattern: tuple[int, int]) -> tuple[np.ndarray | None, str]:
    """Find the inner corners of a ``pattern = (cols, rows)`` board in a grey image.

    Returns ``(points (cols·rows, 2) or None, method or the reason for failure)``; corners dropped by the corner
    check (module docstring) are NaN rows.
    """
    import cv2

    pattern = (int(pattern[0]), int(pattern[1]))
    sb_flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    attempts = []

    def sb(img, scale=1.0):
        ok, c = cv2.findChessboardCornersSB(img, pattern, flags=sb_flags)
        return (c.reshape(-1, 2).astype(np.float64) / scale) if ok else None

    def classic():
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FILTER_QUADS
        ok, c = cv2.findChessboardCorners(grey, pattern, flags=flags)
        return c.reshape(-1, 2).astype(np.float64) if ok else None

    attempts.append(("sb", lambda: sb(grey)))
    attempts.append(("sb-clahe", lambda: sb(cv2.createCLAHE(clipLimit=3.0, tileGridSize=(8, 8)).apply(grey))))
    attempts.append(("classic", classic))
    if grey.shape[0] * grey.shape[1] <= UPSCALE_MAX_PIXELS:
        attempts.append(("sb-x2", lambda: sb(cv2.resize(grey, None, fx=2.0, fy=2.0,
                                                        interpolation=cv2.INTER_CUBIC), 2.0)))
    last = "no board of this pattern found"
    for name, fn in attempts:
        pts = fn()
        if pts is None:
            continue
        if name == "sb-x2":
            # the ×2 image was sampled at pixel centres: x_orig = (x_2 + 0.5) / 2 - 0.5
            pts = pts + (0.5 / 2.0 - 0.5)
        pts, why = _validated(grey, pts, pattern)
        if pts is None:
            last = why
            continue
        return pts, name + why
    return None, last


def _validated(grey: np.ndarray, pts: np.ndarray, pattern,
               max_dropped: float = MAX_DROPPED_FRACTION) -> tuple[np.ndarray | None, str]:
    """The checks every detection goes through: a sane grid, sub-pixel refinement, the corner check and the grid
    check. Returns ``(points with dropped corners NaN, " (k corner(s) dropped)" or "")`` or ``(None, reason)``."""
    n = int(pattern[0]) * int(pattern[1])
    bad = _grid_ok(pts, pattern)
    if bad:
        return None, bad
    pts = _refine(grey, pts, pattern)
    bad = _grid_ok(pts, pattern)
    if bad:
        return None, bad
    pts = grid_outliers(check_corners(grey, pts, pattern), pattern)
    dropped = int(np.sum(~np.all(np.isfinite(pts), axis=1)))
    if dropped > max_dropped * n:
        return None, (f"inconsistent grid: {dropped} of {n} corners are not checkerboard X-junctions or do not "
                      f"fit the grid of their neighbours")
    return pts, (f" ({dropped} corner(s) dropped)" if dropped else "")


def detect_partial(grey: np.ndarray, pattern: tuple[int, int]) -> tuple[np.ndarray | None, tuple[int, int], str]:
    """The visible part of a board that leaves the image or the mirror annulus — most close views of an omni
    camera: ``cv2.findChessboardCornersSBWithMeta`` with ``CALIB_CB_LARGER`` from a small seed pattern returns the
    largest grid it can grow. Returns ``(points (c·r, 2) row-major, (c, r), method)`` or ``(None, (0, 0), reason)``.

    Which part of the board it is, and so the board coordinates of its corners, is unknown — but each view has
    its own pose, so the part's corners in a frame of its own (:func:`board_points` of ``(c, r)``) constrain the
    camera exactly as well. The part must fit inside the board (either way round) and keep at least
    ``PARTIAL_MIN_FRACTION`` of its corners after the same checks as a whole board (losing up to
    ``PARTIAL_MAX_DROPPED`` to them). Local checks cannot see every mislabelled part (SB once skipped a column of
    junctions on a close synthetic board, the grid otherwise regular), so the calibration screens its views
    afterwards (:func:`omnitrack.camera.calibrate.screen_views`)."""
    import cv2

    cols, rows = int(pattern[0]), int(pattern[1])
    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_LARGER
    need = max(PARTIAL_MIN_CORNERS, int(math.ceil(PARTIAL_MIN_FRACTION * cols * rows)))
    last = "no part of a board of this pattern found"
    for seed in ((4, 3), (3, 4)):
        if seed[0] > max(cols, rows) or seed[1] > max(cols, rows):
            continue
        ok, c, meta = cv2.findChessboardCornersSBWithMeta(grey, seed, flags=flags)
        if not ok or meta is None or meta.size == 0:
            continue
        sub = (int(meta.shape[1]), int(meta.shape[0]))  # meta is rows × cols
        c = c.reshape(-1, 2).astype(np.float64)
        if len(c) != sub[0] * sub[1]:
            continue
        if not ((sub[0] <= cols and sub[1] <= rows) or (sub[0] <= rows and sub[1] <= cols)):
            last = f"the grid found ({sub[0]}x{sub[1]}) is larger than the board ({cols}x{rows}); check --pattern"
            continue
        pts, why = _validated(grey, c, sub, PARTIAL_MAX_DROPPED)
        if pts is None:
            last = why
            continue
        kept = int(np.all(np.isfinite(pts), axis=1).sum())
        if kept < need:
            last = f"only {kept} checked corners of a {sub[0]}x{sub[1]} part of the board ({need} needed)"
            continue
        return pts, sub, f"sb-partial {sub[0]}x{sub[1]}" + why
    return None, (0, 0), last


def detect_folder(images: Sequence[Path], pattern: tuple[int, int], square: float,
                  progress: bool = False) -> CornerSet:
    """Detect the board in every image; views that fail are kept in ``failed`` with the reason. An image without
    a whole board is searched for the visible part of one (:func:`detect_partial`)."""
    size = None
    views, failed, method = [], {}, {}
    it: Iterable[Path] = images
    if progress:
        try:
            from tqdm import tqdm  # optional

            it = tqdm(images, desc="corners", unit="img")
        except ImportError:
            pass
    obj = board_points(pattern, square)
    for p in it:
        try:
            grey = read_grey(p)
        except InputDataError as exc:
            failed[p.name] = str(exc).split(": ", 1)[-1]
            continue
        hw = (grey.shape[1], grey.shape[0])
        if size is None:
            size = hw
        elif hw != size:
            failed[p.name] = f"image size {hw[0]}x{hw[1]} differs from the first image's {size[0]}x{size[1]}"
            continue
        pts, how = detect_corners(grey, pattern)
        view_obj = obj
        if pts is None:
            part, sub, how_p = detect_partial(grey, pattern)
            if part is not None:
                pts, how, view_obj = part, how_p, board_points(sub, square)
            elif how_p != how:
                how = f"{how}; {how_p}"
        if pts is None:
            failed[p.name] = how
            continue
        keep = np.all(np.isfinite(pts), axis=1)
        views.append(View(p.name, pts[keep], view_obj[keep]))
        method[p.name] = how
    return CornerSet(size or (0, 0), views, failed, method)


def pattern_hint(images: Sequence[Path], pattern: tuple[int, int], max_images: int = 3) -> str | None:
    """When no board was found anywhere: try the usual mistakes (squares instead of inner corners, one off) on a
    few images and return a hint such as ``"a 6x7 board was found in VMRImage0.jpg"``."""
    import cv2

    cols, rows = pattern
    cands = [(cols - 1, rows - 1), (cols + 1, rows + 1), (cols - 1, rows), (cols, rows - 1), (cols + 1, rows),
             (cols, rows + 1)]
    cands = [c for c in cands if min(c) >= 2]
    for p in list(images)[:max_images]:
        try:
            grey = read_grey(p)
        except InputDataError:
            continue
        small = grey
        s = 1.0
        if max(grey.shape) > 1100:
            s = 1024.0 / max(grey.shape)
            small = cv2.resize(grey, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
        for c in cands:
            ok, _ = cv2.findChessboardCornersSB(small, c, flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
            if ok:
                return f"a {c[0]}x{c[1]} board was found in {p.name}"
    return None


# ------------------------------------------------------------------------------------------------ converters
def from_ocamcalib_record(rec: dict) -> CornerSet:
    """Corners of one record of an OCamCalib/ImprovedOcamCalib ``CalibData_ALL*.json`` export.

    OCamCalib stores ``Xp_abs`` = row and ``Yp_abs`` = column, MATLAB 1-based; omnitrack wants u = column,
    v = row, 0-based: ``u = Yp_abs − 1``, ``v = Xp_abs − 1``. Board points are ``(Xt, Yt, 0)`` in mm.
    """
    board = rec["board"]
    obj = np.stack([np.ravel(board["Xt"]), np.ravel(board["Yt"]), np.zeros(len(np.ravel(board["Xt"])))], axis=1)
    om = rec["ocam_model"]
    size = (int(om["width"]), int(om["height"]))
    views = []
    names = rec.get("image_files") or []
    corners = rec["corners_Xp_abs_Yp_abs_1based"]
    for k in rec["ima_proc_1based"]:
        xy = np.asarray(corners[str(int(k))], dtype=np.float64)  # (N, 2): [Xp_abs (row), Yp_abs (col)]
        ip = np.stack([xy[:, 1] - 1.0, xy[:, 0] - 1.0], axis=1)
        name = names[int(k) - 1] if int(k) - 1 < len(names) else f"view{k}"
        views.append(View(name, ip, obj))
    return CornerSet(size, views)


def from_opencv_points(path, image_size=None) -> CornerSet:
    """Corners from an OpenCV FileStorage file with ``objectPoints`` / ``imagePoints`` (cv::omnidir samples)."""
    import cv2

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    if not fs.isOpened():
        raise InputDataError(f"{path}: not an OpenCV FileStorage file")
    try:
        on, pn = fs.getNode("objectPoints"), fs.getNode("imagePoints")
        if image_size is None:
            sz = fs.getNode("imageSize")
            if sz.empty():
                image_size = None
            elif sz.isSeq():
                image_size = tuple(int(sz.at(i).real()) for i in range(min(2, sz.size())))
            else:
                image_size = tuple(int(v) for v in np.asarray(sz.mat()).ravel()[:2])
        views = []
        for i in range(on.size()):
            op = np.asarray(on.at(i).mat(), dtype=np.float64).reshape(-1, 3)
            ip = np.asarray(pn.at(i).mat(), dtype=np.float64).reshape(-1, 2)
            views.append(View(f"view{i}", ip, op))
    finally:
        fs.release()
    if image_size is None:
        raise InputDataError(f"{path}: no imageSize; pass image_size")
    return CornerSet((int(image_size[0]), int(image_size[1])), views)


def name_of(path: os.PathLike | str) -> str:
    return Path(path).name
