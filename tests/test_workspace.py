"""Workspace: atomic writes, versioned headers, safe loading, manifest resume."""

import json
import os

import numpy as np
import pytest

from omnitrack import workspace as W
from omnitrack.errors import ArtefactError, MissingArtefactError


def test_json_round_trip_and_header(tmp_path):
    p = tmp_path / "a" / "x.json"
    W.write_json(p, {**W.header("omnitrack-metrics"), "v": np.float64(1.5), "a": np.arange(3)})
    obj = W.read_json(p, "omnitrack-metrics")
    assert obj["v"] == 1.5 and obj["a"] == [0, 1, 2]
    assert not [q for q in p.parent.iterdir() if q.name.startswith(".")], "temp files left behind"


def test_unknown_version_rejected(tmp_path):
    p = tmp_path / "x.json"
    p.write_text(json.dumps({"format": "omnitrack-metrics", "version": 99}))
    with pytest.raises(ArtefactError, match="version 99 is not supported"):
        W.read_json(p, "omnitrack-metrics")


def test_wrong_format_rejected(tmp_path):
    p = tmp_path / "x.json"
    p.write_text(json.dumps({"format": "omnitrack-camera", "version": 1}))
    with pytest.raises(ArtefactError, match="expected 'omnitrack-metrics'"):
        W.read_json(p, "omnitrack-metrics")


def test_missing_and_corrupt(tmp_path):
    with pytest.raises(MissingArtefactError):
        W.read_json(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ArtefactError, match="not valid JSON"):
        W.read_json(tmp_path / "bad.json")


def test_atomic_write_failure_keeps_old_file(tmp_path):
    p = tmp_path / "x.txt"
    W.atomic_write_text(p, "old")
    with pytest.raises(RuntimeError):
        with W.atomic_path(p) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert p.read_text() == "old"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["x.txt"]


def test_npz_round_trip_without_pickle(tmp_path):
    p = tmp_path / "m.npz"
    W.save_npz(p, "omnitrack-svm", {"C": 0.1}, w=np.arange(5, dtype=np.float32), b=np.float64(2.0))
    meta, arrays = W.load_npz(p, "omnitrack-svm")
    assert meta["C"] == 0.1 and meta["version"] == 1
    np.testing.assert_array_equal(arrays["w"], np.arange(5, dtype=np.float32))
    with pytest.raises(TypeError):
        W.save_npz(p, "omnitrack-svm", None, o=np.array([{}], dtype=object))


def test_npz_with_pickled_object_is_refused(tmp_path):
    p = tmp_path / "evil.npz"
    np.savez(p, __meta__=np.array(json.dumps({"format": "omnitrack-svm", "version": 1})),
             o=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ArtefactError):
        W.load_npz(p, "omnitrack-svm")


def test_truncated_npz_is_an_artefact_error_not_a_traceback(tmp_path):
    p = W.save_npz(tmp_path / "m.npz", "omnitrack-svm", {}, w=np.arange(50, dtype=np.float32))
    data = p.read_bytes()
    for cut in (len(data) // 2, 10, 0):
        p.write_bytes(data[:cut])
        with pytest.raises(ArtefactError, match="not a readable NPZ"):
            W.load_npz(p, "omnitrack-svm")


def test_manifest_skip_and_resume(tmp_path):
    ws = W.Workspace(tmp_path / "ws").ensure()
    m = ws.manifest()
    key = m.make_key({"video": "abc"}, {"threshold": 0.5}, {"omnitrack-detections": 1})
    out = ws.detections("seq1")
    assert not m.is_current("detect", "seq1", key, [out])
    W.atomic_write_text(out, "frame\n")
    m.record("detect", "seq1", key)
    assert m.is_current("detect", "seq1", key, [out])
    # config change -> stale
    key2 = m.make_key({"video": "abc"}, {"threshold": 0.6}, {"omnitrack-detections": 1})
    assert not m.is_current("detect", "seq1", key2, [out])
    # output deleted -> stale
    os.remove(out)
    assert not m.is_current("detect", "seq1", key, [out])
    # failed record is not current
    m.record("detect", "seq2", key, status="failed", reason="x")
    assert not m.is_current("detect", "seq2", key)
    assert W.read_json(ws.manifest_path, "omnitrack-manifest")["stages"]["detect"]["seq2"]["reason"] == "x"


def test_digest_path_folder_changes_with_content(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    (d / "000.png").write_bytes(b"a")
    a = W.digest_path(d)
    (d / "000.png").write_bytes(b"b")
    assert W.digest_path(d) != a
