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
from .people import SKIN_PARTS, Body, Part, pose_parts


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
    lights: np.ndarray  # (L, 4) x, y, z, intensity
    ambient: float
    falloff: float
    camera_pos: np.ndarray
    extra_prims: list = field(default_factory=list)  # markers, boards


# --------------------------------------------------------------------------------------------------------------
# Random rooms and clutter
# --------------------------------------------------------------------------------------------------------------
WOODS = [(0.55, 0.38, 0.22), (0.7, 0.52, 0.32), (0.35, 0.22, 0.12), (0.82, 0.7, 0.52)]


def _jit(rng, c, amt=0.1):
    return tuple(float(v) for v in np.clip(np.asarray(c) * rng.uniform(1 - amt, 1 + amt, 3), 0.01, 1.0))


def random_room(rng: np.random.Generator, camera_height: float, mount: str, t_bg: float) -> Room:
    hx = rng.uniform(3.0, 7.0)
    hy = rng.uniform(3.0, 7.0)
    ox = rng.uniform(-0.3, 0.3) * hx
    oy = rng.uniform(-0.3, 0.3) * hy
    if mount == "ceiling":
        zc = camera_height + rng.uniform(0.05, 0.35)
    else:
        zc = max(camera_height + 1.2, rng.uniform(2.5, 3.6))
    bounds = np.array([ox - hx, ox + hx, oy - hy, oy + hy, 0.0, zc])
    kind = rng.integers(3)
    if kind == 0:  # tiles
        base = _jit(rng, rng.choice([0.85, 0.6, 0.45]) * np.ones(3), 0.15)
        floor = Material(base, _jit(rng, np.asarray(base) * 0.6), K.TEX_TILES, rng.uniform(0.3, 0.7),
                         rng.uniform(0.005, 0.02), t_bg + rng.uniform(-1.5, 0.5), t_bg - 1.0)
    elif kind == 1:  # carpet / concrete
        base = _jit(rng, rng.uniform(0.2, 0.7, 3), 0.1)
        floor = Material(base, _jit(rng, np.asarray(base) * rng.uniform(0.5, 1.4)), K.TEX_NOISE,
                         rng.uniform(0.05, 0.6), rng.uniform(0.3, 1.0), t_bg + rng.uniform(-1.5, 0.5), t_bg + 1.5)
    else:  # wood planks (stripes along x as noise)
        w = WOODS[rng.integers(len(WOODS))]
        floor = Material(_jit(rng, w), _jit(rng, np.asarray(w) * 0.7), K.TEX_NOISE, rng.uniform(0.1, 0.3), 0.8,
                         t_bg + rng.uniform(-1.0, 0.5), t_bg - 0.5)
    wc = _jit(rng, rng.uniform(0.55, 0.95) * np.ones(3) * rng.uniform(0.85, 1.0, 3), 0.05)
    wall = Material(wc, _jit(rng, np.asarray(wc) * 0.8), K.TEX_NOISE, rng.uniform(0.3, 1.5), rng.uniform(0.1, 0.6),
                    t_bg + rng.uniform(-0.5, 1.5), t_bg + 2.0)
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
    kinds = ["pillar", "coat_stand", "door", "cupboard", "chair", "table", "plant", "radiator", "bin", "poster"]
    weights = np.array([1.0, 1.2, 0.8, 1.0, 1.5, 1.0, 1.2, 0.5, 0.6, 1.2])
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
            style = rng.integers(3)
            if style == 0:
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
    b = room.bounds
    n = int(rng.integers(1, 5))
    out = np.empty((n, 4))
    for k in range(n):
        out[k] = (rng.uniform(b[0] + 0.5, b[1] - 0.5), rng.uniform(b[2] + 0.5, b[3] - 0.5), b[5] - 0.05,
                  rng.uniform(0.4, 1.1) / math.sqrt(n))
    return out


# --------------------------------------------------------------------------------------------------------------
# People → primitives
# --------------------------------------------------------------------------------------------------------------
def person_prims(body: Body, parts: list[Part]) -> list[Prim]:
    out = []
    for p in parts:
        if p.name == "head":
            mat = Material(tuple(body.skin), tuple(body.hair), K.TEX_SPLIT, p.extra["hair_z"], 0.0,
                           body.temp_skin, body.temp_skin - 3.0)
        elif p.name in SKIN_PARTS and p.name != "head":
            if p.name.startswith("lower_arm"):
                # sleeve down to the wrist region, skin on the hand end: use the split at the wrist height
                mat = Material(tuple(body.top), tuple(body.top), K.TEX_FLAT, 1.0, 0.0, body.temp_cloth)
            else:
                mat = Material(tuple(body.skin), t1=body.temp_skin)
        elif p.name in ("torso", "upper_arm_l", "upper_arm_r"):
            mat = Material(tuple(body.top), tuple(body.top2), body.top_tex, body.top_period, 0.5,
                           body.temp_cloth, body.temp_cloth - 0.8)
        elif p.name.startswith("foot"):
            mat = Material(tuple(body.shoes), t1=body.temp_cloth - 3.0)
        else:
            mat = Material(tuple(body.bottom), t1=body.temp_cloth - 1.0)
        if p.kind == "ellipsoid":
            out.append(ellipsoid(p.a, p.axes, p.radii, mat))
        else:
            out.append(capsule(p.a, p.b, p.radius, mat))
        if p.name.startswith("lower_arm"):
            # a hand: skin ellipsoid at the wrist end
            d = p.b - p.a
            d = d / (np.linalg.norm(d) + 1e-12)
            hand_c = p.b + d * 0.04 * body.height / 1.75
            out.append(ellipsoid(hand_c, np.eye(3), np.full(3, 0.045 * body.height / 1.75),
                                 Material(tuple(body.skin), t1=body.temp_skin - 1.0)))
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


def frame_tables(scene: Scene, bodies: list[Body], poses: list, thermal: bool):
    """Kernel tables of one frame: (prims, n_people, blobs, parts per person)."""
    groups = []
    blobs = []
    all_parts = []
    for k, (body, pose) in enumerate(zip(bodies, poses)):
        parts = pose_parts(body, pose)
        all_parts.append(parts)
        groups.append((person_prims(body, parts), k, k))
        blobs.append((pose.x, pose.y, 0.22 * body.width * body.height / 1.75))
    base = len(bodies)
    for j, ob in enumerate(scene.objects):
        groups.append((ob.prims, base + j, -1))
        if ob.shadow and ob.footprint[2] > 0:
            blobs.append((ob.footprint[0], ob.footprint[1], max(0.1, ob.footprint[2] * 0.8)))
    for j, pr in enumerate(scene.extra_prims):
        groups.append(([pr], base + len(scene.objects) + j, -1))
    prims = pack(groups, thermal)
    return prims, len(bodies), np.asarray(blobs, float).reshape(-1, 3), all_parts
