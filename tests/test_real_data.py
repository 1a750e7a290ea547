"""The shipped default detector on a real overhead-fisheye frame (../shared/data/fisheye-people/exhibition.jpg,
89 annotated people): it must find at least a floor fraction of them with few false positives.

The frame is read through an ``annulus`` camera (centre = image centre, r_max = the fisheye circle). Its person size
comes from annotated boxes, never the ones scored: the people are split into two halves by polar angle, the size is
fitted on one half and the detections are scored on the other (both ways). The floors are set slightly below what
the shipped model measured (scripts/real_data_check.py), so a regression fails.
"""

from __future__ import annotations

import numpy as np
import pytest

# measured with the shipped model (scripts/real_data_check.py, "halves" protocol); floors slightly below
AP50_FLOOR = 0.12  # measured 0.144 (make_model seed 11, ram-hog 16x8)
TP_FLOOR = 1  # measured 1 of 89 at p >= 0.5 (the recalibrated posterior is conservative off-domain)
MAX_FP = 10  # measured 2

R_MAX = 508.0  # the fisheye circle of exhibition.jpg (1015x1010), as scripts/real_data_check.fisheye_circle finds it


@pytest.fixture(scope="module")
def exhibition(shared_data):
    cv2 = pytest.importorskip("cv2")
    from omnitrack.io.external import read_cepdof_json

    d = shared_data / "fisheye-people"
    img = cv2.imread(str(d / "exhibition.jpg"))
    assert img is not None
    gt = read_cepdof_json(d / "exhibition_annotations_coco_rbbox.json")
    return img, gt


def _half_split_scores(img, gt, model_dir, threshold):
    """(AP50 over both halves, TP, FP at the operating threshold, n_gt). The operating detections come from a scan
    at ``threshold`` (as ``omnitrack detect`` runs it), the AP ranking from a scan at a near-zero threshold."""
    from dataclasses import replace

    from omnitrack.camera.annulus import AnnulusCamera
    from omnitrack.config.detect import DetectConfig
    from omnitrack.detect.model import Detector, build
    from omnitrack.evaluate.detection import combine_matches, detection_metrics, match_detections
    from omnitrack.features.sampling import gray_of
    from omnitrack.io.external import BoxSequence

    h, w = img.shape[:2]
    centre = ((w - 1) / 2.0, (h - 1) / 2.0)
    gt = BoxSequence("exhibition", "rotated", 1, gt.frame, gt.boxes, ids=gt.ids, centre=centre, image_size=(w, h))
    pol = gt.boxes_as("polar")
    det_model = Detector.load(model_dir)
    g = gray_of(img)
    th = pol[:, 0] % (2 * np.pi)
    # the half-plane [t0, t0 + pi) splitting the people most evenly
    t0 = min(np.sort(th), key=lambda t: abs(2 * int(np.sum(((th - t + 1e-9) % (2 * np.pi)) < np.pi)) - len(th))) - 1e-9
    half = ((th - t0) % (2 * np.pi)) < np.pi
    tp = fp = n_gt = 0
    ranked = []
    for test in (half, ~half):
        # people over / next to the centre become wide rings in polar form: scored, not used for the size fit
        fit = ~test & (pol[:, 1] <= 1.0) & (pol[:, 2] >= 0.05 * R_MAX)
        cam = AnnulusCamera(image_size=(w, h), centre=centre, annulus=(0.0, R_MAX)).fit_person_size(pol[fit])
        for t, collect in ((threshold, "op"), (1e-4, "rank")):
            boxes, f, p = build(det_model, cam, replace(DetectConfig(), threshold=t)).detect(g)
            in_half = ((boxes[:, 0] - t0) % (2 * np.pi)) < np.pi
            keep = in_half if test is half else ~in_half
            det = BoxSequence("det", "polar", 1, np.zeros(int(keep.sum()), int), boxes[keep], scores=f[keep],
                              probs=p[keep], centre=centre)
            m = match_detections(gt.select(test), det, "polar", [0.5], operating_threshold=threshold,
                                 centre=centre, n_frames=1)
            if collect == "op":
                r = detection_metrics(m)
                tp += r["op_TP"]
                fp += r["op_FP"]
                n_gt += r["n_gt"]
            else:
                ranked.append(m)
    return detection_metrics(combine_matches(ranked))["AP50"], tp, fp, n_gt


def test_default_model_finds_real_people_with_few_false_positives(exhibition):
    from omnitrack.config.evaluate import EvaluateConfig
    from omnitrack.detect.model import DEFAULT_MODEL_DIR

    img, gt = exhibition
    thr = EvaluateConfig().operating_threshold  # the operating point users count people at
    ap50, tp, fp, n_gt = _half_split_scores(img, gt, DEFAULT_MODEL_DIR, thr)
    print(f"real exhibition: AP50 {ap50:.3f}; at p >= {thr}: TP {tp} FP {fp} of {n_gt}")
    assert n_gt == 89
    assert ap50 >= AP50_FLOOR, f"default model AP50 {ap50:.3f} on the real frame < floor {AP50_FLOOR}"
    assert tp >= TP_FLOOR, f"default model found {tp}/{n_gt} real people at p >= {thr} (floor {TP_FLOOR})"
    assert fp <= MAX_FP, f"{fp} false positives at p >= {thr} for {n_gt} people (cap {MAX_FP})"
