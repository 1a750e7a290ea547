# omnitrack default configuration — GENERATED from omnitrack/config/*.py by `make config`; do not edit.
# Copy the keys you want to change into <workspace>/config.yaml (overrides only).

synth:  # What ``omnitrack synth`` renders: the preset, its overrides, and the ranges every sequence's look is drawn from.
  preset: demo  # demo | visible | thermal | mixed | boards
  seed: 0  # master seed: the same seed gives identical files
  sequences: 0  # sequences per split (train and test each); 0 = the preset's count
  frames: 0  # frames per sequence; 0 = the preset's count
  fps: 10.0  # frame rate of the rendered sequences
  size: 0  # image width = height in pixels; 0 = the preset's size(s)
  camera_preset: preset  # preset | hyperbolic | parabolic | fisheye: the rig when no --camera is given
  mount: preset  # preset | ceiling | floor
  height_m: 0.0  # camera height above the floor in metres; 0 = the preset's (drawn per rig)
  modality: preset  # preset | visible | thermal | mixed (half visible, half thermal)
  polarity_fraction: 0.34  # fraction of thermal sequences with switched polarity (background warmer)
  people: [1, 6]  # min, max people per sequence
  clutter: [4, 12]  # min, max clutter objects per room
  noise: [0.004, 0.03]  # range of the sensor noise std (fraction of full scale)
  blur: [0.3, 1.3]  # range of the gaussian blur sigma (pixels) when a sequence is blurred
  blur_probability: 0.5  # probability that a visible sequence is blurred (thermal always is, a little)
  contrast: [0.55, 1.0]  # range of the contrast factor (1 = full, lower = washed out)
  vignetting: [0.0, 0.45]  # range of the darkening at the mirror rim
  rapid_fraction: 0.2  # fraction of people whose path includes running bursts
  boards: 0  # checkerboard views to render into boards/ (0 = none; the boards preset uses 12)
  board_pattern: [7, 5]  # inner corners (columns, rows) of the rendered checkerboard
  board_square: 0.06  # checkerboard square size in metres
  write_video: true  # write videos/<seq>.mp4
  write_frames: true  # write frames/<seq>/000000.png (lossless; what the tests and seeds check)
  min_pixels: 30  # people with fewer unoccluded pixels inside the annulus are left out of the annotations
  min_in_annulus: 0.25  # people with a smaller fraction of their body inside the annulus are left out
  tile: 16  # renderer culling tile size in pixels
  preview_frames: 8  # frames on the --preview contact sheet

calibrate:  # Camera calibration from checkerboards, or mirror-rim detection for uncalibrated rigs.
  model: auto  # mei | scaramuzza | auto (fit both, keep the lower leave-one-view-out error) | annulus
  pattern: [0, 0]  # inner corners (cols, rows) of the board; 0x0 = must be given on the CLI
  square: 0.0  # board square size in the unit you want extrinsics in (e.g. mm); 0 = given on the CLI
  robust_loss: soft_l1  # scipy least_squares loss for the refinement: linear | soft_l1 | huber | cauchy
  mount: ceiling  # ceiling (camera looks down) | floor (camera looks up); recorded in camera.yaml
  height_m: 3.0  # height of the effective viewpoint above the floor, metres (person-size model)
  fit_skew: false  # also estimate the Mei skew s (OpenCV omnidir estimates it; most sensors have s = 0)
  robust_scale_px: 1.0  # residual scale (px) of the robust loss in the first refinement pass
  outlier_sigmas: 5.0  # corners beyond this many robust sigmas are dropped before the final pass ...
  outlier_min_px: 2.0  # ... but never those with a residual below this many pixels
  degrees: [3, 4, 5]  # candidate Scaramuzza polynomial degrees, chosen by cross-validation over views
  cv_folds: 3  # folds (over views) of the Scaramuzza degree selection
  heldout_folds: 5  # folds over views of --model auto's held-out comparison; 0 = leave-one-view-out
  annulus_fov_deg: 180.0  # --model annulus without --annotations: full field of view across the rim of the equidistant lens whose person size is the prior

extract_features:  # Positive and negative training windows and the descriptor computed on them.
  descriptor: ram-hog  # ram-hog | ram-haar | ram-gradcode | unwrap-hog (the panorama + OpenCV HOG baseline)
  name: ''  # features/<name>.npz; empty = the descriptor name
  min_visibility: 0.6  # annotated people less visible than this are not used as positives
  jitter: 2  # jittered copies per positive (small shifts in angle/radius/scale)
  polarity_flip: true  # add polarity-inverted copies of thermal positives (255 - I)
  negatives_per_frame: 20  # random person-free windows per training frame
  frame_step: 2  # use every n-th annotated frame
  seed: 0  # seed of every random draw of this stage
  cells_radial: 16  # polar cells along the radius (feet → head) of a window
  cells_angular: 8  # polar cells across the window's angle
  ring_px: 1.5  # lattice ring spacing in pixels (rings equal in ray angle for parametric cameras)
  angle_px: 2.0  # lattice angle-bin length at the rim in pixels
  context_radial: 0.125  # window margin beyond the feet and the head, fraction of the person's length
  context_angular: 0.25  # window margin at each side, fraction of the person's angular width
  person_height_m: 1.7  # the standing adult of the neighbourhood mapping model, metres
  person_width_m: 0.5  # shoulder width of that adult, metres
  min_person_px: 24.0  # people shorter than this (radially, pixels) are not searched for
  width_jitter: 0.25  # positives' angular width also jittered by up to ×/÷ (1 + this) (pose variation)
  colour_gradients: true  # ram-hog / ram-gradcode on colour frames: each pixel's gradient from its strongest colour channel (Dalal & Triggs); gray frames unaffected
  smooth_px: 1.2  # σ in pixels of the Gaussian every frame is smoothed with before its gradients (all descriptors, the unwrap-hog baseline too; stored in the feature spec, so detect and track smooth as the model was trained); held-out demo-rig AP50 (8 sequences, model B0's recipe): 0 → 0.682, 0.8 → 0.750, 1.2 → 0.810
  min_gradient: 1.0  # ram-hog / ram-gradcode: pixels whose gradient magnitude (central differences, gray levels per 2 px) is below this do not vote — flat walls then stay empty after smoothing instead of keeping faint 8-bit ramps that block normalisation blows up
  near_axis: false  # also search for people under a ceiling camera (close to the mirror axis: head and far shoulder imaged around the blind disc, boxes up to 2 rad wide; omnitrack.camera.neighbourhood.person_surface_box). Off by default: one linear template for both views loses elsewhere what it gains there — make demo's test split AP50 0.831 → 0.843 (people under the camera found 0.34 → 0.60) but MOTA 0.779 → 0.745, IDF1 0.738 → 0.726; a second split (seed 7) AP50 0.873 → 0.873, MOTA 0.808 → 0.765; with view_blend AP50 0.821, MOTA 0.710
  min_person_visible: 0.25  # people with this share of their height inside the annulus are trained on and searched for, as their annulus-clipped boxes (0 = whole people only)
  augment: false  # photometric training augmentation (omnitrack.features.augment): extra copies of each training frame under a random tone curve, white balance / saturation, lighting field, floor texture, blur, noise and JPEG; their positives and a share of negatives are trained on
  augment_copies: 1  # augmented copies of each training frame (when augment is on)
  augment_negatives: 0.5  # random negatives drawn on each augmented copy, as a share of negatives_per_frame
  negative_max_iou: 0.0  # negatives (near-misses and mined windows) may overlap a person up to this polar-box IoU: windows a scan would score as false positives (a person shifted, half a person, two people's gap) are trained on as negatives; 0 = negatives overlap no person at all (default: 0.3 with near_misses 1 raised precision but lowered held-out AP50 over 8 demo-rig test sequences, 0.686 → 0.644)
  near_misses: 0  # near-miss negatives per positive: its box shifted along the angle or radius, or scaled, to an IoU below negative_max_iou with everyone (only when negative_max_iou > 0)
  size_correction: radial  # learnt box-size correction: radial (height/width ratios a smooth function of the radius, per mount) | global (one median factor each) | off

train_svm:  # Linear SVM with C by cross-validation, hard-negative mining and a Platt posterior.
  name: ''  # models/<name>/; empty = the features name
  c_grid: [0.001, 0.01, 0.1, 1.0]  # candidate C values, chosen by cross-validation
  cv_folds: 3  # folds of the C cross-validation (stratified)
  cv_groups: none  # none: window folds | sequence: each fold keeps whole training sequences out, so C is chosen for footage the fit has not seen (window folds put one person's neighbouring frames on both sides and overstate: final-round CV AP 0.97 → 0.86 on make model's set). Measured, not adopted: make model's recipe with it (and C 0.03 in the grid) picks C 0.03 for 0.1: its held-out rigs 0.675 → 0.702 and the demo rig 0.805 → 0.835, but the real exhibition frame 0.146 → 0.126 (prior protocol 0.068 → 0.048); on the demo's one-rig set it picks C 0.3, held-out demo-rig AP50 0.795 → 0.794 and make demo's tracking, mean of track seeds 0–2, MOTA 0.580 → 0.562, IDF1 0.604 → 0.579
  hard_negative_rounds: 2  # rounds of mining false positives on person-free regions of training frames
  hard_negatives_per_round: 4000  # cap on mined windows added per round
  view_blend: false  # RAM descriptors: two templates, a person seen from above and one seen from the side, blended by each box's aspect (omnitrack.detect.svm); twice the weights. For a model of one rig: the demo recipe's held-out AP50 (8 sequences) 0.795 → 0.819; off by default because a model of many rigs generalises worse with it (make model's recipe: its held-out rigs 0.675 → 0.684, but the demo rig 0.805 → 0.733 and the real exhibition frame 0.146 → 0.079), and make demo's tracking, mean of track seeds 0–2: AP50 0.742 → 0.751, MOTA 0.580 → 0.610, IDF1 0.604 → 0.566 (IDF1 spans 0.52–0.69 over those seeds)
  platt_holdout: 0.2  # fraction of samples held out to fit the first (window-sample) Platt sigmoid
  calibration_frames: 36  # whole held-out training frames the final Platt sigmoid is refitted on (0 = keep the window fit)
  contour: false  # learn the spatial-contour GMM stage (thesis §7; omnitrack.detect.contour) that re-scores the detections: contour fragments matched by oriented chamfer matching, per-fragment person/background GMMs, combined with the SVM score on held-out training sequences, kept only when it ranks their detections better. Off by default: on make demo's test split it lifts AP50 0.802 → 0.810 and LAMR 0.417 → 0.383, but its posterior is too liberal on the sparse test rooms (precision at p ≥ 0.5 0.896 → 0.814) and tracking suffers (MOTA 0.662 → 0.544, IDF1 0.717 → 0.667); on a second held-out split (demo rig, seed 7) AP50 0.838 → 0.839, precision 0.938 → 0.844, MOTA 0.801 → 0.644
  contour_frames: 48  # training frames the contour fragments and GMMs are fitted on
  box_regression: true  # learn a box regression (omnitrack.detect.boxreg): a ridge map from a detection's descriptor to the correction of its polar box (mid-angle, width, inner and outer radius), fitted on jittered annotated people and the scanner's own detections of training frames, penalty by held-out IoU over sequences
  box_regression_frames: 150  # training frames the box regression samples (the frames extract-features read)
  box_jitter: 12  # random perturbations of each annotated person per frame for the box regression
  seed: 0  # seed of every random draw of this stage

detect:  # The polar sliding-window scan, threshold and polar non-maximum suppression.
  method: ram-hog  # ram-hog | ram-haar | ram-gradcode | unwrap-hog (baseline)
  model: ''  # models/<name>/ in the workspace, or a path; empty = the default model shipped in the package
  threshold: 0.01  # minimum Platt posterior of a detection written to the CSV (= floor_prob; a 0.1 cut truncated the ranked list and so AP: held-out visible AP50 0.60 at 0.1, 0.68 at 0.01; the tail feeds AP's ranking and the tracker's low-score association; people counts and P/R use evaluate.operating_threshold)
  overlay_threshold: 0.5  # detections drawn on --overlay videos have at least this posterior
  nms_iou: 0.4  # polar-box IoU above which the weaker of two detections is suppressed (wraps at 2π)
  scale_steps: 1  # extra window scales on each side of the model-given size (± one step by default)
  scale_step: 1.15  # ratio between neighbouring window scales
  radial_stride: 0.125  # scan step along the radius, as a fraction of the window's radial length
  angular_stride: 0.25  # scan step along the angle, as a fraction of the window's angular width (0.125 with floor_prob 0.003 is worth trying with a model trained on your own rig: on 8 held-out demo-rig sequences AP50 0.673 → 0.750, MOTA 0.535 → 0.583, IDF1 0.659 → 0.704; 0.125 alone 0.682 → 0.725. The scan kernel scores the window at every start column whatever the stride, so a finer stride costs only post-processing (+27 % candidates at 0.125). Not the default because the shipped model on the real exhibition frame went 0.194 → 0.116 with 0.125 alone: a denser grid gives a model that does not know the scene more chances at the background)
  frame_step: 1  # detect on every n-th frame
  angular_factors: [0.85]  # angular-width factors of the scan windows, × the learnt width
  refine_iou: 0.0  # kept boxes become the score-weighted mean of candidates with IoU >= this; 0 = off
  width_search: [0.8, 0.9, 1.0, 1.1, 1.25]  # after NMS each detection's width is re-scored at these factors
  shift_search: [-0.1, 0.0, 0.1]  # ... jointly with centre shifts of these fractions of its width
  contour: true  # re-score the detections with the model's contour stage (train_svm.contour) when it has one: the posterior becomes the held-out logistic combination of the SVM score and the contour fragments' GMM likelihood ratio
  box_regression: true  # correct each detection's box with the model's box regression (train_svm.box_regression) when it has one
  regressed_weight: 0.5  # a regressed detection's score: this share of the SVM decision value of the corrected box, the rest of the scan box's (two windows on the same person, a less noisy score; 0 = the scan box's). 0.5 against 0 on make demo's test split: AP50 0.824 → 0.831, precision 0.927 → 0.958, MOTA 0.720 → 0.779; its model on a second split (seed 7) AP50 0.868 → 0.873, MOTA 0.770 → 0.808; 1 (the corrected box's alone) AP50 0.812
  cascade: true  # the model's stage-1 rejection rule, when it carries one (a second decision rule, not only a speed-up: off, the demo recipe's held-out AP50 falls 0.795 → 0.686)
  floor_prob: 0.01  # NMS and the local search run on every candidate above this posterior, the threshold last (0.003 alone: held-out demo-rig AP50 0.673 → 0.715 but MOTA 0.535 → 0.517, IDF1 0.659 → 0.629; why the extra candidates cost tracking is not yet understood)
  contain_frac: 0.7  # a box whose centre lies in a stronger box and has more than this share inside it is a duplicate (>= 1: off)
  radial_dup_frac: 0.3  # a box on the same azimuth as a stronger one (angular gap < half the narrower width) whose mid-radius is within this fraction of a person's model-given radial length is a duplicate of it (one person found twice along the radius; 0.4+ starts removing real people one behind the other); 0 = off
  radial_search: [-0.1, 0.0, 0.1]  # after the width / shift search each detection's mid-radius is re-scored shifted by these fractions of its radial length ...
  height_search: []  # ... jointly with its radial length × these factors (empty = length kept; 0.9/1/1.1 added background false positives on held-out visible); both empty = off
  radial_margin: 0.5  # ... and a radial move is taken only when it raises the score by more than this, in Platt logit units (|A|·Δf): an ungated search promotes background windows

track:
  tracker: polar-pf  # "polar-pf" (rotational-kinematics particle filter) or "kalman-xy" (baseline)
  seed: 0  # seed of the numpy Generator driving every particle draw
  min_prob: 0.3  # detections with Platt prob below this are ignored
  birth_prob: 0.5  # only detections with prob >= this start / confirm tracks; those in
  min_track_prob: 0.5  # tracks whose mean posterior over their rows is below this (or below
  n_particles: 200  # particles per person at birth and when tracking is easy
  n_min: 100  # lower bound of the adaptive particle count
  n_max: 1000  # upper bound of the adaptive particle count
  adapt_particles: neff  # "neff" (double on trouble, halve back), "kld" (KLD-sampling) or "off"
  kld_epsilon: 0.05  # KLD-sampling error bound ε
  kld_z: 2.326  # KLD-sampling upper quantile z_{1−δ} (δ = 0.01)
  kld_bin: 0.2  # KLD histogram bin, fraction of the person size
  sigma_phi_deg: 0.5  # azimuth process noise per frame, degrees (floor of the angular noise)
  sigma_tan: 0.06  # tangential position noise per frame, fraction of the person width W
  sigma_rad: 0.06  # radial position noise per frame, fraction of the person length L
  sigma_elev_deg: 0.2  # elevation process noise per frame, degrees (camera mode only, floor)
  sigma_vel: 0.02  # angular/radial velocity noise per frame², fraction of the person size
  sigma_scale: 0.02  # log-scale random-walk noise per frame
  velocity_damping: 1.0  # ω ← damping·ω each frame (1 = pure constant velocity; 0.9 lost fast movers)
  mix_cv: 0.7  # proposal mixture: constant angular velocity share
  mix_rw: 0.2  # proposal mixture: random walk with larger noise share
  mix_stop: 0.1  # proposal mixture: stop / reverse share (ω → 0 or −ω)
  rw_factor: 3.0  # noise multiplier of the random-walk mode
  noise_inflate: 2.0  # process-noise factor applied per frame when the likelihood drops
  noise_cap: 8.0  # maximum process-noise inflation
  lik_low: 0.05  # inflate when the best particle's likelihood is below this ...
  neff_low: 0.0  # ... or N_eff / N falls below this (0 = off; 0.2 hurt on WEPDTOF)
  resample_neff: 0.5  # systematic resampling when N_eff / N < this
  init_spread: 0.15  # particle spread at birth, fraction of the person size
  obs_sigma: 0.1  # detection likelihood std, fraction of the person size
  obs_size_sigma: 0.2  # detection likelihood std of log scale
  obs_floor: 0.001  # likelihood floor (clutter / outlier term)
  kappa: 3.0  # sharpening exponent of the appearance posterior, p^κ
  appearance_seen: 1.0  # with a matched detection: use the appearance too if the cloud's best P >= this
  appearance_min: 0.9  # without one: update from the appearance alone if its best P >= this, else coast
  appearance_exclusion: true  # ... and then not at particles within the gate of one of the frame's detections:
  gate: 0.8  # association gate: normalised distance in person sizes
  gate_growth: 0.1  # gate widening per missed frame (lost tracks), person sizes
  gate_max: 3.0  # widest gate
  miss_penalty: 0.05  # cost added per missed frame, so fresh tracks win ties
  birth_k: 4  # consistent detections before a tentative track is confirmed
  birth_misses: 1  # misses tolerated while tentative
  death_m: 5  # misses after which a confirmed track stops being output (becomes lost)
  reid_window: 30  # frames a lost track is kept for re-identification by predicted position
  birth_suppress: 0.5  # no birth from a detection closer than this (cost units) to a confirmed track
  emit_tentative: true  # once confirmed, also output the frames a track spent tentative (offline)
  fill_gaps: true  # output missed frames (interpolated) once re-associated; else coast online
  fill_max_gap: 5  # longest gap (missing frames) interpolated, online and when fragments merge; 0 = any
  size_smoothing: 0.4  # EMA weight of a new detection's polar box size
  min_size_px: 4.0  # floor of the person width / length, pixels
  extend_tracks: true  # extend every track backwards from its first frame through detections
  extend_forward: true  # ... and forwards from its last frame
  extend_min_prob: 0.2  # lowest detection prob an extension takes (never starts a track)
  extend_gap_prob: 0.3  # lowest prob an extension takes right after a missed frame (gap interpolated)
  extend_misses: 8  # an extension stops after this many frames in a row without a detection
  extend_velocity_rows: 5  # rows of the track's end used for the extension's velocity
  extend_velocity_smoothing: 0.3  # EMA weight of a newly associated detection's velocity
  seed_min_hits: 10  # offline births: an unexplained high-score detection grown both ways through
  seed_mean_prob: 0.45  # ... and a mean detection prob of at least this
  resolve_crossings: true  # undo identity swaps where two tracks come close, by motion consistency
  cross_close: 0.6  # tracks closer than this (person sizes) are ambiguous
  cross_rows: 5  # rows each side of an ambiguous interval giving position and velocity
  cross_max_len: 8  # longer close intervals are left alone (extrapolation too uncertain)
  cross_margin: 0.5  # swap only when the swapped links are cheaper by this (person sizes)
  identity_weight: 3.0  # association cost per unit colour-signature distance (frames read); 0 = off
  identity_gate: 0.5  # a detection further than this from a track's template is not associated
  identity_rate: 0.1  # EMA weight of a new isolated detection's signature in the track's template
  identity_isolation: 1.0  # detections closer than this (person sizes) to another leave templates alone
  cross_identity: 2.0  # signature weight in the crossing test (person sizes per unit); 0 = motion only
  cross_identity_max_len: 30  # longer close intervals than cross_max_len, up to this: signatures decide
  cross_identity_margin: 0.2  # ... swapping when the swapped pairs' distances are smaller by this
  merge_fragments: true  # join a track that ends to one starting shortly after with compatible motion
  merge_gap: 30  # largest gap (frames) between the fragments
  merge_overlap: 2  # largest overlap (frames) between the fragments
  merge_gate: 1.0  # both predictions within this many person sizes (+ gate_growth per gap frame)
  merge_slack: 2.0  # ... or one of them, the other within this many gates, both fragments moving the same way (1 = both within the gate); five demo-rig splits (scripts/heldout_splits.py) mean IDF1 0.752 -> 0.760, MOTA 0.697 unchanged
  merge_identity: 1.0  # signature weight ranking merge candidates (frames read); 0 = motion only
  merge_identity_max: 0.5  # fragments whose end signatures are further apart than this are not merged
  iou_threshold: 0.2  # minimum axis-aligned IoU for a kalman-xy association
  kalman_q: 0.05  # process noise, fraction of the box size per frame
  kalman_r: 0.1  # measurement noise, fraction of the box size

evaluate:  # Scoring detections and tracks against ground truth (AP, MR-FPPI, CLEAR, IDF1, HOTA).
  match: auto  # box similarity: auto = the ground truth's own kind (polar for omnitrack, rotated for CEPDOF, aabb for MOT)
  iou_threshold: 0.5  # IoU (or centre similarity) a match needs: AP50's threshold, the operating P/R/F1, MR-FPPI, CLEAR and IDF1
  ap_thresholds: [0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95]  # IoU thresholds averaged into AP[.5:.95] (COCO)
  min_visibility: 0.3  # ground truth less visible than this is "ignore": matches to it are neither TP nor FP, missing it is no FN
  operating_threshold: 0.5  # detection probability at or above which a detection counts for precision / recall / F1 and people counts
  rank_by: score  # detection column that ranks detections for AP and MR-FPPI ("score" = SVM margin, "prob" = Platt probability)
  centre_distance_px: 50.0  # d0 of the centre similarity max(0, 1 - d/d0) in pixels, for match = centre (similarity 0.5 at d0/2)
  fppi_min: 0.01  # lowest false positives per frame sampled by the log-average miss rate (Dollár: 1e-2)
  fppi_max: 1.0  # highest false positives per frame sampled by the log-average miss rate (Dollár: 1e0)
  fppi_points: 9  # number of log-spaced FPPI samples averaged (geometric mean) into the log-average miss rate (Dollár: 9)
  plots: true  # write PR / MR-FPPI / per-sequence PNG plots into eval/
