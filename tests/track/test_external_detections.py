"""``track --detections-only --detections FILE``: MOTChallenge det.txt, CEPDOF/COCO rotated-box JSON (with images,
or a bare results list) and DAFTrack lists, end to end through the stage — where the camera centre comes from, one
id for a person walking across θ = 0, and one-line errors naming the file and line for bad files."""

import json
import logging
import math

import numpy as np
import pytest

from omnitrack.camera import AnnulusCamera
from omnitrack.config.track import TrackConfig
from omnitrack.errors import BatchError, InputDataError, UsageError
from omnitrack.geometry import polar_to_aabb, polar_to_rotated
from omnitrack.io.tables import read_tracks
from omnitrack.workspace import Workspace, read_json

CENTRE = (500.0, 400.0)      # the true camera centre in a 1000 x 800 frame ...
IMG_CENTRE = (499.5, 399.5)  # ... which is what the image size says
N = 60


def walker(f):
    """Walks clockwise on screen across θ = 0 (θ from 0.5 down to −0.68) at 300 px from the centre."""
    return 0.5 - 0.02 * f, 300.0


def stander(f):
    return 2.5, 220.0


def polar_box(th, r):
    return (th % (2 * math.pi), 2 * math.asin(20.0 / r), r - 40.0, r + 40.0)


def people_boxes(people=(walker, stander), centre=CENTRE, frames=range(N)):
    """[(frame, person, polar box)] for every person and frame."""
    return [(f, k, polar_box(*p(f))) for f in frames for k, p in enumerate(people)]


def ids_near(tr, person, centre, tol=30.0):
    ids, covered = set(), 0
    for f in range(N):
        th, r = person(f)
        rows = tr[tr["frame"] == f]
        if not len(rows):
            continue
        d = np.hypot(rows["x"] - (centre[0] + r * math.cos(th)), rows["y"] - (centre[1] + r * math.sin(th)))
        k = int(np.argmin(d))
        if d[k] < tol:
            ids.add(int(rows["track_id"][k]))
            covered += 1
    return ids, covered


def assert_tracked(ws, seq, centre):
    tr = read_tracks(ws.tracks(seq))
    meta = read_json(ws.tracks_meta(seq), "omnitrack-tracks-meta")
    np.testing.assert_allclose(meta["centre"], centre, atol=1e-6)
    iw, cw = ids_near(tr, walker, centre)
    isd, cs = ids_near(tr, stander, centre)
    assert len(iw) == 1 and len(isd) == 1 and iw != isd, (iw, isd)
    assert cw >= N - 3 and cs >= N - 3
    th = tr["theta"][tr["track_id"] == next(iter(iw))]
    assert th.min() < 0.3 and th.max() > 6.0  # the walker's track really crosses the seam
    assert ws.tracks_mot(seq).exists()
    return tr


def write_mot(folder, seqinfo=True, people=(walker, stander), name="walk"):
    seq = folder / name
    (seq / "det").mkdir(parents=True)
    lines = []
    for f, _, b in people_boxes(people):
        x, y, w, h = polar_to_aabb(b, CENTRE)[0]
        lines.append(f"{f + 1},-1,{x:.2f},{y:.2f},{w:.2f},{h:.2f},0.9,-1,-1,-1")
    (seq / "det" / "det.txt").write_text("\n".join(lines) + "\n")
    if seqinfo:
        (seq / "seqinfo.ini").write_text(f"[Sequence]\nname={name}\nimDir=img1\nframeRate=10\nseqLength={N}\n"
                                         "imWidth=1000\nimHeight=800\nimExt=.jpg\n")
    return seq / "det" / "det.txt"


def rotated_entries(stem="walk"):
    out = []
    for f, _, b in people_boxes():
        rb = polar_to_rotated(b, CENTRE)[0]
        out.append({"image_id": f"{stem}_{f + 1:06d}", "bbox": [round(float(v), 3) for v in rb], "score": 0.9,
                    "category_id": 1})
    return out


def ws_at(tmp_path, camera=None):
    ws = Workspace(tmp_path / "ws").ensure()
    if camera is not None:
        AnnulusCamera(image_size=(1000, 800), centre=camera, annulus=(20.0, 390.0)).save(ws.camera)
    return ws


def run(ws, det, **kw):
    from omnitrack.stages import track as stage

    return stage.run(ws, TrackConfig(), detections_only=True, detections=det, **kw)


# --- MOTChallenge det.txt ------------------------------------------------------------------------------------------
def test_mot_det_txt_centre_from_seqinfo(tmp_path):
    det = write_mot(tmp_path / "MOT")
    ws = ws_at(tmp_path)
    res = run(ws, det)
    assert res["done"] == ["walk"]  # <seq>/det/det.txt is named after <seq>
    tr = assert_tracked(ws, "walk", IMG_CENTRE)
    assert tr["frame"].min() == 0 and tr["frame"].max() == N - 1  # 1-based MOT frames → 0-based
    assert read_json(ws.tracks_meta("walk"))["n_frames"] == N  # seqLength


def test_mot_det_txt_camera_wins_over_seqinfo_and_a_folder_works(tmp_path):
    write_mot(tmp_path / "MOT")
    write_mot(tmp_path / "MOT", name="other")
    (tmp_path / "MOT" / "walk" / "gt").mkdir()
    (tmp_path / "MOT" / "walk" / "gt" / "gt.txt").write_text("not,read\n")  # gt.txt is not a detections file
    ws = ws_at(tmp_path, camera=CENTRE)
    res = run(ws, tmp_path / "MOT")
    assert sorted(res["done"]) == ["other", "walk"]
    assert_tracked(ws, "walk", CENTRE)
    again = run(ws, tmp_path / "MOT", inputs=("walk",))
    assert again["skipped"] == ["walk"] and not again["done"]


def test_mot_without_centre_information_asks_for_a_camera(tmp_path):
    # one walker on the right of the image: all its boxes are wide, which leaves the centre's x free
    det = write_mot(tmp_path / "MOT", seqinfo=False, people=(walker,))
    with pytest.raises(UsageError, match=r"det\.txt.*camera centre.*camera\.yaml.*annulus") as ei:
        run(ws_at(tmp_path), det)
    assert "\n" not in str(ei.value)


def test_mot_centre_estimated_from_elongated_boxes(tmp_path, caplog):
    # people all round the camera: tall boxes above and below it, wide ones beside it
    around = [(lambda f, a=a: (a + 0.01 * f, 280.0)) for a in np.linspace(0, 2 * math.pi, 8, endpoint=False)]
    det = write_mot(tmp_path / "MOT", seqinfo=False, people=around)
    ws = ws_at(tmp_path)
    with caplog.at_level(logging.WARNING, logger="omnitrack.stages.track"):
        res = run(ws, det)
    assert res["done"] == ["walk"]
    c = read_json(ws.tracks_meta("walk"))["centre"]
    assert math.hypot(c[0] - CENTRE[0], c[1] - CENTRE[1]) < 5.0
    assert any("estimated" in m and "camera.yaml" in m for m in caplog.messages)
    assert len(np.unique(read_tracks(ws.tracks("walk"))["track_id"])) == 8


# --- CEPDOF / COCO rotated-box JSON ---------------------------------------------------------------------------------
def test_cepdof_json_with_images_centre_from_image_size(tmp_path):
    images = [{"id": k + 100, "file_name": f"walk_{k + 1:06d}.jpg", "width": 1000, "height": 800} for k in range(N)]
    anns = rotated_entries()
    for a in anns:  # COCO image ids are the images' ids, frames follow the file names
        a["image_id"] = int(a["image_id"].split("_")[1]) - 1 + 100
    p = tmp_path / "walk.json"
    p.write_text(json.dumps({"images": images, "annotations": anns, "categories": [{"id": 1, "name": "person"}]}))
    ws = ws_at(tmp_path)
    assert run(ws, p)["done"] == ["walk"]
    tr = assert_tracked(ws, "walk", IMG_CENTRE)
    assert tr["frame"].min() == 0 and np.allclose(tr["score"][tr["frame"] == 20], 0.9, atol=0.1)


def test_coco_results_list_centre_estimated_from_rotated_boxes(tmp_path):
    p = tmp_path / "walk.json"
    p.write_text(json.dumps(rotated_entries()))  # a bare COCO results list: no image size
    ws = ws_at(tmp_path)
    assert run(ws, p)["done"] == ["walk"]
    c = read_json(ws.tracks_meta("walk"))["centre"]
    assert math.hypot(c[0] - CENTRE[0], c[1] - CENTRE[1]) < 1.0  # the long axes meet at the true centre
    assert_tracked(ws, "walk", tuple(c))


def test_daftrack_list_with_camera(tmp_path):
    frames = {}
    for f, _, b in people_boxes():
        frames.setdefault(f, []).append([float(v) for v in polar_to_rotated(b, CENTRE)[0]])
    obj = [{"img_name": f"walk_{f + 1:06d}", "bboxes": bb, "scores": [0.8] * len(bb), "id": [-1] * len(bb)}
           for f, bb in sorted(frames.items())]
    p = tmp_path / "walk.json"
    p.write_text(json.dumps(obj))
    ws = ws_at(tmp_path, camera=CENTRE)
    assert run(ws, p)["done"] == ["walk"]
    assert_tracked(ws, "walk", CENTRE)


# --- bad files: one line naming the file and the line ---------------------------------------------------------------
def _one_line(exc, *parts):
    msg = str(exc)
    assert "\n" not in msg
    for s in parts:
        assert s in msg, msg


def test_bad_mot_lines_are_named(tmp_path):
    det = write_mot(tmp_path / "MOT")
    lines = det.read_text().splitlines()
    ws = ws_at(tmp_path)
    det.write_text("\n".join(lines[:2] + ["3,-1,10,abc,20,40,0.9,-1,-1,-1"] + lines[2:]) + "\n")
    with pytest.raises(InputDataError) as ei:
        run(ws, det)
    _one_line(ei.value, str(det), "line 3", "not numeric")
    det.write_text("\n".join(lines[:4] + ["3,-1,10,20,0,40,0.9,-1,-1,-1"] + lines[4:]) + "\n")
    with pytest.raises(InputDataError) as ei:
        run(ws, det)
    _one_line(ei.value, str(det), "line 5", "width > 0")
    det.write_text("1,2,3\n")
    with pytest.raises(InputDataError) as ei:
        run(ws, det)
    _one_line(ei.value, "line 1", "3 fields")


def test_bad_json_files_are_named_with_the_line(tmp_path):
    ws = ws_at(tmp_path, camera=CENTRE)
    p = tmp_path / "walk.json"
    entries = rotated_entries()[:5]
    text = "[\n" + ",\n".join(json.dumps(e) for e in entries) + "\n]\n"
    p.write_text(text.replace('"category_id": 1}', '"category_id": 1', 1))  # object on line 2 left open
    with pytest.raises(InputDataError) as ei:
        run(ws, p)
    _one_line(ei.value, str(p), "line 3", "not valid JSON")
    entries[3]["bbox"] = entries[3]["bbox"][:4]
    p.write_text("[\n" + ",\n".join(json.dumps(e) for e in entries) + "\n]\n")
    with pytest.raises(InputDataError) as ei:
        run(ws, p)
    _one_line(ei.value, str(p), "line 5", "4 values")
    entries[3]["bbox"] = [1.0, 2.0, -3.0, 4.0, 0.0]
    p.write_text(json.dumps(entries, indent=1))
    with pytest.raises(InputDataError, match="width, height > 0") as ei:
        run(ws, p)
    starts = [i + 1 for i, ln in enumerate(json.dumps(entries, indent=1).splitlines()) if ln == " {"]
    assert len(starts) == 5 and f"line {starts[3]} " in str(ei.value)  # the line where entry 3 starts
    images = [{"id": 1, "file_name": "walk_000001.jpg", "width": 1000, "height": 800}]
    p.write_text(json.dumps({"images": images, "annotations": [{"image_id": 1, "bbox": [1, 2, 3, 4, 0]},
                                                               {"image_id": 9, "bbox": [1, 2, 3, 4, 0]}]}, indent=1))
    with pytest.raises(InputDataError) as ei:
        run(ws, p)
    _one_line(ei.value, str(p), "annotations 1", "image_id 9")
    assert "line " in str(ei.value)
    p.write_text(json.dumps({"some": "thing"}))
    with pytest.raises(InputDataError, match="not a detections JSON"):
        run(ws, p)


def test_a_bad_file_in_a_folder_fails_only_its_sequence(tmp_path):
    folder = tmp_path / "dets"
    folder.mkdir()
    (folder / "walk.json").write_text(json.dumps(rotated_entries()))
    (folder / "broken.json").write_text("[{\"image_id\": 1, \"bbox\": [1, 2, 3]}]")
    ws = ws_at(tmp_path, camera=CENTRE)
    with pytest.raises(BatchError, match="1 of 2") as ei:
        run(ws, folder)
    assert set(ei.value.failures) == {"broken"} and "line 1" in ei.value.failures["broken"]
    assert_tracked(ws, "walk", CENTRE)


def test_cli_reports_a_bad_detections_file_in_one_line(tmp_path, capsys):
    from omnitrack.cli import main

    p = tmp_path / "det.txt"
    p.write_text("1,-1,10,20,30,40,0.9\n2,-1,10,x,30,40,0.9\n")
    code = main(["-w", str(tmp_path / "ws"), "track", "--detections-only", "--detections", str(p)])
    err = capsys.readouterr().err.strip()
    assert code == 1 and "line 2" in err and str(p) in err and len(err.splitlines()) == 1
