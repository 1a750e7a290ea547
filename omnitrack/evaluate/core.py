"""Evaluate whole datasets: every sequence present in both ground truth and predictions, then the overall
(pooled) figures. Pure domain code: :class:`~omnitrack.io.external.BoxSequence` in, a JSON-able dict out."""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ..errors import InputDataError, OmnitrackError
from . import detection, tracking

log = logging.getLogger("omnitrack.evaluate")

# metrics where smaller is better: a --fail-under gate on these fails when the value is *above* the bound
LOWER_IS_BETTER = frozenset({"LAMR", "count_MAE", "FP", "FN", "IDSW", "Frag", "ML", "IDFN", "IDFP", "op_FP",
                             "FP_per_frame", "MLR"})


@dataclass
class EvaluationResult:
    metrics: dict[str, Any]
    curves: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # "overall" / seq → PR & MR-FPPI
    failures: dict[str, str] = field(default_factory=dict)


def resolve_kind(cfg, gt) -> str:
    """The similarity used: ``cfg.match``, or the ground truth's own box kind for "auto"."""
    return gt.kind if cfg.match == "auto" else cfg.match


def _finite(d: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()}


def evaluate_dataset(cfg, gt: Mapping[str, Any], detections: Mapping[str, Any] | None = None,
                     tracks: Mapping[str, Any] | None = None, centre=None) -> EvaluationResult:
    """Score ``detections`` and/or ``tracks`` (``{seq: BoxSequence}``) against ``gt`` (``{seq: BoxSequence}``).

    ``cfg`` is the evaluate section. ``centre`` (the camera centre) is used for conversions between polar and
    rotated/aabb boxes when given; otherwise each ground-truth sequence's own centre. A sequence that fails with
    an omnitrack error is recorded in ``failures`` and the others still complete.
    """
    detections = dict(detections or {})
    tracks = dict(tracks or {})
    det_names = sorted(set(gt) & set(detections))
    trk_names = sorted(set(gt) & set(tracks))
    if not det_names and not trk_names:
        have = sorted(set(detections) | set(tracks))
        raise InputDataError(f"no sequence has both ground truth and predictions (ground truth: "
                             f"{', '.join(sorted(gt)) or 'none'}; predictions: {', '.join(have) or 'none'}); "
                             f"run detect/track on the annotated sequences or point at the right ground truth")
    per_seq: dict[str, dict[str, Any]] = {}
    det_parts: list[detection.DetectionMatches] = []
    trk_parts: list[dict] = []
    curves: dict[str, dict[str, np.ndarray]] = {}
    failures: dict[str, str] = {}
    kinds = set()
    for name in sorted(set(det_names) | set(trk_names)):
        g = gt[name]
        kind = resolve_kind(cfg, g)
        kinds.add(kind)
        c = centre if centre is not None else g.centre
        entry: dict[str, Any] = {"n_frames": int(g.n_frames), "match": kind}
        try:
            d = detections.get(name)
            if d is None and name in tracks and g.ids is None:
                # detection-only ground truth (e.g. a CEPDOF/COCO file without person ids): with no detection
                # files the tracks are scored as detections; identity metrics need ids and are skipped
                d = tracks[name]
            if d is not None:
                if cfg.rank_by == "prob" and d.probs is not None:
                    d = dataclasses.replace(d, scores=d.probs)
                m = detection.match_detections(
                    g, d, kind, cfg.ap_thresholds, iou_threshold=cfg.iou_threshold,
                    min_visibility=cfg.min_visibility, operating_threshold=cfg.operating_threshold, centre=c,
                    centre_distance=cfg.centre_distance_px, n_frames=g.n_frames)
                res = detection.detection_metrics(m, cfg.iou_threshold, cfg.fppi_min, cfg.fppi_max,
                                                  cfg.fppi_points, with_curves=True)
                curves[name] = res.pop("_curves")
                entry["detection"] = _finite(res)
                det_parts.append(m)
            if name in tracks and g.ids is None:
                entry["tracking_skipped"] = "ground truth has no person ids"
                log.warning("%s: ground truth has no person ids; tracking metrics skipped", name)
            elif name in tracks:
                met, counts = tracking.evaluate_tracking(
                    g, tracks[name], kind, centre=c, centre_distance=cfg.centre_distance_px,
                    min_visibility=cfg.min_visibility, n_frames=g.n_frames, threshold=cfg.iou_threshold)
                entry["tracking"] = _finite(met)
                trk_parts.append(counts)
        except OmnitrackError as exc:
            failures[name] = str(exc)
            continue
        per_seq[name] = entry
    overall: dict[str, Any] = {}
    if det_parts:
        pooled = detection.combine_matches(det_parts)
        res = detection.detection_metrics(pooled, cfg.iou_threshold, cfg.fppi_min, cfg.fppi_max, cfg.fppi_points,
                                          with_curves=True)
        curves["overall"] = res.pop("_curves")
        overall["detection"] = _finite(res)
    if trk_parts:
        overall["tracking"] = _finite(tracking.tracking_metrics(tracking.combine_counts(trk_parts)))
    metrics = {"match": sorted(kinds)[0] if len(kinds) == 1 else sorted(kinds),
               "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(cfg).items()},
               "sequences": per_seq, "overall": overall}
    if failures:
        metrics["failures"] = dict(failures)
    return EvaluationResult(metrics, curves, failures)


def flat_overall(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The overall metrics as one flat ``{name: value}`` (detection and tracking names do not collide)."""
    out: dict[str, Any] = {}
    for part in ("detection", "tracking"):
        out.update(metrics.get("overall", {}).get(part, {}))
    return out


def check_gates(metrics: Mapping[str, Any], fail_under) -> list[str]:
    """Validate ``fail_under`` [(name, value), ...] against the overall metrics; return the failed gates' messages.

    Unknown names raise ConfigError with a "did you mean". Higher-is-better metrics fail below the bound; the
    lower-is-better ones (LAMR, count_MAE, FP, FN, IDSW, …) fail above it.
    """
    import difflib

    from ..errors import ConfigError

    flat = flat_overall(metrics)
    known = sorted(set(flat) | set(_ALL_METRIC_NAMES))
    failed = []
    for name, bound in fail_under:
        if name not in known:
            close = difflib.get_close_matches(str(name), known, n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else f"; known: {', '.join(known)}"
            raise ConfigError(f"--fail-under: unknown metric '{name}'{hint}")
        try:
            bound = float(bound)
        except (TypeError, ValueError):
            raise ConfigError(f"--fail-under {name}={bound!r}: the threshold must be a number") from None
        if name not in flat:
            raise ConfigError(f"--fail-under {name}: this evaluation has no {name} (it needs "
                              f"{'detections' if name in _DET_NAMES else 'tracks'}); drop the gate or provide them")
        v = flat[name]
        if v is None:
            failed.append(f"{name} is undefined (no ground truth or predictions), gate {bound:g}")
        elif name in LOWER_IS_BETTER:
            if v > bound:
                failed.append(f"{name} = {v:.4g} is above the allowed {bound:g}")
        elif v < bound:
            failed.append(f"{name} = {v:.4g} is below the required {bound:g}")
    return failed


_DET_NAMES = ("AP50", "AP", "precision", "recall", "F1", "LAMR", "count_MAE", "count_bias", "n_gt", "n_det",
              "op_TP", "op_FP")
_TRK_NAMES = ("HOTA", "DetA", "AssA", "DetRe", "DetPr", "AssRe", "AssPr", "LocA", "MOTA", "MOTP", "MODA", "IDF1",
              "IDP", "IDR", "IDSW", "Frag", "MT", "PT", "ML", "FP", "FN", "TP", "CLR_Re", "CLR_Pr", "sMOTA")
_ALL_METRIC_NAMES = _DET_NAMES + _TRK_NAMES
