"""People: body shape, clothing, walking gait and paths (world frame: metres, floor z = 0, z up).

A person is 16 core parts — head (ellipsoid), neck, torso and pelvis (ellipsoids), upper/lower arms, hands, upper/lower
legs and feet (capsules) — plus optional clothing and accessories drawn per person: a long coat, a skirt or dress,
hair shapes (long hair, bun, big hair, a hat), a backpack, a shoulder bag (with strap), a hand bag or a carried
folder/box, a phone held in front. Arms swing, hang at the sides, or hold the phone / the carried item; standing
people may bend forward. Everything a person wears or carries is part of that person: it carries the person's
index in the id buffer (visibility) and its surface samples bound the polar box (ground truth). Posed per frame from
the person's path state (position, heading, speed, gait phase); proportions follow anthropometric fractions of
stature; widths vary per person.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# Part names in the order they are emitted (every person has them all).
PARTS = ("head", "neck", "torso", "pelvis", "upper_arm_l", "lower_arm_l", "hand_l", "upper_arm_r", "lower_arm_r",
         "hand_r", "upper_leg_l", "lower_leg_l", "upper_leg_r", "lower_leg_r", "foot_l", "foot_r")
# optional parts (drawn per person): hair, hat_brim, hat, coat, skirt, backpack, bag, strap, item, phone
OPTIONAL_PARTS = ("hair", "hat_brim", "hat", "coat", "skirt", "backpack", "bag", "strap", "item", "phone")
SKIN_PARTS = frozenset({"head", "neck", "hand_l", "hand_r"})
OUTFITS = ("plain", "coat", "skirt", "dress")
HAIR_STYLES = ("short", "long", "bun", "big", "hat", "bald")
ARM_STYLES = ("swing", "sides", "phone", "carry")
BAGS = ("none", "backpack", "shoulder", "hand")
# clothing palette: dark and muted colours dominate real crowds (black, navy, charcoal, denim, grey, beige, white),
# then a few saturated ones
CLOTHES = np.array([[0.06, 0.06, 0.07], [0.1, 0.1, 0.12], [0.08, 0.1, 0.2], [0.2, 0.2, 0.22], [0.25, 0.3, 0.42],
                    [0.35, 0.35, 0.37], [0.5, 0.5, 0.52], [0.62, 0.55, 0.42], [0.85, 0.85, 0.86],
                    [0.3, 0.22, 0.15], [0.28, 0.32, 0.2], [0.6, 0.1, 0.1], [0.1, 0.2, 0.55], [0.15, 0.4, 0.2],
                    [0.8, 0.6, 0.1], [0.75, 0.35, 0.55], [0.2, 0.55, 0.7], [0.95, 0.45, 0.15]])
CLOTHES_W = np.array([4, 4, 3, 3, 3, 2, 2, 2, 2, 1.5, 1.5, 1, 1, 1, 0.7, 0.7, 0.7, 0.7])

SKIN_TONES = np.array([[0.96, 0.80, 0.69], [0.90, 0.72, 0.58], [0.78, 0.57, 0.42], [0.62, 0.44, 0.31],
                       [0.45, 0.31, 0.21], [0.33, 0.22, 0.15]])
HAIR = np.array([[0.08, 0.06, 0.05], [0.25, 0.17, 0.10], [0.50, 0.36, 0.20], [0.80, 0.70, 0.45],
                 [0.55, 0.55, 0.55], [0.85, 0.85, 0.82]])


@dataclass
class Body:
    """A person's fixed properties."""

    pid: int
    height: float  # stature, metres (1.5–1.95)
    width: float  # width factor (0.8 slim – 1.3 broad)
    skin: np.ndarray  # rgb
    hair: np.ndarray  # rgb
    top: np.ndarray  # shirt/jacket rgb
    top2: np.ndarray  # secondary colour of the top pattern
    top_tex: int  # kernels.render TEX_* of the top
    top_period: float
    bottom: np.ndarray  # trousers/skirt rgb
    shoes: np.ndarray
    temp_skin: float  # thermal: skin temperature (°C)
    temp_cloth: float  # thermal: clothing surface temperature (°C)
    hair_cap: float = 0.0  # fraction of the head covered by hair (0 bald – 0.6)
    outfit: str = "plain"  # OUTFITS: plain | coat (long, bulky) | skirt | dress
    coat_len: float = 0.5  # coat / dress length, 0 (hip) – 1 (knee)
    coat: np.ndarray | None = None  # coat rgb (default: top)
    hair_style: str = "short"  # HAIR_STYLES
    hat: np.ndarray | None = None  # hat rgb
    arms: str = "swing"  # ARM_STYLES
    bag: str = "none"  # BAGS
    bag_colour: np.ndarray | None = None
    item_colour: np.ndarray | None = None  # carried folder / box / phone
    bend: float = 0.0  # forward bend (radians) when standing still
    bottom_tex: int = 0  # TEX_* of trousers / skirt
    bottom2: np.ndarray | None = None
    temp_hair: float | None = None  # thermal: hair / hat (°C; default skin − 4)
    temp_coat: float | None = None  # thermal: coat / bag surfaces (default cloth − 3)
    temp_bag: float | None = None  # thermal: backpack, bag, carried item


@dataclass
class Pose:
    """Per-frame state of a person on its path."""

    x: float
    y: float
    heading: float  # radians, direction the body faces
    speed: float  # m/s
    phase: float  # gait phase, radians


@dataclass
class Part:
    name: str
    kind: str  # "ellipsoid" | "capsule"
    a: np.ndarray  # ellipsoid centre or capsule end
    b: np.ndarray | None = None  # capsule end
    radius: float = 0.0
    axes: np.ndarray | None = None  # ellipsoid: rows = unit axes
    radii: np.ndarray | None = None  # ellipsoid semi-axes
    extra: dict = field(default_factory=dict)


def random_body(rng: np.random.Generator, pid: int, height_range=(1.5, 1.95), t_bg: float | None = None) -> Body:
    """A random person. ``t_bg`` (°C, optional) lets some people's clothing sit barely above (or, on a hot
    background, below) the background temperature — the hard thermal cases."""
    from ..kernels.render import TEX_FLAT, TEX_PLAID, TEX_PRINT, TEX_STRIPES

    h = float(np.clip(rng.normal(1.72, 0.1), *height_range))
    pw = CLOTHES_W / CLOTHES_W.sum()

    def colour():
        c = CLOTHES[rng.choice(len(CLOTHES), p=pw)] if rng.random() < 0.8 else rng.uniform(0.05, 0.95, 3)
        return np.clip(c * rng.uniform(0.8, 1.15, 3) * rng.uniform(0.85, 1.15), 0.02, 1.0)

    tex = int(rng.choice([TEX_FLAT, TEX_FLAT, TEX_FLAT, TEX_STRIPES, TEX_PLAID, TEX_PRINT]))
    top, top2 = colour(), colour()
    bottom = colour()
    outfit = OUTFITS[int(rng.choice(4, p=[0.55, 0.2, 0.12, 0.13]))]
    hair_style = HAIR_STYLES[int(rng.choice(6, p=[0.42, 0.16, 0.08, 0.12, 0.1, 0.12]))]
    arms = ARM_STYLES[int(rng.choice(4, p=[0.5, 0.22, 0.14, 0.14]))]
    bag = BAGS[int(rng.choice(4, p=[0.5, 0.22, 0.16, 0.12]))]
    if arms == "carry" and bag == "hand":
        bag = "none"
    temp_skin = float(rng.uniform(32.5, 35.5))
    temp_cloth = float(rng.uniform(26.0, 31.0))
    if t_bg is not None and rng.random() < 0.2:
        # barely distinguishable from the background in thermal
        sign = 1.0 if t_bg < 30.0 else -1.0
        temp_cloth = float(t_bg + sign * rng.uniform(0.8, 3.0))
    temp_coat = float(temp_cloth - rng.uniform(1.5, 5.0)) if t_bg is None else \
        float(max(min(temp_cloth, t_bg) + 0.3, temp_cloth - rng.uniform(1.5, 5.0)))
    b_tex = int(rng.choice([TEX_FLAT, TEX_FLAT, TEX_FLAT, TEX_PLAID, TEX_STRIPES]))
    return Body(pid=pid, height=h, width=float(rng.uniform(0.8, 1.3)),
                skin=SKIN_TONES[rng.integers(len(SKIN_TONES))] * rng.uniform(0.92, 1.05),
                hair=HAIR[rng.integers(len(HAIR))] * rng.uniform(0.85, 1.15), top=top, top2=top2, top_tex=tex,
                top_period=float(rng.uniform(0.03, 0.14)), bottom=bottom, shoes=colour() * 0.5,
                temp_skin=temp_skin, temp_cloth=temp_cloth,
                hair_cap=float(rng.uniform(0.15, 0.65)) if hair_style != "bald" else float(rng.uniform(0.0, 0.1)),
                outfit=outfit, coat_len=float(rng.uniform(0.2, 1.0)), coat=colour(), hair_style=hair_style,
                hat=colour(), arms=arms, bag=bag, bag_colour=colour(), item_colour=colour(),
                bend=float(rng.uniform(0.25, 0.7)) if rng.random() < 0.25 else 0.0, bottom_tex=b_tex,
                bottom2=colour(), temp_hair=float(temp_skin - rng.uniform(2.0, 6.0)), temp_coat=temp_coat,
                temp_bag=float((t_bg if t_bg is not None else 22.0) + rng.uniform(-0.5, 2.5)))


def _norm(v) -> float:
    return math.sqrt(float(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))


def _cross(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross is ~20× slower on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _rot_sagittal(fwd: np.ndarray, angle: float) -> np.ndarray:
    """Unit vector pointing down, swung forward by ``angle`` (radians) in the vertical plane of ``fwd``."""
    return np.array([fwd[0] * math.sin(angle), fwd[1] * math.sin(angle), -math.cos(angle)])


def pose_parts(body: Body, pose: Pose) -> list[Part]:
    """The posed body parts of ``body`` at ``pose`` (world frame)."""
    h = body.height
    s = h / 1.75
    wf = body.width
    fwd = np.array([math.cos(pose.heading), math.sin(pose.heading), 0.0])
    lat = np.array([-math.sin(pose.heading), math.cos(pose.heading), 0.0])  # to the person's left
    up = np.array([0.0, 0.0, 1.0])
    base = np.array([pose.x, pose.y, 0.0])
    # gait amplitudes grow with speed (standing: none), saturating when running
    v = pose.speed
    amp = min(1.0, v / 1.4)
    run = min(1.0, max(0.0, (v - 2.0) / 1.5))
    hip_amp = 0.42 * amp + 0.25 * run
    arm_amp = (0.35 * amp + 0.35 * run) * (0.3 if body.arms == "sides" else 1.0)
    ph = pose.phase
    bob = 0.012 * h * amp * abs(math.cos(ph)) - 0.03 * h * run
    lean = 0.05 * amp + 0.15 * run + body.bend * max(0.0, 1.0 - 2.0 * amp)  # forward lean of the trunk (rad)

    hip_z = 0.53 * h + bob
    thigh = 0.245 * h
    shin = 0.246 * h
    uarm = 0.186 * h
    farm = 0.165 * h
    parts: list[Part] = []

    # trunk
    trunk_up = np.array([fwd[0] * math.sin(lean), fwd[1] * math.sin(lean), math.cos(lean)])
    pelvis_c = base + up * hip_z + trunk_up * 0.03 * h
    torso_c = base + up * hip_z + trunk_up * 0.16 * h
    sh_c = base + up * hip_z + trunk_up * 0.285 * h
    neck_a = sh_c + trunk_up * 0.01 * h
    neck_b = sh_c + trunk_up * 0.06 * h
    head_c = sh_c + trunk_up * 0.115 * h + fwd * (0.03 if body.arms == "phone" else 0.01) * h
    # twist: shoulders counter-rotate with the arms
    tw = 0.12 * amp * math.sin(ph)
    lat_t = lat * math.cos(tw) - fwd * math.sin(tw)
    lat_t = lat_t - np.dot(lat_t, trunk_up) * trunk_up
    lat_t /= _norm(lat_t)
    fwd_t = _cross(lat_t, trunk_up)
    fwd_u = _cross(lat, trunk_up)  # forward, orthogonal to the leaning trunk
    fwd_t /= _norm(fwd_t)
    head_r = np.array([0.085, 0.075, 0.115]) * s  # (forward, lateral, up) semi-axes
    parts.append(Part("head", "ellipsoid", head_c, axes=np.stack([fwd_u, lat, trunk_up]), radii=head_r,
                      extra={"hair_z": float(head_c[2] + head_r[2] * (1.0 - 2.0 * body.hair_cap))}))
    parts.append(Part("neck", "capsule", neck_a, neck_b, radius=0.045 * s * math.sqrt(wf)))
    parts.append(Part("torso", "ellipsoid", torso_c, axes=np.stack([fwd_t, lat_t, trunk_up]),
                      radii=np.array([0.11 * wf, 0.18 * wf, 0.17 * h])))
    parts.append(Part("pelvis", "ellipsoid", pelvis_c, axes=np.stack([fwd_u, lat, trunk_up]),
                      radii=np.array([0.105 * wf, 0.165 * wf, 0.09 * h])))
    head_ax = np.stack([fwd_u, lat, trunk_up])
    if body.hair_style == "long":
        parts.append(Part("hair", "ellipsoid", head_c - fwd_u * 0.045 * s - trunk_up * 0.06 * s, axes=head_ax,
                          radii=np.array([0.065, 0.085, 0.13]) * s))
    elif body.hair_style == "bun":
        parts.append(Part("hair", "ellipsoid", head_c - fwd_u * 0.07 * s + trunk_up * 0.07 * s, axes=head_ax,
                          radii=np.full(3, 0.048 * s)))
    elif body.hair_style == "big":
        parts.append(Part("hair", "ellipsoid", head_c - fwd_u * 0.012 * s + trunk_up * 0.03 * s, axes=head_ax,
                          radii=head_r * np.array([1.2, 1.28, 0.95])))
    elif body.hair_style == "hat":
        top = head_c + trunk_up * head_r[2] * 0.55
        parts.append(Part("hat_brim", "cylinder", top, top + trunk_up * 0.012 * s, radius=0.125 * s))
        parts.append(Part("hat", "ellipsoid", top + trunk_up * 0.025 * s, axes=head_ax,
                          radii=np.array([0.088, 0.082, 0.06]) * s))
    coat_r = 0.0
    if body.outfit == "coat":
        top_o = 0.27 * h
        bot_o = -(0.08 * h + 0.17 * h * body.coat_len)
        rz = 0.5 * (top_o - bot_o)
        coat_r = 0.14 * wf
        parts.append(Part("coat", "ellipsoid", base + up * hip_z + trunk_up * (top_o - rz),
                          axes=np.stack([fwd_t, lat_t, trunk_up]), radii=np.array([coat_r, 0.215 * wf, rz])))
    elif body.outfit in ("skirt", "dress"):
        ln = 0.09 + 0.1 * body.coat_len
        parts.append(Part("skirt", "ellipsoid", base + up * (hip_z - ln * 0.55 * h),
                          axes=np.stack([fwd_u, lat, up]), radii=np.array([0.15 * wf, 0.185 * wf, ln * h * 0.62])))
    if body.bag == "backpack":
        back = max(0.11 * wf, coat_r) + 0.07 * s
        parts.append(Part("backpack", "box", sh_c - trunk_up * 0.15 * h - fwd_t * back,
                          axes=np.stack([fwd_t, lat_t, trunk_up]), radii=np.array([0.075, 0.15, 0.2]) * s))
    elif body.bag == "shoulder":
        side = 1.0 if body.pid % 2 else -1.0
        bag_c = pelvis_c + lat * side * (0.2 * wf + 0.05 * s) + up * 0.03 * h
        parts.append(Part("bag", "box", bag_c, axes=np.stack([fwd_u, lat, up]),
                          radii=np.array([0.12, 0.045, 0.1]) * s))
        parts.append(Part("strap", "capsule", bag_c + up * 0.1 * s,
                          sh_c - lat_t * side * 0.1 * wf * s + trunk_up * 0.02 * h, radius=0.015 * s))

    # arms: swing opposite to the legs; elbows bend more when running
    bulky = 1.25 if body.outfit == "coat" else 1.0
    for sgn, name in ((1.0, "l"), (-1.0, "r")):
        shoulder = sh_c + lat_t * sgn * (0.175 * wf * s) - trunk_up * 0.02 * h
        swing = -sgn * arm_amp * math.sin(ph)  # left arm forward when right leg forward
        abduct = 0.08 + 0.04 * wf + (0.08 if body.outfit == "coat" else 0.0)
        bend = 0.15 + 0.35 * amp * max(0.0, math.sin(-sgn * ph)) + 1.2 * run
        holding = name == "r" and body.arms in ("phone", "carry") or name == "l" and body.bag == "hand"
        if holding and body.arms == "phone" and name == "r":
            swing, bend, abduct = 0.25, 1.55, 0.02  # forearm forward and up, the phone in front of the chest
        elif holding:
            swing *= 0.25  # the arm carrying something barely swings
            bend = 0.12
        d_up = _rot_sagittal(fwd, swing) + lat * sgn * math.sin(abduct)
        d_up /= _norm(d_up)
        elbow = shoulder + d_up * uarm
        d_lo = _rot_sagittal(fwd, swing + bend) + lat * sgn * (0.05 if not (holding and body.arms == "phone")
                                                                else -0.25)
        d_lo /= _norm(d_lo)
        wrist = elbow + d_lo * farm
        parts.append(Part(f"upper_arm_{name}", "capsule", shoulder, elbow,
                          radius=0.045 * s * math.sqrt(wf) * bulky))
        parts.append(Part(f"lower_arm_{name}", "capsule", elbow, wrist, radius=0.037 * s * math.sqrt(wf) * bulky))
        hand_c = wrist + d_lo * 0.04 * s
        parts.append(Part(f"hand_{name}", "ellipsoid", hand_c, axes=np.eye(3), radii=np.full(3, 0.045 * s)))
        if name == "r" and body.arms == "phone":
            parts.append(Part("phone", "box", hand_c + up * 0.035 * s, axes=np.stack([fwd, lat, up]),
                              radii=np.array([0.07, 0.035, 0.006]) * s))
        elif name == "r" and body.arms == "carry":
            parts.append(Part("item", "box", hand_c - up * 0.1 * s + lat * sgn * 0.03 * s,
                              axes=np.stack([fwd, lat, up]), radii=np.array([0.16, 0.025, 0.12]) * s))
        elif name == "l" and body.bag == "hand":
            parts.append(Part("bag", "box", hand_c - up * 0.13 * s, axes=np.stack([fwd, lat, up]),
                              radii=np.array([0.14, 0.05, 0.11]) * s))

    # legs
    for sgn, name, off in ((1.0, "l", 0.0), (-1.0, "r", math.pi)):
        hip = base + up * hip_z + lat * sgn * 0.085 * wf * s
        a = ph + off
        hip_ang = hip_amp * math.sin(a)
        knee_bend = (0.12 + 0.55 * amp + 0.6 * run) * max(0.0, math.sin(a - 1.2)) + 0.03
        d_th = _rot_sagittal(fwd, hip_ang) + lat * sgn * 0.02
        d_th /= _norm(d_th)
        knee = hip + d_th * thigh
        d_sh = _rot_sagittal(fwd, hip_ang - knee_bend)
        ankle = knee + d_sh * shin
        # keep the stance foot on the floor: lift everything if the ankle went below the floor
        ankle_min = 0.045 * h
        if ankle[2] < ankle_min:
            ankle = ankle.copy()
            ankle[2] = ankle_min
        toe = ankle + fwd * 0.13 * s - up * 0.02 * h
        toe[2] = max(toe[2], 0.03 * s)
        parts.append(Part(f"upper_leg_{name}", "capsule", hip, knee, radius=0.07 * s * math.sqrt(wf)))
        parts.append(Part(f"lower_leg_{name}", "capsule", knee, ankle, radius=0.05 * s * math.sqrt(wf)))
        parts.append(Part(f"foot_{name}", "capsule", ankle - fwd * 0.03 * s, toe, radius=0.035 * s))
    return parts


def _fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * k / n)
    th = math.pi * (3 - math.sqrt(5)) * k
    return np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], axis=1)


def _box_surface(n: int = 6) -> np.ndarray:
    """An n × n grid on each face of the cube [−1, 1]³ (edges and corners included)."""
    g = np.linspace(-1.0, 1.0, n)
    u, v = (a.ravel() for a in np.meshgrid(g, g))
    one = np.ones_like(u)
    faces = []
    for ax in range(3):
        for sg in (-1.0, 1.0):
            cols = [u, v]
            cols.insert(ax, sg * one)
            faces.append(np.stack(cols, axis=1))
    return np.concatenate(faces)


_BOX = _box_surface()
_SPHERE = _fibonacci_sphere(160)
_SPHERE_CAP = _fibonacci_sphere(80)
_RING = np.linspace(0, 2 * math.pi, 24, endpoint=False)
_RING_T = np.linspace(0.0, 1.0, 9)
_DISC_R = np.array([0.33, 0.67])


def surface_samples(parts: list[Part]) -> np.ndarray:
    """Points on the surface of every part (M, 3), deterministic: 160 Fibonacci-sphere points per ellipsoid; a 6 × 6
    grid per box face; per capsule / cylinder 80 on each end sphere (a superset of a flat cap's disc) and a 9 × 24
    grid on the cylinder."""
    out = []
    for p in parts:
        if p.kind == "ellipsoid":
            out.append(p.a + (_SPHERE * p.radii) @ p.axes)
            continue
        if p.kind == "box":
            out.append(p.a + (_BOX * p.radii) @ p.axes)
            continue
        ax = p.b - p.a
        L = float(_norm(ax))
        flat = p.kind == "cylinder"
        if not flat:
            out.append(p.a + _SPHERE_CAP * p.radius)
            out.append(p.b + _SPHERE_CAP * p.radius)
        if L > 1e-9:
            e = ax / L
            ref = np.array([1.0, 0.0, 0.0]) if abs(e[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            u = _cross(e, ref)
            u /= _norm(u)
            w = _cross(e, u)
            ring = (np.cos(_RING)[:, None] * u + np.sin(_RING)[:, None] * w) * p.radius
            out.append((p.a + _RING_T[:, None, None] * ax + ring[None]).reshape(-1, 3))
            if flat:  # the flat caps: concentric rings and the centres
                disc = (_DISC_R[:, None, None] * ring[None]).reshape(-1, 3)
                out.append(np.concatenate([p.a + disc, p.b + disc, p.a[None], p.b[None]]))
        elif flat:
            out.append(p.a + _SPHERE_CAP * p.radius)
    return np.concatenate(out, axis=0)


# --------------------------------------------------------------------------------------------------------------
# Paths
# --------------------------------------------------------------------------------------------------------------
BEHAVIOURS = ("wander", "orbit", "seam", "cross", "stand", "rush")


@dataclass
class PathPlan:
    behaviour: str
    start: np.ndarray
    waypoints: list  # list of (x, y, target_speed, pause_s, turn_in_place)


def plan_path(rng: np.random.Generator, behaviour: str, half: np.ndarray, view_r: float, duration: float,
              keepout: list[tuple[float, float, float]], exits: list | None = None) -> PathPlan:
    """A path plan for one person in a room of half-size ``half`` (x, y) about the camera, ``view_r`` = visible
    floor radius. ``exits``: (x, y, nx, ny) wall openings with outward normals; a "cross" path enters through one
    and leaves through another (and is then outside the scene, so it drops out of the ground truth)."""
    margin = 0.4
    lim = np.asarray(half, float) - margin

    def free(pt):
        return all(math.hypot(pt[0] - cx, pt[1] - cy) > r + 0.35 for cx, cy, r in keepout) and \
            abs(pt[0]) <= lim[0] and abs(pt[1]) <= lim[1]

    def rand_point(rmin=0.3, rmax=None):
        rmax = view_r if rmax is None else rmax
        for _ in range(200):
            a = rng.uniform(0, 2 * math.pi)
            r = math.sqrt(rng.uniform(rmin ** 2, max(rmax, rmin + 0.1) ** 2))
            pt = np.array([r * math.cos(a), r * math.sin(a)])
            if free(pt):
                return pt
        return np.array([rng.uniform(-lim[0], lim[0]), rng.uniform(-lim[1], lim[1])])

    walk = rng.uniform(0.8, 1.6)
    wps = []
    if behaviour == "orbit":
        # pure azimuth motion around the camera at a constant floor radius
        r = rng.uniform(0.35, 0.9) * view_r
        a0 = rng.uniform(0, 2 * math.pi)
        direction = rng.choice([-1.0, 1.0])
        start = np.array([r * math.cos(a0), r * math.sin(a0)])
        n = int(duration * walk / (r * 0.25)) + 4
        for k in range(1, n):
            a = a0 + direction * 0.25 * k
            wps.append((r * math.cos(a), r * math.sin(a), walk, 0.0, False))
    elif behaviour == "seam":
        # cross the world +X axis (image θ = 0) back and forth
        r = rng.uniform(0.3, 0.85) * view_r
        span = rng.uniform(0.6, 1.2)
        start = np.array([r * math.cos(-span), r * math.sin(-span)])
        for k in range(8):
            a = span if k % 2 == 0 else -span
            wps.append((r * math.cos(a), r * math.sin(a), walk, rng.choice([0.0, 0.0, 0.8]), False))
    elif behaviour == "cross" and exits:
        # enter the room through one exit (a door, or a gap in a wall), cross the view, leave through another
        ia = int(rng.integers(len(exits)))
        ib = int(rng.integers(len(exits)))
        ax_, ay_, anx, any_ = exits[ia]
        bx_, by_, bnx, bny = exits[ib]
        start = np.array([ax_ + 1.2 * anx, ay_ + 1.2 * any_])
        mid = rand_point(0.2, 0.6 * view_r)
        wps.append((ax_ - 0.5 * anx, ay_ - 0.5 * any_, walk, 0.0, False))
        wps.append((mid[0], mid[1], walk, 0.0, False))
        wps.append((bx_ - 0.5 * bnx, by_ - 0.5 * bny, walk, 0.0, False))
        wps.append((bx_ + 3.0 * bnx, by_ + 3.0 * bny, walk, 0.0, False))
        wps.append((bx_ + 30.0 * bnx, by_ + 30.0 * bny, walk, 0.0, False))
    elif behaviour == "cross":
        # cross the visible floor ring from rim to rim
        a = rng.uniform(0, 2 * math.pi)
        far = min(float(np.min(lim)), view_r * 1.3)
        start = np.array([far * math.cos(a), far * math.sin(a)])
        mid = rand_point(0.2, 0.6 * view_r)
        end_a = a + math.pi + rng.uniform(-0.8, 0.8)
        wps.append((mid[0], mid[1], walk, 0.0, False))
        wps.append((far * math.cos(end_a), far * math.sin(end_a), walk, 0.0, False))
        wps.append((start[0], start[1], walk, 0.0, False))
    elif behaviour == "stand":
        start = rand_point(0.3)
        t = 0.0
        while t < duration:
            p = start + rng.normal(0, 0.25, 2)
            wps.append((p[0], p[1], rng.uniform(0.3, 0.8), rng.uniform(1.5, 5.0), bool(rng.random() < 0.6)))
            t += 5.0
    else:  # wander / rush: random waypoints with stops and speed changes, rush = running bursts
        start = rand_point(0.3, view_r * 1.05)
        t = 0.0
        while t < duration + 2:
            p = rand_point(0.3, view_r * 1.05)
            sp = walk * rng.uniform(0.6, 1.3)
            if behaviour == "rush" and rng.random() < 0.6:
                sp = rng.uniform(2.8, 4.2)
            pause = rng.uniform(0.5, 3.0) if rng.random() < 0.3 else 0.0
            wps.append((p[0], p[1], sp, pause, bool(pause > 0 and rng.random() < 0.5)))
            t += 3.0 + pause
    return PathPlan(behaviour=behaviour, start=start, waypoints=wps)


def simulate_path(rng: np.random.Generator, plan: PathPlan, n_frames: int, fps: float, stride: float) -> list[Pose]:
    """Steer along the plan's waypoints: bounded turn rate and acceleration; stops, turning on the spot."""
    substeps = 4
    dt = 1.0 / (fps * substeps)
    pos = plan.start.astype(float).copy()
    wps = list(plan.waypoints)
    first = wps[0] if wps else (pos[0] + 1.0, pos[1], 0.0, 0.0, False)
    heading = math.atan2(first[1] - pos[1], first[0] - pos[0])
    speed = 0.0 if plan.behaviour == "stand" else first[2] * 0.8
    phase = rng.uniform(0, 2 * math.pi)
    pause_left = 0.0
    turn_target = None
    poses = []
    for f in range(n_frames):
        poses.append(Pose(float(pos[0]), float(pos[1]), float(heading), float(speed), float(phase)))
        for _ in range(substeps):
            target_speed = 0.0
            if pause_left > 0:
                pause_left -= dt
                if turn_target is not None:
                    d = (turn_target - heading + math.pi) % (2 * math.pi) - math.pi
                    heading += max(-1.5 * dt, min(1.5 * dt, d))
            elif wps:
                wx, wy, sp, pause, turn = wps[0]
                dxy = np.array([wx - pos[0], wy - pos[1]])
                dist = float(np.hypot(*dxy))
                if dist < max(0.25, speed * 0.3):
                    wps.pop(0)
                    if pause > 0:
                        pause_left = pause
                        turn_target = heading + rng.uniform(-2.5, 2.5) if turn else None
                    continue
                desired = math.atan2(dxy[1], dxy[0])
                d = (desired - heading + math.pi) % (2 * math.pi) - math.pi
                rate = 3.0 if speed < 2.0 else 2.0
                heading += max(-rate * dt, min(rate * dt, d))
                target_speed = sp * (0.5 if abs(d) > 1.2 else 1.0)
            acc = 2.5
            speed += max(-acc * dt, min(acc * dt, target_speed - speed))
            speed = max(0.0, speed)
            pos += speed * dt * np.array([math.cos(heading), math.sin(heading)])
            # stride length grows with speed; phase advances 2π per stride (two steps)
            stride_len = stride * (1.0 + 0.35 * max(0.0, speed - 1.4))
            phase += 2 * math.pi * speed * dt / max(stride_len, 1e-3)
    return poses
