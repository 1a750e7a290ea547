"""Frame-level Platt posterior of train-svm (issue 5): detection labelling against annotations, the choice of
held-out calibration frames, and on a tiny synthetic run that the refit lowers the posterior of the scan's false
positives on whole frames."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from omnitrack.detect.svm import (FALSE, IGNORED, MATCHED, fit_platt, fit_platt_frames, label_detections,
                                  operating_point, platt_prob)
from omnitrack.errors import InputDataError


def test_label_detections_greedy_one_to_one_with_wrap_and_ignore():
    people = np.array([[0.05, 0.4, 50, 90],          # straddles 0 / 2π
                       [2.0, 0.4, 50, 90],
                       [4.0, 0.4, 50, 90]])          # barely visible: its matches are ignored
    vis = np.array([1.0, 0.9, 0.2])
    boxes = np.array([[2 * math.pi - 0.02, 0.4, 50, 90],  # the wrapped twin of person 0
                      [2.02, 0.4, 51, 90],               # person 1, strongest
                      [1.98, 0.4, 50, 89],               # a duplicate of person 1: person already taken
                      [4.0, 0.4, 50, 90],                # person 2 (low visibility)
                      [3.0, 0.4, 50, 90]])               # nobody
    scores = np.array([1.0, 3.0, 2.0, 1.5, 0.5])
    lab = label_detections(boxes, scores, people, vis, iou_min=0.5, min_visibility=0.5)
    assert lab.tolist() == [MATCHED, MATCHED, FALSE, IGNORED, FALSE]
    # the duplicate takes the person when it is the stronger one
    lab2 = label_detections(boxes, np.array([1.0, 2.0, 3.0, 1.5, 0.5]), people, vis)
    assert lab2[[1, 2]].tolist() == [FALSE, MATCHED]
    assert label_detections(boxes, scores, np.zeros((0, 4))).tolist() == [FALSE] * 5
    assert len(label_detections(np.zeros((0, 4)), np.zeros(0), people)) == 0
    with pytest.raises(InputDataError, match="scores"):
        label_detections(boxes, scores[:2], people)


def test_operating_point_and_frame_fit_leave_ignored_out():
    rng = np.random.default_rng(4)
    f = rng.normal(0, 2, 4000)
    A, B = -1.3, 2.0
    lab = np.where(rng.random(len(f)) < platt_prob(f, A, B), MATCHED, FALSE).astype(np.int8)
    ign = rng.random(len(f)) < 0.2
    lab_i = lab.copy()
    lab_i[ign] = IGNORED
    a, b = fit_platt_frames(f, lab_i)
    assert (a, b) == pytest.approx(fit_platt(f[~ign], lab[~ign] == MATCHED))
    assert a == pytest.approx(A, abs=0.15) and b == pytest.approx(B, abs=0.2)
    op = operating_point(f, lab_i, A, B, n_people=1000)
    sel = ~ign & (platt_prob(f, A, B) >= 0.5)
    assert op["detections"] == int(sel.sum()) and op["true"] == int(np.sum(lab[sel] == MATCHED))
    assert op["precision"] == pytest.approx(op["true"] / op["detections"]) and op["recall"] == op["true"] / 1000
    with pytest.raises(InputDataError, match="true and false detections"):
        fit_platt_frames(f[:10], np.full(10, FALSE))


def _ann(path, frames, name="s"):
    from omnitrack.io.annotations import Annotations, FrameAnnotation, PersonBox

    fr = [FrameAnnotation(i, i / 10, [PersonBox(id=1, theta=1.0, dtheta=0.3, r_in=40, r_out=80)]) for i in frames]
    Annotations(name, (200, 200), (99.5, 99.5), 10.0, fr).save(path)
    return str(path)


def test_calibration_frames_are_held_out_and_spread(tmp_path):
    from omnitrack.stages.train_svm import calibration_frames

    seqs = [{"annotations": _ann(tmp_path / "a.json", range(30))},
            {"annotations": _ann(tmp_path / "b.json", range(10))}]
    picks, held = calibration_frames(seqs, 3, 12)
    assert held and sum(map(len, picks)) == 12 and len(picks[1]) == 6  # round robin over the sequences
    assert all(i % 3 for p in picks for i in p)  # extract-features used every 3rd frame from 0
    assert picks[0][0] == 1 and picks[0][-1] == 29  # spread over the whole sequence
    picks, held = calibration_frames(seqs, 3, 1000)  # capped by the frames there are
    assert sum(map(len, picks)) == 20 + 6
    picks, held = calibration_frames(seqs, 1, 4)  # every frame used: the used ones stand in
    assert not held and sum(map(len, picks)) == 4


CFG = """\
synth:
  preset: demo
  sequences: 1
  frames: 20
  seed: 3
  size: 480
extract_features:
  frame_step: 2
  negatives_per_frame: 30
train_svm:
  c_grid: [0.1]
  cv_folds: 2
  hard_negative_rounds: 1
  hard_negatives_per_round: 500
detect:
  threshold: 0.5
"""


def two_sequence_config(train_svm_extra: str) -> str:
    """The config of a tiny two-sequence training set (480 px, 24 frames each) with one mining round and 12
    calibration frames, plus ``train_svm_extra`` (indented YAML lines of the train_svm section)."""
    return ("synth:\n  preset: demo\n  sequences: 2\n  frames: 24\n  seed: 3\n  size: 480\n"
            "extract_features:\n  frame_step: 2\n  negatives_per_frame: 30\n"
            "train_svm:\n  c_grid: [0.1]\n  cv_folds: 2\n  hard_negative_rounds: 1\n  hard_negatives_per_round: 500\n"
            "  calibration_frames: 12\n" + train_svm_extra)


def tiny_workspace(tmp_path, config_text: str):
    """A workspace with ``config_text`` as its config, a synthetic dataset and its features: ``(ws, ws_dir, cfg,
    data)`` ready for train-svm."""
    from omnitrack.config import load as load_config
    from omnitrack.stages import extract_features, synth
    from omnitrack.workspace import Workspace

    ws_dir = tmp_path / "ws"
    ws_dir.mkdir()
    (ws_dir / "config.yaml").write_text(config_text)
    data = tmp_path / "data"
    ws = Workspace(ws_dir)
    cfg = load_config(ws_dir / "config.yaml")
    synth.run(ws, cfg, data, preset="demo", progress=False)
    extract_features.run(ws, cfg, data, progress=False)
    return ws, ws_dir, cfg, data


def test_train_svm_frame_refit_lowers_false_positive_posterior(tmp_path):
    """On whole held-out training frames, the window-sample posterior puts the scan's false positives far too
    high; after the refit they score lower and the precision at p >= 0.5 does not drop."""
    from omnitrack.stages import train_svm

    ws, ws_dir, cfg, data = tiny_workspace(tmp_path, CFG)
    cfg = cfg.replace("train_svm", calibration_frames=12)
    train_svm.run(ws, cfg, progress=False)
    spec = json.loads((ws_dir / "models" / "ram-hog" / "spec.json").read_text())
    cal = spec["platt_calibration"]
    assert cal["held_out"] and cal["applied"] and cal["n_frames"] >= 8
    assert all(i % 2 for fr in cal["frames"].values() for i in fr)
    assert spec["platt"] == cal["platt_frames"] and spec["platt_samples"] == cal["platt_window"]
    assert spec["platt"] != spec["platt_samples"] and spec["platt"]["A"] < 0
    from omnitrack.detect.svm import LinearModel

    lm = LinearModel.load(ws_dir / "models" / "ram-hog" / "svm.npz")
    assert (lm.A, lm.B) == pytest.approx((spec["platt"]["A"], spec["platt"]["B"]))
    # re-scan the calibration frames with the saved model and compare both posteriors on its false positives
    from omnitrack import camera as camera_mod
    from omnitrack.detect.model import Detector, build
    from omnitrack.features.sampling import gray_of
    from omnitrack.io.annotations import Annotations
    from omnitrack.io.frames import open_source

    det = Detector.load(ws_dir / "models" / "ram-hog")
    fspec = json.loads((ws_dir / "features" / "ram-hog.spec.json").read_text())
    import dataclasses

    dcfg = dataclasses.replace(cfg.detect, threshold=cfg.detect.floor_prob)
    fs, labs = [], []
    for s in fspec["sequences"]:
        want = set(cal["frames"].get(s["name"], []))
        scanner = build(det, camera_mod.load(s["camera"]), dcfg)
        by = Annotations.load(s["annotations"]).by_frame()
        for fr in open_source(s["source"]).frames():
            if fr.index in want:
                b, f, _ = scanner.detect(gray_of(fr.image))
                ppl = np.array([q.polar for q in by[fr.index].people]).reshape(-1, 4)
                vis = np.array([q.visibility for q in by[fr.index].people])
                fs.append(f)
                labs.append(label_detections(b, f, ppl, vis))
    f, lab = np.concatenate(fs), np.concatenate(labs)
    fp = f[lab == FALSE]
    assert len(fp) > 0 and np.sum(lab == MATCHED) > 0
    p_win = platt_prob(fp, cal["platt_window"]["A"], cal["platt_window"]["B"])
    p_frm = platt_prob(fp, spec["platt"]["A"], spec["platt"]["B"])
    assert p_frm.mean() < p_win.mean()
    assert np.sum(p_frm >= 0.5) < np.sum(p_win >= 0.5)
    w, fr_ = cal["at_0.5_window"], cal["at_0.5_frames"]
    assert fr_["detections"] < w["detections"]
    assert fr_["precision"] >= w["precision"]
