"""``omnitrack calibrate``: board images (or a corners file) → camera.yaml + calibration/ report, overlays, plot;
``--model annulus FRAMES_OR_VIDEO`` → an annulus camera from the mirror rim."""

from __future__ import annotations

import logging
from pathlib import Path

from ..errors import InputDataError, UsageError
from ..workspace import Workspace, digest_path

log = logging.getLogger("omnitrack.calibrate")


def _camera_path(ws: Workspace, output) -> Path:
    return Path(output) if output is not None else ws.camera


def annulus_size_boxes(path, centre) -> "np.ndarray":
    """Polar person boxes (N, 4) about ``centre`` from a ground-truth file or folder ``read_ground_truth`` reads
    (omnitrack annotations, CEPDOF/COCO rotated boxes, MOT gt.txt): rotated and axis-aligned boxes become the
    smallest sector about the centre that holds them; boxes over the centre (no defined width) are left out."""
    import numpy as np

    from ..geometry import TWO_PI, rotated_to_polar
    from ..io.external import read_ground_truth

    out = []
    for seq in read_ground_truth(path).values():
        b = seq.boxes[~seq.ignore] if len(seq.boxes) else seq.boxes
        if seq.kind == "rotated":
            b = rotated_to_polar(b, centre)
        elif seq.kind == "aabb":
            b = rotated_to_polar(np.column_stack([b[:, 0] + 0.5 * b[:, 2], b[:, 1] + 0.5 * b[:, 3], b[:, 2],
                                                  b[:, 3], np.zeros(len(b))]), centre)
        out.append(b[b[:, 1] < TWO_PI - 1e-9])
    boxes = np.concatenate(out) if out else np.zeros((0, 4))
    if len(boxes) < 3:
        raise InputDataError(f"{path}: {len(boxes)} usable person boxes; the person-size fit needs at least 3 "
                             f"annotated people (not over the image centre)")
    return boxes


def run(ws: Workspace, cfg, images=None, corners=None, output=None, progress: bool = True,
        annotations=None) -> Path:
    """Calibrate; ``cfg`` is the ``calibrate`` config section. Returns the camera.yaml path. ``annotations``
    (annulus mode): ground truth of some frames of the rig, to fit its person size instead of the generic prior."""
    from ..camera.calibrate import calibrate_corners, corners as C, report as R

    out = _camera_path(ws, output)
    cal_dir = ws.calibration_dir
    if cfg.model == "annulus":
        if images is None:
            raise UsageError("--model annulus needs FRAMES_OR_VIDEO (a folder of frames, an image or a video)")
        from ..camera.calibrate import rim

        cam, det = rim.annulus_camera(images, mount=cfg.mount, height_m=cfg.height_m)
        if annotations is not None:
            cam = cam.fit_person_size(annulus_size_boxes(annotations, cam.centre))
            log.info("person size fitted on %d annotated boxes of %s", cam.size_fit["n_boxes"], annotations)
        else:
            cam = cam.with_size_prior(cfg.annulus_fov_deg, cfg.height_m)
            log.warning("person size: the generic %s (give --annotations FILE with a few annotated frames to fit "
                        "the rig's own)", cam.size_fit["source"])
        cam.save(out)
        cal_dir.mkdir(parents=True, exist_ok=True)
        R.save_report(cal_dir / "report.json", {**R.header(R.FORMAT), "source": str(images), "model": "annulus",
                                                "centre": list(det["centre"]), "annulus": [det["r_min"], det["r_max"]],
                                                "rim_inlier_fraction": det["rim_inlier_fraction"],
                                                "disc_inlier_fraction": det["disc_inlier_fraction"],
                                                "size_fit_source": cam.size_fit["source"],
                                                "size_fit_boxes": int(cam.size_fit["n_boxes"])})
        log.info("annulus camera: centre (%.1f, %.1f), r %.1f..%.1f px", *det["centre"], det["r_min"], det["r_max"])
        key = digest_path(images) + (digest_path(annotations) if annotations is not None else "")
        ws.manifest().record("calibrate", "camera", key, output=str(out))
        return out

    image_paths: dict[str, Path] = {}
    if corners is not None:
        cs = C.load_corners(corners)
        source = str(corners)
        if images is not None and Path(images).is_dir():
            image_paths = {p.name: p for p in C.list_images(images)}
    else:
        if images is None:
            raise UsageError("give IMAGES (a folder of board images) or --corners FILE")
        cols, rows = (int(v) for v in cfg.pattern)
        if cols < 2 or rows < 2:
            raise UsageError("--pattern COLSxROWS (inner corners, e.g. 9x6) is required when calibrating from images")
        if not cfg.square > 0:
            raise UsageError("--square SIZE (the board square size, e.g. 25 for 25 mm) is required and must be > 0")
        files = C.list_images(images)
        if not files:
            raise InputDataError(f"{images}: no images ({', '.join(C.IMAGE_EXTS)}) found; give a folder of "
                                 f"checkerboard images")
        cs = C.detect_folder(files, (cols, rows), float(cfg.square), progress=progress)
        image_paths = {p.name: p for p in files}
        source = str(images)
        if not cs.views:
            hint = C.pattern_hint(files, (cols, rows))
            msg = f"no {cols}x{rows} checkerboard (inner corners) found in any of the {len(files)} images in {images}"
            raise InputDataError(msg + (f"; {hint}: check --pattern (it counts inner corners)" if hint else
                                        "; check --pattern (inner corners, not squares) and the images"))
        cal_dir.mkdir(parents=True, exist_ok=True)
        cs.save(cal_dir / "corners.json")
        for name, why in cs.failed.items():
            log.warning("%s: board not found (%s)", name, why)
    if len(cs.views) < 3:
        failed = "; ".join(f"{k}: {v}" for k, v in list(cs.failed.items())[:3])
        raise InputDataError(f"only {len(cs.views)} usable board view(s) in {source}; calibration needs at least 3"
                             + (f" (failed: {failed})" if failed else ""))
    before = set(cs.failed)
    chosen, fits = calibrate_corners(cs, cfg, heldout_folds=cfg.heldout_folds)
    for name in set(cs.failed) - before:
        log.warning("%s: set aside (%s)", name, cs.failed[name])
    rep = R.build_report(chosen, fits, cs.failed, cs.image_size, source, cfg.robust_loss, cs.method)
    cam = chosen.camera.replace(calibration={"source": "omnitrack calibrate", "model_selection": rep["selection"],
                                             "rms_px": chosen.rms, "n_views": len(chosen.views),
                                             "report": "calibration/report.json"})
    cal_dir.mkdir(parents=True, exist_ok=True)
    R.save_report(cal_dir / "report.json", rep)
    R.write_overlays(cal_dir / "overlays", chosen, image_paths, cs.image_size)
    R.write_error_plot(cal_dir / "errors.png", fits)
    cam.save(out)
    log.info("%s camera: rms %.3f px over %d views%s", chosen.model, chosen.rms, len(chosen.views),
             "".join(f"; {k} held-out {f.heldout_rms:.3f} px" for k, f in fits.items() if f.heldout_rms is not None))
    ws.manifest().record("calibrate", "camera", digest_path(corners if corners is not None else images),
                         output=str(out), model=chosen.model, rms_px=chosen.rms)
    return out
