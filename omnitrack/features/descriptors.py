"""RAM descriptors read off the polar integral histogram (DESIGN §6, thesis §4.2–4.3, §5.4–5.5).

- ``ram-hog``: gradient orientation relative to each pixel's own radial direction, unsigned (β mod π), 9 bins;
  polar cells ``cells_radial × cells_angular`` in equal steps of the lattice (equal on the viewing sphere for
  parametric cameras); 2 × 2-cell blocks every cell, L2-Hys (clip 0.2).
- ``ram-gradcode``: distortion-invariant gradient coding (thesis §5.5): the gradient's radial / tangential
  components rescaled to per-radian on the viewing sphere (``J_rad``, ``J_tan / sin α``) before coding its
  unsigned orientation into 8 codes; 2 × 2-cell blocks every 2 cells, L2.
- ``ram-haar``: Haar-like responses (2-cell and 4-cell radial / tangential / diagonal differences of mean-subtracted
  cell means, and cell contrast) on the same polar cells, absolute values (polarity-invariant), L2-Hys over the
  window.

Every descriptor is normalised per window or block, so it does not depend on contrast, and none depends on the
sign of contrast (the thermal polarity switch): the tests check both. A window is read feet→head (reversed
radially on a floor mount) and may be mirrored angularly (training augmentation).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ArtefactError
from ..kernels import ram as K
from .lattice import PolarLattice
from .sizes import SizeModel

RAM_DESCRIPTORS = ("ram-hog", "ram-haar", "ram-gradcode")

# What defines each descriptor (its method, like the Dalal-Triggs 9 bins / L2-Hys 0.2): not tuning knobs.
_DEFINITION = {
    "ram-hog": dict(bins=9, block=2, block_stride=1, clip=0.2, sphere=False),
    "ram-gradcode": dict(bins=8, block=2, block_stride=2, clip=1.0, sphere=True),
    "ram-haar": dict(bins=0, block=0, block_stride=0, clip=0.2, sphere=False),
}
_EPS = 1e-3


@dataclass(frozen=True)
class DescriptorSpec:
    """Everything that fixes a RAM descriptor's vector: a model trained on one spec only scores the same spec."""

    descriptor: str
    cells_radial: int
    cells_angular: int
    ring_px: float  # mean ring spacing of the lattice (pixels)
    angle_px: float  # angle-bin length at the rim (pixels)
    context_radial: float  # window = person box extended by this fraction of its height at each radial end
    context_angular: float  # ... and by this fraction of its angular width at each side
    bins: int = 0
    block: int = 0
    block_stride: int = 0
    clip: float = 0.2
    sphere: bool = False
    colour: bool = False  # HOG-type: each pixel's gradient from its colour channel with the largest one
    smooth: float = 0.0  # σ (pixels) of the Gaussian the frame is smoothed with before any gradient; 0 = none
    min_gradient: float = 0.0  # HOG-type: pixels whose gradient magnitude (central differences in gray levels, times the sphere weights when sphere) is below this do not vote

    @classmethod
    def make(cls, descriptor: str, **kw) -> "DescriptorSpec":
        if descriptor not in _DEFINITION:
            raise ArtefactError(f"descriptor {descriptor!r} is not a RAM descriptor ({', '.join(RAM_DESCRIPTORS)})")
        spec = cls(descriptor=descriptor, **kw, **_DEFINITION[descriptor])
        if spec.cells_radial < 4 or spec.cells_angular < 2:
            raise ArtefactError(f"cells {spec.cells_radial}x{spec.cells_angular}: need at least 4 radial x 2 angular")
        return spec

    @property
    def dim(self) -> int:
        if self.descriptor == "ram-haar":
            return int(K.haar_dim(self.cells_radial, self.cells_angular))
        return int(K.hog_dim(self.cells_radial, self.cells_angular, self.bins, self.block, self.block_stride))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d) -> "DescriptorSpec":
        optional = {"colour": False, "smooth": 0.0, "min_gradient": 0.0}  # fields newer than some stored specs, with the value those were made with
        try:
            return cls(**{k: d[k] if k in d or k not in optional else optional[k] for k in cls.__dataclass_fields__})
        except KeyError as exc:
            raise ArtefactError(f"feature spec lacks {exc}; regenerate it with extract-features") from None

    # --- window <-> person box -----------------------------------------------------------------------------
    def window_of(self, boxes) -> np.ndarray:
        """Person polar boxes (N, 4) → the descriptor windows around them (context added)."""
        b = np.asarray(boxes, float).reshape(-1, 4).copy()
        h = b[:, 3] - b[:, 2]
        b[:, 1] = np.minimum(b[:, 1] * (1 + 2 * self.context_angular), 2 * math.pi)
        b[:, 2] = b[:, 2] - self.context_radial * h
        b[:, 3] = b[:, 3] + self.context_radial * h
        return b

    def person_of(self, windows) -> np.ndarray:
        """Inverse of :meth:`window_of`."""
        b = np.asarray(windows, float).reshape(-1, 4).copy()
        f = self.context_radial
        h = (b[:, 3] - b[:, 2]) / (1 + 2 * f)
        b[:, 1] = b[:, 1] / (1 + 2 * self.context_angular)
        b[:, 2] = b[:, 2] + f * h
        b[:, 3] = b[:, 3] - f * h
        return b


def presmooth(img, sigma: float) -> np.ndarray:
    """``img`` smoothed by a Gaussian of standard deviation ``sigma`` pixels (borders replicated), dtype kept
    (uint8, uint16, int16, float32, float64; others as float32); ``sigma`` ≤ 0 returns ``img`` unchanged. The
    descriptors' gradients are then derivative-of-Gaussian ones: at the lattice's 1.5-pixel rings, the sensor noise
    and texture grain below that scale no longer vote (held-out demo-rig AP50 0.682 → 0.810 at σ 1.2)."""
    if not sigma > 0:
        return img
    import cv2

    img = np.asarray(img)
    if img.dtype not in (np.uint8, np.uint16, np.int16, np.float32, np.float64):
        img = img.astype(np.float32)
    return np.ascontiguousarray(cv2.GaussianBlur(img, (0, 0), float(sigma), borderType=cv2.BORDER_REPLICATE))


def colour_gradients(img) -> tuple[np.ndarray, np.ndarray]:
    """``(gx, gy)`` float32 of an (h, w, 3) image: at each pixel the central-difference gradient of the channel
    where it is largest (Dalal & Triggs's colour HOG), so a person whose clothing differs from the floor in hue
    but not in brightness still has edges. Identical channels give the gray image's gradient exactly."""
    img = np.asarray(img)
    best_x = best_y = best_m = None
    for c in range(img.shape[2]):
        gx, gy = K.gradients(np.ascontiguousarray(img[:, :, c]))
        m = gx * gx + gy * gy
        if best_m is None:
            best_x, best_y, best_m = gx, gy, m
        else:
            sel = m > best_m
            best_x = np.where(sel, gx, best_x)
            best_y = np.where(sel, gy, best_y)
            best_m = np.where(sel, m, best_m)
    return best_x, best_y


class RamExtractor:
    """A descriptor on one camera: its lattice, its size model and the scan windows. Build once per camera."""

    def __init__(self, spec: DescriptorSpec, cam, sizes: SizeModel | None = None, lattice: PolarLattice | None = None):
        self.spec = spec
        self.cam = cam
        self.lattice = lattice or PolarLattice.from_camera(cam, spec.ring_px, spec.angle_px)
        self.sizes = sizes
        self.flip_r = getattr(cam, "mount", "ceiling") == "floor"
        lat = self.lattice
        self._H = None  # per-frame buffers, reused (an extractor serves one process)
        self._S = None
        self._cg = None  # colour frames: the strongest channel's gradient images (2, h, w)
        if spec.sphere and lat.spherical:
            self._jr, self._jt = lat.jr, lat.jt
        else:
            self._jr = self._jt = np.ones(len(lat.pix), np.float32)
        # the one-pass gradient kernel's pixels: the lattice's minus the image-border ones (zero gradient, no
        # vote), with each fine bin's range, so the kernel needs neither bounds checks nor a fine histogram
        w, h = lat.image_size
        y, x = np.divmod(lat.pix, w)
        inner = (x > 0) & (x < w - 1) & (y > 0) & (y < h - 1)
        self._gpix = np.ascontiguousarray(lat.pix[inner])
        self._gcos = np.ascontiguousarray(lat.cosp[inner])
        self._gsin = np.ascontiguousarray(lat.sinp[inner])
        self._gjr = np.ascontiguousarray(self._jr[inner])
        self._gjt = np.ascontiguousarray(self._jt[inner])
        self._gstart = np.searchsorted(lat.pbin[inner], np.arange(lat.nbins + 1)).astype(np.int64)

    # --- per frame ---------------------------------------------------------------------------------------------
    def integral(self, gray, timings: dict | None = None) -> np.ndarray:
        """One frame (2-D, any numeric dtype) → polar integral histogram ``S (nr + 1, na + 1, k)``. The array is
        the extractor's own buffer, overwritten by the next call: copy it to keep it."""
        img = np.ascontiguousarray(gray)
        colour = img.ndim == 3 and bool(self.spec.colour) and self.fast_scan
        if img.ndim == 3 and not colour:
            from ..io.frames import to_gray_float

            img = np.ascontiguousarray(to_gray_float(img))
        if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
            raise ValueError(f"expected a 2-D gray or an (h, w, 3) colour image, got shape {img.shape}")
        w, h = self.lattice.image_size
        if img.shape[:2] != (h, w):
            raise ArtefactError(f"frame is {img.shape[1]}x{img.shape[0]} but the camera is {w}x{h}; use the camera "
                                f"file of this video (--camera) or recalibrate")
        lat = self.lattice
        ts = time.perf_counter()
        img = presmooth(img, self.spec.smooth)
        t0 = time.perf_counter()
        k = 2 if self.spec.descriptor == "ram-haar" else self.spec.bins
        if self._S is None:
            self._S = np.empty((lat.nr + 1, lat.na + 1, k), np.float64)
        S = self._S
        if self.spec.descriptor == "ram-haar":
            if self._H is None:
                self._H = np.empty((lat.nbins, k), np.float64)
            K.bin_values_into(self._H, img, lat.pix, lat.pbin)
            t1 = time.perf_counter()
            K.integral_into(S, self._H)
        elif colour:  # the strongest channel's gradient per pixel (Dalal & Triggs), binning and integral: one pass
            if img.dtype == np.uint8:  # the gradient images in buffers kept from frame to frame
                if self._cg is None or self._cg.shape[1:] != img.shape[:2]:
                    self._cg = np.zeros((2,) + img.shape[:2], np.float32)
                K.integral_colour_orientations_into(S, img, self._gpix, self._gstart, self._gcos, self._gsin,
                                                    self._gjr, self._gjt, float(self.spec.min_gradient),
                                                    self._cg[0], self._cg[1])
            else:  # other dtypes (not what gray_of hands out): the gradient images first, same pass after
                gx, gy = colour_gradients(img)
                K.integral_gradient_orientations_into(S, gx, gy, self._gpix, self._gstart, self._gcos, self._gsin,
                                                      self._gjr, self._gjt, float(self.spec.min_gradient))
            t1 = time.perf_counter()
        else:  # gradients, binning and the integral in one pass (no fine histogram): one figure
            K.integral_image_orientations_into(S, img, self._gpix, self._gstart, self._gcos, self._gsin,
                                               self._gjr, self._gjt, float(self.spec.min_gradient))
            t1 = time.perf_counter()
        if timings is not None:
            t2 = time.perf_counter()
            timings["binning"] = timings.get("binning", 0.0) + (t1 - t0)
            timings["integral"] = timings.get("integral", 0.0) + (t2 - t1)
            if self.spec.smooth > 0:
                timings["gradients"] = timings.get("gradients", 0.0) + (t0 - ts)
        return S

    def describe_windows(self, S, windows) -> np.ndarray:
        """Lattice windows (M, 6 or 7) → descriptors (M, D) float32."""
        sp = self.spec
        win = np.asarray(windows, dtype=np.int64)
        win = np.ascontiguousarray(win.reshape(-1, win.shape[-1] if win.ndim > 1 else 6))
        if sp.descriptor == "ram-haar":
            return K.haar_windows(S, win, sp.cells_radial, sp.cells_angular, sp.clip, _EPS)
        return K.hog_windows(S, win, sp.cells_radial, sp.cells_angular, sp.block, sp.block_stride, sp.clip, _EPS)

    def windows_of_people(self, boxes, mirror=False) -> np.ndarray:
        """Person polar boxes (N, 4) → lattice windows (N, 6) with context, read feet→head."""
        return self.lattice.windows(self.spec.window_of(boxes), flip_r=self.flip_r, flip_a=mirror)

    def describe(self, S, boxes, mirror=False) -> np.ndarray:
        """Descriptors (N, D) of the windows around person polar boxes (N, 4)."""
        return self.describe_windows(S, self.windows_of_people(boxes, mirror))

    def describe_image(self, gray, boxes, mirror=False) -> np.ndarray:
        return self.describe(self.integral(gray), boxes, mirror)

    # --- the scan ----------------------------------------------------------------------------------------------
    @property
    def fast_scan(self) -> bool:
        """HOG-type descriptors scan row by row with shared blocks (:func:`omnitrack.kernels.ram.block_grid`)."""
        return self.spec.descriptor != "ram-haar"

    def scan_rows(self, scales, radial_stride: float, angular_stride: float, aspects=(1.0,)):
        """The scan as rows: for each scale ``s`` and angular factor ``a`` (people vary more in angular width than
        in length), a row of windows at every radius; each row's windows have
        the person size ``(s·h(r), s·a·dθ(r))`` from the size model, ``cells_angular`` of ``ncols`` equal cell
        columns that tile the circle (any ``ncols``, so window widths are not quantised by the lattice), starting
        every ``max(1, round(angular_stride · cells_angular))`` columns; rows follow each other every
        ``radial_stride`` window lengths (both strides are fractions of the window, as detect's config says). Returns ``(rows (R, 4) int64
        [i0, i1, ncols, step], windows (M, 7), row_of (M,), boxes (M, 4))``; ``boxes`` are the model-given person
        boxes at the rows' radii and sizes."""
        if self.sizes is None:
            raise ArtefactError("no size model for this camera; cannot scan")
        lat = self.lattice
        sp = self.spec
        lo, hi = self.sizes.r_range
        rows, wins, row_of, pboxes, seen = [], [], [], [], set()
        min_step = float(np.min(np.diff(lat.edges)))
        for s in scales:
            for asp in aspects:
                r = lo
                while r <= hi + 1e-9:
                    pb = self.sizes.box([0.0], [r], s)  # clipped to the annulus when the size model is
                    pb[:, 1] = min(pb[0, 1] * asp, 2 * math.pi)
                    wb = sp.window_of(pb)[0]
                    i0 = int(np.round(lat.ring_index(wb[2])))
                    i1 = max(i0 + sp.cells_radial // 4, int(np.round(lat.ring_index(wb[3]))))
                    ncols = int(np.clip(round(2 * math.pi * sp.cells_angular / wb[1]), sp.cells_angular, lat.na))
                    step = max(1, int(round(angular_stride * sp.cells_angular)))
                    starts = np.arange(0, ncols, step)
                    r_row = r
                    r += max(radial_stride * (wb[3] - wb[2]), min_step)
                    if (i0, i1, ncols) in seen:
                        continue
                    seen.add((i0, i1, ncols))
                    row = len(rows)
                    rows.append((i0, i1, ncols, step))
                    w = np.zeros((len(starts), 7), np.int64)
                    w[:, 0], w[:, 1], w[:, 2], w[:, 3] = i0, i1, starts * lat.na, sp.cells_angular * lat.na
                    w[:, 4], w[:, 6] = self.flip_r, ncols
                    wins.append(w)
                    row_of.append(np.full(len(starts), row, np.int64))
                    th = (starts + 0.5 * sp.cells_angular) * (2 * math.pi / ncols)
                    pboxes.append(self.sizes.box(np.mod(th, 2 * math.pi), np.full(len(starts), r_row), s))
        return (np.asarray(rows, np.int64).reshape(-1, 4), np.concatenate(wins), np.concatenate(row_of),
                np.concatenate(pboxes))
