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

    def __post_init__(self):
        if self.model not in MODELS:
            raise ConfigError(f"config key 'calibrate.model': {self.model!r} is not one of {', '.join(MODELS)}")
        if self.robust_loss not in ("linear", "soft_l1", "huber", "cauchy"):
            raise ConfigError(f"config key 'calibrate.robust_loss': {self.robust_loss!r} is not one of "
                              "linear, soft_l1, huber, cauchy")
        if self.mount not in ("ceiling", "floor"):
            raise ConfigError(f"config key 'calibrate.mount': {self.mount!r} is not one of ceiling, floor")
        if self.height_m <= 0:
            raise ConfigError(f"config key 'calibrate.height_m': {self.height_m} must be > 0 metres")


Section = CalibrateConfig
