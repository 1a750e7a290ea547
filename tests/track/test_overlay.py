"""Overlay rendering: sector outlines against the analytic boundary, the panorama mapping, seam boxes, the mp4
writer (readable, right size and count, atomic) and ``track --overlay`` on a synthetic frame folder."""

import logging
import math

import cv2
import numpy as np
import pytest

from omnitrack.config.track import TrackConfig
from omnitrack.geometry import angle_diff
from omnitrack.io import overlay as ov
from omnitrack.io.tables import DETECTION_DTYPE, read_tracks, write_detections
from omnitrack.workspace import Workspace, header, write_json


# --- analytic sector boundary ---------------------------------------------------------------------------------------
def _seg_dist(p, a, b):
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
    return np.hypot(*(p - (a + t[:, None] * ab)).T)


def boundary_distance(px, box, centre):
    """Distance of pixels (N, 2) to the boundary of the sector (θ, Δθ, r_in, r_out): two arcs + two radial edges."""
    th, dth, rin, rout = box
    c = np.asarray(centre, float)
    d = px - c
    rho, phi = np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])
    inside = np.abs(angle_diff(phi, th)) <= dth / 2
    ends = [th - dth / 2, th + dth / 2]
    out = np.full(len(px), np.inf)
    for r in (rin, rout):
        arc = np.where(inside, np.abs(rho - r), np.inf)
        for a in ends:
            e = c + r * np.array([math.cos(a), math.sin(a)])
            arc = np.minimum(arc, np.hypot(*(px - e).T))
        out = np.minimum(out, arc)
    for a in ends:
        u = np.array([math.cos(a), math.sin(a)])
        out = np.minimum(out, _seg_dist(px, c + rin * u, c + rout * u))
    return out


def boundary_samples(box, centre, step=1.0):
    th, dth, rin, rout = box
    c = np.asarray(centre, float)
    pts = []
    for r in (rin, rout):
        n = max(2, int(r * dth / step) + 1)
        a = np.linspace(th - dth / 2, th + dth / 2, n)
        pts.append(c + r * np.stack([np.cos(a), np.sin(a)], axis=1))
    for a in (th - dth / 2, th + dth / 2):
        s = np.linspace(rin, rout, int((rout - rin) / step) + 1)
        pts.append(c + s[:, None] * np.array([math.cos(a), math.sin(a)]))
    return np.concatenate(pts)


BOXES = [
    (0.7, 0.5, 60.0, 150.0),            # ordinary sector
    (0.05, 0.6, 90.0, 170.0),           # straddles θ = 0
    (3.6, 0.35, 0.0, 120.0),            # reaches the centre (inner arc collapses)
    (5.0, 2.2, 40.0, 100.0),            # wide (> 90°)
]


@pytest.mark.parametrize("box", BOXES)
@pytest.mark.parametrize("thickness", [1, 3])
def test_polar_box_outline_lies_on_the_sector_boundary(box, thickness):
    centre = (200.3, 190.6)  # off the pixel grid
    img = np.zeros((400, 410), np.uint8)
    ov.draw_polar_boxes(img, [box], centre, colours=[(255, 255, 255)], thickness=thickness)
    ys, xs = np.nonzero(img)
    drawn = np.stack([xs, ys], axis=1).astype(float)
    assert len(drawn) > 100
    d = boundary_distance(drawn, box, centre)
    assert d.max() <= thickness, f"pixel {drawn[np.argmax(d)]} is {d.max():.2f} px off the sector boundary"
    # and the whole boundary is drawn: every boundary point has a drawn pixel within a pixel
    samples = boundary_samples(box, centre)
    gap = np.array([np.min(np.hypot(*(drawn - s).T)) for s in samples[::3]])
    assert gap.max() <= 1.0 + 1e-9


def test_full_ring_is_two_circles_and_grayscale_gets_luminance():
    centre = (100.0, 100.0)
    img = np.zeros((201, 201), np.uint8)
    ov.draw_polar_boxes(img, [(1.0, 2 * math.pi, 40.0, 80.0)], centre, colours=[(0, 0, 255)], thickness=1)
    ys, xs = np.nonzero(img)
    r = np.hypot(xs - 100.0, ys - 100.0)
    assert np.all((np.abs(r - 40) <= 1) | (np.abs(r - 80) <= 1))
    assert (np.abs(r - 40) <= 1).sum() > 200 and (np.abs(r - 80) <= 1).sum() > 400
    assert set(np.unique(img)) == {0, round(0.299 * 255)}  # pure red → its luminance on a gray frame


def test_id_colours_are_stable_and_distinct():
    cols = [ov.id_colour(i) for i in range(1, 21)]
    assert cols == [ov.id_colour(i) for i in range(1, 21)]
    assert ov.id_colour(np.int64(7)) == ov.id_colour(7)
    assert len(set(cols)) == 20
    assert all(max(c) >= 200 for c in cols)  # bright enough to see on a dark frame


def test_trail_follows_the_arc_about_the_centre():
    centre = (150.0, 150.0)
    img = np.zeros((300, 300, 3), np.uint8)
    pts = [(150 + 100 * math.cos(a), 150 + 100 * math.sin(a)) for a in np.linspace(0.2, 1.4, 4)]
    ov.draw_trails(img, {3: pts}, centre, thickness=1, dot_radius=0)
    ys, xs = np.nonzero(img.max(axis=2))
    r = np.hypot(xs - 150.0, ys - 150.0)
    assert np.all(np.abs(r - 100) <= 1.5)  # on the circle, not on the chords (sagitta ≈ 5 px)
    assert np.all(img[ys, xs].max(axis=0) > 0)


# --- panorama ------------------------------------------------------------------------------------------------------
def _radial_line_image(theta, centre, size=(401, 401), half_width=2.0):
    """A ray from the centre with a tent-shaped cross-section (so rasterisation does not shift its middle)."""
    h, w = size
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    dx, dy = xx - centre[0], yy - centre[1]
    along = dx * math.cos(theta) + dy * math.sin(theta)
    across = -dx * math.sin(theta) + dy * math.cos(theta)
    return np.where(along > 0, np.round(255 * np.clip(1 - np.abs(across) / half_width, 0, 1)), 0).astype(np.uint8)


@pytest.mark.parametrize("col", [37, 100, 250])
def test_panorama_maps_a_radial_line_to_its_column(col):
    W, H = 360, 70
    centre = (200.0, 200.0)
    theta = (col + 0.5) * 2 * math.pi / W
    pano = ov.panorama(_radial_line_image(theta, centre), centre, 40.0, 180.0, W, H).astype(float)
    assert pano.shape == (H, W)
    cols = np.arange(W)
    for row in pano:
        assert row.sum() > 0
        assert int(np.argmax(row)) in (col - 1, col, col + 1)
        assert abs((row * cols).sum() / row.sum() - col) < 0.35
        assert row[np.abs(cols - col) > 4].max() == 0


def test_panorama_rows_follow_radius_and_mount():
    centre = (200.0, 200.0)
    yy, xx = np.mgrid[0:401, 0:401].astype(float)
    img = (np.abs(np.hypot(xx - 200, yy - 200) - 150.0) <= 1.0).astype(np.uint8) * 255   # circle r = 150
    pm = ov.PanoramaMap(centre, 40.0, 180.0, 360, 70, outer_top=True)
    prof = pm.unwrap(img).astype(float).mean(axis=1)
    y150 = float(pm.y_of_radius(150.0))
    assert abs(int(np.argmax(prof)) - y150) <= 1
    assert abs(float(pm.radius_of_y(y150)) - 150.0) < 1e-9
    flip = ov.panorama(img, centre, 40.0, 180.0, 360, 70, outer_top=False).astype(float).mean(axis=1)
    np.testing.assert_allclose(flip, prof[::-1], atol=1e-6)
    # the seam: a radial line at θ = 0 falls half in the first and half in the last column
    pano = ov.panorama(_radial_line_image(0.0, centre), centre, 40.0, 180.0, 360, 70).astype(float)
    np.testing.assert_allclose(pano[:, 0], pano[:, -1], atol=2)
    assert pano[:, 0].min() > 40 and pano[:, 3:-3].max() == 0


def test_panorama_boxes_and_the_seam():
    W, H, rmin, rmax = 360, 90, 30.0, 210.0
    pm = ov.PanoramaMap((0.0, 0.0), rmin, rmax, W, H)
    rects, idx = ov.polar_to_panorama_boxes([(math.pi, 0.5, 60.0, 150.0), (0.05, 0.3, 90.0, 120.0),
                                             (6.2, 0.4, 90.0, 120.0)], rmin, rmax, W, H)
    assert list(idx) == [0, 1, 1, 2, 2]
    x0, y0, x1, y1 = rects[0]
    assert abs(0.5 * (x0 + x1) - (W / 2 - 0.5)) < 1e-9 and abs((x1 - x0) - 0.5 * W / (2 * math.pi)) < 1e-9
    assert abs(y1 - pm.y_of_radius(60.0)) < 1e-9 and abs(y0 - pm.y_of_radius(150.0)) < 1e-9  # r_in at the bottom
    for a, b in ((rects[1], rects[2]), (rects[3], rects[4])):  # each seam box: one part per edge, same size
        assert {a[0] < 0, b[0] < 0} == {True, False}
        assert {a[2] > W - 1, b[2] > W - 1} == {True, False}
        assert abs((a[2] - a[0]) - (b[2] - b[0])) < 1e-9 and abs(abs(a[0] - b[0]) - W) < 1e-9
    pano = np.zeros((H, W), np.uint8)
    pm.draw_boxes(pano, [(0.05, 0.3, 90.0, 120.0)], colours=[(255, 255, 255)], thickness=1)
    ys, xs = np.nonzero(pano)
    assert xs.min() == 0 and xs.max() == W - 1 and not np.any((xs > 30) & (xs < W - 30))


# --- video writer --------------------------------------------------------------------------------------------------
def _read_video(path):
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened()
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    cap.release()
    return frames, size


def test_overlay_writer_writes_a_readable_mp4_atomically(tmp_path):
    out = tmp_path / "v" / "clip.mp4"
    with ov.OverlayWriter(out, 12.0, (96, 64)) as w:
        for k in range(7):
            w.write(np.full((64, 96), 30 * k, np.uint8))  # gray frames are converted
        assert not out.exists()  # nothing at the target until the block ends
    frames, size = _read_video(out)
    assert size == (96, 64) and len(frames) == 7
    np.testing.assert_allclose([f.mean() for f in frames], [30 * k for k in range(7)], atol=4)
    assert sorted(p.name for p in out.parent.iterdir()) == ["clip.mp4"]  # no temp files left


def test_overlay_writer_leaves_nothing_on_error(tmp_path):
    out = tmp_path / "clip.mp4"
    with pytest.raises(ValueError, match="64x48"):
        with ov.OverlayWriter(out, 10, (96, 64)) as w:
            w.write(np.zeros((64, 96, 3), np.uint8))
            w.write(np.zeros((48, 64, 3), np.uint8))  # wrong size
    with pytest.raises(RuntimeError):
        with ov.OverlayWriter(out, 10, (96, 64)) as w:
            w.write(np.zeros((64, 96, 3), np.uint8))
            raise RuntimeError("killed")
    assert list(tmp_path.iterdir()) == []


# --- the stage -----------------------------------------------------------------------------------------------------
CENTRE = (79.5, 79.5)


def _person(f):
    return (0.4 - 0.05 * f) % (2 * math.pi), 50.0  # crosses θ = 0 at f = 8


def _frame_folder(root, n=14, size=160):
    root.mkdir(parents=True)
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    for f in range(n):
        th, r = _person(f)
        px, py = CENTRE[0] + r * math.cos(th), CENTRE[1] + r * math.sin(th)
        img = (40 + 160 * np.exp(-((xx - px) ** 2 + (yy - py) ** 2) / 40.0)).astype(np.uint8)
        cv2.imwrite(str(root / f"{f:06d}.png"), img)
    return root


def _detections(ws, seq, n=14):
    rows = []
    for f in range(n):
        th, r = _person(f)
        rows.append((f, th, 2 * math.asin(8.0 / r), r - 15, r + 15, CENTRE[0] + r * math.cos(th),
                     CENTRE[1] + r * math.sin(th), 0.9, 0.9))
    ws.detections_dir.mkdir(parents=True, exist_ok=True)
    write_detections(ws.detections(seq), np.array(rows, dtype=DETECTION_DTYPE))
    write_json(ws.detections_meta(seq), {**header("omnitrack-detections-meta"), "centre": list(CENTRE),
                                         "n_frames": n})


def test_stage_overlay_on_a_synthetic_frame_folder(tmp_path, caplog):
    from omnitrack.stages import track as stage

    ws = Workspace(tmp_path / "ws").ensure()
    frames = _frame_folder(tmp_path / "data" / "frames" / "walk")
    _detections(ws, "walk")
    _detections(ws, "nofr")
    with caplog.at_level(logging.WARNING, logger="omnitrack.stages.track"):
        res = stage.run(ws, TrackConfig(), inputs=(tmp_path / "data",), detections_only=True, overlay=True)
    assert res["done"] == ["walk"]  # the dataset folder restricts to its sequences
    out = ws.overlays_dir / "walk.tracks.mp4"
    assert res["overlays"]["walk"]["frames"] == 14
    vid, size = _read_video(out)
    assert len(vid) == 14
    tr = read_tracks(ws.tracks("walk"))
    assert set(tr["track_id"]) == {1}
    r = ov.TrackRenderer(tr, CENTRE, (160, 160))
    assert size == r.size and size[0] == 160 and size[1] > 160  # omni frame on top, panorama below
    src = [cv2.imread(str(p)) for p in sorted(frames.iterdir())]
    for f in range(14):
        want = r.render(f, src[f])
        assert np.abs(vid[f].astype(float) - want).mean() < 4.0  # the video holds the rendering (mp4v is lossy)
        assert np.abs(want[:160].astype(float) - src[f]).max() > 100  # and the rendering draws on the frame
    # the id colour is on the omni frame at the box's outer arc (frame 10: the person is past the seam)
    row = tr[tr["frame"] == 10][0]
    p = ov.from_polar([row["theta"]], [row["r_out"]], CENTRE)[0]
    patch = vid[10][int(p[1]) - 2:int(p[1]) + 3, int(p[0]) - 2:int(p[0]) + 3].reshape(-1, 3).astype(float)
    assert np.min(np.abs(patch - ov.id_colour(1)).sum(axis=1)) < 60
    # a rerun with unchanged tracks and frames skips the video; a sequence without frames only warns
    again = stage.run(ws, TrackConfig(), inputs=(tmp_path / "data",), detections_only=True, overlay=True)
    assert again["overlays"]["walk"].get("skipped")
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="omnitrack.stages.track"):
        res = stage.run(ws, TrackConfig(), inputs=("nofr",), detections_only=True, overlay=True)
    assert res["done"] == ["nofr"] and not res["failed"]
    assert any("nofr" in m and "no frames" in m for m in caplog.messages)
    assert not (ws.overlays_dir / "nofr.tracks.mp4").exists()
    assert sorted(p.name for p in ws.overlays_dir.iterdir()) == ["walk.tracks.mp4"]  # no temp files


def test_stage_overlay_of_mot_detections_finds_img1(tmp_path):
    # MOTChallenge layout: <seq>/det/det.txt, <seq>/img1/, seqinfo.ini (image size → centre, frame rate)
    from omnitrack.stages import track as stage

    seq = tmp_path / "MOT" / "walk"
    _frame_folder(seq / "img1")
    (seq / "seqinfo.ini").write_text("[Sequence]\nname=walk\nimDir=img1\nframeRate=5\nseqLength=14\n"
                                     "imWidth=160\nimHeight=160\nimExt=.png\n")
    (seq / "det").mkdir()
    lines = []
    for f in range(14):
        th, r = _person(f)
        x, y = CENTRE[0] + r * math.cos(th), CENTRE[1] + r * math.sin(th)
        lines.append(f"{f + 1},-1,{x - 8:.2f},{y - 8:.2f},16,16,0.9,-1,-1,-1")
    (seq / "det" / "det.txt").write_text("\n".join(lines) + "\n")
    ws = Workspace(tmp_path / "ws").ensure()
    res = stage.run(ws, TrackConfig(), detections_only=True, detections=tmp_path / "MOT", overlay=True)
    assert res["done"] == ["walk"] and res["overlays"]["walk"]["frames"] == 14
    cap = cv2.VideoCapture(str(ws.overlays_dir / "walk.tracks.mp4"))
    assert abs(cap.get(cv2.CAP_PROP_FPS) - 5.0) < 1e-6 and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 14
    cap.release()
    # a MOT sequence folder as an input names the sequence (not its img1/) and gives the frames
    ws2 = Workspace(tmp_path / "ws2").ensure()
    res = stage.run(ws2, TrackConfig(), inputs=(seq,), detections_only=True, detections=seq / "det" / "det.txt",
                    overlay=True)
    assert res["done"] == ["walk"] and res["overlays"]["walk"]["frames"] == 14


def test_stage_overlay_finds_frames_named_by_the_detections_meta(tmp_path):
    # detect records its input as "source" in detections/<seq>.json: track --overlay needs no inputs then
    from omnitrack.stages import track as stage

    ws = Workspace(tmp_path / "ws").ensure()
    frames = _frame_folder(tmp_path / "walk")
    _detections(ws, "walk")
    write_json(ws.detections_meta("walk"), {**header("omnitrack-detections-meta"), "centre": list(CENTRE),
                                            "n_frames": 14, "source": str(frames)})
    res = stage.run(ws, TrackConfig(), detections_only=True, overlay=True)
    assert res["overlays"]["walk"]["frames"] == 14 and (ws.overlays_dir / "walk.tracks.mp4").exists()
