"""Training windows: positives from annotated people (visibility ≥ a threshold, small jitter, mirrored copies,
polarity-flipped copies where the descriptor is not provably polarity-invariant), negatives from random windows
that overlap no person, and hard negatives mined by scanning person-free regions of the training frames.

Each function is a pure function of (sequence, spec, parameters, seed), so sequences run in parallel."""

from __future__ import annotations

import math
import numpy as np

from ..errors import InputDataError
from ..io.annotations import Annotations
from ..io.frames import open_source, to_gray_float
from .descriptors import RAM_DESCRIPTORS, DescriptorSpec, RamExtractor
from .sizes import SizeModel, clip_boxes, radial_coordinate

TWO_PI = 2.0 * math.pi

KIND_POSITIVE, KIND_JITTER, KIND_NEGATIVE, KIND_HARD = 0, 1, 2, 3
KIND_AUG_POSITIVE, KIND_AUG_NEGATIVE = 4, 5  # positives (with jitter) / random negatives of augmented frame copies
KIND_NEAR_MISS = 6  # a positive's box moved off the person (IoU below negative_max_iou with everyone): a negative
POSITIVE_KINDS = (KIND_POSITIVE, KIND_JITTER, KIND_AUG_POSITIVE)


def make_extractor(spec: DescriptorSpec, cam, sizes: SizeModel, scale_steps: int, scale_step: float):
    if spec.descriptor in RAM_DESCRIPTORS:
        return RamExtractor(spec, cam, sizes)
    from .unwrap import UnwrapHog

    return UnwrapHog(spec, cam, sizes, scale_steps, scale_step)


def load_camera_and_sizes(seq: dict, ann: Annotations, p: dict):
    from .. import camera as camera_mod

    if not seq.get("camera"):
        raise InputDataError(f"sequence {seq['name']}: the dataset names no camera.yaml; add one")
    cam = camera_mod.load(seq["camera"])
    if tuple(cam.image_size) != tuple(ann.image_size):
        raise InputDataError(f"sequence {seq['name']}: camera {seq['camera']} is {cam.image_size[0]}x"
                             f"{cam.image_size[1]} but the annotations are {ann.image_size[0]}x{ann.image_size[1]}; "
                             f"use the camera of this sequence")
    boxes = ann.to_array()
    boxes = boxes[boxes[:, 6] >= p["min_visibility"]][:, 2:6] if len(boxes) else np.zeros((0, 4))
    mv = min_visible_of(p)
    if mv is not None:
        boxes = clip_boxes(boxes, cam.annulus)
    sizes, cam = SizeModel.for_training(cam, boxes, p["person_height_m"], p["person_width_m"],
                                        p["min_person_px"], min_visible=mv, near_axis=near_axis_of(p))
    return cam, sizes.corrected(correction_of(p), cam)


def near_axis_of(p: dict) -> bool:
    """Whether the size model of stored sampling parameters covers people under the camera (``near_axis``;
    parameters from before it existed: no)."""
    return bool(p.get("near_axis", False))


def min_visible_of(p: dict) -> float | None:
    """The size model's ``min_visible`` of stored sampling parameters: ``min_person_visible`` > 0, else None
    (parameters from before it existed: whole people only)."""
    v = float(p.get("min_person_visible") or 0.0)
    return v if v > 0 else None


def correction_of(p: dict) -> dict | None:
    """The learnt box correction of stored sampling parameters: the radius-dependent one when there is one, else
    the global ``box_correction`` (older parameters), else None."""
    return p.get("radial_correction") or p.get("box_correction") or None


def annotated_boxes(ann: Annotations, cam, p: dict) -> np.ndarray:
    """Polar boxes (N, 4) of the well-visible annotated people, clipped to the annulus when the size model is."""
    a = ann.to_array()
    a = a[a[:, 6] >= p["min_visibility"]][:, 2:6] if len(a) else np.zeros((0, 4))
    return clip_boxes(a, cam.annulus) if min_visible_of(p) is not None else a


def size_samples(seq: dict, p: dict) -> tuple[str, np.ndarray, np.ndarray]:
    """``(mount, u (N,), ratios (N, 2))`` of the sequence's well-visible annotated boxes: their radial coordinate
    (:func:`radial_coordinate`) and their (radial length, angular width) over the camera's uncorrected person-size
    model's at their centre radius (NaN outside its range)."""
    ann = Annotations.load(seq["annotations"])
    q = dict(p, box_correction=None, radial_correction=None)
    cam, sizes = load_camera_and_sizes(seq, ann, q)
    b = annotated_boxes(ann, cam, q)
    if len(b) == 0:
        return cam.mount, np.zeros(0), np.zeros((0, 2))
    return cam.mount, radial_coordinate(cam, 0.5 * (b[:, 2] + b[:, 3]), sizes.source), sizes.ratios(b)


def size_ratios(seq: dict, p: dict) -> np.ndarray:
    """Ratios (N, 2) of the sequence's well-visible annotated boxes to the camera's uncorrected person-size model."""
    return size_samples(seq, p)[2]


def gray_of(img, spec: DescriptorSpec | None = None) -> np.ndarray:
    """The frame as the extractor of ``spec`` reads it: the 8-bit colour frame itself for a colour HOG-type RAM
    descriptor (``spec.colour``) when its channels differ, float32 gray otherwise (a gray frame stored as three equal
    channels — thermal video — takes the faster gray path, which gives the same histogram)."""
    a = np.asarray(img)
    if (spec is not None and getattr(spec, "colour", False) and spec.descriptor in ("ram-hog", "ram-gradcode")
            and a.ndim == 3 and a.shape[2] == 3 and a.dtype == np.uint8 and not _equal_channels(a)):
        return a
    return to_gray_float(img)


def _equal_channels(a: np.ndarray) -> bool:
    """Whether the three channels of ``a`` are identical: a sparse sample first (one differing pixel settles it for
    a colour frame at a fraction of the cost), the whole frame only when the sample agrees."""
    s = a[::7, ::5]
    if not (np.array_equal(s[:, :, 0], s[:, :, 1]) and np.array_equal(s[:, :, 0], s[:, :, 2])):
        return False
    return bool(np.array_equal(a[:, :, 0], a[:, :, 1]) and np.array_equal(a[:, :, 0], a[:, :, 2]))


def _overlaps(cands: np.ndarray, people: np.ndarray) -> np.ndarray:
    from ..evaluate.matching import polar_intersection

    if len(people) == 0 or len(cands) == 0:
        return np.zeros(len(cands), bool)
    return np.any(polar_intersection(cands, people) > 0, axis=1)


def _max_iou(boxes: np.ndarray, people: np.ndarray) -> np.ndarray:
    from ..evaluate.matching import polar_iou

    if len(people) == 0 or len(boxes) == 0:
        return np.zeros(len(boxes))
    return polar_iou(boxes, people).max(axis=1)


def negative_ok(boxes: np.ndarray, windows: np.ndarray, people: np.ndarray, max_iou: float) -> np.ndarray:
    """Which candidate negatives may be trained on: with ``max_iou`` > 0 those whose person box has a polar IoU
    below ``max_iou`` with every annotated person (a scan would count them as false positives), otherwise those
    whose descriptor window overlaps no person at all."""
    if max_iou > 0:
        return _max_iou(boxes, people) < max_iou
    return ~_overlaps(windows, people)


def near_misses(rng, pos: np.ndarray, people: np.ndarray, n: int, max_iou: float) -> np.ndarray:
    """``n`` near-miss boxes per positive box: moved along the angle by 0.6–1.2 of its width, or along the radius
    by 0.5–0.9 of its length, or scaled by ×1.7–2.3 or ×0.4–0.55 (one of the four, at random), kept when their
    IoU with every annotated person is below ``max_iou`` — the poorly placed windows around a person that a scan
    would report as false positives, and that random or person-free negatives never show the classifier."""
    if n == 0 or len(pos) == 0 or max_iou <= 0:
        return np.zeros((0, 4))
    b = np.repeat(np.asarray(pos, float), 3 * n, axis=0)
    m = len(b)
    th, dth, r0, r1 = b[:, 0].copy(), b[:, 1].copy(), b[:, 2].copy(), b[:, 3].copy()
    h = r1 - r0
    rm = 0.5 * (r0 + r1)
    mode = rng.integers(0, 4, m)
    sgn = np.where(rng.random(m) < 0.5, -1.0, 1.0)
    a = mode == 0
    th[a] += sgn[a] * rng.uniform(0.6, 1.2, a.sum()) * dth[a]
    a = mode == 1
    rm[a] += sgn[a] * rng.uniform(0.5, 0.9, a.sum()) * h[a]
    a = mode >= 2
    sc = np.where(mode == 2, rng.uniform(1.7, 2.3, m), rng.uniform(0.4, 0.55, m))
    dth = np.where(a, np.minimum(dth * sc, TWO_PI), dth)
    h = np.where(a, h * sc, h)
    out = np.stack([np.mod(th, TWO_PI), dth, np.maximum(rm - 0.5 * h, 0.0), rm + 0.5 * h], axis=1)
    owner = np.repeat(np.arange(len(pos)), 3 * n)
    ok = (out[:, 3] > out[:, 2] + 1.0) & (_max_iou(out, people) < max_iou)
    out, owner = out[ok], owner[ok]
    # at most n per positive, in draw order
    rank = np.arange(len(owner)) - np.searchsorted(owner, owner)
    return out[rank < n]


def random_negatives(rng, sizes: SizeModel, spec: DescriptorSpec, people: np.ndarray, n: int, smin: float,
                     smax: float) -> np.ndarray:
    """``n`` person boxes at random positions and scales whose descriptor windows overlap no annotated person."""
    lo, hi = sizes.r_range
    out = []
    for _ in range(20):
        m = 4 * n
        th = rng.uniform(0, TWO_PI, m)
        r = rng.uniform(lo, hi, m)
        s = np.exp(rng.uniform(math.log(smin), math.log(smax), m))
        b = sizes.box(th, r, s)
        ok = ~_overlaps(spec.window_of(b), people)
        out.extend(b[ok])
        if len(out) >= n:
            break
    return np.asarray(out[:n], float).reshape(-1, 4)


def jittered(rng, boxes: np.ndarray, n: int, width_jitter: float = 0.0) -> np.ndarray:
    """``n`` copies of each box shifted by up to ±10 % of its width in angle and ±5 % of its height in radius,
    scaled by up to ±5 %, and (``width_jitter`` > 0) its angular width alone scaled by a further log-uniform factor
    in [1/(1 + width_jitter), 1 + width_jitter] — the scan's window widths differ from a person's by that much."""
    if n == 0 or len(boxes) == 0:
        return np.zeros((0, 4))
    b = np.repeat(boxes, n, axis=0)
    h = b[:, 3] - b[:, 2]
    rm = 0.5 * (b[:, 2] + b[:, 3]) + rng.uniform(-0.05, 0.05, len(b)) * h
    s = np.exp(rng.uniform(-0.05, 0.05, len(b)))
    th = b[:, 0] + rng.uniform(-0.1, 0.1, len(b)) * b[:, 1]
    sw = s
    if width_jitter > 0:
        lw = math.log1p(width_jitter)
        sw = s * np.exp(rng.uniform(-lw, lw, len(b)))
    return np.stack([np.mod(th, TWO_PI), np.minimum(b[:, 1] * sw, TWO_PI), rm - 0.5 * h * s, rm + 0.5 * h * s],
                    axis=1)


def extract_sequence(seq: dict, spec_d: dict, p: dict, seed: int) -> dict:
    """Descriptors of one training sequence. ``seq``: name, source, annotations, camera, modality. ``p``:
    min_visibility, jitter, polarity_flip, negatives_per_frame, frame_step, person_height_m, person_width_m,
    scale_steps, scale_step. Returns arrays X, y, kind, frame, box (and the sizes table)."""
    spec = DescriptorSpec.from_dict(spec_d)
    ann = Annotations.load(seq["annotations"])
    cam, sizes = load_camera_and_sizes(seq, ann, p)
    ex = make_extractor(spec, cam, sizes, p["scale_steps"], p["scale_step"])
    rng = np.random.default_rng(seed)
    smax = p["scale_step"] ** p["scale_steps"]
    by_frame = ann.by_frame()
    flip = bool(p["polarity_flip"]) and spec.descriptor not in RAM_DESCRIPTORS and \
        str(seq.get("modality") or "").startswith("thermal")
    Xs, ys, kinds, frames, boxes = [], [], [], [], []
    n_aug = int(p.get("augment_copies") or 0)
    if n_aug:
        from . import augment

        # its own stream, so the unaugmented samples are the same draws as with augmentation off
        arng = np.random.default_rng([seed, 0xA06])
        n_aug_neg = int(round(float(p.get("augment_negatives", 0.5)) * p["negatives_per_frame"]))

    def add(X, kind, fidx, b):
        Xs.append(X)
        ys.append(np.full(len(X), 1 if kind in POSITIVE_KINDS else -1, np.int8))
        kinds.append(np.full(len(X), kind, np.int8))
        frames.append(np.full(len(X), fidx, np.int32))
        boxes.append(np.asarray(b, float).reshape(-1, 4))

    src = open_source(seq["source"])
    for fr in src.frames(step=p["frame_step"]):
        fa = by_frame.get(fr.index)
        if fa is None:
            continue
        gray = gray_of(fr.image, spec)
        people = np.array([q.polar for q in fa.people], float).reshape(-1, 4)
        if sizes.annulus is not None:  # the part of each person the image shows, as the size model has it
            people = clip_boxes(people, sizes.annulus)
        vis = np.array([q.visibility for q in fa.people], float)
        pos = people[vis >= p["min_visibility"]]
        # windows must sit inside the scan's radius range to be comparable with what the scan sees
        rm = 0.5 * (pos[:, 2] + pos[:, 3]) if len(pos) else np.zeros(0)
        pos = pos[(rm >= sizes.r_range[0]) & (rm <= sizes.r_range[1])] if len(pos) else pos
        neg = random_negatives(rng, sizes, spec, people, p["negatives_per_frame"], 1.0 / smax, smax)
        variants = [gray]
        if flip:
            variants.append(255.0 - gray)
        for vi, g in enumerate(variants):
            S = ex.integral(g)
            if len(pos):
                jit = jittered(rng, pos, p["jitter"], float(p.get("width_jitter", 0.0)))
                for mirror in (False, True):
                    add(ex.describe(S, pos, mirror), KIND_POSITIVE, fr.index, pos)
                    if len(jit):
                        add(ex.describe(S, jit, mirror), KIND_JITTER, fr.index, jit)
            if vi == 0 and len(neg):
                add(ex.describe(S, neg, False), KIND_NEGATIVE, fr.index, neg)
            if vi == 0 and len(pos) and p.get("near_misses", 0) and p.get("negative_max_iou", 0.0) > 0:
                nm = near_misses(rng, pos, people, int(p["near_misses"]), float(p["negative_max_iou"]))
                if len(nm):
                    add(ex.describe(S, nm, False), KIND_NEAR_MISS, fr.index, nm)
        for _ in range(n_aug):
            t = augment.draw(arng, augment.is_colour(fr.image))
            pm = None
            if t["texture"] is not None and len(people):  # floor texture around the people, not on them
                pm = augment.people_mask(cam.image_size, cam.centre, people)
            S = ex.integral(gray_of(augment.apply(fr.image, t, pm), spec))
            if len(pos):
                jit = jittered(arng, pos, p["jitter"], float(p.get("width_jitter", 0.0)))
                b = np.concatenate([pos, jit]) if len(jit) else pos
                for mirror in (False, True):
                    add(ex.describe(S, b, mirror), KIND_AUG_POSITIVE, fr.index, b)
            aneg = random_negatives(arng, sizes, spec, people, n_aug_neg, 1.0 / smax, smax) if n_aug_neg else []
            if len(aneg):
                add(ex.describe(S, aneg, False), KIND_AUG_NEGATIVE, fr.index, aneg)
    if not Xs:
        return {"X": np.zeros((0, spec_dim(spec, ex)), np.float32), "y": np.zeros(0, np.int8),
                "kind": np.zeros(0, np.int8), "frame": np.zeros(0, np.int32), "box": np.zeros((0, 4)),
                "sizes": sizes.to_dict()}
    return {"X": np.concatenate(Xs).astype(np.float32), "y": np.concatenate(ys), "kind": np.concatenate(kinds),
            "frame": np.concatenate(frames), "box": np.concatenate(boxes), "sizes": sizes.to_dict()}


def spec_dim(spec: DescriptorSpec, ex) -> int:
    if spec.descriptor in RAM_DESCRIPTORS:
        return spec.dim
    return int(ex.hog.getDescriptorSize())


def mine_sequence(seq: dict, spec_d: dict, p: dict, w: np.ndarray, b: float, cap: int,
                  blend: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Hard negatives of one training sequence: the ``cap`` highest-scoring scan windows with a decision value
    above −1 (inside the margin) whose windows overlap no annotated person. Returns ``(scores, X)``. ``blend``:
    ``w`` is a view-blended model's (:mod:`omnitrack.detect.svm`) and ``X`` are blended features."""
    spec = DescriptorSpec.from_dict(spec_d)
    ann = Annotations.load(seq["annotations"])
    cam, sizes = load_camera_and_sizes(seq, ann, p)
    ex = make_extractor(spec, cam, sizes, p["scale_steps"], p["scale_step"])
    by_frame = ann.by_frame()
    fs, Xs = [], []
    w = np.asarray(w, np.float32)
    if spec.descriptor in RAM_DESCRIPTORS:
        from ..detect.scan import RamDetector
        from ..detect.svm import BLEND_META, LinearModel, blend_coordinate, blend_features

        model = LinearModel(w, b, -1.0, 0.0, {"blend": dict(BLEND_META)} if blend else {})
        det = RamDetector(ex, model, scale_steps=p["scale_steps"],
                          scale_step=p["scale_step"], radial_stride=p["radial_stride"],
                          angular_stride=p["angular_stride"], threshold=0.5, nms_iou=0.5,
                          aspects=tuple(p.get("angular_factors", (1.0,))))
        wins = det.windows
        win_boxes = spec.window_of(det.boxes)
    else:
        from ..detect.svm import LinearModel
        from .unwrap import UnwrapDetector

        det = UnwrapDetector(ex, LinearModel(w, b, -1.0, 0.0), scale_step=p["scale_step"], threshold=0.5,
                             nms_iou=0.5)
    n_frames = max(1, len(by_frame) // p["frame_step"])
    per_frame = max(4, int(math.ceil(2.0 * cap / n_frames)))
    for fr in open_source(seq["source"]).frames(step=p["frame_step"]):
        fa = by_frame.get(fr.index)
        if fa is None:
            continue
        gray = gray_of(fr.image, spec)
        people = np.array([q.polar for q in fa.people], float).reshape(-1, 4)
        if spec.descriptor in RAM_DESCRIPTORS:
            f = det.scores(gray)
            S = ex.integral(gray)
            cand = np.nonzero(f > -1.0)[0]
            cand = cand[negative_ok(det.boxes[cand], win_boxes[cand], people,
                                    float(p.get("negative_max_iou", 0.0)))]
            cand = cand[np.argsort(-f[cand])[:per_frame]]
            if len(cand):
                fs.append(f[cand])
                Xw = ex.describe_windows(S, wins[cand])
                Xs.append(blend_features(Xw, blend_coordinate(det.boxes[cand])) if blend else Xw)
        else:
            S = ex.integral(gray)
            rects, f = det.raw(S, -1.0)
            if len(rects) == 0:
                continue
            pb = ex.people_of_rects(rects)
            ok = negative_ok(pb, spec.window_of(pb), people, float(p.get("negative_max_iou", 0.0)))
            idx = np.nonzero(ok)[0]
            idx = idx[np.argsort(-f[idx])[:per_frame]]
            if len(idx):
                fs.append(f[idx].astype(np.float32))
                Xs.append(ex.describe_rects(S, rects[idx]))
    if not Xs:
        return np.zeros(0, np.float32), np.zeros((0, len(w)), np.float32)  # len(w): blended or not
    f = np.concatenate(fs)
    X = np.concatenate(Xs)
    top = np.argsort(-f)[:cap]
    return f[top], X[top]


def seq_dict(ref) -> dict:
    return {"name": ref.name, "source": str(ref.source), "annotations": str(ref.annotations) if ref.annotations else None,
            "camera": str(ref.camera) if ref.camera else None, "modality": ref.modality, "split": ref.split}

