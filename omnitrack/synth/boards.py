"""Checkerboard calibration sets rendered through a camera, with the exact corners and poses.

Each view puts a planar board (``pattern`` inner corners, ``square`` metres, white margin) somewhere in the camera's
field of view (stratified over the annulus, close — spanning 75–105° of the view, the longer side azimuthal — and
tilted up to 65°: see :func:`random_board_pose` and the notes at ``SPAN_DEG``); about a quarter of the views sit near
the mirror rim so that part of the board falls outside the image. Such close boards overlap the blind disc or the
rim, so most views are partial (``complete`` in corners.json). Rendering is 2×2 supersampled so edges are
anti-aliased (detectable by ``cv2.findChessboardCornersSB``).

Written beside the images: ``camera.yaml`` (the true intrinsics), ``boards.json`` (format ``omnitrack-boards``:
pattern, square and per-view extrinsics board → camera frame: ``rvec``, ``tvec``, ``R``) and ``corners.json``
(format ``omnitrack-corners``: per view the true pixel of every corner inside the annulus and not occluded, with
its board coordinates; ``complete`` says whether all corners are there).
Board frame: origin at the first inner corner, x along the pattern's columns, y along its rows, z = 0 on the board.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..kernels import render as K
from ..workspace import header, write_json
from . import appearance, scene as S
from .render import RayTable, camera_origin, camera_rotation, render_tables, world_to_camera

BOARD_HALF_THICKNESS = 0.002  # metres: the rendered board is a box this thick on each side of its mid-plane
FIELD = (0.03, 0.97)  # board centres from 3 % to 97 % of the annulus's angle range (the blind disc to the rim)
SPAN_DEG = (75.0, 105.0)  # angle the board's longer side subtends at the camera (before the tilt); see below
ORIENT_JITTER_DEG = 20.0  # the longer side runs azimuthally (across the radial line) within this angle
TILT_MAX_DEG = 65.0  # board normal up to this far from the line of sight
# Why these numbers. On these boards (exact corners + σ = 0.2 px noise, 9x6, 20 boards, the 1024 px hyperbolic
# preset) the fit reaches the maximum-likelihood optimum (plain least squares started at the truth lands on the same
# ray map), and what limits the ray error is the principal point: over a board that covers a narrow range of ray
# angles a pose rotation mimics a centre shift. Boards spanning 45–75° with a uniform in-plane rotation left the
# principal point at σ ≈ 0.21 px per axis: ray error RMS (after the best global rotation) 0.04° expected, above
# 0.05° on 2 of 10 seeds (scripts/calibration_figures.py). Boards spanning 75–105° with the longer side azimuthal
# bring σ to ≈ 0.10 px: 0.019° expected (linearised Cramér–Rao over random layouts); rendered seeds 0–19 give a
# median 0.016°, max 0.032° (Mei and Scaramuzza alike). Azimuthal boards also keep more corners inside the annulus
# than radial ones (27 % vs 6 % complete views at 70–100°; 22 % at 75–105°). The nearest board point stays
# ≥ 0.1 m from the viewpoint for 99 % of the views of a 0.6 m board.


def board_corners(pattern, square) -> np.ndarray:
    cols, rows = pattern
    jj, ii = np.mgrid[0:rows, 0:cols]
    return np.stack([ii.ravel() * square, jj.ravel() * square, np.zeros(cols * rows)], axis=1)


def _rodrigues(R: np.ndarray) -> np.ndarray:
    c = max(-1.0, min(1.0, (np.trace(R) - 1) / 2))
    a = math.acos(c)
    if a < 1e-9:
        return np.zeros(3)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if math.pi - a < 1e-6:
        # axis from the symmetric part
        w, V = np.linalg.eigh((R + np.eye(3)) / 2)
        ax = V[:, np.argmax(w)]
        return ax * a
    return v / (2 * math.sin(a)) * a


def random_board_pose(rng, camera, pattern, square, near_rim: bool, u: float | None = None):
    """World-frame board pose: (centre, axes rows ex, ey, n), with n facing the camera within ``TILT_MAX_DEG``.

    A calibration protocol rather than a random scatter: ``u`` in [0, 1) places the board centre along the field
    (angle from the axis, from just outside the blind disc to just inside the rim; the caller stratifies ``u``
    so the views cover the whole annulus), the distance makes the board span ``SPAN_DEG`` of the view (close
    boards constrain the ray map; far ones mostly the pose), the longer side runs azimuthally (within
    ``ORIENT_JITTER_DEG``; such boards keep more corners inside the annulus and pin the principal point better
    than radial ones) and the tilt goes up to ``TILT_MAX_DEG`` (tilted boards separate focal length, mirror
    parameter and distortion, which fronto-parallel ones let trade off)."""
    a_min = float(np.asarray(camera.ray_angle(np.array([max(camera.annulus[0], 1.0)]))).ravel()[0])
    a_max = float(np.asarray(camera.ray_angle(np.array([camera.annulus[1]]))).ravel()[0])
    span = a_max - a_min
    if near_rim:
        ang = rng.uniform(a_max - 0.08 * span, a_max)
    else:
        u = rng.uniform() if u is None else float(u)
        ang = a_min + span * (FIELD[0] + (FIELD[1] - FIELD[0]) * u)
    az = rng.uniform(0, 2 * math.pi)
    d_cam = np.array([math.sin(ang) * math.cos(az), math.sin(ang) * math.sin(az), math.cos(ang)])
    R = camera_rotation(camera.mount)
    d = R @ d_cam
    size = max(pattern) * square
    dist = size / (2 * math.tan(math.radians(rng.uniform(*SPAN_DEG)) / 2))
    c = camera_origin(camera) + d * dist
    n = -d  # faces the camera
    tilt = rng.uniform(0, math.radians(TILT_MAX_DEG))
    ref = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u_ax = np.cross(n, ref)
    u_ax /= np.linalg.norm(u_ax)
    v_ax = np.cross(n, u_ax)
    phi = rng.uniform(0, 2 * math.pi)
    t_axis = math.cos(phi) * u_ax + math.sin(phi) * v_ax
    n = n * math.cos(tilt) + t_axis * math.sin(tilt)
    n /= np.linalg.norm(n)
    # the longer side (ex, along the pattern's columns) across the radial line: the azimuthal direction at the
    # board centre, in the board plane, turned by up to ±ORIENT_JITTER_DEG, either way round
    tang = np.cross(R @ np.array([0.0, 0.0, 1.0]), d)
    tang -= (tang @ n) * n
    if np.linalg.norm(tang) < 1e-6:  # board centre on the optical axis: no azimuthal direction
        tang = np.cross(n, ref)
    tang /= np.linalg.norm(tang)
    rot = math.radians(rng.uniform(-ORIENT_JITTER_DEG, ORIENT_JITTER_DEG)) + (math.pi if rng.uniform() < 0.5 else 0.0)
    ex = math.cos(rot) * tang + math.sin(rot) * np.cross(n, tang)
    ex /= np.linalg.norm(ex)
    ey = np.cross(n, ex)
    return c, np.stack([ex, ey, n])


RIM_EVERY = 4  # every 4th view (v % 4 == 3) sits near the rim


def near_rim_view(v: int) -> bool:
    return v % RIM_EVERY == RIM_EVERY - 1


def stratified_positions(rng, n_views: int) -> np.ndarray:
    """One stratified ``u`` in [0, 1) per view that is not a rim view (in view order): one per stratum, shuffled."""
    n_inner = sum(1 for v in range(n_views) if not near_rim_view(v))
    return (rng.permutation(n_inner) + rng.uniform(size=n_inner)) / max(n_inner, 1)


def protocol_pose(rng, camera, pattern, square, v: int, strata: np.ndarray):
    """The world-frame pose (centre, axes) of view ``v`` of the protocol (``strata``: :func:`stratified_positions`)."""
    rim = near_rim_view(v)
    k = v - (v + 1) // RIM_EVERY  # index of v among the views that are not rim views
    return random_board_pose(rng, camera, pattern, square, rim, None if rim else strata[k])


def view_corners(camera, c, axes, pattern, square):
    """The corners of the board at world pose ``(c, axes)`` → (pixels (N, 2), seen (N,) = finite, inside the annulus
    and the image — occlusion is not checked —, R_bc, t_bc: board → camera frame, X_c = R_bc X_b + t_bc)."""
    cols, rows = pattern
    obj_pts = board_corners(pattern, square)
    ex, ey, n = axes
    # board frame: origin at the first inner corner
    origin_w = c + ex * (-(cols + 1) * square / 2 + square) + ey * (-(rows + 1) * square / 2 + square)
    corners_w = origin_w + obj_pts[:, :1] * ex + obj_pts[:, 1:2] * ey
    pix = camera.project(world_to_camera(camera, corners_w))
    ok = np.all(np.isfinite(pix), axis=1)
    ok[ok] = camera.in_annulus(pix[ok])
    ij = np.round(np.nan_to_num(pix)).astype(int)
    w, h = camera.image_size
    ok &= (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    R_wc = camera_rotation(camera.mount)
    R_bc = R_wc.T @ np.stack([ex, ey, n], axis=1)  # columns = board axes in world
    t_bc = R_wc.T @ (origin_w - camera_origin(camera))
    return pix, ok, R_bc, t_bc


def board_layout(camera, n_views: int, pattern, square, rng) -> list[dict]:
    """The protocol's views without rendering (for accuracy studies; the poses are drawn as :func:`render_boards`
    draws them, but its rng stream also feeds the rendering, so the draws differ): per view ``image_points``,
    ``object_points`` (corners inside the annulus and the image), ``R``, ``tvec`` (board → camera)."""
    obj_pts = board_corners(pattern, square)
    strata = stratified_positions(rng, n_views)
    out = []
    for v in range(n_views):
        c, axes = protocol_pose(rng, camera, pattern, square, v, strata)
        pix, ok, R_bc, t_bc = view_corners(camera, c, axes, pattern, square)
        out.append({"image_points": pix[ok], "object_points": obj_pts[ok], "R": R_bc, "tvec": t_bc,
                    "complete": bool(ok.all())})
    return out


def render_boards(camera, n_views: int, pattern, square, seed: int, out_dir: Path, cfg) -> dict:
    """Render ``n_views`` board images into ``out_dir``; write camera.yaml, boards.json and corners.json."""
    import cv2

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng([int(seed), 77])
    table = RayTable.build(camera, supersample=2, tile=cfg.tile)
    cols, rows = pattern
    nxs, nys = cols + 1, rows + 1
    margin = 0.6 * square
    look = appearance.random_look(rng, "visible", False, cfg)
    look = appearance.Look(**{**look.__dict__, "blur": min(look.blur, 0.6), "noise": min(look.noise, 0.012),
                              "contrast": max(look.contrast, 0.8), "vignetting": min(look.vignetting, 0.2)})
    room = S.random_room(rng, float(camera.height_m), camera.mount, 20.0)
    lights = S.random_lights(rng, room)
    room_arr, room_mat = S.pack_room(room, False)
    shade = appearance.shade_params(look)
    shade[3] = 0.0
    obj_pts = board_corners(pattern, square)
    views, cviews = [], []
    strata = stratified_positions(rng, n_views)
    for v in range(n_views):
        c, axes = protocol_pose(rng, camera, pattern, square, v, strata)
        mat = S.Material((0.04, 0.04, 0.04), (0.93, 0.93, 0.93), K.TEX_BOARD, square, 0.0,
                         extra=(float(nxs), float(nys)))
        # the board is a thin box; its face towards the camera lies on the plane of the true corners (a box
        # centred on that plane put the printed face BOARD_HALF_THICKNESS nearer the camera: a parallax of
        # 0.4–0.7 px between the rendered and the listed corners of close boards)
        n = np.asarray(axes[2], float)
        toward = 1.0 if float(np.dot(camera_origin(camera) - c, n)) >= 0.0 else -1.0
        prim = S.box(c - toward * BOARD_HALF_THICKNESS * n,
                     (nxs * square / 2 + margin, nys * square / 2 + margin, BOARD_HALF_THICKNESS), mat, axes=axes)
        prims = S.pack([([prim], 0, -1)], False)
        out = render_tables(table, prims, 0, room_arr, room_mat, lights, shade, np.zeros((0, 3)))
        img = appearance.finish(out.img, table.valid[::2, ::2], look, camera, rng)
        name = f"board_{v:03d}.png"
        cv2.imwrite(str(out_dir / name), img)
        pix, ok, R_bc, t_bc = view_corners(camera, c, axes, pattern, square)
        ij = np.round(np.nan_to_num(pix)).astype(int)
        ok[ok] = out.obj[ij[ok, 1], ij[ok, 0]] == 0  # and not occluded
        views.append({"image": name, "rvec": _rodrigues(R_bc).tolist(), "tvec": t_bc.tolist(),
                      "R": R_bc.tolist(), "complete": bool(ok.all()), "n_corners": int(ok.sum())})
        cviews.append({"image": name, "image_points": pix[ok].tolist(), "object_points": obj_pts[ok].tolist(),
                       "complete": bool(ok.all())})
    camera.save(out_dir / "camera.yaml")
    write_json(out_dir / "boards.json", {**header("omnitrack-boards"), "pattern": [cols, rows],
                                         "square": square, "frame": "board origin at the first inner corner; "
                                         "X_cam = R X_board + tvec (metres)", "views": views})
    write_json(out_dir / "corners.json", {**header("omnitrack-corners"), "image_size": list(camera.image_size),
                                          "pattern": [cols, rows], "square": square, "views": cviews})
    return {"views": n_views, "complete": int(sum(v["complete"] for v in views))}
