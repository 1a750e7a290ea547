"""Scenes: a room with textured floor/walls/ceiling, clutter, lights, and people; packed into the kernel's tables.

World frame: metres, origin on the floor below (ceiling mount) or at the foot of (floor mount) the camera, z up,
world x = camera x. Every object carries a visible material (colours + procedural texture) and a thermal one
(temperatures in °C), so one scene renders in either modality.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..kernels import render as K
from .people import Body, Part, pose_parts


@dataclass
class Material:
    c1: tuple  # rgb 0..1
    c2: tuple = (0.0, 0.0, 0.0)
    tex: int = K.TEX_FLAT
    p1: float = 1.0
    p2: float = 0.0
    t1: float = 20.0  # temperature of c1 (°C)
    t2: float | None = None  # temperature of c2 (default t1)
    extra: tuple = (0.0, 0.0)  # TEX_BOARD squares (nx, ny)


@dataclass
class Prim:
    kind: int  # K.PRIM_*
    a: np.ndarray
    b: np.ndarray | None = None  # capsule/cylinder end, or box half-extents
    radius: float = 0.0
    matrix: np.ndarray | None = None  # ellipsoid world→unit sphere, box rows = axes
    bound_c: np.ndarray | None = None
    bound_r: float = 0.0
    mat: Material | None = None


def ellipsoid(centre, axes, radii, mat) -> Prim:
    axes = np.asarray(axes, float)
    radii = np.asarray(radii, float)
    m = axes / radii[:, None]
    return Prim(K.PRIM_ELLIPSOID, np.asarray(centre, float), matrix=m, bound_c=np.asarray(centre, float),
                bound_r=float(radii.max()) * 1.0001, mat=mat)


def capsule(a, b, r, mat, flat=False) -> Prim:
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    return Prim(K.PRIM_CYLINDER if flat else K.PRIM_CAPSULE, a, b, float(r), bound_c=0.5 * (a + b),
                bound_r=0.5 * float(np.linalg.norm(b - a)) + r * 1.0001 + 1e-9, mat=mat)


def box(centre, half, mat, yaw=0.0, axes=None) -> Prim:
    if axes is None:
        c, s = math.cos(yaw), math.sin(yaw)
        axes = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    half = np.asarray(half, float)
    return Prim(K.PRIM_BOX, np.asarray(centre, float), half, matrix=np.asarray(axes, float),
                bound_c=np.asarray(centre, float), bound_r=float(np.linalg.norm(half)) * 1.0001, mat=mat)


@dataclass
class SceneObject:
    kind: str
    prims: list
    footprint: tuple  # (x, y, radius) keep-out circle on the floor
    shadow: bool = True


@dataclass
class Room:
    bounds: np.ndarray  # xmin, xmax, ymin, ymax, zmin, zmax
    floor: Material
    wall: Material
    ceiling: Material


@dataclass
class Scene:
    room: Room
    objects: list
    lights: np.ndarray  # (L, 4) x, y, z, intensity or (L, 8) + spot axis, exponent
    ambient: float
    falloff: float
    camera_pos: np.ndarray
    extra_prims: list = field(default_factory=list)  # markers, boards
    sun: np.ndarray = field(default_factory=lambda: np.zeros(4))  # direction towards the sun (3), intensity
    patches: list = field(default_factory=list)  # floor blobs (x, y, r, dx, dy, s): sunlight patches (s < 0)
    shadow: float = 0.0  # strength of the cast shadows of people / clutter (0 = contact shadows only)


def scene_shade(scene: Scene, look) -> np.ndarray:
    """The kernel's (8,) shade vector: the look's (ambient, k_view, falloff, blob) and the scene's sun."""
    from .appearance import shade_params

    return np.concatenate([shade_params(look)[:4], np.asarray(scene.sun, float)[:4]])


# --------------------------------------------------------------------------------------------------------------
# Random rooms and clutter
# --------------------------------------------------------------------------------------------------------------
WOODS = [(0.55, 0.38, 0.22), (0.7, 0.52, 0.32), (0.35, 0.22, 0.12), (0.82, 0.7, 0.52)]


def _jit(rng, c, amt=0.1):
    return tuple(float(v) for v in np.clip(np.asarray(c) * rng.uniform(1 - amt, 1 + amt, 3), 0.01, 1.0))


FLOOR_KINDS = ("tiles", "carpet", "planks", "concrete", "checks")
WALL_KINDS = ("paint", "noise", "panels", "tiles")


def random_room(rng: np.random.Generator, camera_height: float, mount: str, t_bg: float) -> Room:
    """A box room about the camera: floor (tiles, carpet, wood planks, concrete, chequered), walls (paint, noisy
    plaster, wood panelling, wall tiles) and a tiled ceiling."""
    hx = rng.uniform(3.0, 7.0)
    hy = rng.uniform(3.0, 7.0)
    ox = rng.uniform(-0.3, 0.3) * hx
    oy = rng.uniform(-0.3, 0.3) * hy
    if mount == "ceiling":
        zc = camera_height + rng.uniform(0.05, 0.35)
    else:
        zc = max(camera_height + 1.2, rng.uniform(2.5, 3.6))
    bounds = np.array([ox - hx, ox + hx, oy - hy, oy + hy, 0.0, zc])
    kind = FLOOR_KINDS[int(rng.choice(len(FLOOR_KINDS), p=[0.26, 0.22, 0.2, 0.2, 0.12]))]
    tf = t_bg + rng.uniform(-1.5, 0.5)
    if kind == "tiles":
        base = _jit(rng, rng.choice([0.85, 0.7, 0.6, 0.45, 0.3]) * np.ones(3), 0.15)
        floor = Material(base, _jit(rng, np.asarray(base) * rng.uniform(0.4, 0.8)), K.TEX_TILES,
                         rng.uniform(0.25, 0.7), rng.uniform(0.004, 0.02), tf, tf - 1.0)
    elif kind == "carpet":
        base = _jit(rng, [(0.35, 0.36, 0.38), (0.2, 0.24, 0.35), (0.45, 0.2, 0.18), (0.4, 0.33, 0.25),
                          (0.15, 0.15, 0.16), (0.5, 0.5, 0.48)][int(rng.integers(6))], 0.15)
        floor = Material(base, _jit(rng, np.asarray(base) * rng.uniform(0.3, 1.8)), K.TEX_CARPET,
                         rng.uniform(0.006, 0.03), rng.uniform(0.4, 1.0), tf, tf + 0.8)
    elif kind == "planks":
        w = WOODS[rng.integers(len(WOODS))]
        floor = Material(_jit(rng, w), _jit(rng, np.asarray(w) * 0.55), K.TEX_PLANKS, rng.uniform(0.09, 0.25),
                         0.0, tf, tf - 0.5)
    elif kind == "concrete":
        base = _jit(rng, rng.uniform(0.2, 0.75, 3), 0.1)
        floor = Material(base, _jit(rng, np.asarray(base) * rng.uniform(0.5, 1.4)), K.TEX_NOISE,
                         rng.uniform(0.05, 0.6), rng.uniform(0.3, 1.0), tf, t_bg + 1.5)
    else:
        c1 = _jit(rng, rng.uniform(0.5, 0.95) * np.ones(3), 0.1)
        floor = Material(c1, _jit(rng, rng.uniform(0.05, 0.5, 3)), K.TEX_CHECKS, rng.uniform(0.25, 0.6),
                         rng.uniform(0.5, 1.0), tf, tf - 0.7)
    wc = _jit(rng, rng.uniform(0.45, 0.95) * np.ones(3) * rng.uniform(0.8, 1.0, 3), 0.05)
    wk = WALL_KINDS[int(rng.integers(len(WALL_KINDS)))]
    tw = t_bg + rng.uniform(-0.5, 1.5)
    if wk == "paint":
        wall = Material(wc, _jit(rng, np.asarray(wc) * 0.9), K.TEX_NOISE, 1.5, 0.1, tw, tw + 0.5)
    elif wk == "noise":
        wall = Material(wc, _jit(rng, np.asarray(wc) * 0.8), K.TEX_NOISE, rng.uniform(0.3, 1.5),
                        rng.uniform(0.1, 0.6), tw, t_bg + 2.0)
    elif wk == "panels":
        w = WOODS[rng.integers(len(WOODS))]
        wall = Material(_jit(rng, w), _jit(rng, np.asarray(w) * 0.6), K.TEX_PLANKS, rng.uniform(0.12, 0.4), 0.0,
                        tw, tw - 0.3)
    else:
        wall = Material(wc, _jit(rng, np.asarray(wc) * rng.uniform(0.5, 0.85)), K.TEX_TILES,
                        rng.uniform(0.1, 0.3), rng.uniform(0.003, 0.01), tw, tw - 0.5)
    cc = _jit(rng, rng.uniform(0.7, 0.95) * np.ones(3), 0.05)
    ceiling = Material(cc, _jit(rng, np.asarray(cc) * 0.75), K.TEX_TILES, rng.uniform(0.5, 1.2), 0.015,
                       t_bg + rng.uniform(0.0, 2.0), t_bg + 1.0)
    return Room(bounds, floor, wall, ceiling)


def _place(rng, room: Room, keepout: list, radius: float, near_wall=False, min_r=0.8):
    b = room.bounds
    for _ in range(100):
        if near_wall:
            side = rng.integers(4)
            if side < 2:
                x = b[side] + (radius + 0.02) * (1 if side == 0 else -1)
                y = rng.uniform(b[2] + radius, b[3] - radius)
            else:
                y = b[side] + (radius + 0.02) * (1 if side == 2 else -1)
                x = rng.uniform(b[0] + radius, b[1] - radius)
        else:
            x = rng.uniform(b[0] + radius + 0.2, b[1] - radius - 0.2)
            y = rng.uniform(b[2] + radius + 0.2, b[3] - radius - 0.2)
        if math.hypot(x, y) < min_r + radius:
            continue
        if all(math.hypot(x - kx, y - ky) > radius + kr + 0.3 for kx, ky, kr in keepout):
            return x, y
    return None


def random_clutter(rng: np.random.Generator, room: Room, n: int, t_bg: float) -> list[SceneObject]:
    objs: list[SceneObject] = []
    keep: list = []
    zc = room.bounds[5]
    kinds = ["pillar", "coat_stand", "door", "cupboard", "chair", "table", "plant", "radiator", "bin", "poster",
             "desk", "shelf", "counter", "mat", "marking", "screen", "boxes"]
    weights = np.array([0.7, 0.8, 0.8, 0.8, 1.5, 0.9, 0.9, 0.5, 0.5, 1.3, 1.3, 0.9, 0.9, 0.9, 0.8, 0.7, 0.7])
    for _ in range(n):
        kind = kinds[rng.choice(len(kinds), p=weights / weights.sum())]
        prims = []
        wood = Material(_jit(rng, WOODS[rng.integers(len(WOODS))]), _jit(rng, (0.3, 0.2, 0.1)), K.TEX_NOISE,
                        rng.uniform(0.05, 0.3), 0.5, t_bg + rng.uniform(-1, 1))
        metal = Material(_jit(rng, rng.uniform(0.1, 0.8) * np.ones(3), 0.2), t1=t_bg + rng.uniform(-2, 0.5))
        paint = Material(_jit(rng, rng.uniform(0.1, 0.95, 3)), t1=t_bg + rng.uniform(-1, 1))
        yaw = rng.uniform(0, 2 * math.pi)
        if kind == "pillar":
            r = rng.uniform(0.15, 0.35)
            at = _place(rng, room, keep, r)
            if at is None:
                continue
            x, y = at
            mat = Material(_jit(rng, rng.uniform(0.5, 0.9) * np.ones(3)), _jit(rng, (0.4, 0.4, 0.4)), K.TEX_NOISE,
                           0.5, 0.3, t_bg + rng.uniform(-0.5, 1.0))
            if rng.random() < 0.5:
                prims.append(capsule((x, y, 0.0), (x, y, zc), r, mat, flat=True))
            else:
                prims.append(box((x, y, zc / 2), (r, r, zc / 2), mat, yaw))
            fr = r
        elif kind == "coat_stand":
            at = _place(rng, room, keep, 0.35)
            if at is None:
                continue
            x, y = at
            hgt = rng.uniform(1.65, 1.9)
            prims.append(capsule((x, y, 0.0), (x, y, 0.03), 0.25, metal, flat=True))
            prims.append(capsule((x, y, 0.0), (x, y, hgt), 0.02, metal, flat=True))
            for k in range(int(rng.integers(0, 4))):
                a = yaw + k * 2.1
                top = np.array([x + 0.12 * math.cos(a), y + 0.12 * math.sin(a), hgt - 0.1])
                coat = Material(_jit(rng, rng.uniform(0.05, 0.8, 3)), t1=t_bg + rng.uniform(0.0, 2.5))
                ln = rng.uniform(0.5, 1.0)
                prims.append(ellipsoid(top - np.array([0, 0, ln / 2]), np.eye(3),
                                       (rng.uniform(0.1, 0.18), rng.uniform(0.12, 0.2), ln / 2), coat))
            fr = 0.35
        elif kind == "door":
            b = room.bounds
            side = rng.integers(4)
            w = rng.uniform(0.8, 1.0)
            hgt = min(rng.uniform(2.0, 2.2), zc - 0.02)
            if side < 2:
                x = b[side] + (0.03 if side == 0 else -0.03)
                y = rng.uniform(b[2] + 0.6, b[3] - 0.6)
                half = (0.03, w / 2, hgt / 2)
            else:
                y = b[side] + (0.03 if side == 2 else -0.03)
                x = rng.uniform(b[0] + 0.6, b[1] - 0.6)
                half = (w / 2, 0.03, hgt / 2)
            prims.append(box((x, y, hgt / 2), half, wood))
            fr = 0.0
        elif kind == "cupboard":
            w = rng.uniform(0.5, 1.2)
            d = rng.uniform(0.35, 0.6)
            hgt = min(rng.uniform(1.4, 2.2), zc - 0.05)
            at = _place(rng, room, keep, max(w, d) / 2, near_wall=rng.random() < 0.6)
            if at is None:
                continue
            x, y = at
            mat = wood if rng.random() < 0.5 else paint
            if rng.random() < 0.25:
                mat = Material(mat.c1, mat.c2, mat.tex, mat.p1, mat.p2, t_bg + rng.uniform(4, 10))  # warm electronics
            prims.append(box((x, y, hgt / 2), (w / 2, d / 2, hgt / 2), mat, yaw))
            fr = max(w, d) / 2
        elif kind in ("chair", "table"):
            if kind == "chair":
                w, d, zt, th = 0.45, 0.45, rng.uniform(0.42, 0.48), 0.05
            else:
                w, d, zt, th = rng.uniform(0.8, 1.8), rng.uniform(0.6, 0.9), rng.uniform(0.7, 0.76), 0.04
            at = _place(rng, room, keep, math.hypot(w, d) / 2)
            if at is None:
                continue
            x, y = at
            c, s = math.cos(yaw), math.sin(yaw)
            top_mat = wood if rng.random() < 0.6 else paint
            prims.append(box((x, y, zt - th / 2), (w / 2, d / 2, th / 2), top_mat, yaw))
            for sx in (-1, 1):
                for sy in (-1, 1):
                    lx = sx * (w / 2 - 0.04)
                    ly = sy * (d / 2 - 0.04)
                    px, py = x + c * lx - s * ly, y + s * lx + c * ly
                    prims.append(capsule((px, py, 0.0), (px, py, zt - th), 0.02, metal, flat=True))
            if kind == "chair":
                bx, by = x - s * (d / 2 - 0.03), y + c * (d / 2 - 0.03)
                prims.append(box((bx, by, zt + 0.22), (w / 2, 0.025, 0.22), top_mat, yaw))
            fr = math.hypot(w, d) / 2
        elif kind == "plant":
            r = rng.uniform(0.13, 0.25)
            at = _place(rng, room, keep, r + 0.2)
            if at is None:
                continue
            x, y = at
            ph = rng.uniform(0.25, 0.5)
            pot = Material(_jit(rng, rng.choice([0.2, 0.6, 0.9]) * np.array([0.9, 0.55, 0.4])),
                           t1=t_bg + rng.uniform(-1, 0.5))
            prims.append(capsule((x, y, 0.0), (x, y, ph), r, pot, flat=True))
            leaf = Material(_jit(rng, (0.15, 0.45, 0.15), 0.3), _jit(rng, (0.05, 0.25, 0.05)), K.TEX_NOISE,
                            0.05, 1.0, t_bg + rng.uniform(-2.5, -0.5))
            top = ph
            for k in range(int(rng.integers(1, 4))):
                rr = rng.uniform(0.18, 0.35)
                zz = top + rr * rng.uniform(0.6, 1.0)
                off = rng.normal(0, 0.06, 2)
                prims.append(ellipsoid((x + off[0], y + off[1], zz), np.eye(3), (rr, rr * rng.uniform(0.8, 1.2),
                                                                                   rr * rng.uniform(0.9, 1.5)), leaf))
                top = zz + rr * 0.5
            fr = r + 0.2
        elif kind == "radiator":
            at = _place(rng, room, keep, 0.5, near_wall=True)
            if at is None:
                continue
            x, y = at
            mat = Material(_jit(rng, (0.9, 0.9, 0.88)), _jit(rng, (0.6, 0.6, 0.6)), K.TEX_STRIPES, 0.05, 0.3,
                           t_bg + rng.uniform(12, 25), t_bg + rng.uniform(8, 20))
            # orient along the nearest wall
            b = room.bounds
            along_x = min(abs(y - b[2]), abs(y - b[3])) < min(abs(x - b[0]), abs(x - b[1]))
            prims.append(box((x, y, 0.45), (0.5, 0.05, 0.3) if along_x else (0.05, 0.5, 0.3), mat))
            fr = 0.5
        elif kind == "poster":
            # flat wall items: posters, whiteboards, windows (bright in visible light, cold in thermal)
            b = room.bounds
            side = rng.integers(4)
            w = rng.uniform(0.4, 1.8)
            hgt = rng.uniform(0.4, 1.2)
            zc_ = min(rng.uniform(1.1, 1.8), zc - hgt / 2 - 0.05)
            style = rng.integers(4)
            if style == 3:  # printed poster / notice: text-like content
                mat = Material(_jit(rng, rng.uniform(0.6, 1.0, 3)), _jit(rng, rng.uniform(0.0, 0.5, 3)), K.TEX_TEXT,
                               rng.uniform(0.02, 0.08), rng.uniform(0.3, 0.7), t_bg + rng.uniform(-0.3, 0.3),
                               t_bg + rng.uniform(-0.3, 0.3))
            elif style == 0:
                mat = Material(_jit(rng, rng.uniform(0.05, 0.95, 3)), _jit(rng, rng.uniform(0.05, 0.95, 3)),
                               int(rng.choice([K.TEX_STRIPES, K.TEX_NOISE, K.TEX_PLAID])), rng.uniform(0.05, 0.3),
                               0.5, t_bg + rng.uniform(-0.3, 0.3))
            elif style == 1:
                mat = Material(_jit(rng, (0.95, 0.95, 0.95), 0.03), t1=t_bg + rng.uniform(-0.3, 0.3))
            else:
                mat = Material(_jit(rng, (0.9, 0.95, 1.0), 0.05), _jit(rng, (0.6, 0.7, 0.8)), K.TEX_NOISE, 1.0, 0.4,
                               t_bg + rng.uniform(-8.0, -3.0))
                mat = Material(tuple(min(1.0, 1.4 * c) for c in mat.c1), mat.c2, mat.tex, mat.p1, mat.p2, mat.t1)
            if side < 2:
                x = b[side] + (0.01 if side == 0 else -0.01)
                y = rng.uniform(b[2] + w / 2 + 0.1, b[3] - w / 2 - 0.1)
                half = (0.01, w / 2, hgt / 2)
            else:
                y = b[side] + (0.01 if side == 2 else -0.01)
                x = rng.uniform(b[0] + w / 2 + 0.1, b[1] - w / 2 - 0.1)
                half = (w / 2, 0.01, hgt / 2)
            prims.append(box((x, y, zc_), half, mat))
            objs.append(SceneObject(kind, prims, (x, y, 0.0), shadow=False))
            continue
        elif kind == "desk":
            # desk / table with a monitor (warm, bright text-like screen), papers and a keyboard
            w, d, zt = rng.uniform(1.0, 1.8), rng.uniform(0.6, 0.85), rng.uniform(0.71, 0.76)
            at = _place(rng, room, keep, math.hypot(w, d) / 2, near_wall=rng.random() < 0.4)
            if at is None:
                continue
            x, y = at
            c, s_ = math.cos(yaw), math.sin(yaw)
            ex, ey = np.array([c, s_, 0.0]), np.array([-s_, c, 0.0])
            top_mat = wood if rng.random() < 0.6 else Material(_jit(rng, rng.uniform(0.3, 0.95) * np.ones(3)),
                                                               t1=t_bg + rng.uniform(-1, 1))
            prims.append(box((x, y, zt - 0.02), (w / 2, d / 2, 0.02), top_mat, yaw))
            if rng.random() < 0.5:  # a modesty panel instead of legs at the back
                prims.append(box(np.array([x, y, (zt - 0.04) / 2]) + ey * (d / 2 - 0.02),
                                 (w / 2 - 0.02, 0.01, (zt - 0.04) / 2), top_mat, yaw))
            for sx in (-1, 1):
                for sy in (-1, 1):
                    pxy = np.array([x, y, 0.0]) + ex * sx * (w / 2 - 0.05) + ey * sy * (d / 2 - 0.05)
                    prims.append(capsule(pxy, pxy + np.array([0, 0, zt - 0.04]), 0.022, metal, flat=True))
            for _m in range(int(rng.integers(0, 3))):
                mc = np.array([x, y, zt]) + ex * rng.uniform(-w / 2 + 0.3, w / 2 - 0.3) + ey * (d / 2 - 0.15)
                sw, sh = rng.uniform(0.22, 0.35), rng.uniform(0.15, 0.22)
                scr = Material(_jit(rng, (0.75, 0.82, 0.95), 0.2), _jit(rng, (0.1, 0.12, 0.2)), K.TEX_TEXT,
                               rng.uniform(0.012, 0.03), rng.uniform(0.3, 0.8), t_bg + rng.uniform(6, 15),
                               t_bg + rng.uniform(5, 12))
                prims.append(box(mc + np.array([0, 0, 0.1 + sh]), (sw, 0.02, sh), scr, yaw))
                prims.append(box(mc + np.array([0, 0, 0.05]), (0.04, 0.04, 0.05), metal, yaw))
            paper = Material((0.95, 0.95, 0.93), (0.15, 0.15, 0.2), K.TEX_TEXT, rng.uniform(0.008, 0.015), 0.5,
                             t_bg)
            for _p in range(int(rng.integers(0, 4))):
                pc = np.array([x, y, zt + 0.002]) + ex * rng.uniform(-w / 2 + 0.2, w / 2 - 0.2) \
                    + ey * rng.uniform(-d / 2 + 0.15, d / 2 - 0.25)
                prims.append(box(pc, (0.105, 0.15, 0.002), paper, yaw + rng.uniform(-0.5, 0.5)))
            if rng.random() < 0.5:
                kb = np.array([x, y, zt + 0.012]) + ey * (d / 2 - 0.4)
                prims.append(box(kb, (0.22, 0.07, 0.012), Material(_jit(rng, rng.choice([0.1, 0.85]) * np.ones(3)),
                                                                     t1=t_bg + 1.0), yaw))
            fr = math.hypot(w, d) / 2
        elif kind == "shelf":
            # open shelving unit: sides, shelves, and items of many colours
            w, d = rng.uniform(0.8, 1.6), rng.uniform(0.3, 0.45)
            hgt = min(rng.uniform(1.2, 2.1), zc - 0.05)
            at = _place(rng, room, keep, max(w, d) / 2, near_wall=rng.random() < 0.7)
            if at is None:
                continue
            x, y = at
            c, s_ = math.cos(yaw), math.sin(yaw)
            ex, ey = np.array([c, s_, 0.0]), np.array([-s_, c, 0.0])
            frame = wood if rng.random() < 0.5 else metal
            for sx in (-1, 1):
                prims.append(box(np.array([x, y, hgt / 2]) + ex * sx * (w / 2 - 0.01), (0.01, d / 2, hgt / 2),
                                 frame, yaw))
            n_sh = int(rng.integers(3, 6))
            for k in range(n_sh):
                zz = 0.05 + k * (hgt - 0.07) / (n_sh - 1)
                prims.append(box((x, y, zz), (w / 2, d / 2, 0.012), frame, yaw))
                if k < n_sh - 1:
                    u = -w / 2 + 0.04
                    while u < w / 2 - 0.1 and rng.random() < 0.85:
                        bw = rng.uniform(0.03, 0.2)
                        bh = rng.uniform(0.08, 0.8 * (hgt - 0.07) / (n_sh - 1))
                        it = Material(_jit(rng, rng.uniform(0.05, 0.95, 3)), t1=t_bg + rng.uniform(-0.5, 0.5))
                        prims.append(box(np.array([x, y, zz + 0.012 + bh / 2]) + ex * (u + bw / 2),
                                         (bw / 2, d / 2 * rng.uniform(0.6, 0.95), bh / 2), it, yaw))
                        u += bw + rng.uniform(0.0, 0.1)
            fr = max(w, d) / 2
        elif kind == "counter":
            # exhibition stand / reception counter: a printed front panel and a light top
            w, d = rng.uniform(1.0, 2.4), rng.uniform(0.5, 0.8)
            hgt = rng.uniform(0.9, 1.15)
            at = _place(rng, room, keep, math.hypot(w, d) / 2)
            if at is None:
                continue
            x, y = at
            front = Material(_jit(rng, rng.uniform(0.05, 0.95, 3)), _jit(rng, rng.uniform(0.05, 0.95, 3)),
                             int(rng.choice([K.TEX_TEXT, K.TEX_STRIPES, K.TEX_CHECKS])), rng.uniform(0.05, 0.25),
                             rng.uniform(0.4, 0.9), t_bg + rng.uniform(-0.5, 0.5))
            prims.append(box((x, y, hgt / 2), (w / 2, d / 2, hgt / 2), front, yaw))
            prims.append(box((x, y, hgt + 0.02), (w / 2 + 0.03, d / 2 + 0.03, 0.02),
                             Material(_jit(rng, rng.uniform(0.6, 0.95) * np.ones(3)), t1=t_bg), yaw))
            if rng.random() < 0.5:  # a sign on a pole
                prims.append(capsule((x, y, hgt), (x, y, hgt + 0.9), 0.02, metal, flat=True))
                prims.append(box((x, y, hgt + 0.9), (0.5, 0.01, 0.25), front, yaw))
            fr = math.hypot(w, d) / 2
        elif kind == "mat":
            # flat on the floor: patterned mat, rug or painted area (no keep-out; people walk over it)
            w, d = rng.uniform(0.6, 3.0), rng.uniform(0.5, 2.0)
            b = room.bounds
            x = rng.uniform(b[0] + w / 2, b[1] - w / 2) if b[1] - b[0] > w else 0.5 * (b[0] + b[1])
            y = rng.uniform(b[2] + d / 2, b[3] - d / 2) if b[3] - b[2] > d else 0.5 * (b[2] + b[3])
            mat = Material(_jit(rng, rng.uniform(0.05, 0.9, 3)), _jit(rng, rng.uniform(0.05, 0.9, 3)),
                           int(rng.choice([K.TEX_CHECKS, K.TEX_STRIPES, K.TEX_CARPET, K.TEX_PLAID, K.TEX_TEXT,
                                           K.TEX_FLAT])), rng.uniform(0.05, 0.3), rng.uniform(0.4, 1.0),
                           t_bg + rng.uniform(-0.8, 0.8), t_bg + rng.uniform(-0.8, 0.8))
            if mat.tex == K.TEX_STRIPES:  # stripes along z would be invisible on a flat mat: use checks
                mat = Material(mat.c1, mat.c2, K.TEX_CHECKS, mat.p1, mat.p2, mat.t1, mat.t2)
            prims.append(box((x, y, 0.003), (w / 2, d / 2, 0.003), mat, yaw))
            objs.append(SceneObject(kind, prims, (x, y, 0.0), shadow=False))
            continue
        elif kind == "marking":
            # floor tape / painted lines: a few long thin strips (one colour), parallel or at right angles
            b = room.bounds
            col = Material(_jit(rng, [(0.95, 0.8, 0.1), (0.95, 0.95, 0.95), (0.8, 0.15, 0.1), (0.1, 0.5, 0.2),
                                      (0.1, 0.1, 0.1)][int(rng.integers(5))], 0.1), t1=t_bg + rng.uniform(-0.5, 0.5))
            x0, y0 = rng.uniform(b[0] + 0.5, b[1] - 0.5), rng.uniform(b[2] + 0.5, b[3] - 0.5)
            wid = rng.uniform(0.03, 0.1)
            for k in range(int(rng.integers(1, 4))):
                ln = rng.uniform(0.8, 4.0)
                yy = yaw + (math.pi / 2 if rng.random() < 0.4 else 0.0)
                off = k * rng.uniform(0.3, 1.5)
                cx, cy = x0 - math.sin(yaw) * off, y0 + math.cos(yaw) * off
                prims.append(box((cx, cy, 0.002), (ln / 2, wid / 2, 0.002), col, yy))
            objs.append(SceneObject(kind, prims, (x0, y0, 0.0), shadow=False))
            continue
        elif kind == "screen":
            # wall-mounted display or projection: dark frame, bright text-like content, warm in thermal
            b = room.bounds
            side = rng.integers(4)
            w = rng.uniform(0.6, 2.2)
            hgt = w * rng.uniform(0.5, 0.65)
            zc_ = min(rng.uniform(1.2, 2.0), zc - hgt / 2 - 0.05)
            scr = Material(_jit(rng, rng.uniform(0.4, 1.0, 3)), _jit(rng, rng.uniform(0.0, 0.5, 3)), K.TEX_TEXT,
                           rng.uniform(0.03, 0.1), rng.uniform(0.3, 0.8), t_bg + rng.uniform(5, 14),
                           t_bg + rng.uniform(4, 10))
            scr = Material(tuple(min(1.0, 1.3 * v) for v in scr.c1), scr.c2, scr.tex, scr.p1, scr.p2, scr.t1, scr.t2)
            if side < 2:
                x = b[side] + (0.03 if side == 0 else -0.03)
                y = rng.uniform(b[2] + w / 2 + 0.1, b[3] - w / 2 - 0.1)
                half, fh = (0.02, w / 2, hgt / 2), (0.025, w / 2 + 0.04, hgt / 2 + 0.04)
            else:
                y = b[side] + (0.03 if side == 2 else -0.03)
                x = rng.uniform(b[0] + w / 2 + 0.1, b[1] - w / 2 - 0.1)
                half, fh = (w / 2, 0.02, hgt / 2), (w / 2 + 0.04, 0.025, hgt / 2 + 0.04)
            prims.append(box((x, y, zc_), half, scr))
            prims.append(box((x + (0.01 if side == 1 else -0.01 if side == 0 else 0.0),
                              y + (0.01 if side == 3 else -0.01 if side == 2 else 0.0), zc_), fh,
                             Material((0.04, 0.04, 0.05), t1=t_bg + 2.0)))
            objs.append(SceneObject(kind, prims, (x, y, 0.0), shadow=False))
            continue
        elif kind == "boxes":
            # a stack of cardboard boxes / crates
            at = _place(rng, room, keep, 0.45)
            if at is None:
                continue
            x, y = at
            z = 0.0
            card = Material(_jit(rng, (0.65, 0.5, 0.32), 0.15), _jit(rng, (0.45, 0.33, 0.2)), K.TEX_NOISE, 0.2, 0.4,
                            t_bg + rng.uniform(-0.5, 0.5))
            for k in range(int(rng.integers(1, 4))):
                hw = rng.uniform(0.15, 0.35)
                hd = rng.uniform(0.15, 0.3)
                hh = rng.uniform(0.08, 0.25)
                prims.append(box((x + rng.normal(0, 0.04), y + rng.normal(0, 0.04), z + hh), (hw, hd, hh), card,
                                 yaw + rng.normal(0, 0.3)))
                z += 2 * hh
            fr = 0.45
        else:  # bin / low box
            r = rng.uniform(0.12, 0.22)
            at = _place(rng, room, keep, r)
            if at is None:
                continue
            x, y = at
            prims.append(capsule((x, y, 0.0), (x, y, rng.uniform(0.3, 0.7)), r, paint, flat=True))
            fr = r
        keep.append((x, y, fr))
        objs.append(SceneObject(kind, prims, (x, y, fr), shadow=kind not in ("door", "radiator")))
    return objs


def random_lights(rng: np.random.Generator, room: Room) -> np.ndarray:
    """Ceiling lights (L, 8): omni lights and, with probability 0.35 each, spotlights pointing down (at a random
    tilt) with a cone exponent of 4–40 — pools of light and dark corners."""
    b = room.bounds
    n = int(rng.integers(1, 5))
    out = np.zeros((n, 8))
    for k in range(n):
        out[k, :4] = (rng.uniform(b[0] + 0.5, b[1] - 0.5), rng.uniform(b[2] + 0.5, b[3] - 0.5), b[5] - 0.05,
                      rng.uniform(0.4, 1.1) / math.sqrt(n))
        if rng.random() < 0.35:
            tilt = rng.uniform(0.0, 0.6)
            az = rng.uniform(0, 2 * math.pi)
            out[k, 4:7] = (math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), -math.cos(tilt))
            out[k, 7] = rng.uniform(4.0, 40.0)
            out[k, 3] *= rng.uniform(1.5, 3.5)
    return out


def random_sun(rng: np.random.Generator, room: Room) -> tuple[np.ndarray, list, float]:
    """Directional light through windows (visible only): (sun (4,) = direction towards the sun + intensity,
    sunlight patches on the floor as blobs with negative strength, cast-shadow strength). About half the rooms
    get a sun; the others only cast shadows away from their ceiling lights."""
    shadow = float(rng.uniform(0.3, 0.85))
    if rng.random() < 0.5:
        return np.zeros(4), [], shadow
    elev = rng.uniform(0.35, 1.1)
    az = rng.uniform(0, 2 * math.pi)
    d = np.array([math.cos(elev) * math.cos(az), math.cos(elev) * math.sin(az), math.sin(elev)])
    sun = np.array([d[0], d[1], d[2], rng.uniform(0.3, 1.0)])
    b = room.bounds
    patches = []
    # patches lie on the floor in front of the wall facing the sun, stretched away from it
    hl = 1.0 / math.tan(elev)
    for _ in range(int(rng.integers(1, 4))):
        t = rng.uniform(0.15, 0.85)
        if abs(d[0]) > abs(d[1]):
            wx = b[1] if d[0] > 0 else b[0]
            x0, y0 = wx - np.sign(d[0]) * 0.3, b[2] + t * (b[3] - b[2])
        else:
            wy = b[3] if d[1] > 0 else b[2]
            x0, y0 = b[0] + t * (b[1] - b[0]), wy - np.sign(d[1]) * 0.3
        ln = min(4.0, hl * rng.uniform(0.8, 2.0))
        patches.append((x0, y0, rng.uniform(0.3, 0.7), -d[0] / max(math.cos(elev), 1e-3) * ln,
                        -d[1] / max(math.cos(elev), 1e-3) * ln, -rng.uniform(0.4, 1.2)))
    return sun, patches, shadow


# --------------------------------------------------------------------------------------------------------------
# People → primitives
# --------------------------------------------------------------------------------------------------------------
def person_prims(body: Body, parts: list[Part]) -> list[Prim]:
    """Primitives of a posed person, one per part, with the part's visible and thermal material."""
    ts = body.temp_skin
    tc = body.temp_cloth
    t_hair = ts - 4.0 if body.temp_hair is None else body.temp_hair
    t_coat = tc - 3.0 if body.temp_coat is None else body.temp_coat
    t_bag = 22.0 if body.temp_bag is None else body.temp_bag
    coat = tuple(body.top if body.coat is None else body.coat)
    top = Material(tuple(body.top), tuple(body.top2), body.top_tex, body.top_period, 0.5, tc, tc - 0.8)
    if body.top_tex == K.TEX_PRINT:
        top = Material(tuple(body.top), tuple(body.top2), K.TEX_PRINT, body.top_period * 0.7, 0.6, tc, tc - 0.8)
    b2 = tuple(body.bottom if body.bottom2 is None else body.bottom2)
    bottom = Material(tuple(body.bottom), b2, body.bottom_tex, max(body.top_period, 0.06), 0.35, tc - 1.0,
                      tc - 1.5)
    hair = Material(tuple(body.hair), tuple(np.asarray(body.hair) * 0.7), K.TEX_NOISE, 0.05, 0.6, t_hair)
    bag = Material(tuple(body.top2 if body.bag_colour is None else body.bag_colour), t1=t_bag)
    item_c = tuple(body.top2 if body.item_colour is None else body.item_colour)
    mats = {
        "neck": Material(tuple(body.skin), t1=ts - 0.5),
        "hand_l": Material(tuple(body.skin), t1=ts - 1.0),
        "hand_r": Material(tuple(body.skin), t1=ts - 1.0),
        "torso": top, "upper_arm_l": top, "upper_arm_r": top, "lower_arm_l": top, "lower_arm_r": top,
        "pelvis": bottom,
        "hair": hair,
        "hat_brim": Material(tuple(body.hair if body.hat is None else body.hat), t1=t_hair - 1.0),
        "hat": Material(tuple(body.hair if body.hat is None else body.hat), t1=t_hair - 1.0),
        "coat": Material(coat, tuple(np.asarray(coat) * 0.8), K.TEX_NOISE, 0.3, 0.3, t_coat, t_coat - 0.5),
        "skirt": top if body.outfit == "dress" else bottom,
        "backpack": bag, "bag": bag,
        "strap": Material(tuple(np.asarray(bag.c1) * 0.7), t1=t_bag),
        "item": Material(item_c, t1=t_bag),
        "phone": Material((0.05, 0.05, 0.06), t1=t_bag + 4.0),
    }
    if body.outfit in ("skirt", "dress"):  # bare legs or tights below the hem
        legs = Material(tuple(body.skin) if body.pid % 3 else (0.06, 0.06, 0.07), t1=ts - 2.5)
        mats["lower_leg_l"] = mats["lower_leg_r"] = legs
    if body.outfit == "coat":
        cm = Material(coat, tuple(np.asarray(coat) * 0.8), K.TEX_NOISE, 0.3, 0.3, t_coat, t_coat - 0.5)
        for k in ("upper_arm_l", "upper_arm_r", "lower_arm_l", "lower_arm_r"):
            mats[k] = cm
    out = []
    for p in parts:
        if p.name == "head":
            mat = Material(tuple(body.skin), tuple(body.hair), K.TEX_SPLIT, p.extra["hair_z"], 0.0, ts, t_hair)
        elif p.name.startswith("foot"):
            mat = Material(tuple(body.shoes), t1=tc - 3.0)
        else:
            mat = mats.get(p.name, bottom)  # legs: trousers
        if p.kind == "ellipsoid":
            out.append(ellipsoid(p.a, p.axes, p.radii, mat))
        elif p.kind == "box":
            out.append(box(p.a, p.radii, mat, axes=p.axes))
        else:
            out.append(capsule(p.a, p.b, p.radius, mat, flat=p.kind == "cylinder"))
    return out


# --------------------------------------------------------------------------------------------------------------
# Packing for the kernel
# --------------------------------------------------------------------------------------------------------------
def _mat_row(m: Material, thermal: bool):
    if thermal:
        t2 = m.t1 if m.t2 is None else m.t2
        return (m.t1, m.t1, m.t1), (t2, t2, t2)
    return tuple(m.c1), tuple(m.c2)


def pack(groups: list[tuple[list[Prim], int, int]], thermal: bool) -> np.ndarray:
    """``groups`` = [(prims, object index, person index or −1)] → the kernel's (N, NCOL) table."""
    rows = []
    for prims, oi, pi in groups:
        for p in prims:
            r = np.zeros(K.NCOL)
            r[K.C_TYPE] = p.kind
            r[K.C_OBJ] = oi
            r[K.C_PID] = pi
            r[K.C_P0:K.C_P0 + 3] = p.a
            if p.b is not None:
                r[K.C_P1:K.C_P1 + 3] = p.b
            r[K.C_RAD] = p.radius
            if p.matrix is not None:
                r[K.C_M:K.C_M + 9] = np.asarray(p.matrix).ravel()
            c1, c2 = _mat_row(p.mat, thermal)
            r[K.C_COL1:K.C_COL1 + 3] = c1
            r[K.C_COL2:K.C_COL2 + 3] = c2
            r[K.C_TEX] = p.mat.tex
            r[K.C_TP1] = p.mat.p1
            r[K.C_TP2] = p.mat.p2
            r[K.C_BC:K.C_BC + 3] = p.bound_c
            r[K.C_BR] = p.bound_r
            r[K.C_X0], r[K.C_X1] = p.mat.extra
            rows.append(r)
    return np.asarray(rows, dtype=np.float64).reshape(-1, K.NCOL)


def pack_room(room: Room, thermal: bool) -> tuple[np.ndarray, np.ndarray]:
    mats = np.zeros((3, 9))
    for k, m in enumerate((room.floor, room.wall, room.ceiling)):
        c1, c2 = _mat_row(m, thermal)
        mats[k, 0:3] = c1
        mats[k, 3:6] = c2
        mats[k, 6] = m.tex
        mats[k, 7] = m.p1
        mats[k, 8] = m.p2
    return np.asarray(room.bounds, float), mats


def _shadow_dirs(scene: Scene) -> list:
    """Cast-shadow sources: the sun (fixed direction), else the brightest ceiling light (direction per object)."""
    if scene.shadow <= 0:
        return []
    if scene.sun[3] > 0:
        el = max(math.asin(min(1.0, float(scene.sun[2]))), 0.2)
        h = math.hypot(scene.sun[0], scene.sun[1]) + 1e-9
        return [(-scene.sun[0] / h, -scene.sun[1] / h, min(3.0, 1.0 / math.tan(el)),
                 scene.shadow * min(1.0, 0.4 + scene.sun[3]))]
    if len(scene.lights):
        k = int(np.argmax(scene.lights[:, 3]))
        return [(float("nan"), float(k), 0.0, scene.shadow * 0.6)]
    return []


def _cast(sx, sy, per_height, x, y, height, scene):
    """Floor vector of the shadow of an object of ``height`` standing at (x, y)."""
    if not math.isnan(sx):
        return sx * per_height * height, sy * per_height * height
    L = scene.lights[int(sy)]
    dx, dy = x - L[0], y - L[1]
    d = math.hypot(dx, dy) + 1e-9
    ln = min(2.5, height * d / max(L[2] - height, 0.3))
    return dx / d * ln, dy / d * ln


def frame_tables(scene: Scene, bodies: list[Body], poses: list, thermal: bool):
    """Kernel tables of one frame: (prims, n_people, blobs, parts per person)."""
    groups = []
    blobs = []
    all_parts = []
    sd = _shadow_dirs(scene)
    for k, (body, pose) in enumerate(zip(bodies, poses)):
        parts = pose_parts(body, pose)
        all_parts.append(parts)
        groups.append((person_prims(body, parts), k, k))
        rad = 0.22 * body.width * body.height / 1.75
        blobs.append((pose.x, pose.y, rad, 0.0, 0.0, 1.0))
        for sx, sy, per_height, st in sd:  # cast shadows, longer for taller people
            dx, dy = _cast(sx, sy, per_height, pose.x, pose.y, body.height, scene)
            blobs.append((pose.x + 0.15 * dx, pose.y + 0.15 * dy, 0.75 * rad, 0.85 * dx, 0.85 * dy, st))
    base = len(bodies)
    for j, ob in enumerate(scene.objects):
        groups.append((ob.prims, base + j, -1))
        if ob.shadow and ob.footprint[2] > 0:
            r = max(0.1, ob.footprint[2] * 0.8)
            blobs.append((ob.footprint[0], ob.footprint[1], r, 0.0, 0.0, 1.0))
            for sx, sy, per_height, st in sd[:1]:
                dx, dy = _cast(sx, sy, per_height, ob.footprint[0], ob.footprint[1], 1.0, scene)
                blobs.append((ob.footprint[0], ob.footprint[1], 0.8 * r, dx, dy, 0.8 * st))
    blobs.extend(scene.patches)
    for j, pr in enumerate(scene.extra_prims):
        groups.append(([pr], base + len(scene.objects) + j, -1))
    prims = pack(groups, thermal)
    return prims, len(bodies), np.asarray(blobs, float).reshape(-1, 6), all_parts
