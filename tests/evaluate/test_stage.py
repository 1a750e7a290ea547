import json
import math

import numpy as np
import pytest

from omnitrack.config.evaluate import EvaluateConfig
from omnitrack.errors import BatchError, ConfigError, GateError, InputDataError, MissingArtefactError
from omnitrack.io import tables
from omnitrack.io.annotations import Annotations, PersonBox, frames_from_rows
from omnitrack.stages import evaluate as stage
from omnitrack.workspace import Workspace, read_json


def make_case(root, rng, n_frames=30, people=4, perfect=False, seq="seq0"):
    ws = Workspace(root / "ws").ensure()
    rows, det, trk = [], [], []
    th0 = rng.uniform(0, 2 * math.pi, people)
    for t in range(n_frames):
        for p in range(people):
            th = (th0[p] + 0.03 * t) % (2 * math.pi)
            pb = PersonBox(p, th, 0.3, 80 + 15 * p, 150 + 15 * p)
            rows.append((t, pb))
            n = np.zeros(4) if perfect else rng.normal(0, [0.01, 0.01, 2, 2])
            if perfect or rng.random() < 0.9:
                box = (th + n[0], 0.3 + n[1], pb.r_in + n[2], pb.r_out + n[3])
                det.append((t, *box, 0, 0, 2.0 + rng.random(), 0.9))
                trk.append((t, 100 + p, *box, 0, 0, 1.0))
        if not perfect and t % 3 == 0:
            det.append((t, rng.uniform(0, 6.28), 0.3, 80, 150, 0, 0, rng.random(), 0.55))
    ann = Annotations(seq, (400, 400), (199.5, 199.5), 10.0, frames_from_rows(rows, n_frames, 10.0))
    (root / "data" / "annotations").mkdir(parents=True, exist_ok=True)
    ann.save(root / "data" / "annotations" / f"{seq}.json")
    d = tables.empty(tables.DETECTION_COLUMNS, len(det))
    for i, r in enumerate(det):
        d[i] = r
    k = tables.empty(tables.TRACK_COLUMNS, len(trk))
    for i, r in enumerate(trk):
        k[i] = r
    tables.write_detections(ws.detections(seq), d)
    tables.write_tracks(ws.tracks(seq), k)
    return ws


def test_stage_writes_artefacts_and_perfect_scores(tmp_path, rng):
    ws = make_case(tmp_path, rng, perfect=True)
    m = stage.run(ws, EvaluateConfig(plots=True), tmp_path / "data")
    on_disk = read_json(ws.eval_dir / "metrics.json", "omnitrack-metrics")
    assert on_disk["overall"] == json.loads(json.dumps(m["overall"]))
    det, trk = m["overall"]["detection"], m["overall"]["tracking"]
    assert det["AP50"] == 1.0 and det["AP"] == 1.0 and det["LAMR"] == pytest.approx(1e-10)
    assert trk["MOTA"] == 1.0 and trk["IDF1"] == 1.0 and trk["HOTA"] == pytest.approx(1.0) and trk["IDSW"] == 0
    assert m["match"] == "polar" and list(m["sequences"]) == ["seq0"]
    for name in ("report.md", "pr_curve.png", "mr_fppi.png", "per_sequence.png"):
        assert (ws.eval_dir / name).stat().st_size > 0
    assert (ws.eval_dir / "pr_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (ws.eval_dir / "report.md").read_text()
    assert "| sequence | HOTA |" in md and "| **OVERALL** |" in md
    table = stage.format_table(m)
    assert "HOTA" in table and "AP50" in table and "OVERALL" in table
    assert ws.manifest().entry("evaluate", "all")["status"] == "done"


def test_stage_gates_and_errors(tmp_path, rng):
    ws = make_case(tmp_path, rng)
    cfg = EvaluateConfig(plots=False)
    m = stage.run(ws, cfg, tmp_path / "data", fail_under=[("HOTA", 0.1), ("LAMR", 0.99)])
    assert 0.1 < m["overall"]["tracking"]["HOTA"] < 1.0
    assert not (ws.eval_dir / "pr_curve.png").exists()
    with pytest.raises(GateError, match=r"MOTA = 0\.\d+ is below the required 0\.999"):
        stage.run(ws, cfg, tmp_path / "data", fail_under=[("MOTA", 0.999)])
    with pytest.raises(GateError, match="LAMR .* above"):
        stage.run(ws, cfg, tmp_path / "data", fail_under=[("LAMR", 1e-12)])
    with pytest.raises(ConfigError, match="did you mean 'HOTA'"):
        stage.run(ws, cfg, tmp_path / "data", fail_under=[("HOTTA", 0.5)])
    with pytest.raises(ConfigError, match="must be a number"):
        stage.run(ws, cfg, tmp_path / "data", fail_under=[("HOTA", "high")])
    with pytest.raises(InputDataError, match="not found"):
        stage.run(ws, cfg, tmp_path / "missing")
    empty = Workspace(tmp_path / "other").ensure()
    with pytest.raises(MissingArtefactError, match="omnitrack detect"):
        stage.run(empty, cfg, tmp_path / "data")


def test_stage_no_common_sequence_and_batch_failure(tmp_path, rng):
    ws = make_case(tmp_path, rng)
    make_case(tmp_path / "b", rng, seq="other")
    with pytest.raises(InputDataError, match="no sequence has both"):
        stage.run(ws, EvaluateConfig(plots=False), tmp_path / "b" / "data")
    # a second sequence whose tracks are broken (duplicate id in a frame) fails alone; the other is written
    k = tables.read_tracks(ws.tracks("seq0"))
    ann = Annotations.load(tmp_path / "data" / "annotations" / "seq0.json")
    ann.sequence = "seq1"
    ann.save(tmp_path / "data" / "annotations" / "seq1.json")
    k2 = k.copy()
    k2["track_id"][1] = k2["track_id"][0]
    k2["frame"][1] = k2["frame"][0]
    tables.write_tracks(ws.tracks("seq1"), k2)
    with pytest.raises(BatchError, match="seq1"):
        stage.run(ws, EvaluateConfig(plots=False), tmp_path / "data")
    m = read_json(ws.eval_dir / "metrics.json", "omnitrack-metrics")
    assert "seq0" in m["sequences"] and "seq1" in m["failures"]


def test_stage_on_mot_folder(tmp_path):
    from pathlib import Path

    data = Path(__file__).parent / "data" / "mot"
    ws = Workspace(tmp_path / "ws").ensure()
    m = stage.run(ws, EvaluateConfig(plots=False, min_visibility=0.0), data / "gt", predictions=data / "trackers")
    assert m["match"] == "aabb"
    assert m["overall"]["tracking"]["HOTA"] == pytest.approx(0.5743076255431415, abs=1e-9)  # TrackEval, combined


def test_config_validation():
    with pytest.raises(ConfigError, match="evaluate.match.*'polr'.*polar"):
        EvaluateConfig(match="polr")
    with pytest.raises(ConfigError, match="iou_threshold"):
        EvaluateConfig(iou_threshold=0.0)
    with pytest.raises(ConfigError, match="fppi_min"):
        EvaluateConfig(fppi_min=2.0)
    with pytest.raises(ConfigError, match="ap_thresholds"):
        EvaluateConfig(ap_thresholds=(0.5, 1.5))
    from omnitrack.config import evaluate as mod

    assert mod.SECTION == "evaluate" and mod.Section is EvaluateConfig


def test_single_gt_file_pairs_with_the_only_predicted_sequence_and_skips_tracking_without_ids(tmp_path, rng):
    """A CEPDOF/COCO file (named after the file, no person ids) and one predicted sequence (named after its frame
    folder): they are paired, the detections scored, and the tracking metrics skipped (they need ids) instead of
    failing the sequence."""
    from omnitrack.geometry import polar_to_rotated

    ws = make_case(tmp_path, rng, perfect=True)
    ann = Annotations.load(tmp_path / "data" / "annotations" / "seq0.json")
    images, anns = [], []
    for f in ann.frames:
        images.append({"id": f.frame + 1, "file_name": f"{f.frame:06d}.png", "width": 400, "height": 400})
        for p in f.people:
            rb = polar_to_rotated(np.array(p.polar), ann.centre).reshape(-1).tolist()
            anns.append({"id": len(anns) + 1, "image_id": f.frame + 1, "bbox": rb})
    gt = tmp_path / "gt_coco.json"
    gt.write_text(json.dumps({"images": images, "annotations": anns}))
    m = stage.run(ws, EvaluateConfig(plots=False), gt)
    seq = m["sequences"]["seq0"]
    assert seq["match"] == "rotated" and seq["tracking_skipped"] == "ground truth has no person ids"
    assert "tracking" not in seq and seq["detection"]["AP50"] > 0.95
    # a ground-truth *folder* is never paired by position: the names must match
    make_case(tmp_path / "b", rng, seq="other")
    with pytest.raises(InputDataError, match="no sequence has both"):
        stage.run(ws, EvaluateConfig(plots=False), tmp_path / "b" / "data")
