"""The omnitrack annotations format (``annotations/<seq>.json``, DESIGN §4).

```
{"format": "omnitrack-annotations", "version": 1,
 "sequence": "visible_000", "image_size": [w, h], "fps": 10.0,
 "centre": [cx, cy],                      # the camera centre the polar boxes are measured about
 "frames": [{"frame": 0, "time": 0.0,
             "people": [{"id": 3, "theta": .., "dtheta": .., "r_in": .., "r_out": ..,
                         "visibility": 0.93,              # 0..1, fraction of the body's pixels not occluded
                         "rbox": [cx, cy, w, h, deg],     # optional, CEPDOF convention
                         "world": [X, Y, Z]}]}]}          # optional, metres (feet position on the floor)
```
Frames are 0-based. Every frame of the sequence is listed (an empty ``people`` list means "nobody there"), so a
missing frame and an empty frame are not confused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..errors import ArtefactError
from ..workspace import check_header, header, read_json, write_json


@dataclass
class PersonBox:
    id: int
    theta: float
    dtheta: float
    r_in: float
    r_out: float
    visibility: float = 1.0
    rbox: list[float] | None = None
    world: list[float] | None = None

    @property
    def polar(self) -> tuple[float, float, float, float]:
        return (self.theta, self.dtheta, self.r_in, self.r_out)

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"id": int(self.id), "theta": float(self.theta), "dtheta": float(self.dtheta),
                             "r_in": float(self.r_in), "r_out": float(self.r_out),
                             "visibility": float(self.visibility)}
        if self.rbox is not None:
            d["rbox"] = [float(v) for v in self.rbox]
        if self.world is not None:
            d["world"] = [float(v) for v in self.world]
        return d


@dataclass
class FrameAnnotation:
    frame: int
    time: float
    people: list[PersonBox] = field(default_factory=list)


@dataclass
class Annotations:
    sequence: str
    image_size: tuple[int, int]
    centre: tuple[float, float]
    fps: float
    frames: list[FrameAnnotation]
    extra: dict[str, Any] = field(default_factory=dict)

    # --- views -------------------------------------------------------------------------------------------------
    def by_frame(self) -> dict[int, FrameAnnotation]:
        return {f.frame: f for f in self.frames}

    def to_array(self) -> np.ndarray:
        """(N, 7) float array: frame, id, theta, dtheta, r_in, r_out, visibility."""
        rows = [(f.frame, p.id, p.theta, p.dtheta, p.r_in, p.r_out, p.visibility)
                for f in self.frames for p in f.people]
        return np.asarray(rows, dtype=float).reshape(-1, 7)

    # --- io ----------------------------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {**header("omnitrack-annotations"), "sequence": self.sequence,
                "image_size": [int(self.image_size[0]), int(self.image_size[1])],
                "centre": [float(self.centre[0]), float(self.centre[1])], "fps": float(self.fps),
                **self.extra,
                "frames": [{"frame": int(f.frame), "time": float(f.time),
                            "people": [p.to_json() for p in f.people]} for f in self.frames]}

    def save(self, path: str | Path) -> Path:
        return write_json(path, self.to_json(), indent=None)

    @classmethod
    def from_json(cls, obj: dict[str, Any], path: str | Path | None = None) -> "Annotations":
        check_header(obj, "omnitrack-annotations", path)
        where = f"{path}: " if path else ""
        try:
            frames = []
            for f in obj["frames"]:
                people = []
                for p in f.get("people", []):
                    pb = PersonBox(id=int(p["id"]), theta=float(p["theta"]), dtheta=float(p["dtheta"]),
                                   r_in=float(p["r_in"]), r_out=float(p["r_out"]),
                                   visibility=float(p.get("visibility", 1.0)),
                                   rbox=p.get("rbox"), world=p.get("world"))
                    _validate_person(pb, where, f.get("frame"))
                    people.append(pb)
                frames.append(FrameAnnotation(frame=int(f["frame"]), time=float(f.get("time", 0.0)),
                                              people=people))
            known = {"format", "version", "sequence", "image_size", "centre", "fps", "frames"}
            extra = {k: v for k, v in obj.items() if k not in known}
            w, h = obj["image_size"]
            c = obj.get("centre", [(w - 1) / 2, (h - 1) / 2])
            return cls(sequence=str(obj["sequence"]), image_size=(int(w), int(h)), centre=(float(c[0]), float(c[1])),
                       fps=float(obj.get("fps", 0.0)), frames=frames, extra=extra)
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtefactError(f"{where}malformed omnitrack annotations ({type(exc).__name__}: {exc})") from None

    @classmethod
    def load(cls, path: str | Path) -> "Annotations":
        return cls.from_json(read_json(path), path)


def _validate_person(p: PersonBox, where: str, frame: Any) -> None:
    vals = (p.theta, p.dtheta, p.r_in, p.r_out, p.visibility)
    if not all(math.isfinite(v) for v in vals):
        raise ArtefactError(f"{where}frame {frame}, person {p.id}: non-finite polar box {vals}")
    if not (0 < p.dtheta <= 2 * math.pi + 1e-9) or p.r_in < 0 or p.r_out <= p.r_in:
        raise ArtefactError(f"{where}frame {frame}, person {p.id}: invalid polar box "
                            f"(dtheta={p.dtheta:.4g}, r_in={p.r_in:.4g}, r_out={p.r_out:.4g}); "
                            f"need 0 < dtheta <= 2π and 0 <= r_in < r_out")
    if not (0.0 <= p.visibility <= 1.0):
        raise ArtefactError(f"{where}frame {frame}, person {p.id}: visibility {p.visibility} outside [0, 1]")


def frames_from_rows(rows: Iterable[tuple], n_frames: int, fps: float) -> list[FrameAnnotation]:
    """Build a full frame list (every frame present) from (frame, PersonBox) rows."""
    frames = [FrameAnnotation(frame=i, time=i / fps if fps else 0.0) for i in range(n_frames)]
    for fi, pb in rows:
        frames[int(fi)].people.append(pb)
    return frames
