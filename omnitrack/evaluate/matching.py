"""Box similarity and matching for evaluation: polar-sector IoU (closed form, wrap at 2π), rotated-box IoU (exact
convex-polygon intersection), axis-aligned IoU, centre-distance similarity; greedy and Hungarian matching.

Every pairwise function takes ``a (N, k)`` and ``b (M, k)`` and returns an ``(N, M)`` float array; all are
vectorised numpy (no cv2), so a frame of 10 × 10 boxes costs a few tens of microseconds.

Polar box ``(theta, dtheta, r_in, r_out)`` (DESIGN §4): the annular sector of angular width ``dtheta`` centred on
``theta`` between radii ``r_in < r_out``. Its area is ``½·dθ·(r_out² − r_in²)``. Two sectors about the same centre
intersect in ``overlap(angular arcs) × ½·(min(r_out)² − max(r_in)²)`` when the radial ranges overlap: the region of
points whose angle lies in both arcs and whose radius lies in both ranges is itself a union of annular sectors.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
_EPS = 1e-12


def _as2d(x, k: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        return a.reshape(0, k)
    a = a.reshape(-1, a.shape[-1]) if a.ndim > 1 else a.reshape(1, -1)
    if a.shape[1] != k:
        raise ValueError(f"{name}: expected boxes with {k} columns, got shape {a.shape}")
    return a


# ----------------------------------------------------------------------------------------------------------------
# Polar sectors
# ----------------------------------------------------------------------------------------------------------------
def arc_overlap(theta_a, dtheta_a, theta_b, dtheta_b) -> np.ndarray:
    """Length of the intersection of two arcs on the circle (broadcasting); the result may come from two pieces.

    Arc A is put at ``[−dθa/2, dθa/2]``; arc B at ``[d − dθb/2, d + dθb/2]`` with ``d = θb − θa`` wrapped to
    (−π, π]. B's lifts by −2π, 0 and +2π are the only ones that can meet A, and being at most 2π long they never
    overlap each other, so the sum of the three interval overlaps is the measure on the circle.
    """
    la = np.minimum(np.asarray(dtheta_a, float), TWO_PI)
    lb = np.minimum(np.asarray(dtheta_b, float), TWO_PI)
    d = np.mod(np.asarray(theta_b, float) - np.asarray(theta_a, float) + math.pi, TWO_PI) - math.pi
    a0, a1 = -0.5 * la, 0.5 * la
    total = np.zeros(np.broadcast(la, lb, d).shape)
    for k in (-TWO_PI, 0.0, TWO_PI):
        b0 = d - 0.5 * lb + k
        b1 = d + 0.5 * lb + k
        total = total + np.maximum(0.0, np.minimum(a1, b1) - np.maximum(a0, b0))
    return np.minimum(total, np.minimum(la, lb))


def polar_area(box) -> np.ndarray:
    """Areas (...,) of polar boxes (..., 4): ``½·dθ·(r_out² − r_in²)``."""
    b = np.asarray(box, dtype=float)
    return 0.5 * np.minimum(b[..., 1], TWO_PI) * (b[..., 3] ** 2 - b[..., 2] ** 2)


def polar_intersection_elem(a, b) -> np.ndarray:
    """Intersection areas of polar boxes ``a (..., 4)`` and ``b (..., 4)`` (broadcasting), same centre."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ang = arc_overlap(a[..., 0], a[..., 1], b[..., 0], b[..., 1])
    rin = np.maximum(a[..., 2], b[..., 2])
    rout = np.minimum(a[..., 3], b[..., 3])
    rad = np.where(rout > rin, 0.5 * (rout ** 2 - rin ** 2), 0.0)
    return ang * rad


def polar_iou_elem(a, b) -> np.ndarray:
    """IoU of polar boxes ``a (..., 4)`` and ``b (..., 4)`` (broadcasting)."""
    inter = polar_intersection_elem(a, b)
    union = polar_area(a) + polar_area(b) - inter
    return np.where(union > _EPS, inter / np.maximum(union, _EPS), 0.0)


def polar_intersection(a, b) -> np.ndarray:
    """Pairwise intersection areas (N, M) of polar boxes about the same centre."""
    a = _as2d(a, 4, "polar box a")
    b = _as2d(b, 4, "polar box b")
    return polar_intersection_elem(a[:, None, :], b[None, :, :])


def polar_iou(a, b) -> np.ndarray:
    """Pairwise IoU (N, M) of polar boxes ``(theta, dtheta, r_in, r_out)`` (closed form, wraps at 2π)."""
    a = _as2d(a, 4, "polar box a")
    b = _as2d(b, 4, "polar box b")
    return polar_iou_elem(a[:, None, :], b[None, :, :])


# ----------------------------------------------------------------------------------------------------------------
# Axis-aligned boxes [left, top, width, height] (MOTChallenge)
# ----------------------------------------------------------------------------------------------------------------
def aabb_iou_elem(a, b) -> np.ndarray:
    """IoU of axis-aligned boxes ``[left, top, width, height]`` (broadcasting; continuous, no +1 pixel)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    iw = np.minimum(a[..., 0] + a[..., 2], b[..., 0] + b[..., 2]) - np.maximum(a[..., 0], b[..., 0])
    ih = np.minimum(a[..., 1] + a[..., 3], b[..., 1] + b[..., 3]) - np.maximum(a[..., 1], b[..., 1])
    inter = np.maximum(iw, 0.0) * np.maximum(ih, 0.0)
    union = a[..., 2] * a[..., 3] + b[..., 2] * b[..., 3] - inter
    return np.where(union > _EPS, inter / np.maximum(union, _EPS), 0.0)


def aabb_iou(a, b) -> np.ndarray:
    """Pairwise IoU (N, M) of axis-aligned boxes ``[left, top, width, height]``."""
    a = _as2d(a, 4, "aabb a")
    b = _as2d(b, 4, "aabb b")
    return aabb_iou_elem(a[:, None, :], b[None, :, :])


# ----------------------------------------------------------------------------------------------------------------
# Rotated boxes [cx, cy, w, h, angle_deg] (CEPDOF convention)
# ----------------------------------------------------------------------------------------------------------------
def _corners(rb: np.ndarray) -> np.ndarray:
    from ..geometry import rotated_corners

    return rotated_corners(rb) if len(rb) else np.zeros((0, 4, 2))


def _cross2(u, v):
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def convex_intersection_area(pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """Areas (P,) of the intersections of P pairs of convex quadrilaterals ``pa, pb (P, 4, 2)`` (any orientation).

    The intersection of two convex polygons is the convex hull of: A's vertices inside B, B's vertices inside A
    and the crossing points of their edges. These ≤ 24 candidates are sorted by angle about their mean and summed
    with the shoelace formula; invalid candidates are replaced by the first valid one, so they add zero area.
    """
    P = len(pa)
    if P == 0:
        return np.zeros(0)
    # orient both counter-clockwise in the (x, y) frame so "inside" is "left of every edge"
    def ccw(p):
        area2 = np.sum(_cross2(p, np.roll(p, -1, axis=1)), axis=1)
        return np.where((area2 < 0)[:, None, None], p[:, ::-1], p)

    pa, pb = ccw(pa), ccw(pb)
    ea = np.roll(pa, -1, axis=1) - pa  # (P, 4, 2)
    eb = np.roll(pb, -1, axis=1) - pb
    tol = 1e-9 * (1.0 + np.abs(pa).max() + np.abs(pb).max())

    def inside(pts, poly, edges):  # pts (P, K, 2) in convex poly (P, 4, 2)
        rel = pts[:, :, None, :] - poly[:, None, :, :]  # (P, K, 4, 2)
        c = _cross2(edges[:, None, :, :], rel)
        return np.all(c >= -tol * np.linalg.norm(edges, axis=-1)[:, None, :], axis=2)

    a_in_b = inside(pa, pb, eb)
    b_in_a = inside(pb, pa, ea)
    # edge i of A: pa_i + s·ea_i ; edge j of B: pb_j + t·eb_j
    r = ea[:, :, None, :]
    s_ = eb[:, None, :, :]
    qp = pb[:, None, :, :] - pa[:, :, None, :]
    den = _cross2(r, s_)  # (P, 4, 4)
    ok = np.abs(den) > 1e-15
    dsafe = np.where(ok, den, 1.0)
    s = _cross2(qp, s_) / dsafe
    t = _cross2(qp, r) / dsafe
    hit = ok & (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
    xpt = pa[:, :, None, :] + s[..., None] * r
    cand = np.concatenate([pa, pb, xpt.reshape(P, 16, 2)], axis=1)  # (P, 24, 2)
    valid = np.concatenate([a_in_b, b_in_a, hit.reshape(P, 16)], axis=1)
    nvalid = valid.sum(axis=1)
    cnt = np.maximum(nvalid, 1)[:, None]
    centre = np.where(valid[..., None], cand, 0.0).sum(axis=1) / cnt
    ang = np.arctan2(cand[..., 1] - centre[:, None, 1], cand[..., 0] - centre[:, None, 0])
    ang = np.where(valid, ang, np.inf)
    order = np.argsort(ang, axis=1)
    pts = np.take_along_axis(cand, order[..., None], axis=1)
    vsorted = np.take_along_axis(valid, order, axis=1)
    pts = np.where(vsorted[..., None], pts, pts[:, :1, :])
    area = 0.5 * np.sum(_cross2(pts, np.roll(pts, -1, axis=1)), axis=1)
    return np.where(nvalid >= 3, np.abs(area), 0.0)


def rotated_iou(a, b) -> np.ndarray:
    """Pairwise IoU (N, M) of rotated boxes ``[cx, cy, w, h, angle_deg]`` by exact convex-polygon intersection."""
    a = _as2d(a, 5, "rotated box a")
    b = _as2d(b, 5, "rotated box b")
    N, M = len(a), len(b)
    if N == 0 or M == 0:
        return np.zeros((N, M))
    ca, cb = _corners(a), _corners(b)
    # cheap reject by circumscribed circles
    ra = 0.5 * np.hypot(a[:, 2], a[:, 3])
    rb = 0.5 * np.hypot(b[:, 2], b[:, 3])
    dc = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    near = dc < (ra[:, None] + rb[None, :])
    ii, jj = np.nonzero(near)
    inter = np.zeros((N, M))
    if len(ii):
        inter[ii, jj] = convex_intersection_area(ca[ii], cb[jj])
    union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None, :] - inter
    return np.where(union > _EPS, np.clip(inter / np.maximum(union, _EPS), 0.0, 1.0), 0.0)


def rotated_iou_elem(a, b) -> np.ndarray:
    """IoU of row-aligned rotated boxes ``a (P, 5)`` and ``b (P, 5)`` (pair i is a[i] with b[i])."""
    a = _as2d(a, 5, "rotated box a")
    b = _as2d(b, 5, "rotated box b")
    if len(a) == 0:
        return np.zeros(0)
    inter = np.zeros(len(a))
    near = np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1]) < 0.5 * (np.hypot(a[:, 2], a[:, 3])
                                                                  + np.hypot(b[:, 2], b[:, 3]))
    if near.any():
        inter[near] = convex_intersection_area(_corners(a[near]), _corners(b[near]))
    union = a[:, 2] * a[:, 3] + b[:, 2] * b[:, 3] - inter
    return np.where(union > _EPS, np.clip(inter / np.maximum(union, _EPS), 0.0, 1.0), 0.0)


# ----------------------------------------------------------------------------------------------------------------
# Point annotations
# ----------------------------------------------------------------------------------------------------------------
def centre_similarity_elem(a, b, d0: float) -> np.ndarray:
    """Similarity of points ``a (..., 2)``, ``b (..., 2)`` (broadcasting): ``max(0, 1 − d/d0)``."""
    if not d0 > 0:
        raise ValueError(f"centre distance scale d0 must be > 0, got {d0}")
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    d = np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1])
    return np.maximum(0.0, 1.0 - d / d0)


def centre_similarity(a, b, d0: float) -> np.ndarray:
    """Pairwise similarity (N, M) of points ``(x, y)``: ``max(0, 1 − d/d0)`` — 1 at the same spot, 0.5 at d0/2."""
    a = _as2d(a, 2, "points a")
    b = _as2d(b, 2, "points b")
    return centre_similarity_elem(a[:, None, :], b[None, :, :], d0)


# ----------------------------------------------------------------------------------------------------------------
# Dispatch by box kind
# ----------------------------------------------------------------------------------------------------------------
MATCH_KINDS = ("polar", "rotated", "aabb", "centre")
BOX_COLUMNS = {"polar": 4, "rotated": 5, "aabb": 4, "centre": 2}


def pair_similarity(kind: str, a, b, centre_distance: float = 50.0) -> np.ndarray:
    """Similarity of row-aligned pairs ``a[i]``, ``b[i]`` for a match kind ("polar" | "rotated" | "aabb" | "centre")."""
    if kind == "polar":
        return polar_iou_elem(a, b)
    if kind == "rotated":
        return rotated_iou_elem(a, b)
    if kind == "aabb":
        return aabb_iou_elem(a, b)
    if kind == "centre":
        return centre_similarity_elem(a, b, centre_distance)
    raise ValueError(f"unknown match kind {kind!r}; expected one of {', '.join(MATCH_KINDS)}")


def pairwise_similarity(kind: str, a, b, centre_distance: float = 50.0) -> np.ndarray:
    """Pairwise similarity (N, M) of boxes ``a (N, k)`` and ``b (M, k)`` for a match kind."""
    k = BOX_COLUMNS.get(kind)
    if k is None:
        raise ValueError(f"unknown match kind {kind!r}; expected one of {', '.join(MATCH_KINDS)}")
    a = _as2d(a, k, f"{kind} boxes a")
    b = _as2d(b, k, f"{kind} boxes b")
    n, m = len(a), len(b)
    if n == 0 or m == 0:
        return np.zeros((n, m))
    ii, jj = np.divmod(np.arange(n * m), m)
    return pair_similarity(kind, a[ii], b[jj], centre_distance).reshape(n, m)


# ----------------------------------------------------------------------------------------------------------------
# Matching
# ----------------------------------------------------------------------------------------------------------------
def hungarian_match(sim: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Maximum-total-similarity one-to-one matching among pairs with ``sim >= threshold``; returns (rows, cols)."""
    from scipy.optimize import linear_sum_assignment

    sim = np.asarray(sim, dtype=float)
    if sim.size == 0:
        return np.zeros(0, int), np.zeros(0, int)
    eps = np.finfo(float).eps
    score = np.where(sim >= threshold - eps, sim, 0.0)
    r, c = linear_sum_assignment(-score)
    keep = score[r, c] > eps
    return r[keep], c[keep]


def greedy_match(sim: np.ndarray, threshold: float, order: np.ndarray | None = None) -> np.ndarray:
    """Greedy matching of columns (e.g. detections, in ``order``, default left to right) to rows (ground truth).

    Each column in turn takes the unmatched row of highest similarity ``>= threshold``. Returns ``match (M,)``:
    the matched row per column, or −1.
    """
    sim = np.asarray(sim, dtype=float)
    n, m = sim.shape
    match = np.full(m, -1, dtype=np.int64)
    taken = np.zeros(n, dtype=bool)
    for j in (range(m) if order is None else order):
        if n == 0:
            break
        s = np.where(taken, -np.inf, sim[:, j])
        i = int(np.argmax(s))
        if s[i] >= threshold - 1e-12:
            match[j] = i
            taken[i] = True
    return match
