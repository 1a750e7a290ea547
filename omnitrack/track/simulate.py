"""Drive a tracker from ground truth: a seeded detector model that degrades true boxes into detections, and an
estimate of the fisheye centre from radially oriented rotated boxes (when the image size is unknown)."""

from __future__ import annotations

import numpy as np

from ..geometry import rotated_to_polar
from ..io.tables import DETECTION_DTYPE


def estimate_centre(rboxes, iterations: int = 20) -> tuple[float, float]:
    """The point the long axes of rotated boxes ``[cx, cy, w, h, angle_deg]`` (CEPDOF: h along the person, angle
    clockwise) converge to: an overhead fisheye sees standing people radially. Robust (IRLS, Huber-like) least
    squares over the elongated boxes; falls back to the boxes' bounding-box middle."""
    b = np.asarray(rboxes, dtype=float).reshape(-1, 5)
    mid = (0.5 * (b[:, 0].min() + b[:, 0].max()), 0.5 * (b[:, 1].min() + b[:, 1].max())) if len(b) else (0.0, 0.0)
    b = b[np.abs(b[:, 3] - b[:, 2]) > 0.2 * np.maximum(b[:, 2], b[:, 3])]
    if len(b) < 3:
        return mid
    a = np.radians(b[:, 4])
    n = np.stack([np.cos(a), np.sin(a)], axis=1)   # normal of the long axis (−sin a, cos a)
    c = np.einsum("ij,ij->i", n, b[:, :2])
    w = np.ones(len(b))
    sol = np.asarray(mid, float)
    for _ in range(iterations):
        sol, *_ = np.linalg.lstsq(n * w[:, None], c * w, rcond=None)
        res = np.abs(n @ sol - c)
        s = 3.0 * np.median(res) + 1e-6
        w = 1.0 / np.maximum(1.0, res / s)
    if not np.all(np.isfinite(sol)):
        return mid
    return float(sol[0]), float(sol[1])


def degrade_ground_truth(frames, rboxes, centre, rng: np.random.Generator, miss: float = 0.10, fp: float = 0.05,
                         jitter: float = 0.05, prob_range=(0.5, 1.0)) -> np.ndarray:
    """A seeded detector model: ground-truth rotated boxes (N, 5) at ``frames`` (N,) → a detections table.

    Each true box is missed with probability ``miss``; a kept one has its centre jittered by N(0, jitter·w) across
    and N(0, jitter·h) along the person. Per frame, Poisson(fp · #true boxes) false positives are added: a random
    true box of the sequence rotated about ``centre`` by a uniform angle (so its size and orientation stay
    plausible for where it lands). Every detection's prob is uniform in ``prob_range`` (true and false alike, so
    the tracker cannot tell them apart by score).
    """
    frames = np.asarray(frames, dtype=np.int64).ravel()
    rb = np.asarray(rboxes, dtype=float).reshape(-1, 5)
    cx, cy = float(centre[0]), float(centre[1])
    keep = rng.random(len(rb)) >= miss
    a = np.radians(rb[:, 4])
    ja = rng.standard_normal(len(rb)) * jitter * rb[:, 2]
    jb = rng.standard_normal(len(rb)) * jitter * rb[:, 3]
    det = rb.copy()
    # width axis (cos a, sin a), height axis (−sin a, cos a) for a clockwise-on-screen angle in y-down pixels
    det[:, 0] += ja * np.cos(a) - jb * np.sin(a)
    det[:, 1] += ja * np.sin(a) + jb * np.cos(a)
    det_f = frames[keep]
    det = det[keep]
    uf, counts = np.unique(frames, return_counts=True)
    n_fp = rng.poisson(fp * counts)
    fp_f = np.repeat(uf, n_fp)
    if len(fp_f) and len(rb):
        src = rb[rng.integers(0, len(rb), len(fp_f))].copy()
        rot = rng.uniform(0, 2 * np.pi, len(fp_f))
        dx, dy = src[:, 0] - cx, src[:, 1] - cy
        src[:, 0] = cx + dx * np.cos(rot) - dy * np.sin(rot)
        src[:, 1] = cy + dx * np.sin(rot) + dy * np.cos(rot)
        src[:, 4] = np.mod(src[:, 4] + np.degrees(rot) + 90.0, 180.0) - 90.0
        det = np.concatenate([det, src])
        det_f = np.concatenate([det_f, fp_f])
    order = np.argsort(det_f, kind="stable")
    det, det_f = det[order], det_f[order]
    polar = rotated_to_polar(det, (cx, cy)) if len(det) else np.zeros((0, 4))
    out = np.zeros(len(det), dtype=DETECTION_DTYPE)
    out["frame"] = det_f
    out["theta"], out["dtheta"], out["r_in"], out["r_out"] = polar.T
    out["x"], out["y"] = det[:, 0], det[:, 1]
    p = rng.uniform(prob_range[0], prob_range[1], len(det))
    out["score"] = p
    out["prob"] = p
    return out
