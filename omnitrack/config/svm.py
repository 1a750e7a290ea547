"""Linear SVM training settings (owned by the train-svm stage)."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError

SECTION = "train_svm"


@dataclass(frozen=True)
class SvmConfig:
    """Linear SVM with C by cross-validation, hard-negative mining and a Platt posterior."""

    name: str = ""  # models/<name>/; empty = the features name
    c_grid: tuple[float, ...] = (0.001, 0.01, 0.1, 1.0)  # candidate C values, chosen by cross-validation
    cv_folds: int = 3  # folds of the C cross-validation (stratified)
    cv_groups: str = "none"  # none: window folds | sequence: each fold keeps whole training sequences out, so C is chosen for footage the fit has not seen (window folds put one person's neighbouring frames on both sides and overstate: final-round CV AP 0.97 → 0.86 on make model's set). Measured, not adopted: make model's recipe with it (and C 0.03 in the grid) picks C 0.03 for 0.1: its held-out rigs 0.675 → 0.702 and the demo rig 0.805 → 0.835, but the real exhibition frame 0.146 → 0.126 (prior protocol 0.068 → 0.048); on the demo's one-rig set it picks C 0.3, held-out demo-rig AP50 0.795 → 0.794 and make demo's tracking, mean of track seeds 0–2, MOTA 0.580 → 0.562, IDF1 0.604 → 0.579
    hard_negative_rounds: int = 2  # rounds of mining false positives on person-free regions of training frames
    hard_negatives_per_round: int = 4000  # cap on mined windows added per round
    view_blend: bool = False  # RAM descriptors: two templates, a person seen from above and one seen from the side, blended by each box's aspect (omnitrack.detect.svm); twice the weights. For a model of one rig: the demo recipe's held-out AP50 (8 sequences) 0.795 → 0.819; off by default because a model of many rigs generalises worse with it (make model's recipe: its held-out rigs 0.675 → 0.684, but the demo rig 0.805 → 0.733 and the real exhibition frame 0.146 → 0.079), and make demo's tracking, mean of track seeds 0–2: AP50 0.742 → 0.751, MOTA 0.580 → 0.610, IDF1 0.604 → 0.566 (IDF1 spans 0.52–0.69 over those seeds)
    platt_holdout: float = 0.2  # fraction of samples held out to fit the first (window-sample) Platt sigmoid
    calibration_frames: int = 36  # whole held-out training frames the final Platt sigmoid is refitted on (0 = keep the window fit)
    contour: bool = False  # learn the spatial-contour GMM stage (thesis §7; omnitrack.detect.contour) that re-scores the detections: contour fragments matched by oriented chamfer matching, per-fragment person/background GMMs, combined with the SVM score on held-out training sequences, kept only when it ranks their detections better. Off by default: on make demo's test split it lifts AP50 0.802 → 0.810 and LAMR 0.417 → 0.383, but its posterior is too liberal on the sparse test rooms (precision at p ≥ 0.5 0.896 → 0.814) and tracking suffers (MOTA 0.662 → 0.544, IDF1 0.717 → 0.667); on a second held-out split (demo rig, seed 7) AP50 0.838 → 0.839, precision 0.938 → 0.844, MOTA 0.801 → 0.644
    contour_frames: int = 48  # training frames the contour fragments and GMMs are fitted on
    box_regression: bool = True  # learn a box regression (omnitrack.detect.boxreg): a ridge map from a detection's descriptor to the correction of its polar box (mid-angle, width, inner and outer radius), fitted on jittered annotated people and the scanner's own detections of training frames, penalty by held-out IoU over sequences
    box_regression_frames: int = 150  # training frames the box regression samples (the frames extract-features read)
    box_jitter: int = 12  # random perturbations of each annotated person per frame for the box regression
    seed: int = 0  # seed of every random draw of this stage

    def __post_init__(self):
        if not self.c_grid or any(c <= 0 for c in self.c_grid):
            raise ConfigError(f"config key 'train_svm.c_grid': {list(self.c_grid)} must be positive numbers")
        if self.cv_folds < 2:
            raise ConfigError(f"config key 'train_svm.cv_folds': {self.cv_folds} must be >= 2")
        if self.cv_groups not in ("sequence", "none"):
            raise ConfigError(f"config key 'train_svm.cv_groups': {self.cv_groups!r} must be sequence or none")
        if self.calibration_frames < 0:
            raise ConfigError(f"config key 'train_svm.calibration_frames': {self.calibration_frames} must be >= 0")
        if self.box_regression_frames < 1 or self.box_jitter < 1:
            raise ConfigError(f"config keys 'train_svm.box_regression_frames' / 'train_svm.box_jitter': "
                              f"{self.box_regression_frames} / {self.box_jitter} must be >= 1")
        if self.contour_frames < 1:
            raise ConfigError(f"config key 'train_svm.contour_frames': {self.contour_frames} must be >= 1")
        if not 0.0 < self.platt_holdout < 0.9:
            raise ConfigError(f"config key 'train_svm.platt_holdout': {self.platt_holdout} not in (0, 0.9)")


Section = SvmConfig
