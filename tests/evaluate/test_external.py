import json
import math
from pathlib import Path

import numpy as np
import pytest

from omnitrack import geometry
from omnitrack.errors import InputDataError
from omnitrack.io import external as X

DATA = Path(__file__).parent / "data" / "mot"


def test_read_mot_gt_and_results(tmp_path):
    gt = X.read_mot(DATA / "gt" / "walk3" / "gt" / "gt.txt")
    assert gt.name == "walk3" and gt.kind == "aabb" and gt.n_frames == 50  # from seqinfo.ini
    assert gt.frame.min() == 0 and gt.frame.max() == 49 and len(gt) == 150 and gt.scores is None
    first = (DATA / "gt" / "walk3" / "gt" / "gt.txt").read_text().splitlines()[0].split(",")
    assert np.allclose(gt.boxes[0], [float(v) for v in first[2:6]]) and gt.ids[0] == int(first[1])
    # zero-marked rows are dropped, distractor classes become ignore, other classes are dropped
    p = tmp_path / "gt.txt"
    p.write_text("1,1,0,0,10,10,1,1,0.9\n1,2,0,0,10,10,0,1,1\n2,3,0,0,10,10,1,7,1\n2,4,0,0,10,10,1,3,1\n")
    g = X.read_mot(p)
    assert g.ids.tolist() == [1, 3] and g.ignore.tolist() == [False, True] and g.frame.tolist() == [0, 1]
    assert g.visibility[0] == pytest.approx(0.9)
    tr = X.read_mot(DATA / "trackers" / "walk3.txt")
    assert tr.scores is not None and tr.ids is not None
    # round trip
    out = X.write_mot(tmp_path / "r.txt", tr)
    back = X.read_mot(out, is_gt=False)
    assert np.allclose(back.boxes, tr.boxes, atol=1e-3) and (back.frame == tr.frame).all()
    bad = tmp_path / "bad.txt"
    bad.write_text("0,1,0,0,10,10,1\n")
    with pytest.raises(InputDataError, match="1-based"):
        X.read_mot(bad)
    bad.write_text("1,1,x,0,10,10\n")
    with pytest.raises(InputDataError, match="line 1"):
        X.read_mot(bad)


def test_read_ground_truth_dispatch(tmp_path):
    seqs = X.read_ground_truth(DATA / "gt")
    assert sorted(seqs) == ["pair2", "walk3"]
    with pytest.raises(InputDataError, match="not found"):
        X.read_ground_truth(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputDataError, match="no ground truth"):
        X.read_ground_truth(tmp_path / "empty")
    # omnitrack annotations in a dataset folder
    from omnitrack.io.annotations import Annotations, PersonBox, frames_from_rows

    ann = Annotations("v0", (64, 48), (31.5, 23.5), 10.0,
                      frames_from_rows([(0, PersonBox(1, 6.2, 0.3, 5, 20, 0.5)), (2, PersonBox(1, 0.1, 0.3, 5, 20))],
                                       3, 10.0))
    (tmp_path / "ds" / "annotations").mkdir(parents=True)
    ann.save(tmp_path / "ds" / "annotations" / "v0.json")
    s = X.read_ground_truth(tmp_path / "ds")["v0"]
    assert s.kind == "polar" and s.n_frames == 3 and s.frame.tolist() == [0, 2]
    assert s.visibility.tolist() == [0.5, 1.0] and s.centre == (31.5, 23.5)
    # conversions go through omnitrack.geometry
    assert np.allclose(s.boxes_as("rotated"), geometry.polar_to_rotated(s.boxes, s.centre))


def test_cepdof_coco_json_reader(tmp_path):
    obj = {"images": [{"id": "Lunch1_000002", "file_name": "Lunch1_000002.jpg", "width": 2048, "height": 2048},
                      {"id": "Lunch1_000001", "file_name": "Lunch1_000001.jpg", "width": 2048, "height": 2048}],
           "annotations": [{"image_id": "Lunch1_000001", "bbox": [100, 200, 40, 90, 10], "person_id": 3},
                           {"image_id": "Lunch1_000002", "bbox": [104, 200, 40, 90, 12], "person_id": 3}]}
    p = tmp_path / "Lunch1.json"
    p.write_text(json.dumps(obj))
    s = X.read_ground_truth(p)["Lunch1"]
    assert s.kind == "rotated" and s.frame.tolist() == [0, 1] and s.ids.tolist() == [3, 3]
    assert s.centre == (1023.5, 1023.5) and s.image_size == (2048, 2048)
    obj["annotations"][0]["image_id"] = "nope"
    p.write_text(json.dumps(obj))
    with pytest.raises(InputDataError, match="unknown image_id"):
        X.read_cepdof_json(p)


def test_real_exhibition_annotations(shared_data):
    s = X.read_ground_truth(shared_data / "fisheye-people" / "exhibition_annotations_coco_rbbox.json")
    (seq,) = s.values()
    assert len(seq) == 89 and seq.image_size == (1015, 1010) and seq.n_frames == 1
    assert seq.ids is None  # this file has no person_id


def _radial_misalignment_deg(boxes, centre, sign=1.0):
    """Angle between each box's h axis (per geometry.rotated_corners, angle sign flipped if sign=-1) and the ray."""
    b = np.asarray(boxes, float).copy()
    b[:, 4] *= sign
    cor = geometry.rotated_corners(b)
    h_axis = cor[:, 3] - cor[:, 0]  # from the (−w/2, −h/2) corner to (−w/2, +h/2): along h
    ray = b[:, :2] - np.asarray(centre)
    cosang = np.abs(np.sum(h_axis * ray, axis=1)) / (np.linalg.norm(h_axis, axis=1) * np.linalg.norm(ray, axis=1))
    return np.degrees(np.arccos(np.clip(cosang, 0, 1)))


def test_cepdof_angle_convention_matches_geometry(shared_data):
    """People stand radially in overhead fisheye images: the annotated h axis must point at the image centre under
    geometry.py's convention (clockwise on screen), and polar_to_rotated must reproduce the annotated angles."""
    obj = json.loads((shared_data / "fisheye-people" / "exhibition_annotations_coco_rbbox.json").read_text())
    im = obj["images"][0]
    c = ((im["width"] - 1) / 2, (im["height"] - 1) / 2)
    b = np.asarray([a["bbox"] for a in obj["annotations"]], float)
    r = np.hypot(b[:, 0] - c[0], b[:, 1] - c[1])
    use = (r > 0.15 * r.max()) & (b[:, 3] > 1.3 * b[:, 2])  # off-centre, clearly elongated boxes
    assert use.sum() > 60
    assert (b[:, 3] >= b[:, 2]).all()  # h is the long side: along the person
    cw = _radial_misalignment_deg(b[use], c, +1.0)
    ccw = _radial_misalignment_deg(b[use], c, -1.0)
    assert np.median(cw) < 8.0 and np.percentile(cw, 90) < 20.0
    assert np.median(ccw) > 25.0  # the opposite sign convention is clearly wrong
    # the polar → rotated conversion of the sector each box spans gives back the annotated angle (mod 180°)
    pol = geometry.rotated_to_polar(b[use], c)
    rb = geometry.polar_to_rotated(pol, c)
    dang = np.abs((rb[:, 4] - b[use, 4] + 90.0) % 180.0 - 90.0)
    assert np.median(dang) < 8.0


def test_real_wepdtof_tracks(shared_data):
    p = shared_data / "tracking-gt" / "WEPDTOF" / "warehouse.json.gz"
    s = X.read_ground_truth(p)["warehouse"]
    raw = json.loads(__import__("gzip").open(p, "rt").read())
    assert s.kind == "rotated" and len(s) == sum(len(e["bboxes"]) for e in raw)
    # frame names are 1-based: warehouse_000451 is frame 450
    first = int(raw[0]["img_name"].rsplit("_", 1)[1])
    assert s.frame.min() == first - 1 and len(np.unique(s.ids)) == 11
    # GT against itself: perfect tracking scores
    from omnitrack.evaluate import tracking

    sub = s.select(s.frame < s.frame.min() + 60)
    m, _ = tracking.evaluate_tracking(sub, sub, "rotated")
    assert m["MOTA"] == 1.0 and m["IDF1"] == 1.0 and m["HOTA"] == pytest.approx(1.0)
    assert math.isfinite(m["LocA"])
