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
    cells_radial: int = 16  # polar cells along the radius (feet → head) of a window
    cells_angular: int = 8  # polar cells across the window's angle
    ring_px: float = 1.5  # lattice ring spacing in pixels (rings equal in ray angle for parametric cameras)
    angle_px: float = 2.0  # lattice angle-bin length at the rim in pixels
    context_radial: float = 0.125  # window margin beyond the feet and the head, fraction of the person's length
    context_angular: float = 0.25  # window margin at each side, fraction of the person's angular width
    person_height_m: float = 1.7  # the standing adult of the neighbourhood mapping model, metres
    person_width_m: float = 0.5  # shoulder width of that adult, metres
    min_person_px: float = 24.0  # people shorter than this (radially, pixels) are not searched for
    width_jitter: float = 0.25  # positives' angular width also jittered by up to ×/÷ (1 + this) (pose variation)
    colour_gradients: bool = True  # ram-hog / ram-gradcode on colour frames: each pixel's gradient from its strongest colour channel (Dalal & Triggs); gray frames unaffected
    smooth_px: float = 1.2  # σ in pixels of the Gaussian every frame is smoothed with before its gradients (all descriptors, the unwrap-hog baseline too; stored in the feature spec, so detect and track smooth as the model was trained); held-out demo-rig AP50 (8 sequences, model B0's recipe): 0 → 0.682, 0.8 → 0.750, 1.2 → 0.810
    min_gradient: float = 1.0  # ram-hog / ram-gradcode: pixels whose gradient magnitude (central differences, gray levels per 2 px) is below this do not vote — flat walls then stay empty after smoothing instead of keeping faint 8-bit ramps that block normalisation blows up
    near_axis: bool = False  # also search for people under a ceiling camera (close to the mirror axis: head and far shoulder imaged around the blind disc, boxes up to 2 rad wide; omnitrack.camera.neighbourhood.person_surface_box). Off by default: one linear template for both views loses elsewhere what it gains there — make demo's test split AP50 0.831 → 0.843 (people under the camera found 0.34 → 0.60) but MOTA 0.779 → 0.745, IDF1 0.738 → 0.726; a second split (seed 7) AP50 0.873 → 0.873, MOTA 0.808 → 0.765; with view_blend AP50 0.821, MOTA 0.710
    min_person_visible: float = 0.25  # people with this share of their height inside the annulus are trained on and searched for, as their annulus-clipped boxes (0 = whole people only)
    augment: bool = False  # photometric training augmentation (omnitrack.features.augment): extra copies of each training frame under a random tone curve, white balance / saturation, lighting field, floor texture, blur, noise and JPEG; their positives and a share of negatives are trained on
    augment_copies: int = 1  # augmented copies of each training frame (when augment is on)
    augment_negatives: float = 0.5  # random negatives drawn on each augmented copy, as a share of negatives_per_frame
    negative_max_iou: float = 0.0  # negatives (near-misses and mined windows) may overlap a person up to this polar-box IoU: windows a scan would score as false positives (a person shifted, half a person, two people's gap) are trained on as negatives; 0 = negatives overlap no person at all (default: 0.3 with near_misses 1 raised precision but lowered held-out AP50 over 8 demo-rig test sequences, 0.686 → 0.644)
    near_misses: int = 0  # near-miss negatives per positive: its box shifted along the angle or radius, or scaled, to an IoU below negative_max_iou with everyone (only when negative_max_iou > 0)
    size_correction: str = "radial"  # learnt box-size correction: radial (height/width ratios a smooth function of the radius, per mount) | global (one median factor each) | off

    def __post_init__(self):
        if self.descriptor not in DESCRIPTORS:
            raise ConfigError(f"config key 'extract_features.descriptor': {self.descriptor!r} is not one of "
                              f"{', '.join(DESCRIPTORS)}")
        if not 0.0 <= self.min_visibility <= 1.0:
            raise ConfigError(f"config key 'extract_features.min_visibility': {self.min_visibility} not in [0, 1]")
        if self.cells_radial < 2 or self.cells_angular < 2:
            raise ConfigError(f"config keys 'extract_features.cells_radial/cells_angular': "
                              f"{self.cells_radial}x{self.cells_angular} must both be >= 2")
        if not 0.0 <= self.min_gradient <= 50.0:
            raise ConfigError(f"config key 'extract_features.min_gradient': {self.min_gradient} not in [0, 50] gray "
                              f"levels; give e.g. 1.0 (0 = every non-zero gradient votes)")
        if not 0.0 <= self.smooth_px <= 10.0:
            raise ConfigError(f"config key 'extract_features.smooth_px': {self.smooth_px} not in [0, 10] pixels; "
                              f"give e.g. 1.2 (0 = no smoothing)")
        if self.ring_px <= 0 or self.angle_px <= 0:
            raise ConfigError(f"config keys 'extract_features.ring_px/angle_px': {self.ring_px}/{self.angle_px} "
                              f"must be > 0 pixels")
        if not (0.5 <= self.person_height_m <= 2.5 and 0.1 <= self.person_width_m <= 1.5):
            raise ConfigError(f"config keys 'extract_features.person_height_m/person_width_m': "
                              f"{self.person_height_m}/{self.person_width_m} m are not a person's size")
        if not 0.0 <= self.min_person_visible <= 1.0:
            raise ConfigError(f"config key 'extract_features.min_person_visible': {self.min_person_visible} not in "
                              f"[0, 1]; give e.g. 0.25 (0 = whole people only)")
        if self.size_correction not in ("radial", "global", "off"):
            raise ConfigError(f"config key 'extract_features.size_correction': {self.size_correction!r} is not one "
                              f"of radial, global, off")
        if self.augment_copies < 0:
            raise ConfigError(f"config key 'extract_features.augment_copies': {self.augment_copies} must be >= 0")
        if not 0.0 <= self.augment_negatives <= 4.0:
            raise ConfigError(f"config key 'extract_features.augment_negatives': {self.augment_negatives} not in "
                              f"[0, 4]; give e.g. 0.5 (half of negatives_per_frame per augmented copy)")
        if not 0.0 <= self.negative_max_iou < 0.5:
            raise ConfigError(f"config key 'extract_features.negative_max_iou': {self.negative_max_iou} not in "
                              f"[0, 0.5); give e.g. 0.3 (0 = negatives overlap no person)")
        if self.near_misses < 0:
            raise ConfigError(f"config key 'extract_features.near_misses': {self.near_misses} must be >= 0")
        if self.frame_step < 1:
            raise ConfigError(f"config key 'extract_features.frame_step': {self.frame_step} must be >= 1")


Section = FeaturesConfig
