"""``omnitrack evaluate``: score detections and tracks against ground truth; write eval/metrics.json, report.md and
PNG plots; optionally gate on overall metrics (``--fail-under METRIC=VALUE``, exit 3)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Iterable

from ..errors import BatchError, ConfigError, GateError, InputDataError, MissingArtefactError
from ..evaluate import core, report
from ..io import external, tables
from ..workspace import Manifest, Workspace, atomic_write_text, digest_path, header, read_yaml, write_json

log = logging.getLogger(__name__)


def _camera_centre(ws: Workspace):
    if not ws.camera.exists():
        return None
    try:
        cam = read_yaml(ws.camera)
        c = cam.get("centre") if isinstance(cam, dict) else None
        return (float(c[0]), float(c[1])) if c is not None else None
    except Exception:  # a broken camera.yaml is the calibrate stage's business; fall back to the GT centre
        log.warning("%s: could not read the camera centre; using each ground-truth sequence's own", ws.camera)
        return None


def _read_csv_any(path: Path):
    head = path.read_text(encoding="utf-8").split("\n", 1)[0]
    cols = [c.strip() for c in head.split(",")]
    if "track_id" in cols:
        return "tracks", external.from_tracks_table(path.stem, tables.read_tracks(path))
    return "detections", external.from_detections_table(path.stem, tables.read_detections(path))


def load_predictions(ws: Workspace, predictions=None) -> tuple[dict, dict]:
    """``(detections, tracks)`` as ``{seq: BoxSequence}`` from the workspace or a given file / folder.

    A folder may be a workspace (with detections/ and tracks/), a folder of ``<seq>.csv`` (detections or tracks,
    told apart by the header) or of MOTChallenge results ``<seq>.txt``.
    """
    dets: dict = {}
    trks: dict = {}
    if predictions is None:
        folders = [ws.detections_dir, ws.tracks_dir]
    else:
        p = Path(predictions)
        if not p.exists():
            raise InputDataError(f"{p}: predictions not found; give a detections/tracks CSV, a MOT results txt or "
                                 f"a folder of them")
        if p.is_file():
            folders = []
            if p.suffix == ".csv":
                what, seq = _read_csv_any(p)
                (trks if what == "tracks" else dets)[seq.name] = seq
            elif p.suffix == ".txt":
                seq = external.read_mot(p, is_gt=False, name=p.name.split(".")[0])
                trks[seq.name] = seq
            else:
                raise InputDataError(f"{p}: unknown predictions file type; expected .csv or MOT .txt")
        elif (p / "detections").is_dir() or (p / "tracks").is_dir():
            folders = [p / "detections", p / "tracks"]
        else:
            folders = [p]
    for folder in folders:
        if not folder.is_dir():
            continue
        for f in sorted(folder.glob("*.csv")):
            what, seq = _read_csv_any(f)
            (trks if what == "tracks" else dets)[seq.name] = seq
        for f in sorted(folder.glob("*.txt")):
            name = f.name.split(".")[0]
            if name in trks:
                continue  # tracks/<seq>.mot.txt is the export of tracks/<seq>.csv
            trks[name] = external.read_mot(f, is_gt=False, name=name)
    if not dets and not trks:
        where = predictions if predictions is not None else f"{ws.detections_dir} or {ws.tracks_dir}"
        raise MissingArtefactError(f"no detections or tracks found in {where}; run `omnitrack detect` / "
                                   f"`omnitrack track` first, or pass the predictions path")
    return dets, trks


def _validate_gate_names(fail_under: Iterable[tuple[str, Any]]) -> list[tuple[str, float]]:
    import difflib

    known = list(core._ALL_METRIC_NAMES)
    out = []
    for item in fail_under:
        try:
            name, value = item
        except (TypeError, ValueError):
            raise ConfigError(f"--fail-under {item!r}: expected METRIC=VALUE, e.g. HOTA=0.5") from None
        if name not in known:
            close = difflib.get_close_matches(str(name), known, n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else f"; known: {', '.join(known)}"
            raise ConfigError(f"--fail-under: unknown metric '{name}'{hint}")
        try:
            out.append((str(name), float(value)))
        except (TypeError, ValueError):
            raise ConfigError(f"--fail-under {name}={value!r}: the threshold must be a number") from None
    return out


def run(ws: Workspace, cfg, gt, predictions=None, kind: str = "auto", fail_under=(), out=None) -> dict:
    """Evaluate every sequence present in both ``gt`` and the predictions; write ``eval/``; return the metrics.

    ``cfg``: the evaluate config section (or a whole Config). ``gt``: annotations folder/file, dataset folder,
    CEPDOF/COCO or DAFTrack JSON, MOT gt.txt or MOT folder. ``kind``: the ground-truth format ("auto" sniffs it).
    ``fail_under``: ``[(metric, value), ...]`` gates on the overall metrics (GateError when one is not met).
    """
    if hasattr(cfg, "evaluate") and not hasattr(cfg, "iou_threshold"):
        cfg = cfg.evaluate
    gates = _validate_gate_names(fail_under)
    if kind not in external.GT_FORMATS:
        raise ConfigError(f"ground-truth kind {kind!r} unknown; use one of {', '.join(external.GT_FORMATS)}")
    gt_seqs = external.read_ground_truth(gt, fmt=kind)
    dets, trks = load_predictions(ws, predictions)
    pred_names = set(dets) | set(trks)
    if Path(gt).is_file() and len(gt_seqs) == 1 and len(pred_names) == 1 and not set(gt_seqs) & pred_names:
        # one ground-truth file (a CEPDOF/COCO JSON or gt.txt, named after the file) and one predicted sequence
        # (named after its video or frame folder): the same recording whatever the names
        (g_name,), (p_name,) = tuple(gt_seqs), tuple(pred_names)
        log.warning("pairing the ground truth of %s (%r) with the only predicted sequence %r", gt, g_name, p_name)
        gt_seqs = {p_name: gt_seqs[g_name]}
    centre = _camera_centre(ws)
    result = core.evaluate_dataset(cfg, gt_seqs, dets, trks, centre=centre)
    metrics = {**header("omnitrack-metrics"), "ground_truth": str(gt),
               "predictions": str(predictions) if predictions is not None else "workspace", **result.metrics}

    out_dir = Path(out) if out is not None else ws.eval_dir
    plots = report.write_plots(out_dir, metrics, result.curves) if cfg.plots else []
    write_json(out_dir / "metrics.json", metrics)
    atomic_write_text(out_dir / "report.md", report.report_markdown(metrics, [str(p) for p in plots]))

    gt_path = Path(gt)
    inputs = {"ground_truth": digest_path(gt_path)}
    if predictions is not None:
        inputs["predictions"] = digest_path(Path(predictions))
    else:
        for d in (ws.detections_dir, ws.tracks_dir):
            if d.is_dir():
                inputs[d.name] = digest_path(d)
    key = Manifest.make_key(inputs, metrics["config"], {"omnitrack-metrics": header("omnitrack-metrics")["version"]})
    ws.manifest().record("evaluate", "all", key, status="failed" if result.failures else "done",
                         sequences=sorted(metrics["sequences"]), outputs=[str(out_dir / "metrics.json")])

    if result.failures:
        raise BatchError(f"{len(result.failures)} sequence(s) failed to evaluate: "
                         + "; ".join(f"{k}: {v}" for k, v in result.failures.items()), result.failures)
    failed = core.check_gates(metrics, gates)
    if failed:
        raise GateError("evaluate gate not met: " + "; ".join(failed))
    return metrics


format_table = report.format_table
