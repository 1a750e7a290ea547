"""Feature extraction settings (owned by the extract-features stage)."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError

SECTION = "extract_features"

DESCRIPTORS = ("ram-hog", "ram-haar", "ram-gradcode", "unwrap-hog")


@dataclass(frozen=True)
class FeaturesConfig:
    """Positive and negative training windows and the descriptor computed on them."""

    descriptor: str = "ram-hog"  # ram-hog | ram-haar | ram-gradcode | unwrap-hog (the panorama + OpenCV HOG baseline)
    name: str = ""  # features/<name>.npz; empty = the descriptor name
    min_visibility: float = 0.6  # annotated people less visible than this are not used as positives
    jitter: int = 2  # jittered copies per positive (small shifts in angle/radius/scale)
    polarity_flip: bool = True  # add polarity-inverted copies of thermal positives (255 - I)
    negatives_per_frame: int = 20  # random person-free windows per training frame
    frame_step: int = 2  # use every n-th annotated frame
    seed: int = 0  # seed of every random draw of this stage

    def __post_init__(self):
        if self.descriptor not in DESCRIPTORS:
            raise ConfigError(f"config key 'extract_features.descriptor': {self.descriptor!r} is not one of "
                              f"{', '.join(DESCRIPTORS)}")
        if not 0.0 <= self.min_visibility <= 1.0:
            raise ConfigError(f"config key 'extract_features.min_visibility': {self.min_visibility} not in [0, 1]")
        if self.frame_step < 1:
            raise ConfigError(f"config key 'extract_features.frame_step': {self.frame_step} must be >= 1")


Section = FeaturesConfig
