"""Synthetic dataset settings (owned by the synth stage)."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError

SECTION = "synth"

PRESETS = ("demo", "visible", "thermal", "mixed", "boards")
MODALITIES = ("preset", "visible", "thermal", "mixed")
CAMERA_PRESETS = ("preset", "hyperbolic", "parabolic", "fisheye")
MOUNTS = ("preset", "ceiling", "floor")


@dataclass(frozen=True)
class SynthConfig:
    """What ``omnitrack synth`` renders: the preset, its overrides, and the ranges every sequence's look is drawn from."""

    preset: str = "demo"  # demo | visible | thermal | mixed | boards
    seed: int = 0  # master seed: the same seed gives identical files
    sequences: int = 0  # sequences per split (train and test each); 0 = the preset's count
    frames: int = 0  # frames per sequence; 0 = the preset's count
    fps: float = 10.0  # frame rate of the rendered sequences
    size: int = 0  # image width = height in pixels; 0 = the preset's size(s)
    camera_preset: str = "preset"  # preset | hyperbolic | parabolic | fisheye: the rig when no --camera is given
    mount: str = "preset"  # preset | ceiling | floor
    height_m: float = 0.0  # camera height above the floor in metres; 0 = the preset's (drawn per rig)
    modality: str = "preset"  # preset | visible | thermal | mixed (half visible, half thermal)
    polarity_fraction: float = 0.34  # fraction of thermal sequences with switched polarity (background warmer)
    people: tuple[int, int] = (1, 6)  # min, max people per sequence
    clutter: tuple[int, int] = (4, 12)  # min, max clutter objects per room
    noise: tuple[float, float] = (0.004, 0.03)  # range of the sensor noise std (fraction of full scale)
    blur: tuple[float, float] = (0.3, 1.3)  # range of the gaussian blur sigma (pixels) when a sequence is blurred
    blur_probability: float = 0.5  # probability that a visible sequence is blurred (thermal always is, a little)
    contrast: tuple[float, float] = (0.55, 1.0)  # range of the contrast factor (1 = full, lower = washed out)
    vignetting: tuple[float, float] = (0.0, 0.45)  # range of the darkening at the mirror rim
    rapid_fraction: float = 0.2  # fraction of people whose path includes running bursts
    boards: int = 0  # checkerboard views to render into boards/ (0 = none; the boards preset uses 12)
    board_pattern: tuple[int, int] = (7, 5)  # inner corners (columns, rows) of the rendered checkerboard
    board_square: float = 0.06  # checkerboard square size in metres
    write_video: bool = True  # write videos/<seq>.mp4
    write_frames: bool = True  # write frames/<seq>/000000.png (lossless; what the tests and seeds check)
    min_pixels: int = 30  # people with fewer unoccluded pixels inside the annulus are left out of the annotations
    min_in_annulus: float = 0.25  # people with a smaller fraction of their body inside the annulus are left out
    tile: int = 16  # renderer culling tile size in pixels
    preview_frames: int = 8  # frames on the --preview contact sheet

    def __post_init__(self):
        def choice(key, value, allowed):
            if value not in allowed:
                raise ConfigError(f"config key 'synth.{key}': {value!r} is not one of {', '.join(allowed)}")

        choice("preset", self.preset, PRESETS)
        choice("modality", self.modality, MODALITIES)
        choice("camera_preset", self.camera_preset, CAMERA_PRESETS)
        choice("mount", self.mount, MOUNTS)
        for key in ("sequences", "frames", "size", "boards"):
            if getattr(self, key) < 0:
                raise ConfigError(f"config key 'synth.{key}': {getattr(self, key)} must be >= 0")
        if self.size and not 64 <= self.size <= 4096:
            raise ConfigError(f"config key 'synth.size': {self.size} must be 0 (preset) or in [64, 4096]")
        if not self.fps > 0:
            raise ConfigError(f"config key 'synth.fps': {self.fps} must be > 0")
        if self.height_m < 0:
            raise ConfigError(f"config key 'synth.height_m': {self.height_m} must be >= 0 (0 = preset)")
        for key in ("people", "clutter"):
            lo, hi = getattr(self, key)
            if not 0 <= lo <= hi:
                raise ConfigError(f"config key 'synth.{key}': {[lo, hi]} must be [min, max] with 0 <= min <= max")
        if self.people[1] > 30:
            raise ConfigError(f"config key 'synth.people': max {self.people[1]} > 30 people per sequence")
        for key in ("noise", "blur", "contrast", "vignetting"):
            lo, hi = getattr(self, key)
            if not 0 <= lo <= hi:
                raise ConfigError(f"config key 'synth.{key}': {[lo, hi]} must be a range [low, high] with 0 <= low <= high")
        if self.contrast[1] > 2 or self.contrast[0] <= 0:
            raise ConfigError(f"config key 'synth.contrast': {list(self.contrast)} must lie in (0, 2]")
        if self.vignetting[1] >= 1:
            raise ConfigError(f"config key 'synth.vignetting': {list(self.vignetting)} must lie in [0, 1)")
        for key in ("polarity_fraction", "blur_probability", "rapid_fraction", "min_in_annulus"):
            if not 0 <= getattr(self, key) <= 1:
                raise ConfigError(f"config key 'synth.{key}': {getattr(self, key)} not in [0, 1]")
        if min(self.board_pattern) < 2:
            raise ConfigError(f"config key 'synth.board_pattern': {list(self.board_pattern)} needs >= 2 inner "
                              f"corners each way")
        if not 0.005 <= self.board_square <= 0.5:
            raise ConfigError(f"config key 'synth.board_square': {self.board_square} m not in [0.005, 0.5]")
        if self.min_pixels < 1:
            raise ConfigError(f"config key 'synth.min_pixels': {self.min_pixels} must be >= 1")
        if not 4 <= self.tile <= 128:
            raise ConfigError(f"config key 'synth.tile': {self.tile} not in [4, 128]")
        if self.preview_frames < 1:
            raise ConfigError(f"config key 'synth.preview_frames': {self.preview_frames} must be >= 1")


Section = SynthConfig
