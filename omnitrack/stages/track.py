"""``omnitrack track``: detections/<seq>.csv (or external MOT / rotated-box files) → tracks/<seq>.{csv,mot.txt,json}.

Each sequence is a pure function of (its detections, the camera, the ``track`` config section); sequences run in a
process pool with ``jobs > 1``; a failing sequence is reported and the others complete (BatchError at the end).
"""

from __future__ import annotations

import dataclasses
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


def _detections_from_external(path: Path, centre) -> dict[str, tuple[np.ndarray, int, Any]]:
    """External detections (MOT det.txt, CEPDOF / DAFTrack rotated-box JSON, or a folder of them) → tables."""
    from ..io import external as ex
    from ..io.tables import DETECTION_DTYPE

    path = Path(path)
    if not path.exists():
        raise UsageError(f"--detections {path}: not found; give a MOT det.txt, a rotated-box JSON or a folder")
    files = [path] if path.is_file() else sorted(
        p for p in path.rglob("*") if p.is_file() and (p.suffix == ".txt" or p.name.endswith((".json", ".json.gz"))))
    out = {}
    for p in files:
        if p.suffix == ".txt":
            seq = ex.read_mot(p, is_gt=False, name=p.parent.parent.name if p.parent.name == "det" else p.stem)
        else:
            seq = next(iter(ex.read_ground_truth(p).values()))
        c = centre if centre is not None else seq.centre
        if c is None:
            raise UsageError(f"{p}: converting its boxes to polar needs the camera centre; add camera.yaml to the "
                             f"workspace or give the centre")
        polar = seq.boxes_as("polar", c)
        xy = seq.boxes_as("centre", c) if seq.kind != "polar" else polar_centres(polar, c)
        t = np.zeros(len(seq), dtype=DETECTION_DTYPE)
        t["frame"] = seq.frame
        t["theta"], t["dtheta"], t["r_in"], t["r_out"] = polar.T if len(polar) else np.zeros((4, 0))
        t["x"], t["y"] = (xy[:, 0], xy[:, 1]) if len(xy) else (0.0, 0.0)
        sc = seq.scores if seq.scores is not None else np.ones(len(seq))
        t["score"] = sc
        t["prob"] = seq.probs if seq.probs is not None else sc
        out[seq.name] = (t, seq.n_frames, tuple(map(float, c)), digest_file(p))
    return out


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
    tr = track_sequence(det, cfg, centre, camera=camera if cfg.tracker == "polar-pf" else None, frames=frames,
                        rng=rng)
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
            "observation": "detections", "n_frames": len(frames), "n_tracks": int(len(np.unique(tr["track_id"]))),
            "n_rows": int(len(tr)), "seconds": round(time.perf_counter() - t0, 3)}
    write_json(out["json"], meta)
    return meta


def run(ws: Workspace, cfg, inputs=(), detections_only: bool = False, tracker: str | None = None,
        detections=None, jobs: int = 1, force: bool = False, overlay: bool = False, progress: bool = True,
        centre=None) -> dict:
    """Track every sequence of ``detections/`` (or the external ``detections`` file/folder).

    ``inputs`` restricts to these sequence names (or detections CSV paths). ``tracker`` overrides
    ``track.tracker``. Without a camera.yaml only ``detections_only`` works; the centre then comes from
    ``detections/<seq>.json`` (key ``centre``) or ``centre``. Returns ``{"done", "skipped", "failed", "results"}``.
    """
    sec = _section(cfg)
    if tracker is not None:
        sec = dataclasses.replace(sec, tracker=tracker)
    camera = _load_camera(ws)
    if camera is None and not detections_only:
        raise MissingArtefactError(f"camera not found at {ws.camera}; run `omnitrack calibrate` (or write an "
                                   f"annulus camera.yaml), or track from detections alone with --detections-only")
    if not detections_only:
        # the frame-based appearance observation (SVM posterior at each particle's window) belongs to the detector;
        # until it exists the filter observes detections only, and the meta says so
        log.warning("track: appearance likelihood not available in this build; tracking from detections only")
    cam_centre = tuple(map(float, camera.centre)) if camera is not None else None
    cam_digest = digest_file(ws.camera) if camera is not None else "none"
    jobs_in: list[dict] = []
    names = {Path(str(i)).name.removesuffix(".csv") for i in inputs}
    if detections is not None:
        given = centre if centre is not None else cam_centre
        for seq, (table, n_frames, c, dig) in _detections_from_external(Path(detections), given).items():
            if names and seq not in names:
                continue
            jobs_in.append({"sequence": seq, "detections": table, "n_frames": n_frames, "centre": c,
                            "inputs": {"detections": dig, "camera": cam_digest}})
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
            jobs_in.append({"sequence": p.stem, "detections_path": str(p), "n_frames": int(meta.get("n_frames", 0)),
                            "centre": c, "inputs": {"detections": digest_file(p), "camera": cam_digest}})
    section_dict = dataclasses.asdict(sec)
    cdig = digest_obj(section_dict)
    man = ws.manifest()
    result: dict[str, Any] = {"done": [], "skipped": [], "failed": {}, "results": {}}
    todo = []
    for j in jobs_in:
        seq = j["sequence"]
        if j["centre"] is None:
            result["failed"][seq] = (f"no camera centre: no {ws.camera}, no 'centre' in {ws.detections_meta(seq)}; "
                                     f"add camera.yaml or give the centre")
            continue
        j["outputs"] = {"csv": str(ws.tracks(seq)), "mot": str(ws.tracks_mot(seq)), "json": str(ws.tracks_meta(seq))}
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
        log.warning("track: --overlay is not implemented yet; no video written")
    if result["failed"]:
        lines = "; ".join(f"{k}: {v}" for k, v in sorted(result["failed"].items()))
        raise BatchError(f"track: {len(result['failed'])} of {len(jobs_in)} sequence(s) failed ({lines})",
                         result["failed"])
    return result


__all__ = ["run", "track_one"]
