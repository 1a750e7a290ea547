"""The ``evaluate`` config section: how detections and tracks are scored against ground truth."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError

MATCH_CHOICES = ("auto", "polar", "rotated", "aabb", "centre")
RANK_CHOICES = ("score", "prob")


@dataclass(frozen=True)
class EvaluateConfig:
    """Scoring detections and tracks against ground truth (AP, MR-FPPI, CLEAR, IDF1, HOTA)."""

    # box similarity: auto = the ground truth's own kind (polar for omnitrack, rotated for CEPDOF, aabb for MOT)
    match: str = "auto"
    # IoU (or centre similarity) a match needs: AP50's threshold, the operating P/R/F1, MR-FPPI, CLEAR and IDF1
    iou_threshold: float = 0.5
    # IoU thresholds averaged into AP[.5:.95] (COCO)
    ap_thresholds: tuple[float, ...] = (0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95)
    # ground truth less visible than this is "ignore": matches to it are neither TP nor FP, missing it is no FN
    min_visibility: float = 0.3
    # detection probability at or above which a detection counts for precision / recall / F1 and people counts
    operating_threshold: float = 0.5
    # detection column that ranks detections for AP and MR-FPPI ("score" = SVM margin, "prob" = Platt probability)
    rank_by: str = "score"
    # d0 of the centre similarity max(0, 1 - d/d0) in pixels, for match = centre (similarity 0.5 at d0/2)
    centre_distance_px: float = 50.0
    # lowest false positives per frame sampled by the log-average miss rate (Dollár: 1e-2)
    fppi_min: float = 0.01
    # highest false positives per frame sampled by the log-average miss rate (Dollár: 1e0)
    fppi_max: float = 1.0
    # number of log-spaced FPPI samples averaged (geometric mean) into the log-average miss rate (Dollár: 9)
    fppi_points: int = 9
    # write PR / MR-FPPI / per-sequence PNG plots into eval/
    plots: bool = True

    def __post_init__(self):
        _choice("evaluate.match", self.match, MATCH_CHOICES)
        _choice("evaluate.rank_by", self.rank_by, RANK_CHOICES)
        _range("evaluate.iou_threshold", self.iou_threshold, 0.0, 1.0, lo_open=True)
        _range("evaluate.min_visibility", self.min_visibility, 0.0, 1.0)
        _range("evaluate.operating_threshold", self.operating_threshold, 0.0, 1.0)
        if not (isinstance(self.ap_thresholds, tuple) and self.ap_thresholds):
            raise ConfigError(f"config key 'evaluate.ap_thresholds': {self.ap_thresholds!r}: need a non-empty list of IoUs "
                              f"in (0, 1]")
        for t in self.ap_thresholds:
            _range("evaluate.ap_thresholds", t, 0.0, 1.0, lo_open=True)
        if not (isinstance(self.centre_distance_px, (int, float)) and self.centre_distance_px > 0):
            raise ConfigError(f"config key 'evaluate.centre_distance_px': {self.centre_distance_px!r}: must be > 0 pixels")
        if not (0 < self.fppi_min < self.fppi_max):
            raise ConfigError(f"config key 'evaluate.fppi_min'/'fppi_max': {self.fppi_min!r}/{self.fppi_max!r}: need "
                              f"0 < fppi_min < fppi_max")
        if not (isinstance(self.fppi_points, int) and not isinstance(self.fppi_points, bool)
                and self.fppi_points >= 2):
            raise ConfigError(f"config key 'evaluate.fppi_points': {self.fppi_points!r}: need an integer >= 2")


def _choice(key: str, value, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"config key '{key}': {value!r} is not one of {', '.join(allowed)}")


def _range(key: str, value, lo: float, hi: float, lo_open: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and (
        (lo < value) if lo_open else (lo <= value)) and value <= hi
    if not ok:
        raise ConfigError(f"config key '{key}': {value!r} must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]")


SECTION = "evaluate"
Section = EvaluateConfig
