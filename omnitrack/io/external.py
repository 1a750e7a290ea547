"""Readers for ground truth and predictions in external formats, into one in-memory representation.

:class:`BoxSequence` holds one sequence as flat arrays sorted by frame (0-based): ``frame, ids, boxes, scores,
probs, visibility, ignore`` plus the box ``kind`` ("polar" | "rotated" | "aabb") and, where known, the camera
``centre`` and ``image_size``. Readers:

- omnitrack annotations (``annotations/<seq>.json``) and detections / tracks CSV (:mod:`omnitrack.io.tables`);
- CEPDOF / COCO rotated-box JSON: ``images[{id, file_name, width, height}]``, ``annotations[{image_id,
  bbox: [cx, cy, w, h, angle_deg], person_id?}]`` (angle clockwise on screen, h along the person);
- the DAFTrack/WEPDTOF list JSON (optionally .gz): ``[{img_name, bboxes: [[cx, cy, w, h, deg]], scores, id}]``;
- MOTChallenge ``gt.txt`` / results txt: ``frame, id, left, top, w, h, conf, class, visibility`` (1-based frames,
  converted to 0-based). In gt files, as in MOTChallenge/TrackEval, rows with conf 0 are dropped, pedestrian
  (class 1) rows kept, rows of the distractor classes (2 person on vehicle, 7 static person, 8 distractor,
  12 reflection) become "ignore", any other class is dropped.

Frames named ``<stem>_NNNNNN`` (CEPDOF, WEPDTOF) map to frame ``NNNNNN − 1``: the datasets count from 1.
"""

from __future__ import annotations

import gzip
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputDataError

BOX_KINDS = ("polar", "rotated", "aabb")
_NCOLS = {"polar": 4, "rotated": 5, "aabb": 4}
MOT_DISTRACTOR_CLASSES = (2, 7, 8, 12)


@dataclass
class BoxSequence:
    """One sequence of boxes (ground truth, detections or tracks) as flat arrays sorted by frame."""

    name: str
    kind: str
    n_frames: int
    frame: np.ndarray
    boxes: np.ndarray
    ids: np.ndarray | None = None  # None for detections
    scores: np.ndarray | None = None  # ranking score (detections / tracks); None for ground truth
    probs: np.ndarray | None = None  # calibrated probability for the operating threshold (defaults to scores)
    visibility: np.ndarray | None = None  # 0..1 per ground-truth box
    ignore: np.ndarray | None = None  # ground truth that counts neither way (distractors)
    centre: tuple[float, float] | None = None
    image_size: tuple[int, int] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in BOX_KINDS:
            raise ValueError(f"box kind {self.kind!r} not in {BOX_KINDS}")
        n = len(self.frame)
        self.frame = np.asarray(self.frame, dtype=np.int64).reshape(n)
        self.boxes = np.asarray(self.boxes, dtype=float).reshape(n, _NCOLS[self.kind])
        order = np.argsort(self.frame, kind="stable")  # keep file order within a frame
        self.frame = self.frame[order]
        self.boxes = self.boxes[order]
        for name in ("ids", "scores", "probs", "visibility", "ignore"):
            v = getattr(self, name)
            if v is not None:
                v = np.asarray(v).reshape(n)[order]
                setattr(self, name, v)
        if self.ids is not None:
            self.ids = self.ids.astype(np.int64)
        if self.scores is not None:
            self.scores = self.scores.astype(float)
        if self.probs is None and self.scores is not None:
            self.probs = self.scores
        if self.visibility is None:
            self.visibility = np.ones(n)
        self.visibility = np.asarray(self.visibility, dtype=float)
        self.ignore = np.zeros(n, bool) if self.ignore is None else np.asarray(self.ignore, dtype=bool)
        if n and (self.frame.min() < 0):
            raise InputDataError(f"{self.name}: negative frame index {self.frame.min()}; frames are 0-based")
        self.n_frames = int(max(self.n_frames, (self.frame.max() + 1) if n else 0))

    def __len__(self) -> int:
        return len(self.frame)

    def frame_slices(self) -> np.ndarray:
        """(n_frames + 1,) offsets: the rows of frame f are ``[off[f], off[f+1])``."""
        return np.searchsorted(self.frame, np.arange(self.n_frames + 1), side="left")

    def select(self, mask: np.ndarray) -> "BoxSequence":
        m = np.asarray(mask, bool)
        pick = (lambda v: None if v is None else v[m])
        return BoxSequence(self.name, self.kind, self.n_frames, self.frame[m], self.boxes[m], ids=pick(self.ids),
                           scores=pick(self.scores), probs=pick(self.probs), visibility=pick(self.visibility),
                           ignore=pick(self.ignore), centre=self.centre, image_size=self.image_size,
                           extra=dict(self.extra))

    # --- conversions -------------------------------------------------------------------------------------------
    def boxes_as(self, kind: str, centre=None) -> np.ndarray:
        """This sequence's boxes in another kind ("polar" | "rotated" | "aabb" | "centre" = (x, y) points).

        Polar ↔ rotated need the camera ``centre`` (default: the sequence's own).
        """
        from .. import geometry as g

        c = self.centre if centre is None else centre
        need_c = {("polar", "rotated"), ("polar", "aabb"), ("rotated", "polar"), ("polar", "centre"),
                  ("aabb", "polar")}
        if (self.kind, kind) in need_c and c is None:
            raise InputDataError(f"{self.name}: converting {self.kind} boxes to {kind} needs the camera centre; "
                                 f"give the annotations a 'centre' or use a camera.yaml")
        b = self.boxes
        if kind == self.kind:
            return b.copy()
        if len(b) == 0:
            return np.zeros((0, 2 if kind == "centre" else _NCOLS[kind]))
        if self.kind == "polar":
            if kind == "rotated":
                return g.polar_to_rotated(b, c)
            if kind == "aabb":
                return g.polar_to_aabb(b, c)
            if kind == "centre":
                return g.polar_box_centre(b, c)
        if self.kind == "rotated":
            if kind == "polar":
                return g.rotated_to_polar(b, c)
            if kind == "aabb":
                cor = g.rotated_corners(b)
                lo, hi = cor.min(axis=1), cor.max(axis=1)
                return np.concatenate([lo, hi - lo], axis=1)
            if kind == "centre":
                return b[:, :2].copy()
        if self.kind == "aabb":
            if kind == "centre":
                return b[:, :2] + 0.5 * b[:, 2:4]
            if kind == "rotated":
                return np.concatenate([b[:, :2] + 0.5 * b[:, 2:4], b[:, 2:4], np.zeros((len(b), 1))], axis=1)
            if kind == "polar":
                rb = np.concatenate([b[:, :2] + 0.5 * b[:, 2:4], b[:, 2:4], np.zeros((len(b), 1))], axis=1)
                return g.rotated_to_polar(rb, c)
        raise ValueError(f"cannot convert {self.kind} boxes to {kind!r}")


# --------------------------------------------------------------------------------------------------------------
# omnitrack formats
# --------------------------------------------------------------------------------------------------------------
def from_annotations(ann) -> BoxSequence:
    """An :class:`omnitrack.io.annotations.Annotations` → polar ground truth."""
    a = ann.to_array()
    return BoxSequence(ann.sequence, "polar", len(ann.frames), a[:, 0].astype(int), a[:, 2:6], ids=a[:, 1],
                       visibility=a[:, 6], centre=tuple(ann.centre), image_size=tuple(ann.image_size))


def read_omnitrack_annotations(path: str | Path) -> BoxSequence:
    from .annotations import Annotations

    return from_annotations(Annotations.load(path))


def from_detections_table(name: str, table: np.ndarray, n_frames: int = 0, centre=None) -> BoxSequence:
    """A detections structured array (``omnitrack.io.tables``) → polar detections (no ids)."""
    return BoxSequence(name, "polar", n_frames, table["frame"],
                       np.stack([table[c] for c in ("theta", "dtheta", "r_in", "r_out")], axis=1).reshape(-1, 4),
                       scores=table["score"], probs=table["prob"], centre=centre)


def from_tracks_table(name: str, table: np.ndarray, n_frames: int = 0, centre=None) -> BoxSequence:
    """A tracks structured array → polar tracks with ids."""
    return BoxSequence(name, "polar", n_frames, table["frame"],
                       np.stack([table[c] for c in ("theta", "dtheta", "r_in", "r_out")], axis=1).reshape(-1, 4),
                       ids=table["track_id"], scores=table["score"], centre=centre)


# --------------------------------------------------------------------------------------------------------------
# CEPDOF / COCO rotated-box JSON, DAFTrack list JSON
# --------------------------------------------------------------------------------------------------------------
_TRAILING_NUM = re.compile(r"(\d+)(?:\.[A-Za-z0-9]+)?$")


def _frame_numbers(names: list[str]) -> list[int]:
    """0-based frames from names ending in digits (1-based in the datasets); else the order given."""
    nums = []
    for n in names:
        m = _TRAILING_NUM.search(Path(str(n)).name)
        if m is None:
            return list(range(len(names)))
        nums.append(int(m.group(1)))
    if len(set(nums)) != len(nums):
        return list(range(len(names)))
    base = 1 if min(nums, default=1) >= 1 else 0
    return [v - base for v in nums]


def _load_json_any(path: Path) -> Any:
    try:
        if path.name.endswith(".gz"):
            with gzip.open(path, "rt", encoding="utf-8") as fh:
                return json.load(fh)
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputDataError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputDataError(f"{path}: not readable JSON ({exc}); check the file") from None


def _check_rboxes(b: np.ndarray, path: Path) -> np.ndarray:
    b = np.asarray(b, dtype=float).reshape(-1, 5) if np.size(b) else np.zeros((0, 5))
    if not np.all(np.isfinite(b)):
        raise InputDataError(f"{path}: non-finite rotated box values; fix the annotation file")
    if len(b) and (b[:, 2].min() <= 0 or b[:, 3].min() <= 0):
        raise InputDataError(f"{path}: rotated box with non-positive width/height; fix the annotation file")
    return b


def read_cepdof_json(path: str | Path, obj: Any | None = None) -> BoxSequence:
    """CEPDOF / COCO rotated-box JSON → rotated ground truth (one sequence, named after the file)."""
    path = Path(path)
    obj = _load_json_any(path) if obj is None else obj
    if not isinstance(obj, dict) or "images" not in obj or "annotations" not in obj:
        raise InputDataError(f"{path}: not a COCO/CEPDOF JSON (needs 'images' and 'annotations')")
    try:
        images = list(obj["images"])
        frames = _frame_numbers([im.get("file_name", im["id"]) for im in images])
        fmap = {im["id"]: f for im, f in zip(images, frames)}
        sizes = {(int(im["width"]), int(im["height"])) for im in images if "width" in im and "height" in im}
        rows, ids, fr = [], [], []
        for k, a in enumerate(obj["annotations"]):
            if a["image_id"] not in fmap:
                raise InputDataError(f"{path}: annotation {k} refers to unknown image_id {a['image_id']!r}")
            rows.append([float(v) for v in a["bbox"]])
            pid = a.get("person_id", a.get("track_id", a.get("id", -1)))
            ids.append(int(pid) if pid is not None else -1)
            fr.append(fmap[a["image_id"]])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputDataError(f"{path}: malformed COCO/CEPDOF JSON ({type(exc).__name__}: {exc})") from None
    boxes = _check_rboxes(rows, path)
    size = sorted(sizes)[0] if len(sizes) == 1 else None
    centre = ((size[0] - 1) / 2.0, (size[1] - 1) / 2.0) if size else None
    has_pid = any("person_id" in a for a in obj["annotations"])
    stem = path.name.split(".")[0]
    return BoxSequence(stem, "rotated", (max(frames) + 1) if frames else 0, fr, boxes,
                       ids=np.asarray(ids) if has_pid else None, centre=centre, image_size=size)


def read_daftrack_json(path: str | Path, obj: Any | None = None, image_size: tuple[int, int] | None = None
                       ) -> BoxSequence:
    """DAFTrack / WEPDTOF list JSON (``[{img_name, bboxes, scores, id}]``, .json or .json.gz) → rotated boxes."""
    path = Path(path)
    obj = _load_json_any(path) if obj is None else obj
    if not isinstance(obj, list):
        raise InputDataError(f"{path}: expected a JSON list of frames with img_name/bboxes/id")
    try:
        frames = _frame_numbers([e["img_name"] for e in obj])
        fr, rows, ids, sc = [], [], [], []
        for f, e in zip(frames, obj):
            bb = e.get("bboxes", [])
            idl = e.get("id", [-1] * len(bb))
            sl = e.get("scores", [1.0] * len(bb))
            if len(idl) != len(bb) or len(sl) != len(bb):
                raise InputDataError(f"{path}: frame {e['img_name']!r} has {len(bb)} boxes but "
                                     f"{len(idl)} ids / {len(sl)} scores")
            fr += [f] * len(bb)
            rows += [[float(v) for v in b] for b in bb]
            ids += [int(i) for i in idl]
            sc += [float(s) for s in sl]
    except (KeyError, TypeError, ValueError) as exc:
        raise InputDataError(f"{path}: malformed DAFTrack JSON ({type(exc).__name__}: {exc})") from None
    centre = ((image_size[0] - 1) / 2.0, (image_size[1] - 1) / 2.0) if image_size else None
    return BoxSequence(path.name.split(".")[0], "rotated", (max(frames) + 1) if frames else 0, fr,
                       _check_rboxes(rows, path), ids=ids, scores=sc, centre=centre, image_size=image_size)


# --------------------------------------------------------------------------------------------------------------
# MOTChallenge
# --------------------------------------------------------------------------------------------------------------
def _seqinfo_length(folder: Path) -> int:
    ini = folder / "seqinfo.ini"
    if ini.exists():
        m = re.search(r"^\s*seqLength\s*=\s*(\d+)", ini.read_text(errors="replace"), re.M)
        if m:
            return int(m.group(1))
    return 0


def read_mot(path: str | Path, is_gt: bool | None = None, name: str | None = None, n_frames: int = 0
             ) -> BoxSequence:
    """MOTChallenge gt.txt or results txt → axis-aligned boxes (0-based frames).

    ``is_gt`` defaults to "the file is called gt.txt". The sequence length comes from ``seqinfo.ini`` beside the
    ``gt/`` folder when present. Name: the ``<seq>`` of ``<seq>/gt/gt.txt``, else the file stem.
    """
    path = Path(path)
    if not path.exists():
        raise InputDataError(f"{path}: file not found")
    is_gt = (path.name == "gt.txt") if is_gt is None else is_gt
    if name is None:
        name = path.parent.parent.name if path.parent.name == "gt" else path.stem
    if not n_frames and path.parent.name == "gt":
        n_frames = _seqinfo_length(path.parent.parent)
    rows = []
    for ln, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
        line = line.strip()
        if not line:
            continue
        parts = re.split(r"[,\s]+", line)
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            raise InputDataError(f"{path}: line {ln} is not numeric MOT data: {line[:80]!r}") from None
        if len(vals) < 6:
            raise InputDataError(f"{path}: line {ln} has {len(vals)} fields; MOT needs frame,id,left,top,w,h,...")
        vals += [1.0, 1.0, 1.0][: max(0, 9 - len(vals))]
        rows.append(vals[:9])
    a = np.asarray(rows, dtype=float).reshape(-1, 9)
    if len(a) and a[:, 0].min() < 1:
        raise InputDataError(f"{path}: frame {int(a[:, 0].min())} < 1; MOTChallenge frames are 1-based")
    if not np.all(np.isfinite(a[:, 2:6])):
        raise InputDataError(f"{path}: non-finite box values")
    ignore = None
    vis = None
    if is_gt:
        conf, cls = a[:, 6], a[:, 7]
        distractor = np.isin(cls, MOT_DISTRACTOR_CLASSES)
        keep = (conf != 0) & ((cls == 1) | distractor)
        a, distractor = a[keep], distractor[keep]
        ignore = distractor
        vis = np.clip(a[:, 8], 0.0, 1.0)
    n = max(n_frames, int(a[:, 0].max()) if len(a) else 0)
    return BoxSequence(name, "aabb", n, a[:, 0].astype(int) - 1, a[:, 2:6], ids=a[:, 1].astype(int),
                       scores=None if is_gt else a[:, 6], visibility=vis, ignore=ignore)


def write_mot(path: str | Path, seq: BoxSequence) -> Path:
    """Write an aabb sequence in MOTChallenge layout (1-based frames)."""
    from ..workspace import atomic_write_text

    if seq.kind != "aabb":
        raise ValueError("write_mot needs an aabb sequence; convert with boxes_as('aabb')")
    lines = []
    ids = seq.ids if seq.ids is not None else np.full(len(seq), -1)
    sc = seq.scores if seq.scores is not None else np.ones(len(seq))
    for f, i, b, s in zip(seq.frame, ids, seq.boxes, sc):
        lines.append(f"{f + 1},{i},{b[0]:.3f},{b[1]:.3f},{b[2]:.3f},{b[3]:.3f},{s:.4f},-1,-1,-1")
    return atomic_write_text(path, "\n".join(lines) + ("\n" if lines else ""))


# --------------------------------------------------------------------------------------------------------------
# Dispatch
# --------------------------------------------------------------------------------------------------------------
GT_FORMATS = ("auto", "omnitrack", "cepdof", "daftrack", "mot")


def _sniff_json(path: Path, fmt: str) -> BoxSequence:
    obj = _load_json_any(path)
    if fmt in ("auto", "omnitrack") and isinstance(obj, dict) and obj.get("format") == "omnitrack-annotations":
        from .annotations import Annotations

        return from_annotations(Annotations.from_json(obj, path))
    if fmt in ("auto", "cepdof") and isinstance(obj, dict) and "annotations" in obj:
        return read_cepdof_json(path, obj)
    if fmt in ("auto", "daftrack") and isinstance(obj, list):
        return read_daftrack_json(path, obj)
    raise InputDataError(f"{path}: not a {'known' if fmt == 'auto' else fmt} ground-truth JSON (omnitrack "
                         f"annotations, COCO/CEPDOF rotated boxes or a DAFTrack frame list)")


def read_ground_truth(path: str | Path, fmt: str = "auto") -> dict[str, BoxSequence]:
    """Ground truth from a file or folder → ``{sequence: BoxSequence}``.

    Accepts an omnitrack ``annotations/<seq>.json`` file or folder of them, a dataset folder containing
    ``annotations/``, a CEPDOF/COCO or DAFTrack JSON(.gz), a MOT ``gt.txt`` or a MOT folder ``<seq>/gt/gt.txt``.
    """
    if fmt not in GT_FORMATS:
        raise InputDataError(f"ground-truth format {fmt!r} unknown; use one of {', '.join(GT_FORMATS)}")
    path = Path(path)
    if not path.exists():
        raise InputDataError(f"{path}: ground truth not found; give an annotations folder/file, a CEPDOF JSON "
                             f"or a MOT gt.txt")
    out: dict[str, BoxSequence] = {}
    if path.is_file():
        seq = read_mot(path) if path.suffix == ".txt" else _sniff_json(path, fmt)
        out[seq.name] = seq
        return out
    if (path / "annotations").is_dir():
        path = path / "annotations"
    mot = sorted(path.glob("*/gt/gt.txt")) + ([path / "gt" / "gt.txt"] if (path / "gt" / "gt.txt").exists() else [])
    jsons = sorted(p for p in path.iterdir() if p.is_file() and (p.name.endswith(".json")
                                                                    or p.name.endswith(".json.gz")))
    if fmt == "mot" or (mot and fmt == "auto"):
        for p in mot:
            s = read_mot(p)
            out[s.name] = s
    if fmt != "mot":
        for p in jsons:
            if p.name.endswith(".spec.json"):
                continue
            s = _sniff_json(p, fmt)
            if s.name in out:
                raise InputDataError(f"{p}: sequence {s.name!r} appears twice in {path}")
            out[s.name] = s
    if not out:
        raise InputDataError(f"{path}: no ground truth found (expected annotations/*.json, *.json(.gz) "
                             f"or <seq>/gt/gt.txt)")
    return out


__all__ = ["BoxSequence", "BOX_KINDS", "GT_FORMATS", "from_annotations", "from_detections_table",
           "from_tracks_table", "read_omnitrack_annotations", "read_cepdof_json", "read_daftrack_json",
           "read_mot", "write_mot", "read_ground_truth"]
