"""The whole pipeline through the CLI, as a user runs it (DESIGN §7): synth → extract-features → train-svm →
detect → track → evaluate on a tiny synthetic dataset; artefacts valid, metrics above a floor, reruns skip
up-to-date work, and the --fail-under gate exits 3."""

from __future__ import annotations

import json

import pytest

from ._cli import omni

CFG = """\
synth:
  preset: demo
  sequences: 1
  frames: 16
  seed: 11
  modality: thermal  # one tiny training sequence: thermal people, so the floor does not hinge on a hard visible draw
  size: 640
  write_video: false
extract_features:
  frame_step: 1
  negatives_per_frame: 100
train_svm:
  c_grid: [0.1]
  cv_folds: 2
  hard_negative_rounds: 2
  hard_negatives_per_round: 3000
detect:
  threshold: 0.05  # keep the tail, so AP ranks (nearly) every detection, not only the confident ones
"""


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipeline")
    ws = root / "ws"
    ws.mkdir()
    (ws / "config.yaml").write_text(CFG)
    data = root / "data"
    omni(ws, "synth", data)
    omni(ws, "extract-features", data)
    omni(ws, "train-svm")
    omni(ws, "detect", data, "--split", "test", "--model", "ram-hog")
    omni(ws, "track", data, "--split", "test")
    ev = omni(ws, "evaluate", data)
    return root, ws, data, ev


def test_every_stage_writes_valid_artefacts(run):
    root, ws, data, ev = run
    names = [s["name"] for s in _dataset(data)["sequences"] if s["split"] == "test"]
    assert names
    for n in names:
        assert (ws / "detections" / f"{n}.csv").exists()
        assert (ws / "tracks" / f"{n}.csv").exists() and (ws / "tracks" / f"{n}.mot.txt").exists()
    metrics = json.loads((ws / "eval" / "metrics.json").read_text())
    assert metrics["format"] == "omnitrack-metrics"
    assert (ws / "eval" / "report.md").exists()
    resolved = (ws / "config.resolved.yaml").read_text()
    assert "frames: 16" in resolved  # the workspace records what produced its artefacts
    assert "AP50" in ev.stdout  # the terminal table


def test_metrics_above_floor(run):
    root, ws, data, ev = run
    m = json.loads((ws / "eval" / "metrics.json").read_text())
    overall = m["overall"]
    det = overall.get("detection", overall)
    trk = overall.get("tracking", overall)
    # one 16-frame training sequence, tested on another room and other people: this floor catches a broken
    # pipeline, not accuracy (measured 2026-12-13, thermal draw: AP50 0.46, recall at p >= 0.5 0.44, HOTA 0.40,
    # IDF1 0.42, MOTA -0.14; an undertrained model's false positives can push MOTA below 0); the accuracy
    # targets are measured on the full demo split by scripts/detection_figures.py and scripts/track_figures.py
    assert det["AP50"] >= 0.15, det
    assert trk["HOTA"] >= 0.1 and trk["IDF1"] >= 0.06 and trk["MOTA"] > -1.0, trk


def test_rerun_skips_up_to_date_and_force_recomputes(run):
    root, ws, data, ev = run
    csv = next((ws / "detections").glob("*.csv"))
    before = csv.stat().st_mtime_ns
    p = omni(ws, "detect", data, "--split", "test", "--model", "ram-hog")
    assert "up to date" in (p.stdout + p.stderr)
    assert csv.stat().st_mtime_ns == before
    omni(ws, "track", data, "--split", "test")
    p = omni(ws, "detect", data, "--split", "test", "--model", "ram-hog", "--force")
    assert csv.stat().st_mtime_ns != before


def test_fail_under_gate_exits_3(run):
    root, ws, data, ev = run
    p = omni(ws, "evaluate", data, "--fail-under", "AP50=1.01", check=False)
    assert p.returncode == 3 and "AP50" in p.stderr and "Traceback" not in p.stderr
    p = omni(ws, "evaluate", data, "--fail-under", "AP5O=0.5", check=False)
    assert p.returncode == 2 and "did you mean" in p.stderr


def _dataset(data):
    import yaml

    return yaml.safe_load((data / "dataset.yaml").read_text())
