"""Calibration settings (owned by the calibrate stage)."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError

SECTION = "calibrate"

MODELS = ("auto", "mei", "scaramuzza", "annulus")


@dataclass(frozen=True)
class CalibrateConfig:
    """Camera calibration from checkerboards, or mirror-rim detection for uncalibrated rigs."""

    model: str = "auto"  # mei | scaramuzza | auto (fit both, keep the lower leave-one-view-out error) | annulus
    pattern: tuple[int, int] = (0, 0)  # inner corners (cols, rows) of the board; 0x0 = must be given on the CLI
    square: float = 0.0  # board square size in the unit you want extrinsics in (e.g. mm); 0 = given on the CLI
    robust_loss: str = "soft_l1"  # scipy least_squares loss for the refinement: linear | soft_l1 | huber | cauchy
    mount: str = "ceiling"  # ceiling (camera looks down) | floor (camera looks up); recorded in camera.yaml
    height_m: float = 3.0  # height of the effective viewpoint above the floor, metres (person-size model)
    fit_skew: bool = False  # also estimate the Mei skew s (OpenCV omnidir estimates it; most sensors have s = 0)
    robust_scale_px: float = 1.0  # residual scale (px) of the robust loss in the first refinement pass
    outlier_sigmas: float = 5.0  # corners beyond this many robust sigmas are dropped before the final pass ...
    outlier_min_px: float = 2.0  # ... but never those with a residual below this many pixels
    degrees: tuple[int, ...] = (3, 4, 5)  # candidate Scaramuzza polynomial degrees, chosen by cross-validation over views
    cv_folds: int = 3  # folds (over views) of the Scaramuzza degree selection
    heldout_folds: int = 5  # folds over views of --model auto's held-out comparison; 0 = leave-one-view-out
    annulus_fov_deg: float = 180.0  # --model annulus without --annotations: full field of view across the rim of the equidistant lens whose person size is the prior

    def __post_init__(self):
        if self.model not in MODELS:
            raise ConfigError(f"config key 'calibrate.model': {self.model!r} is not one of {', '.join(MODELS)}")
        if self.robust_loss not in ("linear", "soft_l1", "huber", "cauchy"):
            raise ConfigError(f"config key 'calibrate.robust_loss': {self.robust_loss!r} is not one of "
                              "linear, soft_l1, huber, cauchy")
        if self.mount not in ("ceiling", "floor"):
            raise ConfigError(f"config key 'calibrate.mount': {self.mount!r} is not one of ceiling, floor")
        if not self.degrees or any(d < 2 or d > 8 for d in self.degrees):
            raise ConfigError(f"config key 'calibrate.degrees': {list(self.degrees)} must be degrees in 2..8")
        if self.heldout_folds == 1 or self.heldout_folds < 0:
            raise ConfigError(f"config key 'calibrate.heldout_folds': {self.heldout_folds} must be 0 "
                              f"(leave-one-view-out) or >= 2")
        if self.cv_folds < 2:
            raise ConfigError(f"config key 'calibrate.cv_folds': {self.cv_folds} must be >= 2")
        if self.robust_scale_px <= 0 or self.outlier_sigmas <= 0 or self.outlier_min_px < 0:
            raise ConfigError("config keys 'calibrate.robust_scale_px' / 'outlier_sigmas' must be > 0 and "
                              "'outlier_min_px' >= 0")
        if not 20.0 <= self.annulus_fov_deg <= 340.0:
            raise ConfigError(f"config key 'calibrate.annulus_fov_deg': {self.annulus_fov_deg} must be 20..340 "
                              f"degrees (e.g. 180 for an overhead fisheye)")
        if self.height_m <= 0:
            raise ConfigError(f"config key 'calibrate.height_m': {self.height_m} must be > 0 metres")


Section = CalibrateConfig
