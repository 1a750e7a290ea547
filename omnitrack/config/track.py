"""Config section ``track``: the multi-person tracker (polar particle filter, or the kalman-xy baseline).

Sizes are relative to the person's own polar box (tangential width ``W = 2·r·sin(dtheta/2)`` and radial length
``L = r_out − r_in`` in pixels), so one set of defaults serves every rig and resolution.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError

SECTION = "track"

TRACKERS = ("polar-pf", "kalman-xy")
ADAPT_PARTICLES = ("neff", "kld", "off")


@dataclass(frozen=True)
class TrackConfig:
    tracker: str = "polar-pf"            # "polar-pf" (rotational-kinematics particle filter) or "kalman-xy" (baseline)
    seed: int = 0                        # seed of the numpy Generator driving every particle draw
    min_prob: float = 0.3                # detections with Platt prob below this are ignored
    birth_prob: float = 0.5              # only detections with prob >= this start / confirm tracks; those in
                                         # [min_prob, birth_prob) only continue confirmed tracks (ByteTrack 2nd stage)
    min_track_prob: float = 0.5          # tracks whose mean posterior over their rows is below this (or below
                                         # birth_prob, if lower) are dropped from the output (0 = off): by their own
                                         # evidence more likely not a person. make demo, track seeds 0/1/2: MOTA
                                         # 0.704/0.715/0.709 -> 0.733/0.744/0.738, IDF1 +0.01 (a potted plant's track
                                         # at mean 0.37 goes); held-out seed-7 split MOTA 0.801 -> 0.799, IDF1
                                         # 0.842 -> 0.848; WEPDTOF unchanged
    # --- particle filter ------------------------------------------------------------------------------------------
    n_particles: int = 200               # particles per person at birth and when tracking is easy
    n_min: int = 100                     # lower bound of the adaptive particle count
    n_max: int = 1000                    # upper bound of the adaptive particle count
    adapt_particles: str = "neff"        # "neff" (double on trouble, halve back), "kld" (KLD-sampling) or "off"
    kld_epsilon: float = 0.05            # KLD-sampling error bound ε
    kld_z: float = 2.326                 # KLD-sampling upper quantile z_{1−δ} (δ = 0.01)
    kld_bin: float = 0.2                 # KLD histogram bin, fraction of the person size
    sigma_phi_deg: float = 0.5           # azimuth process noise per frame, degrees (floor of the angular noise)
    sigma_tan: float = 0.06              # tangential position noise per frame, fraction of the person width W
    sigma_rad: float = 0.06              # radial position noise per frame, fraction of the person length L
    sigma_elev_deg: float = 0.2          # elevation process noise per frame, degrees (camera mode only, floor)
    sigma_vel: float = 0.02              # angular/radial velocity noise per frame², fraction of the person size
    sigma_scale: float = 0.02            # log-scale random-walk noise per frame
    velocity_damping: float = 1.0        # ω ← damping·ω each frame (1 = pure constant velocity; 0.9 lost fast movers)
    mix_cv: float = 0.7                  # proposal mixture: constant angular velocity share
    mix_rw: float = 0.2                  # proposal mixture: random walk with larger noise share
    mix_stop: float = 0.1                # proposal mixture: stop / reverse share (ω → 0 or −ω)
    rw_factor: float = 3.0               # noise multiplier of the random-walk mode
    noise_inflate: float = 2.0           # process-noise factor applied per frame when the likelihood drops
    noise_cap: float = 8.0               # maximum process-noise inflation
    lik_low: float = 0.05                # inflate when the best particle's likelihood is below this ...
    neff_low: float = 0.0                # ... or N_eff / N falls below this (0 = off; 0.2 hurt on WEPDTOF)
    resample_neff: float = 0.5           # systematic resampling when N_eff / N < this
    init_spread: float = 0.15            # particle spread at birth, fraction of the person size
    obs_sigma: float = 0.1               # detection likelihood std, fraction of the person size
    obs_size_sigma: float = 0.2          # detection likelihood std of log scale
    obs_floor: float = 1e-3              # likelihood floor (clutter / outlier term)
    kappa: float = 3.0                   # sharpening exponent of the appearance posterior, p^κ
    appearance_seen: float = 1.0         # with a matched detection: use the appearance too if the cloud's best P >= this
                                         # (1 = never: the appearance only bridges missed detections; multiplying it
                                         # into matched updates pulled boxes off the people, train split MOTA −0.05)
    appearance_min: float = 0.9          # without one: update from the appearance alone if its best P >= this, else coast
    appearance_exclusion: bool = True    # ... and then not at particles within the gate of one of the frame's detections:
                                         # the posterior is the detector's own SVM, high on ANY person, so there it
                                         # sees a neighbour the association already gave to another track. Without
                                         # this, most appearance updates (e.g. 95 of 148 misses on a thermal train
                                         # sequence) pulled coasting tracks onto detected neighbours: train draws
                                         # (d5 / seed 101, 3 seeds) IDSW 30.7 -> 25.0, FP 283 -> 239 on d5; with it the
                                         # appearance updates 5 of 865 misses (d5), 1 of 723 (seed 101), so the
                                         # variant equals detections-only within seed noise (issue #6)
    # --- association and lifecycle (both trackers) ----------------------------------------------------------------
    gate: float = 0.8                    # association gate: normalised distance in person sizes
    gate_growth: float = 0.1             # gate widening per missed frame (lost tracks), person sizes
    gate_max: float = 3.0                # widest gate
    miss_penalty: float = 0.05           # cost added per missed frame, so fresh tracks win ties
    birth_k: int = 4                     # consistent detections before a tentative track is confirmed
    birth_misses: int = 1                # misses tolerated while tentative
    death_m: int = 5                     # misses after which a confirmed track stops being output (becomes lost)
    reid_window: int = 30                # frames a lost track is kept for re-identification by predicted position
    birth_suppress: float = 0.5          # no birth from a detection closer than this (cost units) to a confirmed track
    emit_tentative: bool = True          # once confirmed, also output the frames a track spent tentative (offline)
    fill_gaps: bool = True               # output missed frames (interpolated) once re-associated; else coast online
    fill_max_gap: int = 5                # longest gap (missing frames) interpolated, online and when fragments merge; 0 = any
    size_smoothing: float = 0.4          # EMA weight of a new detection's polar box size
    min_size_px: float = 4.0             # floor of the person width / length, pixels
    # --- offline refinement (polar-pf; omnitrack.track.offline) ---------------------------------------------------
    extend_tracks: bool = True           # extend every track backwards from its first frame through detections
    extend_forward: bool = True          # ... and forwards from its last frame
    extend_min_prob: float = 0.2         # lowest detection prob an extension takes (never starts a track)
    extend_gap_prob: float = 0.3         # lowest prob an extension takes right after a missed frame (gap interpolated)
                                         # (off-path fills to weak detections were most offline FP / IDSW; on the
                                         # tuning draws seed 101 / 303 IDF1 +0.00…+0.08 vs 0.2; 0.5 was worse)
    extend_misses: int = 8               # an extension stops after this many frames in a row without a detection
    extend_velocity_rows: int = 5        # rows of the track's end used for the extension's velocity
    extend_velocity_smoothing: float = 0.3  # EMA weight of a newly associated detection's velocity
    seed_min_hits: int = 10              # offline births: an unexplained high-score detection grown both ways through
                                         # detections >= extend_min_prob becomes a track with this many (0 = off)
    seed_mean_prob: float = 0.45         # ... and a mean detection prob of at least this
    resolve_crossings: bool = True       # undo identity swaps where two tracks come close, by motion consistency
    cross_close: float = 0.6             # tracks closer than this (person sizes) are ambiguous
    cross_rows: int = 5                  # rows each side of an ambiguous interval giving position and velocity
    cross_max_len: int = 8               # longer close intervals are left alone (extrapolation too uncertain)
    cross_margin: float = 0.5            # swap only when the swapped links are cheaper by this (person sizes)
    identity_weight: float = 3.0         # association cost per unit colour-signature distance (frames read); 0 = off
    identity_gate: float = 0.5           # a detection further than this from a track's template is not associated
    identity_rate: float = 0.1           # EMA weight of a new isolated detection's signature in the track's template
    identity_isolation: float = 1.0      # detections closer than this (person sizes) to another leave templates alone
    cross_identity: float = 2.0          # signature weight in the crossing test (person sizes per unit); 0 = motion only
    cross_identity_max_len: int = 30     # longer close intervals than cross_max_len, up to this: signatures decide
    cross_identity_margin: float = 0.2   # ... swapping when the swapped pairs' distances are smaller by this
    merge_fragments: bool = True         # join a track that ends to one starting shortly after with compatible motion
    merge_gap: int = 30                  # largest gap (frames) between the fragments
    merge_overlap: int = 2               # largest overlap (frames) between the fragments
    merge_gate: float = 1.0              # both predictions within this many person sizes (+ gate_growth per gap frame)
    merge_slack: float = 2.0             # ... or one of them, the other within this many gates, both fragments moving the same way (1 = both within the gate); five demo-rig splits (scripts/heldout_splits.py) mean IDF1 0.752 -> 0.760, MOTA 0.697 unchanged
    merge_identity: float = 1.0          # signature weight ranking merge candidates (frames read); 0 = motion only
    merge_identity_max: float = 0.5      # fragments whose end signatures are further apart than this are not merged
    # --- kalman-xy baseline ---------------------------------------------------------------------------------------
    iou_threshold: float = 0.2           # minimum axis-aligned IoU for a kalman-xy association
    kalman_q: float = 0.05               # process noise, fraction of the box size per frame
    kalman_r: float = 0.1                # measurement noise, fraction of the box size

    def __post_init__(self):
        def bad(key, value, allowed):
            raise ConfigError(f"track.{key} = {value!r} is not allowed; use {allowed}")

        if not 0.0 <= self.min_track_prob < 1.0:
            bad("min_track_prob", self.min_track_prob, "a value in [0, 1)")
        if self.tracker not in TRACKERS:
            bad("tracker", self.tracker, " | ".join(TRACKERS))
        if self.adapt_particles not in ADAPT_PARTICLES:
            bad("adapt_particles", self.adapt_particles, " | ".join(ADAPT_PARTICLES))
        if not (1 <= self.n_min <= self.n_particles <= self.n_max):
            bad("n_particles", (self.n_min, self.n_particles, self.n_max),
                "1 <= n_min <= n_particles <= n_max")
        for k in ("sigma_phi_deg", "sigma_tan", "sigma_rad", "sigma_elev_deg", "sigma_vel", "sigma_scale",
                  "obs_floor", "kappa", "birth_suppress", "gate_growth", "miss_penalty", "kalman_q"):
            if getattr(self, k) < 0:
                bad(k, getattr(self, k), "a value >= 0")
        for k in ("obs_sigma", "obs_size_sigma", "gate", "gate_max", "init_spread", "kld_epsilon", "kld_bin",
                  "min_size_px", "kalman_r", "rw_factor", "kld_z"):
            if not getattr(self, k) > 0:
                bad(k, getattr(self, k), "a value > 0")
        for k in ("min_prob", "birth_prob", "neff_low", "resample_neff", "lik_low", "velocity_damping", "size_smoothing",
                  "iou_threshold", "mix_cv", "mix_rw", "mix_stop", "appearance_min",
                  "appearance_seen", "extend_min_prob", "extend_gap_prob", "extend_velocity_smoothing", "seed_mean_prob"):
            if not 0 <= getattr(self, k) <= 1:
                bad(k, getattr(self, k), "a value in [0, 1]")
        if abs(self.mix_cv + self.mix_rw + self.mix_stop - 1.0) > 1e-6:
            bad("mix_cv", (self.mix_cv, self.mix_rw, self.mix_stop), "mix_cv + mix_rw + mix_stop = 1")
        if self.noise_inflate < 1 or self.noise_cap < 1:
            bad("noise_inflate", (self.noise_inflate, self.noise_cap), "noise_inflate >= 1 and noise_cap >= 1")
        for k in ("birth_k", "death_m"):
            if getattr(self, k) < 1:
                bad(k, getattr(self, k), "an integer >= 1")
        for k in ("identity_weight", "identity_rate", "identity_isolation", "cross_identity", "cross_identity_margin",
                  "merge_identity", "merge_identity_max", "identity_gate"):
            if getattr(self, k) < 0:
                bad(k, getattr(self, k), "a value >= 0")
        if self.identity_rate > 1:
            bad("identity_rate", self.identity_rate, "a value in [0, 1]")
        if self.merge_slack < 1:
            bad("merge_slack", self.merge_slack, "a value >= 1 (1 = both predictions within the gate)")
        for k in ("merge_gate", "cross_close"):
            if not getattr(self, k) > 0:
                bad(k, getattr(self, k), "a value > 0")
        if self.cross_margin < 0:
            bad("cross_margin", self.cross_margin, "a value >= 0")
        for k in ("extend_misses", "extend_velocity_rows", "merge_gap", "cross_rows", "cross_max_len",
                  "cross_identity_max_len"):
            if getattr(self, k) < 1:
                bad(k, getattr(self, k), "an integer >= 1")
        for k in ("birth_misses", "reid_window", "merge_overlap", "seed_min_hits", "fill_max_gap"):
            if getattr(self, k) < 0:
                bad(k, getattr(self, k), "an integer >= 0")


Section = TrackConfig
