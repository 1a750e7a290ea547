"""Detection settings (owned by the detect stage)."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError

SECTION = "detect"

METHODS = ("ram-hog", "ram-haar", "ram-gradcode", "unwrap-hog")


@dataclass(frozen=True)
class DetectConfig:
    """The polar sliding-window scan, threshold and polar non-maximum suppression."""

    method: str = "ram-hog"  # ram-hog | ram-haar | ram-gradcode | unwrap-hog (baseline)
    model: str = ""  # models/<name>/ in the workspace, or a path; empty = the default model shipped in the package
    threshold: float = 0.01  # minimum Platt posterior of a detection written to the CSV (= floor_prob; a 0.1 cut truncated the ranked list and so AP: held-out visible AP50 0.60 at 0.1, 0.68 at 0.01; the tail feeds AP's ranking and the tracker's low-score association; people counts and P/R use evaluate.operating_threshold)
    overlay_threshold: float = 0.5  # detections drawn on --overlay videos have at least this posterior
    nms_iou: float = 0.4  # polar-box IoU above which the weaker of two detections is suppressed (wraps at 2π)
    scale_steps: int = 1  # extra window scales on each side of the model-given size (± one step by default)
    scale_step: float = 1.15  # ratio between neighbouring window scales
    radial_stride: float = 0.125  # scan step along the radius, as a fraction of the window's radial length
    angular_stride: float = 0.25  # scan step along the angle, as a fraction of the window's angular width (0.125 with floor_prob 0.003 is worth trying with a model trained on your own rig: on 8 held-out demo-rig sequences AP50 0.673 → 0.750, MOTA 0.535 → 0.583, IDF1 0.659 → 0.704; 0.125 alone 0.682 → 0.725. The scan kernel scores the window at every start column whatever the stride, so a finer stride costs only post-processing (+27 % candidates at 0.125). Not the default because the shipped model on the real exhibition frame went 0.194 → 0.116 with 0.125 alone: a denser grid gives a model that does not know the scene more chances at the background)
    frame_step: int = 1  # detect on every n-th frame
    angular_factors: tuple[float, ...] = (0.85,)  # angular-width factors of the scan windows, × the learnt width
    refine_iou: float = 0.0  # kept boxes become the score-weighted mean of candidates with IoU >= this; 0 = off
    width_search: tuple[float, ...] = (0.8, 0.9, 1.0, 1.1, 1.25)  # after NMS each detection's width is re-scored at these factors
    shift_search: tuple[float, ...] = (-0.1, 0.0, 0.1)  # ... jointly with centre shifts of these fractions of its width
    contour: bool = True  # re-score the detections with the model's contour stage (train_svm.contour) when it has one: the posterior becomes the held-out logistic combination of the SVM score and the contour fragments' GMM likelihood ratio
    box_regression: bool = True  # correct each detection's box with the model's box regression (train_svm.box_regression) when it has one
    regressed_weight: float = 0.5  # a regressed detection's score: this share of the SVM decision value of the corrected box, the rest of the scan box's (two windows on the same person, a less noisy score; 0 = the scan box's). 0.5 against 0 on make demo's test split: AP50 0.824 → 0.831, precision 0.927 → 0.958, MOTA 0.720 → 0.779; its model on a second split (seed 7) AP50 0.868 → 0.873, MOTA 0.770 → 0.808; 1 (the corrected box's alone) AP50 0.812
    cascade: bool = True  # the model's stage-1 rejection rule, when it carries one (a second decision rule, not only a speed-up: off, the demo recipe's held-out AP50 falls 0.795 → 0.686)
    floor_prob: float = 0.01  # NMS and the local search run on every candidate above this posterior, the threshold last (0.003 alone: held-out demo-rig AP50 0.673 → 0.715 but MOTA 0.535 → 0.517, IDF1 0.659 → 0.629; why the extra candidates cost tracking is not yet understood)
    contain_frac: float = 0.7  # a box whose centre lies in a stronger box and has more than this share inside it is a duplicate (>= 1: off)
    radial_dup_frac: float = 0.3  # a box on the same azimuth as a stronger one (angular gap < half the narrower width) whose mid-radius is within this fraction of a person's model-given radial length is a duplicate of it (one person found twice along the radius; 0.4+ starts removing real people one behind the other); 0 = off
    radial_search: tuple[float, ...] = (-0.1, 0.0, 0.1)  # after the width / shift search each detection's mid-radius is re-scored shifted by these fractions of its radial length ...
    height_search: tuple[float, ...] = ()  # ... jointly with its radial length × these factors (empty = length kept; 0.9/1/1.1 added background false positives on held-out visible); both empty = off
    radial_margin: float = 0.5  # ... and a radial move is taken only when it raises the score by more than this, in Platt logit units (|A|·Δf): an ungated search promotes background windows

    def __post_init__(self):
        if self.method not in METHODS:
            raise ConfigError(f"config key 'detect.method': {self.method!r} is not one of {', '.join(METHODS)}")
        if not 0.0 <= self.threshold <= 1.0:
            raise ConfigError(f"config key 'detect.threshold': {self.threshold} not in [0, 1]")
        if not 0.0 <= self.overlay_threshold <= 1.0:
            raise ConfigError(f"config key 'detect.overlay_threshold': {self.overlay_threshold} not in [0, 1]")
        if not 0.0 < self.nms_iou < 1.0:
            raise ConfigError(f"config key 'detect.nms_iou': {self.nms_iou} not in (0, 1)")
        if not self.angular_factors or any(f <= 0 for f in self.angular_factors):
            raise ConfigError(f"config key 'detect.angular_factors': {list(self.angular_factors)} must be > 0")
        if not self.width_search or any(f <= 0 for f in self.width_search):
            raise ConfigError(f"config key 'detect.width_search': {list(self.width_search)} must be > 0")
        if not 0.0 <= self.regressed_weight <= 1.0:
            raise ConfigError(f"config key 'detect.regressed_weight': {self.regressed_weight} not in [0, 1]")
        if not 0.0 < self.floor_prob < 1.0:
            raise ConfigError(f"config key 'detect.floor_prob': {self.floor_prob} not in (0, 1)")
        if self.contain_frac <= 0:
            raise ConfigError(f"config key 'detect.contain_frac': {self.contain_frac} must be > 0")
        if self.radial_dup_frac < 0:
            raise ConfigError(f"config key 'detect.radial_dup_frac': {self.radial_dup_frac} must be >= 0 (0 = off)")
        if any(f <= 0 for f in self.height_search):
            raise ConfigError(f"config key 'detect.height_search': {list(self.height_search)} must be > 0")
        if self.radial_margin < 0:
            raise ConfigError(f"config key 'detect.radial_margin': {self.radial_margin} must be >= 0")
        if not 0.0 <= self.refine_iou < 1.0:
            raise ConfigError(f"config key 'detect.refine_iou': {self.refine_iou} not in [0, 1)")
        if self.frame_step < 1:
            raise ConfigError(f"config key 'detect.frame_step': {self.frame_step} must be >= 1")


Section = DetectConfig
