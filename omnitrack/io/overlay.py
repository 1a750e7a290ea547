"""Overlay rendering: polar boxes, ids and trails on the omni frame and on its unwrapped panorama, written as mp4.

Used by ``track --overlay`` (and meant for ``detect --overlay``). Geometry follows :mod:`omnitrack.geometry`:
pixel (0, 0) is the centre of the top-left pixel, ``theta = atan2(y − cy, x − cx)`` in [0, 2π).

Panorama mapping (:class:`PanoramaMap`): column ``c`` samples ``theta = (c + 0.5) · 2π / width`` (so the seam
θ = 0 is the left edge), row ``j`` samples a radius linear in the row, ``r_max`` at the top edge and ``r_min`` at
the bottom when ``outer_top`` (a ceiling mount: heads point outward, so people stand upright), the reverse
otherwise. Continuous coordinates: ``x = theta · width / 2π − 0.5``, ``y = (r_max − r) / (r_max − r_min) · height
− 0.5`` (outer_top).

cv2 is imported at module level: this module is only imported inside stage bodies.
"""

from __future__ import annotations

import math
import os
import zlib
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import cv2
import numpy as np

from ..errors import ArtefactError, InputDataError
from ..geometry import TWO_PI, angle_diff, from_polar, to_polar, wrap_angle
from ..workspace import atomic_path

_SHIFT = 4                      # cv2 sub-pixel drawing: coordinates carry 4 fractional bits
_SCALE = float(1 << _SHIFT)
ARC_STEP_PX = 2.0               # maximum chord length when sampling arcs (sagitta < 0.01 px at r ≥ 50 px)


# --------------------------------------------------------------------------------------------------------------
# Colours
# --------------------------------------------------------------------------------------------------------------
def id_colour(track_id) -> tuple[int, int, int]:
    """A stable BGR colour for an id: hue from a hash (crc32) of the id, fixed high saturation and value."""
    h = zlib.crc32(str(int(track_id) if isinstance(track_id, (int, np.integer)) else track_id).encode())
    hue = (h % 180)                              # OpenCV 8-bit hue range [0, 180)
    sat = 170 + (h >> 8) % 86                    # 170..255
    val = 200 + (h >> 16) % 56                   # 200..255
    hsv = np.array([[[hue, sat, val]]], dtype=np.uint8)
    b, g, r = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0]
    return int(b), int(g), int(r)


def _colour_for(img: np.ndarray, colour) -> tuple | int:
    """A BGR colour adapted to the image: kept for 3 channels, luminance for grayscale."""
    c = tuple(int(v) for v in (colour if np.ndim(colour) else (colour, colour, colour)))
    if img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 1):
        return int(round(0.114 * c[0] + 0.587 * c[1] + 0.299 * c[2]))
    return c


def to_bgr8(img: np.ndarray) -> np.ndarray:
    """Any frame (uint8/uint16/float, gray or BGR) → a contiguous uint8 BGR copy for drawing."""
    a = np.asarray(img)
    if a.dtype != np.uint8:
        a = a.astype(np.float32)
        lo, hi = (float(a.min()), float(a.max())) if a.size else (0.0, 0.0)
        a = ((a - lo) * (255.0 / (hi - lo)) if hi > lo else np.zeros_like(a)).astype(np.uint8)
    if a.ndim == 2:
        return cv2.cvtColor(a, cv2.COLOR_GRAY2BGR)
    if a.ndim == 3 and a.shape[2] == 1:
        return cv2.cvtColor(a[:, :, 0], cv2.COLOR_GRAY2BGR)
    if a.ndim == 3 and a.shape[2] == 4:
        return np.ascontiguousarray(a[:, :, :3])
    if a.ndim == 3 and a.shape[2] == 3:
        return np.ascontiguousarray(a).copy()
    raise InputDataError(f"overlay: frame of shape {a.shape} is not an image (H, W) or (H, W, 3)")


# --------------------------------------------------------------------------------------------------------------
# Polar boxes on the omni frame
# --------------------------------------------------------------------------------------------------------------
def _arc(theta0: float, theta1: float, r: float, centre, step: float = ARC_STEP_PX) -> np.ndarray:
    """Points (M, 2) along the arc of radius r from theta0 to theta1 (theta1 may be < theta0), both ends included."""
    n = max(2, int(math.ceil(abs(theta1 - theta0) * max(r, 0.0) / step)) + 1)
    t = np.linspace(theta0, theta1, n)
    return from_polar(t, np.full(n, r), centre)


def sector_outline(box, centre, step: float = ARC_STEP_PX) -> list[tuple[np.ndarray, bool]]:
    """The outline of one polar box ``(theta, dtheta, r_in, r_out)`` as polylines ``[(points (M, 2), closed)]``.

    A sector is one closed polyline: the outer arc, a radial edge, the inner arc backwards, the other radial
    edge (the inner arc collapses to the centre when ``r_in = 0``). A full ring (``dtheta ≥ 2π``) is two circles.
    """
    th, dth, rin, rout = (float(v) for v in np.asarray(box, dtype=float).ravel()[:4])
    rin, rout = max(0.0, min(rin, rout)), max(rin, rout)
    if dth >= TWO_PI - 1e-9:
        out = [(_arc(0.0, TWO_PI, rout, centre, step)[:-1], True)]
        if rin > 0:
            out.append((_arc(0.0, TWO_PI, rin, centre, step)[:-1], True))
        return out
    a0, a1 = th - 0.5 * dth, th + 0.5 * dth
    outer = _arc(a0, a1, rout, centre, step)
    inner = _arc(a1, a0, rin, centre, step) if rin > 0 else np.asarray([centre], dtype=float)
    return [(np.concatenate([outer, inner]), True)]


def _polyline(img, pts: np.ndarray, closed: bool, colour, thickness: int, line_type=cv2.LINE_8):
    p = np.round(np.asarray(pts, dtype=float) * _SCALE).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [p], closed, colour, int(thickness), line_type, _SHIFT)


def draw_polar_boxes(img: np.ndarray, boxes, centre, labels: Sequence | None = None,
                     colours: Sequence | None = None, thickness: int = 2, font_scale: float = 0.5,
                     line_type=cv2.LINE_8) -> np.ndarray:
    """Draw polar boxes (N, 4) on ``img`` in place as their true annular-sector outlines; returns ``img``.

    ``colours``: one BGR tuple per box (default: ``id_colour`` of the label, else green). ``labels``: text drawn
    just outside the outer arc's middle (e.g. the track ids). Grayscale images get the colour's luminance.
    """
    b = np.asarray(boxes, dtype=float).reshape(-1, 4)
    for i, box in enumerate(b):
        if colours is not None:
            col = colours[i]
        elif labels is not None:
            col = id_colour(labels[i])
        else:
            col = (0, 255, 0)
        c = _colour_for(img, col)
        for pts, closed in sector_outline(box, centre):
            _polyline(img, pts, closed, c, thickness, line_type)
        if labels is not None:
            text = str(labels[i])
            anchor = from_polar([box[0]], [max(box[2], box[3]) + 4.0 + 6.0 * font_scale], centre)[0]
            (tw, tht), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, font_scale, 1)
            org = (int(round(anchor[0] - tw / 2)), int(round(anchor[1] + tht / 2)))
            cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, font_scale, c, max(1, thickness // 2),
                        cv2.LINE_AA)
    return img


def _polar_path(p0, p1, centre, step: float = ARC_STEP_PX) -> np.ndarray:
    """Points from p0 to p1 interpolated in (theta, r) about ``centre`` (the short way round), ends included."""
    (t0, t1), (r0, r1) = to_polar(np.asarray([p0, p1], dtype=float), centre)
    d = float(angle_diff(t1, t0))
    length = abs(d) * max(r0, r1) + abs(r1 - r0)
    n = max(2, int(math.ceil(length / step)) + 1)
    s = np.linspace(0.0, 1.0, n)
    return from_polar(t0 + s * d, r0 + s * (r1 - r0), centre)


def draw_trails(img: np.ndarray, trails: Mapping, centre=None, colours: Mapping | None = None,
                thickness: int = 2, dot_radius: int = 3) -> np.ndarray:
    """Draw trails ``{id: [(x, y), ...]}`` (oldest first) on ``img`` in place; returns ``img``.

    With ``centre``, consecutive points are joined along the spiral path in polar coordinates about it (people
    move round the camera, so chords would cut the corner); without it, by straight segments. A dot marks the
    newest point. Colours default to ``id_colour(id)``.
    """
    for tid, pts in trails.items():
        p = np.asarray(list(pts), dtype=float).reshape(-1, 2)
        if not len(p):
            continue
        c = _colour_for(img, colours[tid] if colours is not None and tid in colours else id_colour(tid))
        if len(p) > 1:
            if centre is not None:
                path = np.concatenate([_polar_path(p[k], p[k + 1], centre)[:-1] for k in range(len(p) - 1)]
                                      + [p[-1:]])
            else:
                path = p
            _polyline(img, path, False, c, thickness, cv2.LINE_AA)
        if dot_radius > 0:
            q = np.round(p[-1] * _SCALE).astype(int)
            cv2.circle(img, (int(q[0]), int(q[1])), int(dot_radius * _SCALE), c, -1, cv2.LINE_AA, _SHIFT)
    return img


# --------------------------------------------------------------------------------------------------------------
# The panorama
# --------------------------------------------------------------------------------------------------------------
class PanoramaMap:
    """The polar unwrapping of the ring ``r_min ≤ r ≤ r_max`` about ``centre`` to a ``width × height`` panorama."""

    def __init__(self, centre, r_min: float, r_max: float, width: int, height: int, outer_top: bool = True):
        if not (0 <= r_min < r_max) or not (math.isfinite(r_min) and math.isfinite(r_max)):
            raise InputDataError(f"panorama: radii [{r_min}, {r_max}] need 0 <= r_min < r_max (pixels)")
        if int(width) < 1 or int(height) < 1:
            raise InputDataError(f"panorama: size {width}x{height} must be positive")
        self.centre = (float(centre[0]), float(centre[1]))
        self.r_min, self.r_max = float(r_min), float(r_max)
        self.width, self.height = int(width), int(height)
        self.outer_top = bool(outer_top)
        self._map: tuple[np.ndarray, np.ndarray] | None = None

    # --- coordinates -------------------------------------------------------------------------------------------
    def x_of_theta(self, theta) -> np.ndarray:
        return np.asarray(theta, dtype=float) * (self.width / TWO_PI) - 0.5

    def theta_of_x(self, x) -> np.ndarray:
        return (np.asarray(x, dtype=float) + 0.5) * (TWO_PI / self.width)

    def y_of_radius(self, r) -> np.ndarray:
        f = (np.asarray(r, dtype=float) - self.r_min) / (self.r_max - self.r_min)
        return (1.0 - f if self.outer_top else f) * self.height - 0.5

    def radius_of_y(self, y) -> np.ndarray:
        f = (np.asarray(y, dtype=float) + 0.5) / self.height
        return self.r_min + (1.0 - f if self.outer_top else f) * (self.r_max - self.r_min)

    def points(self, xy) -> np.ndarray:
        """Omni-frame pixels (N, 2) → panorama coordinates (N, 2)."""
        th, r = to_polar(xy, self.centre)
        return np.stack([self.x_of_theta(th), self.y_of_radius(r)], axis=1)

    # --- image -------------------------------------------------------------------------------------------------
    @property
    def maps(self) -> tuple[np.ndarray, np.ndarray]:
        if self._map is None:
            th = self.theta_of_x(np.arange(self.width))
            r = self.radius_of_y(np.arange(self.height))
            cx, cy = self.centre
            self._map = ((cx + r[:, None] * np.cos(th)[None, :]).astype(np.float32),
                         (cy + r[:, None] * np.sin(th)[None, :]).astype(np.float32))
        return self._map

    def unwrap(self, img: np.ndarray, interpolation=cv2.INTER_LINEAR) -> np.ndarray:
        mx, my = self.maps
        return cv2.remap(np.ascontiguousarray(img), mx, my, interpolation, borderMode=cv2.BORDER_CONSTANT)

    def box_rects(self, boxes) -> tuple[np.ndarray, np.ndarray]:
        """Polar boxes (N, 4) → panorama rectangles (M, 4) ``[x0, y0, x1, y1]`` and the box index of each (M,).

        A box straddling the seam θ = 0 gives two rectangles, one running off the right edge and one off the left,
        so each edge shows its part; a full ring spans the width.
        """
        b = np.asarray(boxes, dtype=float).reshape(-1, 4)
        rects, idx = [], []
        for i, (th, dth, rin, rout) in enumerate(b):
            ya, yb = self.y_of_radius([rin, rout])
            y0, y1 = min(ya, yb), max(ya, yb)
            if dth >= TWO_PI - 1e-9:
                spans = [(0.0, TWO_PI)]
            else:
                a0 = float(wrap_angle(th)) - 0.5 * dth
                a1 = a0 + dth
                spans = [(a0, a1)]
                if a0 < 0:
                    spans.append((a0 + TWO_PI, a1 + TWO_PI))
                elif a1 > TWO_PI:
                    spans.append((a0 - TWO_PI, a1 - TWO_PI))
            for a0, a1 in spans:
                # column edges: theta a lies at x = a·W/2π − 0.5 (pixel centres); the rectangle spans the columns
                rects.append((float(self.x_of_theta(a0)), y0, float(self.x_of_theta(a1)), y1))
                idx.append(i)
        return np.asarray(rects, dtype=float).reshape(-1, 4), np.asarray(idx, dtype=np.int64)

    def draw_boxes(self, pano: np.ndarray, boxes, labels: Sequence | None = None, colours: Sequence | None = None,
                   thickness: int = 2, font_scale: float = 0.45) -> np.ndarray:
        """Draw polar boxes on a panorama image in place (axis-aligned rectangles, both edges at the seam)."""
        rects, idx = self.box_rects(boxes)
        for (x0, y0, x1, y1), i in zip(rects, idx):
            col = colours[i] if colours is not None else (id_colour(labels[i]) if labels is not None else (0, 255, 0))
            c = _colour_for(pano, col)
            p0 = (int(round(x0 * _SCALE)), int(round(y0 * _SCALE)))
            p1 = (int(round(x1 * _SCALE)), int(round(y1 * _SCALE)))
            cv2.rectangle(pano, p0, p1, c, int(thickness), cv2.LINE_8, _SHIFT)
            if labels is not None:
                org = (int(round(max(x0, 0.0) + 2)), int(round(max(y0 - 3, 10.0))))
                if x0 < self.width and x1 > 0:
                    cv2.putText(pano, str(labels[i]), org, cv2.FONT_HERSHEY_SIMPLEX, font_scale, c, 1, cv2.LINE_AA)
        return pano

    def draw_trails(self, pano: np.ndarray, trails: Mapping, colours: Mapping | None = None,
                    thickness: int = 1) -> np.ndarray:
        """Trails ``{id: [(x, y) omni pixels]}`` on the panorama: broken where they cross the seam."""
        for tid, pts in trails.items():
            p = np.asarray(list(pts), dtype=float).reshape(-1, 2)
            if len(p) < 2:
                continue
            c = _colour_for(pano, colours[tid] if colours is not None and tid in colours else id_colour(tid))
            q = self.points(p)
            jumps = np.flatnonzero(np.abs(np.diff(q[:, 0])) > 0.5 * self.width) + 1
            for part in np.split(q, jumps):
                if len(part) > 1:
                    _polyline(pano, part, False, c, thickness, cv2.LINE_AA)
        return pano


def panorama(img: np.ndarray, centre, r_min: float, r_max: float, width: int, height: int,
             outer_top: bool = True) -> np.ndarray:
    """The unwrapped panorama of ``img`` (cv2.remap, bilinear): θ along x from the seam, radius along y."""
    return PanoramaMap(centre, r_min, r_max, width, height, outer_top).unwrap(img)


def polar_to_panorama_boxes(boxes, r_min: float, r_max: float, width: int, height: int, outer_top: bool = True
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Polar boxes → panorama rectangles ``[x0, y0, x1, y1]`` and source indices (see :meth:`PanoramaMap.box_rects`;
    the centre plays no part: polar boxes are already about it)."""
    return PanoramaMap((0.0, 0.0), r_min, r_max, width, height, outer_top).box_rects(boxes)


# --------------------------------------------------------------------------------------------------------------
# Composition and video
# --------------------------------------------------------------------------------------------------------------
def compose(omni: np.ndarray, pano: np.ndarray, layout: str = "below") -> np.ndarray:
    """One BGR image: the omni frame top-left and the panorama below it (``below``) or right of it (``beside``)."""
    a, b = to_bgr8(omni), to_bgr8(pano)
    (ha, wa), (hb, wb) = a.shape[:2], b.shape[:2]
    if layout == "below":
        out = np.zeros((ha + hb, max(wa, wb), 3), np.uint8)
        out[:ha, :wa] = a
        out[ha:, :wb] = b
    elif layout == "beside":
        out = np.zeros((max(ha, hb), wa + wb, 3), np.uint8)
        out[:ha, :wa] = a
        out[:hb, wa:] = b
    else:
        raise ValueError(f"layout {layout!r}: use 'below' or 'beside'")
    return out


class OverlayWriter:
    """Context manager writing an mp4 (mp4v) atomically: frames go to a temp file beside ``path``, which replaces
    ``path`` only when the block ends without an exception (a failed render leaves nothing behind).

    ``size`` is ``(width, height)``; every frame must have it (gray and 16-bit frames are converted to BGR8).
    """

    def __init__(self, path: str | os.PathLike, fps: float, size: tuple[int, int]):
        self.path = Path(path)
        self.fps = float(fps) if fps and fps > 0 else 10.0
        self.size = (int(size[0]), int(size[1]))
        if self.size[0] < 2 or self.size[1] < 2:
            raise InputDataError(f"{self.path}: overlay size {self.size[0]}x{self.size[1]} is too small")
        self.n_frames = 0
        self._ctx = None
        self._writer = None

    def __enter__(self) -> "OverlayWriter":
        self._ctx = atomic_path(self.path)
        tmp = self._ctx.__enter__()
        self._writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, self.size)
        if not self._writer.isOpened():
            err = ArtefactError(f"{self.path}: cv2.VideoWriter cannot open an mp4v video of {self.size[0]}x"
                                f"{self.size[1]} (OpenCV built without a video backend?)")
            self._ctx.__exit__(type(err), err, None)
            raise err
        return self

    def write(self, frame: np.ndarray) -> None:
        f = to_bgr8(frame)
        if (f.shape[1], f.shape[0]) != self.size:
            raise ValueError(f"{self.path}: frame {self.n_frames} is {f.shape[1]}x{f.shape[0]}, the video is "
                             f"{self.size[0]}x{self.size[1]}")
        self._writer.write(f)
        self.n_frames += 1

    def __exit__(self, exc_type, exc, tb):
        try:
            self._writer.release()
        except BaseException as rel:  # noqa: BLE001 - the temp file must go whatever failed
            self._ctx.__exit__(type(rel), rel, rel.__traceback__)
            raise
        if exc_type is None and self.n_frames == 0:
            err = ArtefactError(f"{self.path}: no frames were written; nothing to save")
            self._ctx.__exit__(type(err), err, None)
            raise err
        return self._ctx.__exit__(exc_type, exc, tb)


# --------------------------------------------------------------------------------------------------------------
# Tracks → overlay video
# --------------------------------------------------------------------------------------------------------------
class TrackRenderer:
    """Draws a tracks table (``omnitrack.io.tables`` TRACK columns) frame by frame: sector boxes, ids and trails
    on the omni frame, the same on the panorama below it."""

    def __init__(self, tracks: np.ndarray, centre, image_size: tuple[int, int], annulus: tuple[float, float] | None
                 = None, outer_top: bool = True, trail_frames: int = 30, pano_size: tuple[int, int] | None = None,
                 thickness: int = 2):
        w, h = int(image_size[0]), int(image_size[1])
        self.centre = (float(centre[0]), float(centre[1]))
        self.trail_frames = int(trail_frames)
        self.thickness = int(thickness)
        if annulus is None:
            cx, cy = self.centre
            r_max = max(1.0, min(cx, cy, w - 1 - cx, h - 1 - cy))
            if len(tracks):
                r_max = max(r_max, float(np.max(tracks["r_out"])) + 4.0)
            r_max = min(r_max, math.hypot(max(cx, w - 1 - cx), max(cy, h - 1 - cy)))
            annulus = (0.0, r_max)
        r_min, r_max = float(annulus[0]), float(annulus[1])
        if pano_size is None:
            pw = w - (w % 2)
            r_mid = 0.5 * (r_min + r_max)
            ph = int(round(pw * (r_max - r_min) / (math.pi * max(r_mid, 1.0))))  # 2× squeezed in θ
            ph = max(32, min(ph, h // 2))
            pano_size = (pw, ph - (ph % 2))
        self.pmap = PanoramaMap(self.centre, r_min, r_max, pano_size[0], pano_size[1], outer_top)
        self.frame_size = (w, h)
        self.size = (max(w, self.pmap.width), h + self.pmap.height)
        self.size = (self.size[0] + self.size[0] % 2, self.size[1] + self.size[1] % 2)
        order = np.argsort(tracks["frame"], kind="stable")
        self.tracks = tracks[order]
        self._off = np.searchsorted(self.tracks["frame"], np.arange(int(self.tracks["frame"].max()) + 2)
                                    if len(self.tracks) else np.zeros(1, int))
        self._hist: dict[int, list[tuple[int, float, float]]] = {}

    def rows(self, frame: int) -> np.ndarray:
        if frame + 1 >= len(self._off) or frame < 0:
            return self.tracks[:0]
        return self.tracks[self._off[frame]:self._off[frame + 1]]

    def render(self, frame: int, image: np.ndarray) -> np.ndarray:
        """The composed overlay image for ``frame`` (call in increasing frame order: trails accumulate)."""
        omni = to_bgr8(image)
        if (omni.shape[1], omni.shape[0]) != self.frame_size:
            raise InputDataError(f"overlay: frame {frame} is {omni.shape[1]}x{omni.shape[0]}, expected "
                                 f"{self.frame_size[0]}x{self.frame_size[1]}")
        pano = self.pmap.unwrap(omni)
        rows = self.rows(frame)
        boxes = np.stack([rows["theta"], rows["dtheta"], rows["r_in"], rows["r_out"]], axis=1)
        ids = [int(i) for i in rows["track_id"]]
        for i, x, y in zip(ids, rows["x"], rows["y"]):
            self._hist.setdefault(i, []).append((frame, float(x), float(y)))
        trails = {}
        for i in list(self._hist):
            h = [p for p in self._hist[i] if p[0] > frame - self.trail_frames]
            if not h:
                del self._hist[i]
                continue
            self._hist[i] = h
            trails[i] = [(x, y) for _, x, y in h]
        draw_trails(omni, trails, self.centre, thickness=max(1, self.thickness - 1))
        draw_polar_boxes(omni, boxes, self.centre, labels=ids, thickness=self.thickness)
        self.pmap.draw_trails(pano, trails, thickness=1)
        self.pmap.draw_boxes(pano, boxes, labels=ids, thickness=self.thickness)
        out = compose(omni, pano, "below")
        if (out.shape[1], out.shape[0]) != self.size:
            pad = np.zeros((self.size[1], self.size[0], 3), np.uint8)
            pad[:out.shape[0], :out.shape[1]] = out
            out = pad
        cv2.putText(out, f"{frame}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        return out


def write_track_overlay(path: str | os.PathLike, frames: Iterable, tracks: np.ndarray, centre, fps: float,
                        annulus=None, outer_top: bool = True, trail_frames: int = 30) -> int:
    """Render ``frames`` (an iterable of objects with ``index`` and ``image``, e.g. a FrameSource) with the tracks
    to an mp4 at ``path`` (atomically; the frame size comes from the first frame). Returns the frames written."""
    it = iter(frames)
    first = next(it, None)
    if first is None:
        raise InputDataError(f"{path}: the frame source yielded no frames; nothing to overlay")
    h, w = np.asarray(first.image).shape[:2]
    r = TrackRenderer(tracks, centre, (w, h), annulus=annulus, outer_top=outer_top, trail_frames=trail_frames)
    with OverlayWriter(path, fps, r.size) as wr:
        wr.write(r.render(int(first.index), first.image))
        for fr in it:
            wr.write(r.render(int(fr.index), fr.image))
    return wr.n_frames


__all__ = ["id_colour", "to_bgr8", "sector_outline", "draw_polar_boxes", "draw_trails", "PanoramaMap", "panorama",
           "polar_to_panorama_boxes", "compose", "OverlayWriter", "TrackRenderer", "write_track_overlay"]
