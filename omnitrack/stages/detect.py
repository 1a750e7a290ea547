"""``omnitrack detect VIDEOS_OR_DIRS...`` → ``detections/<seq>.csv`` + ``detections/<seq>.json`` sidecar."""

from __future__ import annotations

import logging
import math
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..errors import BatchError, InputDataError, OmnitrackError
from ..workspace import Manifest, digest_path, header, write_json

log = logging.getLogger("omnitrack.detect")

STAGE = "detect"


def detect_sequence(source: str, camera_path: str, model_path: str, dcfg_d: dict, scan: dict | None, out_csv: str,
                    out_meta: str, overlay: str | None = None, progress: bool = False) -> dict:
    """Detect people in every ``frame_step``-th frame of one video / frame folder; write the CSV and sidecar.
    ``scan``: scan settings not yet in the config (overrides of the detect config's scan fields; None = the config's).
    The descriptor and person-size geometry come from the model. A pure function of its arguments (runs in a
    worker process). BLAS runs on one thread meanwhile (the scan kernel's small matrix products)."""
    from ..threads import single_thread_blas

    with single_thread_blas():
        return _detect_sequence(source, camera_path, model_path, dcfg_d, scan, out_csv, out_meta, overlay, progress)


def _detect_sequence(source, camera_path, model_path, dcfg_d, scan, out_csv, out_meta, overlay, progress) -> dict:
    from .. import camera as camera_mod
    from ..config.detect import DetectConfig
    from ..detect.model import Detector, build
    from ..features.sampling import gray_of
    from ..geometry import polar_box_centre
    from ..io.frames import open_source
    from ..io.tables import DETECTION_DTYPE, write_detections

    dcfg = DetectConfig(**dcfg_d)
    cam = camera_mod.load(camera_path)
    det = Detector.load(model_path)
    if det.method != dcfg.method:
        raise InputDataError(f"model {model_path} is a {det.method} model but detect.method is {dcfg.method}; give "
                             f"--model of a {dcfg.method} model or --method {det.method}")
    src = open_source(source)
    if src.size is not None and tuple(src.size) != tuple(cam.image_size):
        raise InputDataError(f"{source}: frames are {src.size[0]}x{src.size[1]} but camera {camera_path} is "
                             f"{cam.image_size[0]}x{cam.image_size[1]}; give the camera of this video (--camera)")
    t_build = time.perf_counter()
    scanner = build(det, cam, dcfg, scan=scan)
    t_build = time.perf_counter() - t_build
    rows = []
    timings: dict[str, float] = {}
    n = 0
    writer = None
    t0 = time.perf_counter()
    try:
        for fr in src.frames(step=dcfg.frame_step):
            g = gray_of(fr.image, getattr(getattr(scanner, "ex", None), "spec", None))
            if g.shape[:2] != (cam.image_size[1], cam.image_size[0]):
                raise InputDataError(f"{source}: frame {fr.index} is {g.shape[1]}x{g.shape[0]} but camera "
                                     f"{camera_path} is {cam.image_size[0]}x{cam.image_size[1]}; give the camera "
                                     f"of this video (--camera)")
            boxes, f, p = scanner.detect(g, timings)
            xy = polar_box_centre(boxes, cam.centre) if len(boxes) else np.zeros((0, 2))
            for b, s, pr, c in zip(boxes, f, p, xy):
                rows.append((fr.index, b[0], b[1], b[2], b[3], c[0], c[1], s, pr))
            if overlay is not None:
                keep = p >= dcfg.overlay_threshold
                writer = _overlay_frame(writer, overlay, fr.image, boxes[keep], p[keep], cam.centre, src.fps)
            n += 1
    finally:
        if writer is not None:
            writer[0].release()
            Path(writer[1]).replace(overlay)
    elapsed = time.perf_counter() - t0
    table = np.array(rows, dtype=DETECTION_DTYPE) if rows else np.zeros(0, DETECTION_DTYPE)
    write_detections(out_csv, table)
    # absolute paths: track (which reads the frames and the camera again) may run from another directory
    meta = {**header("omnitrack-detections-meta"), "sequence": src.name, "source": str(Path(source).resolve()),
            "camera": str(Path(camera_path).resolve()), "camera_digest": cam.digest(),
            "model": str(Path(model_path).resolve()),
            "model_digest": det.digest, "method": dcfg.method, "centre": list(cam.centre),
            "image_size": list(cam.image_size), "frames": n, "detections": len(table),
            "detect": dcfg_d, "scan": scan, "timing": {"seconds": elapsed, "fps": n / elapsed if elapsed > 0 else math.nan,
                                         "setup_seconds": t_build,
                                         "ms_per_frame": {k: 1000 * v / max(n, 1) for k, v in timings.items()}}}
    write_json(out_meta, meta)
    return {"frames": n, "detections": len(table), "fps": meta["timing"]["fps"]}


def _overlay_frame(writer, path, img, boxes, probs, centre, fps):
    import cv2

    from ..geometry import from_polar

    vis = img.copy() if img.ndim == 3 else cv2.cvtColor(np.clip(img, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    if vis.dtype != np.uint8:
        vis = np.clip(vis, 0, 255).astype(np.uint8)
    for b, p in zip(boxes, probs):
        th, dth, rin, rout = b
        a = np.linspace(th - dth / 2, th + dth / 2, 16)
        pts = np.concatenate([from_polar(a, np.full(16, rin), centre), from_polar(a[::-1], np.full(16, rout), centre)])
        cv2.polylines(vis, [np.round(pts).astype(np.int32)], True, (0, 255, 0), 1)
    if writer is None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        tmp = str(Path(path).with_name(f".{Path(path).stem}.tmp.mp4"))
        w = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), fps, (vis.shape[1], vis.shape[0]))
        writer = (w, tmp)
    writer[0].write(vis)
    return writer


def _job(kw):
    try:
        return kw["name"], detect_sequence(**kw["args"]), None
    except OmnitrackError as exc:
        return kw["name"], None, str(exc)


def run(ws, cfg, inputs, camera=None, overlay: bool = False, force: bool = False, jobs: int = 1,
        progress: bool = True, scan: dict | None = None):
    from ..detect.model import Detector, resolve_model
    from ..features.dataset import camera_path_for
    from ..io.frames import discover_sources, sequence_name

    dcfg = cfg.detect
    from ..detect.scan import scan_settings

    pend = {**scan_settings(dcfg), **(scan or {})}
    sources = discover_sources(inputs)
    model_path = resolve_model(ws, dcfg.model, dcfg.method)
    det = Detector.load(model_path)  # fail early on a bad model, for every input at once
    if det.method != dcfg.method:
        raise InputDataError(f"model {model_path} is a {det.method} model but detect.method is {dcfg.method}; give "
                             f"--model of a {dcfg.method} model or --method {det.method}")
    man = ws.manifest()
    failures: dict[str, str] = {}
    tasks = []
    skipped = 0
    seen = set()
    for src in sources:
        name = sequence_name(src)
        if name in seen:
            failures[name] = f"two inputs are named {name!r}; rename one (outputs are detections/<name>.csv)"
            continue
        seen.add(name)
        try:
            cam_path = camera_path_for(src, camera, ws.camera)
        except OmnitrackError as exc:
            if len(sources) == 1:
                raise
            failures[name] = str(exc)
            continue
        out_csv, out_meta = ws.detections(name), ws.detections_meta(name)
        ov = str(ws.overlays_dir / f"{name}.mp4") if overlay else None
        key = Manifest.make_key({"source": digest_path(src), "camera": digest_path(cam_path), "model": det.digest},
                                {"detect": asdict(dcfg), "scan": pend}, {"detections": 1})
        outputs = [out_csv, out_meta] + ([Path(ov)] if ov else [])
        if not force and man.is_current(STAGE, name, key, outputs):
            skipped += 1
            continue
        tasks.append({"name": name, "key": key, "args": dict(source=str(src), camera_path=str(cam_path),
                                                              model_path=str(model_path), dcfg_d=asdict(dcfg),
                                                              scan=pend, out_csv=str(out_csv),
                                                              out_meta=str(out_meta), overlay=ov)})
    done = {}
    keys = {t["name"]: t["key"] for t in tasks}

    def finish(name, res, err):
        if err:
            failures[name] = err
            log.error("%s: %s", name, err)
            man.record(STAGE, name, keys[name], status="failed", reason=err)
        else:
            done[name] = res
            man.record(STAGE, name, keys[name], status="done", **res)
            log.info("%s: %d frames, %d detections, %.1f fps", name, res["frames"], res["detections"], res["fps"])

    if jobs > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            futs = [ex.submit(_job, t) for t in tasks]
            for fut in as_completed(futs):
                finish(*fut.result())
    else:
        for t in tasks:
            finish(*_job(t))
    summary = (f"detect ({dcfg.method}): {len(done)} sequence(s) done, {skipped} up to date, "
               f"{len(failures)} failed; detections in {ws.detections_dir}")
    if failures:
        raise BatchError(summary + " — " + "; ".join(f"{k}: {v}" for k, v in sorted(failures.items())), failures)
    return summary
