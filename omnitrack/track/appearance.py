"""The appearance observation of the particle filter: the detector's SVM Platt posterior at each particle's window
(thesis §6.2), read from the frame's polar integral histogram.

Per frame the histogram ``S`` is computed once (``extractor.integral`` of the gray frame); the windows of every
particle of every track are then described in one call (``extractor.describe(S, boxes)``, O(1) cell look-ups per
window) and scored by the linear SVM: ``P(person | window) = platt(w·x + b)``.

:class:`SvmAppearance` implements :class:`~omnitrack.track.likelihood.AppearanceLikelihood` (``(frame, windows) →
(K,)``) and adds :meth:`SvmAppearance.batch` (a list of window arrays → a list of posteriors, one describe call),
which :class:`~omnitrack.track.tracker.PolarTracker` uses to score all its tracks at once.

Frames come from a callable ``frame_index → 2-D gray image`` — :class:`SequentialFrames` wraps a frame iterator
(a video decodes forward only) — or from a mapping / sequence of gray images.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np

from ..errors import InputDataError


class SequentialFrames:
    """``frame_index → gray`` over an iterator of :class:`~omnitrack.io.frames.Frame` (or ``(index, image)``),
    read forward only: asking for a frame behind the last one read is an error (the tracker steps forward)."""

    def __init__(self, frames: Iterable[Any], name: str = "sequence", to_gray: Callable | None = None):
        self._it: Iterator[Any] = iter(frames)
        self.name = name
        if to_gray is None:
            from ..io.frames import to_gray_float

            to_gray = to_gray_float
        self._gray = to_gray
        self._index = -1
        self._image = None
        self._raw = None
        self.decode_seconds = 0.0

    def __call__(self, frame_index: int) -> np.ndarray | None:
        """The gray image of ``frame_index``; None when the source has no such frame (ended, or skipped it)."""
        import time

        f = int(frame_index)
        if f < self._index:
            raise InputDataError(f"{self.name}: frame {f} asked after frame {self._index}; frames are read forward")
        t0 = time.perf_counter()
        while self._index < f:
            try:
                item = next(self._it)
            except StopIteration:
                self._index, self._image = 1 << 62, None
                break
            idx, img = (item.index, item.image) if hasattr(item, "image") else item
            self._index, self._image, self._raw = int(idx), img, img
        self.decode_seconds += time.perf_counter() - t0
        if self._index != f or self._image is None:
            return None
        if not isinstance(self._image, np.ndarray) or self._image.ndim != 2 or self._image.dtype != np.float32:
            self._image = self._gray(self._image)
        return self._image

    def raw(self, frame_index: int) -> np.ndarray | None:
        """The frame ``frame_index`` as decoded (colour for a colour video), before the conversion; None when the
        source has no such frame. Reads forward like :meth:`__call__`."""
        if self(frame_index) is None:
            return None
        return self._raw


def _unique_rows(wins: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct rows of lattice windows (K, 6) int64 and the inverse index (K,)."""
    if not len(wins):
        return wins, np.zeros(0, np.int64)
    lo, hi = wins.min(0), wins.max(0)
    span = hi - lo + 1
    if float(np.prod(span.astype(float))) < 2.0 ** 62:
        key = np.zeros(len(wins), np.int64)
        for j in range(wins.shape[1]):
            key = key * span[j] + (wins[:, j] - lo[j])
        _, first, inv = np.unique(key, return_index=True, return_inverse=True)
        return wins[first], inv.reshape(-1)
    uniq, inv = np.unique(wins, axis=0, return_inverse=True)
    return uniq, inv.reshape(-1)


class SvmAppearance:
    """SVM Platt posterior at polar windows, from one frame's integral histogram.

    ``extractor``: a RAM extractor of the model's camera (``.integral(gray) → S``, ``.describe(S, boxes) → X``);
    ``model``: the linear model (``w``, ``b``, ``prob(f)``); ``frames``: ``frame_index → gray`` (None when the frame
    is missing: the posterior is then ``None`` and the filter observes the detections only), or a sequence of
    gray images indexed by frame. Windows are person polar boxes ``(theta, dtheta, r_in, r_out)``; the extractor
    adds the descriptor's context margin.
    """

    def __init__(self, extractor, model, frames):
        self.ex = extractor
        self.model = model
        if callable(frames):
            self._frames = frames
        else:
            seq = frames
            self._frames = lambda f: seq[f] if 0 <= f < len(seq) else None
        self._w = np.ascontiguousarray(np.asarray(model.w, np.float32).ravel())
        self._b = np.float32(model.b)
        self._frame = None
        self._S = None
        self.n_frames = 0       # histograms computed
        self.n_windows = 0      # windows scored
        self.n_described = 0    # distinct lattice windows described (duplicates are scored once)
        self.seconds_histogram = 0.0
        self.seconds_windows = 0.0

    def integral(self, frame_index: int):
        """The frame's polar integral histogram (computed once per frame); None when the frame is missing."""
        import time

        f = int(frame_index)
        if self._frame != f:
            img = self._frames(f)
            t0 = time.perf_counter()
            self._S = None if img is None else self.ex.integral(img)
            self.seconds_histogram += time.perf_counter() - t0
            self._frame = f
            self.n_frames += img is not None
        return self._S

    def posterior(self, frame_index: int, windows) -> np.ndarray | None:
        """P(person | window) (K,) in [0, 1] at person polar boxes ``windows`` (K, 4); None without the frame."""
        import time

        S = self.integral(frame_index)
        if S is None:
            return None
        b = np.asarray(windows, dtype=float).reshape(-1, 4)
        if not len(b):
            return np.zeros(0)
        t0 = time.perf_counter()
        # a particle the camera cannot image (its box has no finite radius: beyond the mirror's view) is no person;
        # its box must not reach the float → int cast of the lattice lookup (undefined for NaN)
        ok = np.all(np.isfinite(b), axis=1)
        p = np.zeros(len(b))
        if ok.any():
            wins = self.ex.windows_of_people(b[ok])
            uniq, inv = _unique_rows(wins)  # particles of one cloud often fall on the same lattice window
            X = self.ex.describe_windows(S, uniq)
            if getattr(self.model, "blended", False):  # each particle's own viewing coordinate
                from ..detect.svm import blend_coordinate

                w1, w2 = self.model.templates()
                v = blend_coordinate(b[ok])
                f = (1.0 - v) * (X @ w1)[inv] + v * (X @ w2)[inv] + float(self._b)
                p[ok] = np.asarray(self.model.prob(f.astype(float)), dtype=float)
            else:
                f = X @ self._w + self._b
                p[ok] = np.asarray(self.model.prob(f.astype(float)), dtype=float)[inv]
        self.seconds_windows += time.perf_counter() - t0
        self.n_windows += len(b)
        self.n_described += len(uniq)
        return p

    __call__ = posterior

    def batch(self, frame_index: int, windows_list) -> list[np.ndarray] | None:
        """Posteriors of several window arrays (e.g. one per track) scored in one call; None without the frame."""
        arrs = [np.asarray(w, dtype=float).reshape(-1, 4) for w in windows_list]
        if not arrs:
            return []
        p = self.posterior(frame_index, np.concatenate(arrs))
        if p is None:
            return None
        return np.split(p, np.cumsum([len(a) for a in arrs])[:-1])


def appearance_for_camera(detector, cam, frames) -> SvmAppearance:
    """The appearance term of a loaded :class:`~omnitrack.detect.model.Detector` (a RAM descriptor model) on
    camera ``cam`` over ``frames``."""
    from ..errors import ArtefactError
    from ..features.descriptors import RAM_DESCRIPTORS, DescriptorSpec, RamExtractor

    fs = DescriptorSpec.from_dict(detector.spec_doc["feature_spec"])
    if fs.descriptor not in RAM_DESCRIPTORS:
        raise ArtefactError(f"{detector.path}: a {fs.descriptor} model has no polar integral histogram, so it cannot "
                            f"score particle windows; use a RAM model ({', '.join(RAM_DESCRIPTORS)}) or "
                            f"--detections-only")
    return SvmAppearance(RamExtractor(fs, cam), detector.model, frames)


__all__ = ["SequentialFrames", "SvmAppearance", "appearance_for_camera"]
