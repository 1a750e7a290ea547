"""A small, fast end-to-end run through the CLI: synth → extract-features → train-svm → detect, an AP floor on the
held-out split, and the bad-input contract of detect (a truncated video, a camera of another image size, a model
of another method: clear one-line message, exit 1, the other videos still done)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from .._cli import omni

CFG = """\
synth:
  preset: demo
  sequences: 1
  frames: 20
  seed: 3
  size: 480
extract_features:
  frame_step: 1
  negatives_per_frame: 100
train_svm:
  c_grid: [0.1]
  cv_folds: 2
  hard_negative_rounds: 1
  hard_negatives_per_round: 3000
detect:
  threshold: 0.05
"""


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    ws = root / "ws"
    ws.mkdir()
    (ws / "config.yaml").write_text(CFG)
    data = root / "data"
    omni(ws, "synth", data, "--preset", "demo")
    omni(ws, "extract-features", data)
    omni(ws, "train-svm")
    return root, ws, data


def test_pipeline_artefacts_and_ap_floor(trained):
    from omnitrack.detect.quality import ap50
    from omnitrack.features.dataset import read_dataset
    from omnitrack.io.annotations import Annotations
    from omnitrack.io.tables import read_detections

    root, ws, data = trained
    spec = json.loads((ws / "features" / "ram-hog.spec.json").read_text())
    assert spec["dataset"] == str(data.resolve()) and spec["counts"]["positives"] > 20
    model = json.loads((ws / "models" / "ram-hog" / "spec.json").read_text())
    assert len(model["rounds"]) == 2 and model["rounds"][1]["hard_negatives"] > 0
    # window-level CV AP of a 20-frame, one-sequence training set with 100 negatives a frame (measured 0.58 on the
    # current renderer, whose textured floors, walls, shadows and clutter make such a tiny set hard; the full demo
    # train split gives 0.99)
    assert model["platt"]["A"] < 0 and model["cv_ap"] > 0.45

    def ap_of(split):
        seqs = read_dataset(data, split=split)
        omni(ws, "detect", *[s.source for s in seqs], "--model", "ram-hog")
        pairs = []
        for s in seqs:
            det = read_detections(ws / "detections" / f"{s.name}.csv")
            meta = json.loads((ws / "detections" / f"{s.name}.json").read_text())
            assert meta["format"] == "omnitrack-detections-meta" and meta["method"] == "ram-hog"
            assert meta["frames"] == 20 and len(meta["camera_digest"]) == 16
            ann = Annotations.load(s.annotations)
            pairs.append((ann, det, [f.frame for f in ann.frames]))
        return ap50(pairs), seqs

    # Floors that catch a broken pipeline (mis-placed boxes, a wrong model, a wrong camera), not accuracy figures
    # (those are scripts/detection_figures.py's, on the full demo and mixed splits). On the frames it was trained on
    # the scan must find the people (measured 0.40); the tiny model barely generalises to the other room of the
    # held-out split (measured 0.04), so that one is only checked to produce detections.
    ap_train, _ = ap_of("train")
    assert ap_train >= 0.25, f"AP50 {ap_train:.3f} on the training frames"
    ap_test, test = ap_of("test")
    assert 0.0 < ap_test <= 1.0, f"AP50 {ap_test:.3f} on the held-out split"
    # a second run is up to date
    p = omni(ws, "detect", *[s.source for s in test], "--model", "ram-hog")
    assert "up to date" in p.stdout


def test_bad_inputs_are_reported_and_the_rest_done(trained, tmp_path):
    from omnitrack.features.dataset import read_dataset

    root, ws, data = trained
    test = read_dataset(data, split="test")[0]
    good = tmp_path / "good.mp4"
    shutil.copy(data / "videos" / f"{test.name}.mp4", good)
    raw = good.read_bytes()
    bad = tmp_path / "truncated.mp4"
    bad.write_bytes(raw[: len(raw) // 2])
    vids = tmp_path / "vids"
    vids.mkdir()
    shutil.copy(good, vids / "good.mp4")
    shutil.copy(bad, vids / "truncated.mp4")
    p = omni(ws, "detect", vids, "--camera", data / "camera.yaml", "--model", "ram-hog", "--force", check=False)
    assert p.returncode == 1
    assert "truncated" in p.stderr and ("decode" in p.stderr or "open" in p.stderr)
    assert (ws / "detections" / "good.csv").exists()
    # a camera for another image size
    import yaml

    cam = yaml.safe_load((data / "camera.yaml").read_text())
    cam["image_size"] = [640, 640]
    cam["centre"] = [319.5, 319.5]
    (tmp_path / "cam640.yaml").write_text(yaml.safe_dump(cam))
    p = omni(ws, "detect", good, "--camera", tmp_path / "cam640.yaml", "--model", "ram-hog", "--force", check=False)
    assert p.returncode == 1 and "640x640" in p.stderr and "--camera" in p.stderr
    # a model of another method
    p = omni(ws, "detect", good, "--camera", data / "camera.yaml", "--model", "ram-hog", "--method", "ram-haar",
             "--force", check=False)
    assert p.returncode == 1 and "ram-hog model" in p.stderr


def test_missing_camera_says_how_to_get_one(tmp_path, trained):
    root, ws, data = trained
    clip = tmp_path / "clip"
    clip.mkdir()
    src = sorted((data / "frames").iterdir())[0]
    for f in sorted(src.iterdir())[:2]:
        shutil.copy(f, clip / f.name)
    ws2 = tmp_path / "ws2"
    ws2.mkdir()
    shutil.copytree(ws / "models", ws2 / "models")
    p = omni(ws2, "detect", clip, "--model", "ram-hog", check=False)
    assert p.returncode == 2 and "calibrate" in p.stderr and "annulus" in p.stderr
    _ = np


def test_unwrap_hog_baseline_trains_and_detects_through_the_cli(trained):
    """The baseline's whole path (panorama HOG features, SVM with the frame-level Platt refit on whole frames,
    detectMultiScale) through the same commands; its scanner has no RAM extractor (regression: train-svm and
    detect asked it for one)."""
    from omnitrack.features.dataset import read_dataset
    from omnitrack.io.tables import read_detections

    root, ws, data = trained
    omni(ws, "extract-features", data, "--descriptor", "unwrap-hog")
    omni(ws, "train-svm", "--features", "unwrap-hog")
    spec = json.loads((ws / "models" / "unwrap-hog" / "spec.json").read_text())
    assert spec["platt"]["A"] < 0 and spec["platt_calibration"]["n_frames"] > 0
    test = read_dataset(data, split="test")[0]
    omni(ws, "detect", test.source, "--method", "unwrap-hog", "--model", "unwrap-hog")
    meta = json.loads((ws / "detections" / f"{test.name}.json").read_text())
    det = read_detections(ws / "detections" / f"{test.name}.csv")
    assert meta["method"] == "unwrap-hog" and meta["frames"] == 20
    assert len(det) == 0 or (np.all(det["prob"] >= 0.05) and np.all(det["r_out"] > det["r_in"]))


def test_view_blended_model_trains_and_detects_through_the_cli(trained, tmp_path):
    """``train_svm.view_blend``: the stage trains two templates (twice the weights, a cascade over both), and
    detect scans with it; on the frames it was trained on it finds the people as the plain model does."""
    from omnitrack.detect.model import Detector
    from omnitrack.detect.quality import ap50
    from omnitrack.features.dataset import read_dataset
    from omnitrack.io.annotations import Annotations
    from omnitrack.io.tables import read_detections

    root, ws, data = trained
    wb = tmp_path / "wsb"
    wb.mkdir()
    shutil.copytree(ws / "features", wb / "features")
    (wb / "config.yaml").write_text(CFG.replace("train_svm:\n", "train_svm:\n  view_blend: true\n"))
    omni(wb, "train-svm")
    det = Detector.load(wb / "models" / "ram-hog")
    plain = Detector.load(ws / "models" / "ram-hog")
    assert det.model.blended and not plain.model.blended
    assert len(det.model.w) == 2 * len(plain.model.w) == 2 * det.spec_doc["dim"]
    cas = det.model.meta["cascade"]
    assert cas["n_pos"] > 0 and 0.5 < cas["neg_rejected"] <= 1.0
    w_top, w_side = det.model.templates()
    assert np.linalg.norm(w_top - w_side) > 0.05 * np.linalg.norm(w_top)
    seqs = read_dataset(data, split="train")
    omni(wb, "detect", *[s.source for s in seqs], "--model", "ram-hog")
    pairs = [(Annotations.load(s.annotations), read_detections(wb / "detections" / f"{s.name}.csv"),
              [f.frame for f in Annotations.load(s.annotations).frames]) for s in seqs]
    assert ap50(pairs) >= 0.25
