import json

import numpy as np
import pytest

from omnitrack.errors import ArtefactError
from omnitrack.io import tables
from omnitrack.io.annotations import Annotations, FrameAnnotation, PersonBox


def test_detections_round_trip(tmp_path):
    t = tables.empty(tables.DETECTION_COLUMNS, 3)
    t["frame"] = [0, 0, 5]
    t["theta"] = [0.1, 6.2, 3.0]
    t["dtheta"] = 0.2
    t["r_in"], t["r_out"] = 50.0, 120.0
    t["prob"] = [0.9, 0.8, 0.55]
    p = tables.write_detections(tmp_path / "d.csv", t)
    assert p.read_text().splitlines()[0] == "frame,theta,dtheta,r_in,r_out,x,y,score,prob"
    back = tables.read_detections(p)
    assert back.dtype == tables.DETECTION_DTYPE
    np.testing.assert_allclose(back["theta"], t["theta"], atol=1e-6)
    np.testing.assert_array_equal(back["frame"], t["frame"])


def test_empty_table_round_trip(tmp_path):
    p = tables.write_tracks(tmp_path / "t.csv", tables.empty(tables.TRACK_COLUMNS))
    assert len(tables.read_tracks(p)) == 0


def test_bad_tables(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("frame,theta\n1,2\n")
    with pytest.raises(ArtefactError, match="lacks column"):
        tables.read_detections(p)
    p.write_text(",".join(tables.DETECTION_COLUMNS) + "\n1,2,x,4,5,6,7,8,9\n")
    with pytest.raises(ArtefactError, match="line 2"):
        tables.read_detections(p)


def _ann():
    frames = [FrameAnnotation(0, 0.0, [PersonBox(1, 0.1, 0.2, 40, 120, 0.9, rbox=[1, 2, 3, 4, 5], world=[1, 2, 0])]),
              FrameAnnotation(1, 0.1, [])]
    return Annotations("seq", (640, 640), (319.5, 319.5), 10.0, frames)


def test_annotations_round_trip(tmp_path):
    a = _ann()
    p = a.save(tmp_path / "a.json")
    b = Annotations.load(p)
    assert b.to_json() == a.to_json()
    assert b.to_array().shape == (1, 7)


@pytest.mark.parametrize("patch, needle", [
    ({"r_out": 10.0}, "invalid polar box"),
    ({"theta": float("nan")}, "non-finite"),
    ({"visibility": 1.5}, "visibility"),
])
def test_annotations_validation(tmp_path, patch, needle):
    obj = _ann().to_json()
    obj["frames"][0]["people"][0].update(patch)
    p = tmp_path / "a.json"
    p.write_text(json.dumps(obj))
    with pytest.raises(ArtefactError, match=needle):
        Annotations.load(p)
