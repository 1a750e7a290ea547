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
        try:
            return cls(**{k: d[k] for k in cls.__dataclass_fields__})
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
        if spec.sphere and lat.spherical:
            self._jr, self._jt = lat.jr, lat.jt
        else:
            self._jr = self._jt = np.ones(len(lat.pix), np.float32)

    # --- per frame ---------------------------------------------------------------------------------------------
    def integral(self, gray, timings: dict | None = None) -> np.ndarray:
        """One frame (2-D, any numeric dtype) → polar integral histogram ``S (nr + 1, na + 1, k)``. The array is
        the extractor's own buffer, overwritten by the next call: copy it to keep it."""
        img = np.ascontiguousarray(gray)
        if img.ndim != 2:
            raise ValueError(f"expected a 2-D gray image, got shape {img.shape}")
        w, h = self.lattice.image_size
        if img.shape != (h, w):
            raise ArtefactError(f"frame is {img.shape[1]}x{img.shape[0]} but the camera is {w}x{h}; use the camera "
                                f"file of this video (--camera) or recalibrate")
        lat = self.lattice
        t0 = time.perf_counter()
        k = 2 if self.spec.descriptor == "ram-haar" else self.spec.bins
        if self._H is None:
            self._H = np.empty((lat.nbins, k), np.float64)
            self._S = np.empty((lat.nr + 1, lat.na + 1, k), np.float64)
        H, S = self._H, self._S
        if self.spec.descriptor == "ram-haar":
            K.bin_values_into(H, img, lat.pix, lat.pbin)
        else:  # gradients are computed inside the binning pass (fused), so "gradients" + "binning" is one figure
            K.bin_image_orientations_into(H, img, lat.pix, lat.pbin, lat.cosp, lat.sinp, self._jr, self._jt)
        t1 = time.perf_counter()
        K.integral_into(S, H)
        if timings is not None:
            t2 = time.perf_counter()
            timings["binning"] = timings.get("binning", 0.0) + (t1 - t0)
            timings["integral"] = timings.get("integral", 0.0) + (t2 - t1)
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
                    h, dth = (float(v) for v in self.sizes.at(r))
                    h, dth = h * s, dth * s * asp
                    wb = sp.window_of(np.array([[0.0, min(dth, 2 * math.pi), r - 0.5 * h, r + 0.5 * h]]))[0]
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
