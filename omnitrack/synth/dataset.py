"""Whole synthetic datasets: presets → sequence specs → rendered files (DESIGN §3 layout, data/README.md).

```
OUT/dataset.yaml              format omnitrack-dataset: name, preset, seed, sequences (name, split, modality,
                              polarity, frames, fps, camera preset/mount/height/size, people, seed, camera path, ...)
OUT/camera.yaml               the true camera when every sequence shares one rig;
OUT/cameras/<seq>.yaml        per-sequence cameras when the preset mixes rigs (``mixed``); dataset.yaml names each
                              sequence's camera file either way (key ``camera``, relative to OUT)
OUT/videos/<seq>.mp4          mp4v video (write_video)
OUT/frames/<seq>/000000.png   lossless frames (write_frames)
OUT/annotations/<seq>.json    omnitrack-annotations (exact ground truth)
OUT/boards/                   checkerboard views + camera.yaml + boards.json + corners.json (--boards N)
OUT/preview.png               contact sheet with the ground-truth boxes (--preview)
```
Each sequence is a pure function of (spec, camera, config): the specs are drawn from the master seed before any
rendering, so ``--jobs N`` gives the same files as ``--jobs 1``.
"""

from __future__ import annotations

import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BatchError, UsageError
from ..workspace import header, write_yaml

# Preset table: what each preset renders. Overridable per field by SynthConfig (sequences, frames, size, ...).
PRESETS: dict[str, dict[str, Any]] = {
    # demo: four visible training rooms, because visible people against cluttered rooms are the hard case (one
    # visible room → four: held-out AP50 over 8 test sequences of another seed 0.577 → 0.686; eight rooms of half
    # the frames gave no more, 0.684); and crowded training rooms, 6-12 people in the visible ones and 3-7 in the
    # thermal ones where the test rooms have 2-5 (a "<split>_people[_<modality>]" key overrides "people"): the
    # visible misses were people with busy surroundings (median gradient ring-to-inside ratio 1.9 against 3.0 for
    # those found), and a crowd gives the template more people, more of them beside someone else. Held-out AP50 over
    # the 8 sequences, trained on the demo's seed-0 / seed-5 training draws: 0.795 / 0.820 → 0.830 / 0.845 (visible
    # 0.692 / 0.735 → 0.755 / 0.804, thermal 0.891 / 0.903 → 0.895 / 0.893); make demo AP50 0.742 → 0.803 and, over
    # track seeds 0-2, MOTA 0.645 → 0.694, IDF1 0.684 → 0.683, HOTA 0.495 → 0.510. Crowding the visible rooms only:
    # 0.832 / 0.817 (thermal 0.886 / 0.865: one template serves both, and visible positives then outnumber thermal
    # ones 5:1), make demo MOTA 0.656, IDF1 0.716. Every room 6-12: 0.834 at seed 0, but make demo's thermal
    # precision at p ≥ 0.5 fell 0.91 → 0.71 (near-axis false positives beside groups; crowded calibration frames
    # also inflate the posterior for sparse rooms) and MOTA 0.651 → 0.611.
    "demo": {"size": (640,), "frames": 100, "train": ["visible"] * 4 + ["thermal", "thermal-switched"],
             "test": ["visible", "visible", "thermal", "thermal-switched"], "rigs": [("hyperbolic", "ceiling")],
             "height": (2.9, 2.9), "people": (2, 5), "train_people_visible": (6, 12), "train_people_thermal": (3, 7),
             "boards": 0},
    "visible": {"size": (640,), "frames": 200, "n_train": 6, "n_test": 3, "modality": "visible",
                "rigs": [("hyperbolic", "ceiling")], "height": (2.5, 3.5), "boards": 0},
    "thermal": {"size": (640,), "frames": 200, "n_train": 6, "n_test": 3, "modality": "thermal",
                "rigs": [("hyperbolic", "ceiling")], "height": (2.5, 3.5), "boards": 0},
    # mixed: the varied set the shipped model trains on: overhead fisheye weighted up (the real footage users
    # bring), low to high ceilings (people fill more or fewer pixels), crowds, and real-camera degradations
    # (lighting gradient, low-res thermal, thermal halo / sharpening, JPEG blocks, motion blur, over/under exposure,
    # colour casts, chromatic aberration, high-gain noise; appearance.Degrade); crowds of up to 22 people
    "mixed": {"size": (640, 1024), "frames": 150, "n_train": 8, "n_test": 4, "modality": "mixed",
              "rigs": [("hyperbolic", "ceiling"), ("parabolic", "ceiling"), ("fisheye", "ceiling"),
                       ("fisheye", "ceiling"), ("hyperbolic", "floor"), ("fisheye", "floor")],
              "height": (2.3, 4.2), "floor_height": (0.6, 1.2), "people": (2, 22), "clutter": (8, 22),
              "degrade": True, "boards": 0},
    "boards": {"size": (640,), "frames": 0, "n_train": 0, "n_test": 0, "modality": "visible",
               "rigs": [("hyperbolic", "ceiling")], "height": (2.8, 2.8), "boards": 12},
}


def _default_people():
    from ..config.synth import SynthConfig

    return tuple(SynthConfig.__dataclass_fields__["people"].default)


def _default_clutter():
    from ..config.synth import SynthConfig

    return tuple(SynthConfig.__dataclass_fields__["clutter"].default)


_DEFAULT_PEOPLE = _default_people()  # a preset's own people range applies unless the user changed synth.people
_DEFAULT_CLUTTER = _default_clutter()  # likewise its clutter range (preset key "clutter")


def _pick(rng, n: int) -> int:
    # an index from one uniform double: consecutive small-range rng.integers calls share one 64-bit draw and
    # came out visibly correlated here (rig index vs size index)
    return min(n - 1, int(rng.random() * n))


def _modality_list(rng, n: int, modality: str, polarity_fraction: float) -> list[str]:
    out = []
    for k in range(n):
        if modality == "visible":
            m = "visible"
        elif modality == "thermal":
            m = "thermal"
        else:
            m = "visible" if k % 2 == 0 else "thermal"
        if m == "thermal" and rng.random() < polarity_fraction:
            m = "thermal-switched"
        out.append(m)
    return out


def _people_range(p: dict, split: str, modality: str) -> tuple[int, int]:
    """A preset's people range for one sequence: ``<split>_people_<modality>`` (modality visible or thermal, the
    switched thermal included), else ``<split>_people``, else ``people``, else the config default."""
    mod = "thermal" if modality.startswith("thermal") else "visible"
    for key in (f"{split}_people_{mod}", f"{split}_people", "people"):
        if key in p:
            return p[key]
    return _DEFAULT_PEOPLE


def make_specs(cfg, user_camera=None, splits=("train", "test")) -> list[dict[str, Any]]:
    """The sequence specs of a dataset (plain values only), drawn from ``cfg.seed``."""
    p = PRESETS[cfg.preset]
    specs: list[dict[str, Any]] = []
    for si, split in enumerate(("train", "test")):
        # each split draws from its own stream, so the test split does not change when the training set grows
        rng = np.random.default_rng([int(cfg.seed), 4242, si])
        if cfg.sequences:
            n = cfg.sequences
            mods = None
        elif f"{split}" in p:
            mods = list(p[split])
            n = len(mods)
        else:
            n = p.get(f"n_{split}", 0)
            mods = None
        if mods is None or cfg.modality != "preset":
            mode = p.get("modality", "mixed") if cfg.modality == "preset" else cfg.modality
            mods = _modality_list(rng, n, mode, cfg.polarity_fraction)
        for k in range(n):
            if split not in splits:
                break
            rig = p["rigs"][_pick(rng, len(p["rigs"]))]
            cam_preset = rig[0] if cfg.camera_preset == "preset" else cfg.camera_preset
            mount = rig[1] if cfg.mount == "preset" else cfg.mount
            size = int(cfg.size or p["size"][_pick(rng, len(p["size"]))])
            hr = p.get("floor_height", (0.6, 1.2)) if mount == "floor" else p["height"]
            height = float(cfg.height_m or round(float(rng.uniform(*hr)), 3))
            m = mods[k]
            lo, hi = _people_range(p, split, m) if tuple(cfg.people) == _DEFAULT_PEOPLE else cfg.people
            spec = {"name": f"{split}_{k:03d}_{m.split('-')[0]}", "split": split,
                    "modality": "thermal" if m.startswith("thermal") else "visible",
                    "switched": m == "thermal-switched",
                    "polarity": "switched" if m == "thermal-switched" else "normal",
                    "frames": int(cfg.frames or p["frames"]),
                    "fps": float(cfg.fps), "people": int(rng.integers(lo, hi + 1)),
                    "seed": int(rng.integers(0, 2 ** 31 - 1)), "degrade": bool(p.get("degrade", False))}
            if "clutter" in p and tuple(cfg.clutter) == _DEFAULT_CLUTTER:
                spec["clutter"] = [int(v) for v in p["clutter"]]
            if spec["switched"]:
                spec["name"] += "_switched"
            if user_camera is not None:
                spec.update(camera_preset="user", mount=user_camera.mount, height_m=float(user_camera.height_m),
                            size=int(user_camera.image_size[0]))
            else:
                spec.update(camera_preset=cam_preset, mount=mount, height_m=height, size=size)
            specs.append(spec)
    return specs


def spec_camera(spec: dict, user_camera=None):
    if user_camera is not None:
        return user_camera
    from ..camera.presets import get_preset

    return get_preset(spec["camera_preset"], spec["size"], spec["mount"], spec["height_m"])


def render_one(spec: dict, cam_dict: dict, cfg, out: str) -> dict[str, Any]:
    """Render and write one sequence (the unit of ``--jobs`` parallelism). Returns a summary."""
    import cv2

    from ..camera import from_dict
    from .sequence import render_sequence

    out_p = Path(out)
    camera = from_dict(cam_dict)
    name = spec["name"]
    t0 = time.perf_counter()
    frames_dir = out_p / "frames" / name
    if cfg.write_frames:
        frames_dir.mkdir(parents=True, exist_ok=True)
    writer = None
    vid_path = out_p / "videos" / f"{name}.mp4"
    tmp_vid = None
    if cfg.write_video:
        vid_path.parent.mkdir(parents=True, exist_ok=True)
        tmp_vid = vid_path.with_name(f".{name}.tmp.mp4")
        writer = cv2.VideoWriter(str(tmp_vid), cv2.VideoWriter_fourcc(*"mp4v"), float(spec["fps"]),
                                 tuple(camera.image_size))

    def on_frame(i, img):
        if cfg.write_frames:
            cv2.imwrite(str(frames_dir / f"{i:06d}.png"), img)
        if writer is not None:
            writer.write(img)

    try:
        ann = render_sequence(spec, camera, cfg, on_frame=on_frame)
    finally:
        if writer is not None:
            writer.release()
    if tmp_vid is not None:
        os.replace(tmp_vid, vid_path)
    ann.save(out_p / "annotations" / f"{name}.json")
    n_boxes = sum(len(f.people) for f in ann.frames)
    return {"name": name, "seconds": time.perf_counter() - t0, "boxes": n_boxes, "frames": len(ann.frames)}


class _Bar:
    """A minimal stderr progress bar, drawn only on a TTY."""

    def __init__(self, total: int, label: str, enabled: bool):
        self.total = max(int(total), 1)
        self.n = 0
        self.label = label
        self.enabled = enabled and sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def update(self, k: int = 1):
        self.n += k
        if not self.enabled:
            return
        frac = min(1.0, self.n / self.total)
        w = 30
        el = time.perf_counter() - self.t0
        sys.stderr.write(f"\r{self.label} [{'#' * int(frac * w):<{w}}] {self.n}/{self.total} {el:5.1f}s")
        sys.stderr.flush()

    def close(self):
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def build_dataset(cfg, out: str | Path, user_camera=None, jobs: int = 1, preview: bool = False,
                  progress: bool = True, splits=("train", "test")) -> Path:
    """Render the whole dataset of ``cfg`` into ``out``; return ``out``."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"synth output {out} exists and is not a folder; give a folder path")
    out.mkdir(parents=True, exist_ok=True)
    if jobs < 1:
        raise UsageError(f"--jobs {jobs}: need at least 1")
    specs = make_specs(cfg, user_camera, splits)
    cams = [spec_camera(s, user_camera) for s in specs]
    digests = {c.digest() for c in cams}
    shared = len(digests) <= 1
    for s, c in zip(specs, cams):
        if shared:
            s["camera"] = "camera.yaml"
        else:
            s["camera"] = f"cameras/{s['name']}.yaml"
            c.save(out / s["camera"])
        if cfg.write_video:
            s["video"] = f"videos/{s['name']}.mp4"
        if cfg.write_frames:
            s["frames_dir"] = f"frames/{s['name']}"
        s["annotations"] = f"annotations/{s['name']}.json"
    n_boards = cfg.boards if cfg.boards else PRESETS[cfg.preset]["boards"]
    if shared and cams:
        cams[0].save(out / "camera.yaml")
    elif not cams:
        base = user_camera if user_camera is not None else spec_camera(
            {"camera_preset": "hyperbolic" if cfg.camera_preset == "preset" else cfg.camera_preset,
             "size": cfg.size or PRESETS[cfg.preset]["size"][0],
             "mount": "ceiling" if cfg.mount == "preset" else cfg.mount,
             "height_m": cfg.height_m or PRESETS[cfg.preset]["height"][0]})
        base.save(out / "camera.yaml")
        cams_for_boards = base
    if cams:
        cams_for_boards = cams[0]

    failures: dict[str, str] = {}
    summaries: dict[str, dict] = {}
    total = sum(s["frames"] for s in specs)
    bar = _Bar(total, f"synth {cfg.preset}", progress)
    if jobs == 1 or len(specs) <= 1:
        for s, c in zip(specs, cams):
            try:
                summaries[s["name"]] = render_one(s, c.to_dict(), cfg, str(out))
            except Exception as exc:  # noqa: BLE001 - a failing sequence is reported, the rest still render
                failures[s["name"]] = f"{type(exc).__name__}: {exc}"
            bar.update(s["frames"])
    else:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            futs = {ex.submit(render_one, s, c.to_dict(), cfg, str(out)): s for s, c in zip(specs, cams)}
            for fut in as_completed(futs):
                s = futs[fut]
                try:
                    summaries[s["name"]] = fut.result()
                except Exception as exc:  # noqa: BLE001
                    failures[s["name"]] = f"{type(exc).__name__}: {exc}"
                bar.update(s["frames"])
    bar.close()
    boards_info = None
    if n_boards:
        from .boards import render_boards

        pattern = tuple(cfg.board_pattern)
        info = render_boards(cams_for_boards, n_boards, pattern, cfg.board_square, cfg.seed, out / "boards", cfg)
        boards_info = {"folder": "boards", "views": n_boards, "complete": info["complete"],
                       "pattern": list(pattern), "square": cfg.board_square, "camera": "boards/camera.yaml",
                       "corners": "boards/corners.json", "extrinsics": "boards/boards.json"}
    meta = {**header("omnitrack-dataset"), "name": f"synth-{cfg.preset}-{cfg.seed}", "preset": cfg.preset,
            "seed": int(cfg.seed), "generator": "omnitrack synth",
            "world_frame": "metres; floor z = 0, z up; camera viewpoint at (0, 0, height_m); world x = camera x",
            "camera": "camera.yaml" if shared else None, "sequences": specs}
    if boards_info:
        meta["boards"] = boards_info
    write_yaml(out / "dataset.yaml", meta)
    if preview and specs:
        contact_sheet(out, n=cfg.preview_frames)
    if failures:
        raise BatchError(f"synth: {len(failures)} of {len(specs)} sequences failed: "
                         + "; ".join(f"{k}: {v}" for k, v in failures.items()), failures)
    return out


def read_frame(out: Path, spec: dict, index: int):
    import cv2

    if "frames_dir" in spec:
        return cv2.imread(str(out / spec["frames_dir"] / f"{index:06d}.png"))
    cap = cv2.VideoCapture(str(out / spec["video"]))
    cap.set(cv2.CAP_PROP_POS_FRAMES, index)
    ok, img = cap.read()
    cap.release()
    return img if ok else None


def draw_polar_box(img, box, centre, colour=(0, 0, 255), thickness=1):
    import cv2

    th, dth, rin, rout = box
    n = max(8, int(dth / (2 * math.pi) * 120))
    a = np.linspace(th - dth / 2, th + dth / 2, n)
    outer = np.stack([centre[0] + rout * np.cos(a), centre[1] + rout * np.sin(a)], 1)
    inner = np.stack([centre[0] + rin * np.cos(a[::-1]), centre[1] + rin * np.sin(a[::-1])], 1)
    pts = np.round(np.concatenate([outer, inner]) * 4).astype(np.int32)
    cv2.polylines(img, [pts], True, colour, thickness, cv2.LINE_AA, shift=2)


def contact_sheet(out: str | Path, n: int = 8, thumb: int = 360, path: str | Path | None = None) -> Path:
    """A grid of frames from the dataset's sequences with their ground-truth polar boxes → OUT/preview.png."""
    import cv2

    from ..io.annotations import Annotations
    from ..workspace import atomic_path, read_yaml

    out = Path(out)
    meta = read_yaml(out / "dataset.yaml", "omnitrack-dataset")
    specs = meta["sequences"]
    tiles = []
    k = 0
    while len(tiles) < n and specs and k < 4 * n:
        spec = specs[k % len(specs)]
        ann = Annotations.load(out / spec["annotations"])
        fi = min(len(ann.frames) - 1, (k // len(specs)) * max(1, len(ann.frames) // 3) + len(ann.frames) // 4)
        k += 1
        img = read_frame(out, spec, fi)
        if img is None:
            continue
        for p in ann.frames[fi].people:
            col = (0, 0, 255) if p.visibility > 0.5 else (0, 200, 255)
            draw_polar_box(img, p.polar, ann.centre, col, max(1, img.shape[0] // 400))
        img = cv2.resize(img, (thumb, thumb), interpolation=cv2.INTER_AREA)
        cv2.putText(img, f"{spec['name']} #{fi}", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1,
                    cv2.LINE_AA)
        tiles.append(img)
    if not tiles:
        raise UsageError(f"{out}: no frames to preview (write_frames and write_video both off?)")
    cols = min(4, len(tiles))
    rows = math.ceil(len(tiles) / cols)
    sheet = np.zeros((rows * thumb, cols * thumb, 3), np.uint8)
    for i, t in enumerate(tiles):
        r, c = divmod(i, cols)
        sheet[r * thumb:(r + 1) * thumb, c * thumb:(c + 1) * thumb] = t
    path = Path(path) if path else out / "preview.png"
    with atomic_path(path) as tmp:
        cv2.imwrite(str(tmp), sheet)
    return path


def config_for(cfg, **overrides):
    """``cfg`` with the non-None overrides applied (validated by the dataclass)."""
    ch = {k: v for k, v in overrides.items() if v is not None}
    return replace(cfg, **ch) if ch else cfg


__all__ = ["PRESETS", "make_specs", "build_dataset", "contact_sheet", "render_one", "config_for"]
