"""Observation models of the particle filter: pluggable likelihoods over particle windows.

A particle's *window* is its polar box ``(theta, dtheta, r_in, r_out)`` (K, 4). Any callable
``(frame_index, windows) -> (K,)`` can weight particles:

- :class:`DetectionLikelihood` — from the frame's detections: a mixture of Gaussians in the (tangential, radial)
  offset between the window centre and each detection, in units of the detection's size, weighted by the
  detection's Platt probability, plus a floor for clutter;
- an :class:`AppearanceLikelihood` — the detector's SVM Platt posterior at each window (implemented by the detector
  from its polar integral histogram); the filter uses it as ``p^κ`` (thesis §6.2).

:func:`combine` multiplies the available terms.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class AppearanceLikelihood(Protocol):
    """The SVM posterior P(person | window) at each particle's polar window."""

    def __call__(self, frame_index: int, windows: np.ndarray) -> np.ndarray:  # (K, 4) -> (K,) in [0, 1]
        ...


def person_size(boxes, min_size: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Tangential width W = 2·r_mid·sin(min(dθ, π)/2) and radial length L = r_out − r_in (pixels) of polar boxes."""
    b = np.asarray(boxes, dtype=float).reshape(-1, 4)
    rm = 0.5 * (b[:, 2] + b[:, 3])
    w = 2.0 * rm * np.sin(0.5 * np.minimum(b[:, 1], np.pi))
    length = b[:, 3] - b[:, 2]
    return np.maximum(w, min_size), np.maximum(length, min_size)


def polar_offsets(theta_a, r_a, theta_b, r_b):
    """Offsets of points a from points b in b's radial frame: (tangential, radial) pixels, broadcasting.

    Exact Euclidean decomposition (no small-angle approximation), periodic in the angle — so it is continuous across
    θ = 0 and through the image centre: ``t = r_a·sin(θa − θb)``, ``d = r_a·cos(θa − θb) − r_b``.
    """
    dth = np.asarray(theta_a, dtype=float) - np.asarray(theta_b, dtype=float)
    ra = np.asarray(r_a, dtype=float)
    return ra * np.sin(dth), ra * np.cos(dth) - np.asarray(r_b, dtype=float)


class DetectionLikelihood:
    """Mixture of Gaussians around detections (M, 4) with weights ``probs`` (M,).

    ``p(window) = floor + Σ_j prob_j · exp(−½[(t/σ W_j)² + (d/σ L_j)² + (log(ℓ/L_j)/σ_s)²])`` where (t, d) are the
    window centre's tangential / radial offsets from detection j and ℓ the window's radial length.
    """

    def __init__(self, boxes, probs, sigma: float, size_sigma: float, floor: float, min_size: float = 1.0):
        self.boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        self.probs = np.asarray(probs, dtype=float).reshape(-1)
        if len(self.probs) != len(self.boxes):
            raise ValueError(f"{len(self.boxes)} detection boxes but {len(self.probs)} probabilities")
        self.sigma = float(sigma)
        self.size_sigma = float(size_sigma)
        self.floor = float(floor)
        w, length = person_size(self.boxes, min_size)
        self._inv_t = 1.0 / (self.sigma * w)
        self._inv_r = 1.0 / (self.sigma * length)
        self._log_l = np.log(length)
        self._theta = self.boxes[:, 0]
        self._rm = 0.5 * (self.boxes[:, 2] + self.boxes[:, 3])
        self.min_size = float(min_size)

    @property
    def peak(self) -> float:
        """The largest value the likelihood can take (the best detection's prob plus the floor)."""
        return self.floor + (float(self.probs.max()) if len(self.probs) else 0.0)

    def __call__(self, frame_index, windows) -> np.ndarray:
        win = np.asarray(windows, dtype=float).reshape(-1, 4)
        out = np.full(len(win), self.floor)
        if not len(self.boxes):
            return out
        rm = 0.5 * (win[:, 2] + win[:, 3])
        ll = np.log(np.maximum(win[:, 3] - win[:, 2], self.min_size))
        if len(self.boxes) == 1:
            t, d = polar_offsets(win[:, 0], rm, self._theta[0], self._rm[0])
            e = (t * self._inv_t[0]) ** 2 + (d * self._inv_r[0]) ** 2 + ((ll - self._log_l[0]) / self.size_sigma) ** 2
            return out + self.probs[0] * np.exp(-0.5 * e)
        t, d = polar_offsets(win[:, 0, None], rm[:, None], self._theta[None], self._rm[None])
        e = (t * self._inv_t) ** 2 + (d * self._inv_r) ** 2 + ((ll[:, None] - self._log_l[None]) / self.size_sigma) ** 2
        return out + np.exp(-0.5 * e) @ self.probs


def combine(frame_index, windows, detection=None, appearance=None, kappa: float = 1.0):
    """Product of the available likelihood terms at ``windows``; ``None`` when there is none."""
    out = None
    if detection is not None:
        out = detection(frame_index, windows)
    if appearance is not None:
        p = np.clip(np.asarray(appearance(frame_index, windows), dtype=float), 1e-6, 1.0) ** kappa
        out = p if out is None else out * p
    return out
