"""The ``kalman-xy`` baseline: SORT-like tracking in the image plane.

Per person a ``filterpy.kalman.KalmanFilter`` with constant velocity in image x, y and box size,
state ``[cx, cy, w, h, vx, vy, vw, vh]`` of the axis-aligned box of the detection's polar box; association by
axis-aligned IoU with the Hungarian method; the same birth / death / re-identification lifecycle and output policy
as the polar tracker (:class:`omnitrack.track.tracker._Manager`), so a comparison measures the motion model and the
association metric, nothing else.
"""

from __future__ import annotations

import numpy as np

from ..geometry import polar_to_aabb, to_polar
from .tracker import _box_from, _Manager


def iou_matrix(a, b) -> np.ndarray:
    """IoU of axis-aligned boxes ``[left, top, w, h]``: (A, 4) × (B, 4) → (A, B)."""
    a = np.asarray(a, dtype=float).reshape(-1, 4)
    b = np.asarray(b, dtype=float).reshape(-1, 4)
    ax0, ay0, ax1, ay1 = a[:, 0, None], a[:, 1, None], (a[:, 0] + a[:, 2])[:, None], (a[:, 1] + a[:, 3])[:, None]
    bx0, by0, bx1, by1 = b[None, :, 0], b[None, :, 1], (b[:, 0] + b[:, 2])[None], (b[:, 1] + b[:, 3])[None]
    iw = np.clip(np.minimum(ax1, bx1) - np.maximum(ax0, bx0), 0, None)
    ih = np.clip(np.minimum(ay1, by1) - np.maximum(ay0, by0), 0, None)
    inter = iw * ih
    union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


class _KalmanModel:
    def __init__(self, mgr: "KalmanXYTracker", box, prob, frame):
        from filterpy.kalman import KalmanFilter

        self.mgr = mgr
        cfg = mgr.cfg
        z = mgr.measure(box)
        kf = KalmanFilter(dim_x=8, dim_z=4)
        kf.F = np.eye(8)
        kf.F[:4, 4:] = np.eye(4)
        kf.H = np.eye(4, 8)
        kf.x = np.concatenate([z, np.zeros(4)])[:, None]
        s = np.array([z[2], z[3], z[2], z[3]])
        kf.P = np.diag(np.concatenate([(cfg.kalman_r * s) ** 2, (0.5 * s) ** 2]))
        self.kf = kf
        self._set_noise()

    def _set_noise(self):
        cfg = self.mgr.cfg
        w, h = max(float(self.kf.x[2, 0]), cfg.min_size_px), max(float(self.kf.x[3, 0]), cfg.min_size_px)
        s = np.array([w, h, w, h])
        q = (cfg.kalman_q * s) ** 2
        # discrete white-noise acceleration per axis: position q/4, velocity q
        Q = np.zeros((8, 8))
        Q[:4, :4] = np.diag(q / 4)
        Q[4:, 4:] = np.diag(q)
        Q[:4, 4:] = Q[4:, :4] = np.diag(q / 2)
        self.kf.Q = Q
        self.kf.R = np.diag((cfg.kalman_r * s) ** 2)

    def predict(self, frame):
        self._set_noise()
        self.kf.predict()
        self.kf.x[2, 0] = max(self.kf.x[2, 0], self.mgr.cfg.min_size_px)
        self.kf.x[3, 0] = max(self.kf.x[3, 0], self.mgr.cfg.min_size_px)

    def update(self, frame, box, prob, after_miss=False):
        self.kf.update(self.mgr.measure(box)[:, None])

    def miss(self, frame):
        pass

    def aabb(self) -> np.ndarray:
        x, y, w, h = self.kf.x[:4, 0]
        return np.array([x - w / 2, y - h / 2, w, h])

    def centre_xy(self):
        return self.kf.x[0, 0], self.kf.x[1, 0]


class KalmanXYTracker(_Manager):
    """SORT-like image-plane baseline (``tracker: kalman-xy``)."""

    def new_model(self, box, prob, frame):
        return _KalmanModel(self, box, prob, frame)

    def measure(self, box) -> np.ndarray:
        left, top, w, h = polar_to_aabb(np.asarray(box, float)[None], self.centre)[0]
        return np.array([left + w / 2, top + h / 2, w, h])

    def estimate_box(self, t) -> tuple:
        x, y = t.model.centre_xy()
        th, r = to_polar(np.array([[x, y]]), self.centre)
        return _box_from(th[0], r[0], t.dtheta, t.length)

    def cost(self, tracks, boxes) -> np.ndarray:
        pred = np.stack([t.model.aabb() for t in tracks])
        det = polar_to_aabb(boxes, self.centre)
        iou = iou_matrix(pred, det)
        return np.where(iou >= self.cfg.iou_threshold, 1.0 - iou, np.inf)
