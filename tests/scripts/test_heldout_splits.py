"""scripts/heldout_splits.py: the table of several held-out splits (rows, mean / min, failing rooms) from
``omnitrack evaluate`` metrics documents, and its refusal of a missing model."""

import importlib.util
import math
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "heldout_splits.py"


@pytest.fixture(scope="module")
def hs():
    spec = importlib.util.spec_from_file_location("heldout_splits", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _metrics(rooms: dict, mota: float, idf1: float = 0.8, hota: float = 0.6) -> dict:
    ap = sum(rooms.values()) / len(rooms)
    return {"overall": {"detection": {"AP50": ap, "precision": 0.9, "recall": 0.7},
                        "tracking": {"MOTA": mota, "IDF1": idf1, "HOTA": hota}},
            "sequences": {n: {"detection": {"AP50": v}} for n, v in rooms.items()}}


def test_rows_summary_and_failing_rooms(hs):
    a = hs.split_row("demo seed 7", _metrics({"test_000_visible": 0.8, "test_001_visible": 0.6,
                                              "test_002_thermal": 0.9, "test_003_thermal_switched": 1.0}, 0.7))
    b = hs.split_row("demo seed 8", _metrics({"test_000_visible": 0.9, "test_001_visible": 0.1,
                                              "test_002_thermal": 0.95, "test_003_thermal_switched": 0.85}, 0.5))
    assert a["AP50 visible"] == pytest.approx(0.7) and a["AP50 thermal"] == pytest.approx(0.95)
    assert b["worst"] == ("test_001_visible", 0.1)
    s = hs.summary([a, b])
    assert s["MOTA"] == (pytest.approx(0.6), 0.5)
    assert s["AP50 visible"] == (pytest.approx(0.6), pytest.approx(0.5))
    md = hs.table([a, b], fail_ap=0.5)
    assert md.count("\n| demo seed") == 2 and "| **mean** |" in md and "| min |" in md
    assert "below 0.5: demo seed 8 test_001_visible 0.100." in md
    assert "below 0.05: none." in hs.table([a, b], fail_ap=0.05)


def test_a_split_without_thermal_rooms_has_no_thermal_figure(hs):
    r = hs.split_row("visible only", _metrics({"test_000_visible": 0.5}, 0.4))
    assert math.isnan(r["AP50 thermal"])
    assert hs.summary([r])["AP50 thermal"][0] != hs.summary([r])["AP50 thermal"][0]  # nan: no thermal room anywhere


def test_missing_model_is_one_line_and_exit_1(hs, tmp_path, capsys):
    assert hs.main(["--workspace", str(tmp_path), "--seeds"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no model at" in err[0] and "train-svm" in err[0]


def test_modalities_come_from_the_dataset_yaml(hs, tmp_path):
    (tmp_path / "dataset.yaml").write_text(
        "format: omnitrack-dataset\nversion: 1\nsequences:\n"
        "- {name: room_a, split: test, modality: thermal}\n- {name: room_b, split: test, modality: visible}\n")
    mods = hs.modalities(tmp_path)
    assert mods == {"room_a": "thermal", "room_b": "visible"}
    r = hs.split_row("own", _metrics({"room_a": 0.9, "room_b": 0.3}, 0.5), mods)
    assert r["AP50 thermal"] == pytest.approx(0.9) and r["AP50 visible"] == pytest.approx(0.3)


def test_a_failing_split_is_one_line_and_exit_1(hs, tmp_path, capsys):
    model = tmp_path / "model"
    model.mkdir()
    (model / "svm.npz").write_bytes(b"not a model")
    rc = hs.main(["--workspace", str(tmp_path), "--model", str(model), "--seeds", "--dataset", str(tmp_path / "none"),
                  "--root", str(tmp_path / "root"), "--out", str(tmp_path / "out.md")])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("heldout_splits:")]
    assert rc == 1 and len(err) == 2 and "failed" in err[0] and "no split could be scored" in err[1]
    assert not (tmp_path / "out.md").exists()
