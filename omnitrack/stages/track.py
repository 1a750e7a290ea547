"""``omnitrack track``: detections/<seq>.csv (or external MOT / rotated-box files) → tracks/<seq>.{csv,mot.txt,json}.

Each sequence is a pure function of (its detections, the camera, the ``track`` config section, and without
``--detections-only`` the frames and the detector model of the appearance term); sequences run in a
process pool with ``jobs > 1``; a failing sequence is reported and the others complete (BatchError at the end).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
import zlib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from ..config.track import TrackConfig
from ..errors import BatchError, MissingArtefactError, OmnitrackError, UsageError
from ..workspace import Manifest, Workspace, digest_file, digest_obj, header, read_json, write_json

log = logging.getLogger(__name__)
STAGE = "track"
TRACKS_VERSION = 1


def _section(cfg) -> TrackConfig:
    if cfg is None:
        return TrackConfig()
    if isinstance(cfg, TrackConfig):
        return cfg
    sec = getattr(cfg, "track", None)
    if isinstance(sec, TrackConfig):
        return sec
    raise UsageError(f"track: config {type(cfg).__name__} has no 'track' section; pass an omnitrack Config")


def _load_camera(ws: Workspace):
    if not ws.camera.exists():
        return None
    from .. import camera as cam

    loader = getattr(cam, "load", None)
    if loader is None:
        raise MissingArtefactError(f"{ws.camera}: this build has no camera loader (omnitrack.camera.load); "
                                   f"use --detections-only without camera.yaml")
    return loader(ws.camera)


# --------------------------------------------------------------------------------------------------------------
# External detections: MOT det.txt, CEPDOF / COCO rotated-box JSON (with images, or a bare results list),
# DAFTrack frame lists, omnitrack annotations
# --------------------------------------------------------------------------------------------------------------
def _external_files(path: Path) -> list[Path]:
    """The detection files of ``--detections``: the file itself, or in a folder every ``<seq>/det/det.txt`` (else
    every ``*.txt`` but ``gt.txt``) and every ``*.json(.gz)`` (but ``*.spec.json``)."""
    if path.is_file():
        return [path]
    txt = sorted(path.rglob("det/det.txt")) or sorted(
        p for p in path.rglob("*.txt") if p.is_file() and p.name != "gt.txt")
    js = sorted(p for p in path.rglob("*") if p.is_file() and p.name.endswith((".json", ".json.gz"))
                and not p.name.endswith(".spec.json"))
    if not txt and not js:
        raise UsageError(f"--detections {path}: the folder holds no MOT det.txt or rotated-box JSON files")
    return txt + js


def _seqinfo(path: Path) -> dict[str, str]:
    """``seqinfo.ini`` beside a MOT detections file (``<seq>/det/det.txt`` → ``<seq>/seqinfo.ini``), as a dict."""
    import re

    for folder in (path.parent, path.parent.parent):
        ini = folder / "seqinfo.ini"
        if ini.is_file():
            out = {"__folder__": str(folder)}
            for line in ini.read_text(encoding="utf-8", errors="replace").splitlines():
                m = re.match(r"\s*([A-Za-z_]\w*)\s*=\s*(.*?)\s*$", line)
                if m:
                    out[m.group(1)] = m.group(2)
            return out
    return {}


def _ini_int(info: dict, key: str, path: Path) -> int | None:
    from ..errors import InputDataError

    if key not in info:
        return None
    try:
        v = int(float(info[key]))
    except ValueError:
        raise InputDataError(f"{info['__folder__']}/seqinfo.ini: {key} = {info[key]!r} is not a number "
                             f"(needed for {path.name}); fix seqinfo.ini") from None
    return v


def _read_mot_detections(path: Path):
    """MOT det.txt → (aabb BoxSequence, centre from seqinfo.ini or None, frames folder or None, fps or None)."""
    from ..errors import InputDataError
    from ..io import external as ex

    info = _seqinfo(path)
    name = path.parent.parent.name if path.parent.name == "det" else path.stem
    n = _ini_int(info, "seqLength", path) or 0
    seq = ex.read_mot(path, is_gt=False, name=name, n_frames=n)
    bad = (seq.boxes[:, 2] <= 0) | (seq.boxes[:, 3] <= 0) if len(seq) else np.zeros(0, bool)
    if bad.any():  # name the first bad line (read_mot keeps no line numbers: find it again)
        for ln, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
            parts = [v for v in line.replace(",", " ").split() if v]
            if len(parts) >= 6 and (float(parts[4]) <= 0 or float(parts[5]) <= 0):
                raise InputDataError(f"{path}: line {ln} has a box of width {parts[4]} / height {parts[5]}; MOT "
                                     f"boxes need width > 0 and height > 0")
    centre = None
    w, h = _ini_int(info, "imWidth", path), _ini_int(info, "imHeight", path)
    if w and h:
        centre = ((w - 1) / 2.0, (h - 1) / 2.0)
    frames_dir = None
    if info:
        d = Path(info["__folder__"]) / info.get("imDir", "img1")
        frames_dir = d if d.is_dir() else None
    fps = None
    if "frameRate" in info:
        try:
            fps = float(info["frameRate"])
        except ValueError:
            fps = None
    return seq, centre, frames_dir, fps


def _json_item_lines(text: str, key: str | None) -> list[int] | None:
    """Line numbers (1-based) of the items of a JSON list: the top level (``key`` None) or the value of a
    top-level object's ``key``. None when the text is not shaped that way. Only called to name a bad item."""
    dec = json.JSONDecoder()
    n = len(text)

    def skip(i):
        while i < n and text[i] in " \t\r\n":
            i += 1
        return i

    try:
        i = skip(0)
        if key is not None:
            if text[i] != "{":
                return None
            i = skip(i + 1)
            while text[i] != "}":
                k, i = dec.raw_decode(text, i)
                i = skip(i)
                if text[i] != ":":
                    return None
                i = skip(i + 1)
                if k == key:
                    break
                _, i = dec.raw_decode(text, i)
                i = skip(i)
                if text[i] == ",":
                    i = skip(i + 1)
            else:
                return None
        if text[i] != "[":
            return None
        i = skip(i + 1)
        lines, pos, line = [], 0, 1
        while text[i] != "]":
            line += text.count("\n", pos, i)
            pos = i
            lines.append(line)
            _, i = dec.raw_decode(text, i)
            i = skip(i)
            if text[i] == ",":
                i = skip(i + 1)
        return lines
    except (ValueError, IndexError):
        return None


def _read_json_text(path: Path) -> tuple[str, Any]:
    import gzip

    from ..errors import InputDataError

    try:
        if path.name.endswith(".gz"):
            with gzip.open(path, "rt", encoding="utf-8") as fh:
                text = fh.read()
        else:
            text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError, EOFError) as exc:
        raise InputDataError(f"{path}: cannot read ({exc}); check the file") from None
    try:
        return text, json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputDataError(f"{path}: line {exc.lineno} column {exc.colno}: not valid JSON ({exc.msg}); fix the "
                             f"file") from None


def _read_coco_detections(path: Path, text: str, obj: Any):
    """COCO / CEPDOF rotated-box detections → a rotated BoxSequence (with scores).

    Either ``{"images": [{id, file_name, width, height}], "annotations": [{image_id, bbox, score}]}`` (the image
    size gives the centre) or a bare COCO results list ``[{image_id, bbox, score}]``; ``bbox`` is
    ``[cx, cy, w, h, angle_deg]`` (clockwise, h along the person). Frames follow the image names / ids
    (``<stem>_NNNNNN`` → NNNNNN − 1, as for the ground truth)."""
    from ..errors import InputDataError
    from ..io import external as ex

    key = "annotations" if isinstance(obj, dict) else None
    anns = obj["annotations"] if key else obj
    if not isinstance(anns, list):
        raise InputDataError(f"{path}: 'annotations' must be a list of {{image_id, bbox, score}}")

    def bad(k, what):
        lines = _json_item_lines(text, key)
        where = f"line {lines[k]}" if lines and k < len(lines) else f"entry {k}"
        raise InputDataError(f"{path}: {where} ({key or 'detection'} {k}): {what}")

    size = None
    if key:
        images = obj.get("images")
        if not isinstance(images, list) or not all(isinstance(im, dict) and "id" in im for im in images):
            raise InputDataError(f"{path}: 'images' must be a list of {{id, file_name, width, height}}")
        frames = ex._frame_numbers([im.get("file_name", im["id"]) for im in images])
        fmap = {im["id"]: f for im, f in zip(images, frames)}
        try:
            sizes = {(int(im["width"]), int(im["height"])) for im in images if "width" in im and "height" in im}
        except (TypeError, ValueError):
            raise InputDataError(f"{path}: image width/height must be integers") from None
        size = next(iter(sizes)) if len(sizes) == 1 else None
        n_frames = (max(frames) + 1) if frames else 0
    else:
        ids = []
        for k, a in enumerate(anns):
            if not isinstance(a, dict) or "image_id" not in a:
                bad(k, "expected an object with image_id, bbox [cx, cy, w, h, angle_deg] and score")
            ids.append(a["image_id"])
        uniq = sorted(set(ids), key=lambda v: (str(type(v)), v))
        fmap = dict(zip(uniq, ex._frame_numbers([str(v) for v in uniq])))
        n_frames = (max(fmap.values()) + 1) if fmap else 0
    fr, rows, sc = [], [], []
    for k, a in enumerate(anns):
        if not isinstance(a, dict):
            bad(k, "expected an object with image_id, bbox [cx, cy, w, h, angle_deg] and score")
        if a.get("image_id") not in fmap:
            bad(k, f"image_id {a.get('image_id')!r} is not in 'images'")
        b = a.get("bbox")
        try:
            b = [float(v) for v in b]
        except (TypeError, ValueError):
            bad(k, f"bbox {b!r} is not a list of numbers")
        if len(b) != 5:
            bad(k, f"bbox has {len(b)} values; rotated boxes are [cx, cy, w, h, angle_deg]")
        if not all(np.isfinite(b)) or b[2] <= 0 or b[3] <= 0:
            bad(k, f"bbox {b} needs finite values and width, height > 0")
        s = a.get("score", 1.0)
        try:
            s = float(s)
        except (TypeError, ValueError):
            bad(k, f"score {s!r} is not a number")
        if not np.isfinite(s):
            bad(k, f"score {s} is not finite")
        fr.append(fmap[a["image_id"]])
        rows.append(b)
        sc.append(s)
    centre = ((size[0] - 1) / 2.0, (size[1] - 1) / 2.0) if size else None
    return ex.BoxSequence(path.name.split(".")[0], "rotated", n_frames, fr, np.asarray(rows).reshape(-1, 5),
                          scores=np.asarray(sc), centre=centre, image_size=size)


def _read_external(path: Path):
    """One detections file → (BoxSequence, centre from the file or None, frames folder or None, fps or None)."""
    from ..errors import InputDataError
    from ..io import external as ex

    if path.suffix == ".txt":
        return _read_mot_detections(path)
    text, obj = _read_json_text(path)
    if isinstance(obj, dict) and obj.get("format") == "omnitrack-annotations":
        from ..io.annotations import Annotations

        seq = ex.from_annotations(Annotations.from_json(obj, path))
        seq.scores = np.ones(len(seq))
        seq.probs = seq.scores
        seq.ids = None
    elif isinstance(obj, dict) and "annotations" in obj:
        seq = _read_coco_detections(path, text, obj)
    elif isinstance(obj, list) and obj and isinstance(obj[0], dict) and "image_id" in obj[0]:
        seq = _read_coco_detections(path, text, obj)
    elif isinstance(obj, list) and obj and isinstance(obj[0], dict) and "img_name" in obj[0]:
        seq = ex.read_daftrack_json(path, obj)
    elif isinstance(obj, list) and not obj:
        raise InputDataError(f"{path}: the detection list is empty; nothing to track")
    else:
        raise InputDataError(f"{path}: not a detections JSON (expected COCO/CEPDOF rotated boxes {{images, "
                             f"annotations}}, a COCO results list [{{image_id, bbox, score}}] or a DAFTrack list "
                             f"[{{img_name, bboxes, scores}}])")
    frames_dir = None
    stem = path.name.split(".")[0]
    from ..io.frames import is_source

    for cand in (path.parent / stem, path.parent.parent / stem):
        if cand != path and cand.is_dir() and is_source(cand):
            frames_dir = cand
            break
    return seq, seq.centre, frames_dir, None


def _estimate_centre(seq) -> tuple[tuple[float, float], str] | None:
    """A coarse centre from the boxes when nothing else gives it: radially oriented people (an overhead view).

    Rotated boxes: :func:`omnitrack.track.simulate.estimate_centre` (their long axes meet at the centre).
    Axis-aligned boxes: only strongly elongated boxes tell a direction (tall → the centre is above/below them,
    wide → beside them); they are turned into rotated boxes along their long side and fed to the same estimator,
    which needs both orientations. None when the boxes do not determine it."""
    from ..track.simulate import estimate_centre

    b = seq.boxes
    if seq.kind == "rotated":
        el = np.abs(b[:, 3] - b[:, 2]) > 0.2 * np.maximum(b[:, 2], b[:, 3])
        if el.sum() < 3:
            return None
        a = np.radians(b[el, 4])
        # the long axes must not all be parallel (a single direction leaves the centre free along it)
        if np.abs(np.mean(np.exp(2j * a))) > 0.995:
            return None
        c = estimate_centre(b)
        return c, "estimated from the rotated boxes' long axes"
    if seq.kind == "aabb":
        w, h = b[:, 2], b[:, 3]
        tall, wide = h >= 1.5 * w, w >= 1.5 * h
        if tall.sum() < 3 or wide.sum() < 3:
            return None
        pick = tall | wide
        cx, cy = b[pick, 0] + 0.5 * w[pick], b[pick, 1] + 0.5 * h[pick]
        long_, short = np.maximum(w, h)[pick], np.minimum(w, h)[pick]
        ang = np.where(tall[pick], 0.0, -90.0)
        c = estimate_centre(np.stack([cx, cy, short, long_, ang], axis=1))
        return c, "estimated from elongated axis-aligned boxes (coarse)"
    return None


def _detections_from_external(path: Path, centre, camera_hint: str | None = None
                              ) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
    """External detections (a file or a folder of them) → ``({seq: job fields}, {seq: error})``.

    Centre, in order: ``centre`` (the camera's, when the workspace has camera.yaml), the image size in the file
    (COCO ``images``) or in ``seqinfo.ini`` beside a MOT file, an estimate from the boxes (warned), else a
    UsageError asking for a camera.yaml. A bad single file raises; in a folder, a bad file fails its sequence only.
    """
    from ..errors import InputDataError
    from ..io.tables import DETECTION_DTYPE

    path = Path(path)
    if not path.exists():
        raise UsageError(f"--detections {path}: not found; give a MOT det.txt, a rotated-box JSON or a folder")
    files = _external_files(path)
    single = path.is_file()
    out: dict[str, dict[str, Any]] = {}
    failed: dict[str, str] = {}
    for p in files:
        try:
            seq, file_centre, frames_dir, fps = _read_external(p)
            if seq.name in out:
                raise InputDataError(f"{p}: sequence {seq.name!r} appears twice under {path}; rename one")
            c, how = (tuple(map(float, centre)), "camera") if centre is not None else (file_centre, "image size")
            if c is None and seq.kind != "polar":
                est = _estimate_centre(seq)
                if est is not None:
                    c, how = est
                    log.warning("track: %s: no camera.yaml and no image size; camera centre %s (%.1f, %.1f) — "
                                "write a camera.yaml (e.g. an annulus camera) for exact polar boxes",
                                p, how, c[0], c[1])
            if c is None:
                raise UsageError(f"{p}: converting its boxes to polar needs the camera centre, and neither the file "
                                 f"(image size / seqinfo.ini) nor the boxes give it; write {camera_hint or 'camera.yaml'}"
                                 f" (e.g. an annulus camera: model annulus, image_size, centre, annulus)")
            polar = seq.boxes_as("polar", c)
            xy = seq.boxes_as("centre", c) if seq.kind != "polar" else polar_centres(polar, c)
            t = np.zeros(len(seq), dtype=DETECTION_DTYPE)
            t["frame"] = seq.frame
            if len(polar):
                t["theta"], t["dtheta"], t["r_in"], t["r_out"] = polar.T
                t["x"], t["y"] = xy[:, 0], xy[:, 1]
            sc = seq.scores if seq.scores is not None else np.ones(len(seq))
            t["score"] = sc
            pr = seq.probs if seq.probs is not None else sc
            if len(pr) and (pr.min() < 0 or pr.max() > 1):
                log.warning("track: %s: scores span [%.3g, %.3g], not probabilities; all detections are kept "
                            "(track.min_prob does not apply) and scores only rank them", p, pr.min(), pr.max())
                pr = np.ones(len(seq))
            t["prob"] = pr
            out[seq.name] = {"table": t, "n_frames": seq.n_frames, "centre": tuple(map(float, c)),
                             "centre_source": how, "digest": digest_file(p), "file": str(p),
                             "frames_dir": str(frames_dir) if frames_dir else None, "fps": fps}
        except OmnitrackError as exc:
            if single:
                raise
            failed[p.name.split(".")[0] if p.name != "det.txt" else p.parent.parent.name] = str(exc)
    return out, failed


def _resolve_inputs(inputs) -> tuple[set[str], dict[str, Path]]:
    """CLI inputs → (sequence names to restrict to, {sequence: frame source}).

    An input that exists on disk (a video, a frame folder, a folder of them or a dataset folder with ``videos/`` /
    ``frames/``) names the sequences inside it and gives their frames; anything else (or a ``.csv``) is a sequence
    name (the stem of a detections CSV)."""
    from ..io.frames import discover_sources, sequence_name

    names: set[str] = set()
    sources: dict[str, Path] = {}
    for raw in inputs:
        p = Path(str(raw))
        mot = ([p] if (p / "seqinfo.ini").is_file() else sorted(q.parent for q in p.glob("*/seqinfo.ini"))
               ) if p.is_dir() else []
        if mot:  # MOTChallenge sequence folder(s): <seq>/seqinfo.ini names the frame folder (imDir, default img1)
            for d in mot:
                info = _seqinfo(d / "seqinfo.ini")
                sources.setdefault(d.name, d / info.get("imDir", "img1"))
                names.add(d.name)
            continue
        if p.exists() and not (p.is_file() and p.suffix == ".csv"):
            for src in discover_sources([p]):
                sources.setdefault(sequence_name(src), src)
                names.add(sequence_name(src))
        else:
            names.add(p.name.removesuffix(".csv"))
    return names, sources


OVERLAY_STAGE = "track-overlay"
OVERLAY_VERSION = 1


def overlay_path(ws: Workspace, seq: str) -> Path:
    return ws.overlays_dir / f"{seq}.tracks.mp4"


def overlay_one(job: dict) -> dict:
    """One overlay video: a pure function of (tracks CSV, frames, centre, annulus, mount, output path)."""
    from ..io import tables
    from ..io.frames import open_source
    from ..io.overlay import write_track_overlay

    t0 = time.perf_counter()
    tr = tables.read_tracks(job["tracks"])
    src = open_source(job["source"], fps=job.get("fps"))
    n = write_track_overlay(job["output"], src.frames(), tr, job["centre"], src.fps, annulus=job.get("annulus"),
                            outer_top=job.get("outer_top", True))
    return {"frames": n, "path": job["output"], "seconds": round(time.perf_counter() - t0, 3)}


def _overlays(ws: Workspace, camera, cam_digest: str, jobs_done: list[dict], sources: dict[str, Path], force: bool,
              result: dict) -> None:
    """Write overlays/<seq>.tracks.mp4 for every tracked sequence whose frames can be found (warn otherwise)."""
    from ..workspace import digest_path

    man = ws.manifest()
    for j in jobs_done:
        seq = j["sequence"]
        src = sources.get(seq) or (Path(j["frames_dir"]) if j.get("frames_dir") else None)
        if src is None or not src.exists():
            log.warning("track: no frames found for sequence %s, so no overlay video; give its video or frame "
                        "folder (or the dataset folder) as an input", seq)
            continue
        out = overlay_path(ws, seq)
        tracks_csv = ws.tracks(seq)
        try:
            meta = read_json(ws.tracks_meta(seq), "omnitrack-tracks-meta")
            job = {"tracks": str(tracks_csv), "source": str(src), "output": str(out), "fps": j.get("fps"),
                   "centre": tuple(map(float, meta["centre"])),
                   "annulus": tuple(map(float, camera.annulus)) if camera is not None else None,
                   "outer_top": getattr(camera, "mount", "ceiling") != "floor"}
            key = Manifest.make_key({"tracks": digest_file(tracks_csv), "frames": digest_path(src),
                                     "camera": cam_digest}, {k: job[k] for k in ("centre", "annulus", "outer_top",
                                                                                 "fps")},
                                    {"overlay": OVERLAY_VERSION})
            if not force and man.is_current(OVERLAY_STAGE, seq, key, [out]):
                result["overlays"][seq] = {"path": str(out), "skipped": True}
                continue
            info = overlay_one(job)
            man.record(OVERLAY_STAGE, seq, key, outputs=[str(out)])
            result["overlays"][seq] = info
            log.info("track: overlay %s (%d frames, %.1f s)", out, info["frames"], info["seconds"])
        except Exception as exc:  # noqa: BLE001 - reported per sequence, the others still get their video
            result["failed"][seq] = f"overlay: {exc}" if isinstance(exc, OmnitrackError) else \
                f"overlay: {type(exc).__name__}: {exc}"


def polar_centres(polar, centre):
    from ..geometry import polar_box_centre

    return polar_box_centre(polar, centre)


def track_one(job: dict) -> dict:
    """One sequence: a pure function of the job (detections table, centre, camera path, config, seed, outputs)."""
    from ..geometry import polar_to_aabb
    from ..io import tables
    from ..track.tracker import track_sequence

    cfg: TrackConfig = job["cfg"]
    seq = job["sequence"]
    t0 = time.perf_counter()
    det = job["detections"] if job.get("detections") is not None else tables.read_detections(job["detections_path"])
    camera = None
    if job.get("camera_path"):
        from .. import camera as cam

        camera = cam.load(job["camera_path"])
    centre = job["centre"]
    n_frames = job.get("n_frames") or 0
    if n_frames:
        frames = range(0, int(n_frames))
    elif len(det):
        frames = range(int(det["frame"].min()), int(det["frame"].max()) + 1)
    else:
        frames = range(0)
    rng = np.random.default_rng([cfg.seed, zlib.crc32(seq.encode())])
    appearance = None
    app = job.get("appearance")
    if app is not None and cfg.tracker == "polar-pf":
        from .. import camera as cam
        from ..detect.model import Detector
        from ..io.frames import open_source
        from ..track.appearance import SequentialFrames, appearance_for_camera

        app_cam = cam.load(app["camera"])
        src = open_source(app["source"])
        if src.size is not None and tuple(src.size) != tuple(app_cam.image_size):
            from ..errors import InputDataError

            raise InputDataError(f"{app['source']}: frames are {src.size[0]}x{src.size[1]} but camera "
                                 f"{app['camera']} is {app_cam.image_size[0]}x{app_cam.image_size[1]}; give the "
                                 f"camera of this video")
        from ..features.descriptors import DescriptorSpec
        from ..features.sampling import gray_of

        model = Detector.load(app["model"])
        fspec = DescriptorSpec.from_dict(model.spec_doc["feature_spec"])
        # the frames as the model's extractor reads them (colour for a colour-gradient model), as detect does
        reader = SequentialFrames(src.frames(), name=seq, to_gray=lambda im: gray_of(im, fspec))
        appearance = appearance_for_camera(model, app_cam, reader)
    identity = None
    if appearance is not None and max(cfg.identity_weight, cfg.cross_identity, cfg.merge_identity) > 0:
        from ..track.identity import DetectionSignatures

        identity = DetectionSignatures(reader.raw, centre, app_cam.image_size)
    tr = track_sequence(det, cfg, centre, camera=camera if cfg.tracker == "polar-pf" else None, frames=frames,
                        rng=rng, appearance=appearance, identity=identity)
    out = job["outputs"]
    tables.write_tracks(out["csv"], tr)
    lines = []
    if len(tr):
        boxes = polar_to_aabb(np.stack([tr["theta"], tr["dtheta"], tr["r_in"], tr["r_out"]], axis=1), centre)
        for row, b in zip(tr, boxes):
            lines.append(f"{int(row['frame']) + 1},{int(row['track_id'])},{b[0]:.3f},{b[1]:.3f},{b[2]:.3f},"
                         f"{b[3]:.3f},{row['score']:.4f},-1,-1,-1")
    from ..workspace import atomic_write_text

    atomic_write_text(out["mot"], "\n".join(lines) + ("\n" if lines else ""))
    meta = {**header("omnitrack-tracks-meta"), "sequence": seq, "tracker": cfg.tracker,
            "config_digest": job["config_digest"], "inputs": job["inputs"], "centre": list(centre),
            "radial": "elevation" if (camera is not None and cfg.tracker == "polar-pf"
                                      and getattr(camera, "is_parametric", False)) else "radius",
            "observation": "detections+appearance" if appearance is not None else "detections",
            "identity": identity is not None,
            **({"appearance": {"model": app["model"], "source": app["source"], "camera": app["camera"],
                               "histograms": appearance.n_frames, "windows": appearance.n_windows,
                               "seconds_histogram": round(appearance.seconds_histogram, 3),
                               "seconds_windows": round(appearance.seconds_windows, 3),
                               "seconds_decode": round(reader.decode_seconds, 3)}} if appearance is not None else {}),
            "n_frames": len(frames), "n_tracks": int(len(np.unique(tr["track_id"]))),
            "n_rows": int(len(tr)), "seconds": round(time.perf_counter() - t0, 3)}
    write_json(out["json"], meta)
    return meta


class _AppearanceModel:
    """Resolves, per sequence, what the appearance term needs: the detector model (the one named in
    ``detections/<seq>.json``, else ``detect.model`` / the workspace's trained model / the shipped default), the
    frames (a CLI input, else the sidecar's ``source``) and the camera (the workspace's, else the sidecar's)."""

    def __init__(self, ws: Workspace, cfg):
        self.ws = ws
        dsec = getattr(cfg, "detect", None)
        self.model_name = getattr(dsec, "model", "") if dsec is not None else ""
        self.method = getattr(dsec, "method", "ram-hog") if dsec is not None else "ram-hog"
        self._digests: dict[str, str] = {}

    def _model(self, j) -> Path:
        from ..detect.model import resolve_model

        named = j.get("det_model")
        if named and (Path(named) / "svm.npz").exists():
            return Path(named)
        if named:
            log.warning("track: %s: the detections' model %s is gone; scoring particle windows with the configured "
                        "model instead", j["sequence"], named)
        return resolve_model(self.ws, self.model_name, self.method)

    def for_job(self, j, source, camera) -> dict:
        from ..io.frames import is_source
        from ..workspace import digest_path

        seq = j["sequence"]
        src = Path(source) if source is not None else (Path(j["frames_dir"]) if j.get("frames_dir") else None)
        if src is None or not src.exists() or not is_source(src):
            where = f"the detections name source {src}, which is not a video or frame folder" if src else \
                "no frames are known for it"
            raise MissingArtefactError(f"{seq}: the appearance term re-reads the frames but {where}; give the "
                                       f"sequence's video or frame folder as an input, or use --detections-only")
        cam_path = self.ws.camera if camera is not None else (Path(j["det_camera"]) if j.get("det_camera") else None)
        if cam_path is None or not cam_path.exists():
            raise MissingArtefactError(f"{seq}: no camera for the appearance term (no {self.ws.camera}, and the "
                                       f"detections name none); add camera.yaml or use --detections-only")
        model = self._model(j)
        key = str(model)
        if key not in self._digests:
            from ..detect.model import Detector

            self._digests[key] = Detector.load(model).digest
        if j.get("det_model_digest") and Path(j.get("det_model") or "") == model \
                and j["det_model_digest"] != self._digests[key]:
            log.warning("track: %s: model %s changed since detect ran; rerun detect for matching detections", seq,
                        model)
        return {"model": str(model), "source": str(src), "camera": str(cam_path),
                "digest": digest_obj([self._digests[key], digest_path(src), digest_file(cam_path)])}


def run(ws: Workspace, cfg, inputs=(), detections_only: bool = False, tracker: str | None = None,
        detections=None, jobs: int = 1, force: bool = False, overlay: bool = False, progress: bool = True,
        centre=None) -> dict:
    """Track every sequence of ``detections/`` (or the external ``detections`` file/folder).

    ``inputs`` restricts to these sequences: names (or detections CSV paths), or frame sources — videos, frame
    folders, folders of them, dataset folders — which also give the frames for ``overlay`` and the appearance term.

    Without ``detections_only`` the polar PF also observes the SVM's Platt posterior at every particle's window
    (:mod:`omnitrack.track.appearance`): the model named in ``detections/<seq>.json`` (else ``detect.model`` when
    ``cfg`` is a whole Config, else the workspace's ``models/ram-hog`` or the shipped default), the frames of the
    input or of the sidecar's ``source``, and the workspace camera or the sidecar's ``camera``; a sequence whose frames
    cannot be found fails (use ``detections_only``). The meta records ``"observation": "detections+appearance"``. ``tracker`` overrides
    ``track.tracker``. Without a camera.yaml only ``detections_only`` works; the centre then comes from
    ``detections/<seq>.json`` (key ``centre``) or ``centre``; for external ``detections`` see
    :func:`_detections_from_external`. ``overlay`` writes ``overlays/<seq>.tracks.mp4`` (omni frame with sector
    boxes, ids and trails, the panorama below) for every sequence whose frames are found — from ``inputs``, the
    MOT ``img1/`` folder or a frame folder named like a JSON detections file — and warns for the others.
    Returns ``{"done", "skipped", "failed", "results", "overlays"}``.
    """
    sec = _section(cfg)
    if tracker is not None:
        sec = dataclasses.replace(sec, tracker=tracker)
    camera = _load_camera(ws)
    app_model = None if detections_only else _AppearanceModel(ws, cfg)
    cam_centre = tuple(map(float, camera.centre)) if camera is not None else None
    cam_digest = digest_file(ws.camera) if camera is not None else "none"
    jobs_in: list[dict] = []
    names, sources = _resolve_inputs(inputs)
    pre_failed: dict[str, str] = {}
    if detections is not None:
        given = centre if centre is not None else cam_centre
        ext, pre_failed = _detections_from_external(Path(detections), given, camera_hint=str(ws.camera))
        if names:
            pre_failed = {k: v for k, v in pre_failed.items() if k in names}
        for seq, e in ext.items():
            if names and seq not in names:
                continue
            c = e["centre"]
            jobs_in.append({"sequence": seq, "detections": e["table"], "n_frames": e["n_frames"], "centre": c,
                            "frames_dir": e["frames_dir"], "fps": e["fps"], "det_camera": None, "det_model": None,
                            "inputs": {"detections": e["digest"], "camera": cam_digest,
                                       "centre": f"{c[0]:.4f},{c[1]:.4f}"}})
    else:
        if not ws.detections_dir.is_dir():
            raise MissingArtefactError(f"no detections at {ws.detections_dir}; run `omnitrack detect` first or give "
                                       f"--detections FILE")
        paths = sorted(ws.detections_dir.glob("*.csv"))
        if names:
            missing = names - {p.stem for p in paths}
            if missing:
                raise MissingArtefactError(f"detections for {', '.join(sorted(missing))} not found in "
                                           f"{ws.detections_dir}; run `omnitrack detect` on them first")
            paths = [p for p in paths if p.stem in names]
        for p in paths:
            meta_path = ws.detections_meta(p.stem)
            meta = read_json(meta_path) if meta_path.exists() else {}
            c = cam_centre or (tuple(map(float, meta["centre"])) if "centre" in meta else None) or \
                (tuple(map(float, centre)) if centre is not None else None)
            src = meta.get("source")
            jobs_in.append({"sequence": p.stem, "detections_path": str(p), "n_frames": int(meta.get("n_frames", 0)),
                            "centre": c, "frames_dir": str(src) if isinstance(src, str) else None,
                            "det_camera": meta.get("camera"), "det_model": meta.get("model"),
                            "det_model_digest": meta.get("model_digest"),
                            "inputs": {"detections": digest_file(p), "camera": cam_digest}})
    if app_model is not None and camera is None and not any(
            j.get("det_camera") and Path(j["det_camera"]).exists() for j in jobs_in):
        raise MissingArtefactError(f"camera not found at {ws.camera} (nor in the detections' sidecars); run "
                                   f"`omnitrack calibrate` (or write an annulus camera.yaml), or track from "
                                   f"detections alone with --detections-only")
    section_dict = dataclasses.asdict(sec)
    cdig = digest_obj(section_dict)
    man = ws.manifest()
    result: dict[str, Any] = {"done": [], "skipped": [], "failed": dict(pre_failed), "results": {},
                              "overlays": {}}
    todo = []
    for j in jobs_in:
        seq = j["sequence"]
        if j["centre"] is None:
            result["failed"][seq] = (f"no camera centre: no {ws.camera}, no 'centre' in {ws.detections_meta(seq)}; "
                                     f"add camera.yaml or give the centre")
            continue
        j["outputs"] = {"csv": str(ws.tracks(seq)), "mot": str(ws.tracks_mot(seq)), "json": str(ws.tracks_meta(seq))}
        j["appearance"] = None
        if app_model is not None and sec.tracker == "polar-pf":
            try:
                j["appearance"] = app_model.for_job(j, sources.get(seq), camera)
            except OmnitrackError as exc:
                result["failed"][seq] = str(exc)
                continue
            j["inputs"] = {**j["inputs"], "appearance": j["appearance"]["digest"]}
        j["key"] = Manifest.make_key(j["inputs"], section_dict, {"omnitrack-tracks-meta": TRACKS_VERSION})
        j["cfg"] = sec
        j["config_digest"] = cdig
        j["camera_path"] = str(ws.camera) if camera is not None else None
        if not force and man.is_current(STAGE, seq, j["key"], [Path(p) for p in j["outputs"].values()]):
            result["skipped"].append(seq)
            continue
        todo.append(j)
    ws.tracks_dir.mkdir(parents=True, exist_ok=True)

    def finish(j, meta=None, err=None):
        seq = j["sequence"]
        if err is None:
            man.record(STAGE, seq, j["key"], outputs=list(j["outputs"].values()))
            result["done"].append(seq)
            result["results"][seq] = meta
        else:
            man.record(STAGE, seq, j["key"], status="failed", error=err)
            result["failed"][seq] = err

    def describe(exc):
        return str(exc) if isinstance(exc, OmnitrackError) else f"{type(exc).__name__}: {exc}"

    if jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = [(j, pool.submit(track_one, j)) for j in todo]
            for j, fu in futs:
                try:
                    finish(j, fu.result())
                except Exception as exc:  # noqa: BLE001 - reported per sequence
                    finish(j, err=describe(exc))
    else:
        for j in todo:
            try:
                finish(j, track_one(j))
            except Exception as exc:  # noqa: BLE001 - reported per sequence
                finish(j, err=describe(exc))
    if overlay:
        _overlays(ws, camera, cam_digest, [j for j in jobs_in if j["sequence"] in set(result["done"])
                                           | set(result["skipped"])], sources, force, result)
    if result["failed"]:
        lines = "; ".join(f"{k}: {v}" for k, v in sorted(result["failed"].items()))
        n_all = len({j["sequence"] for j in jobs_in} | set(result["failed"]))
        raise BatchError(f"track: {len(result['failed'])} of {n_all} sequence(s) failed ({lines})",
                         result["failed"])
    return result


__all__ = ["run", "track_one"]
