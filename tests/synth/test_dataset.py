"""Datasets: reproducibility, seeds, layout, polarity, boards, config validation."""

import hashlib
import json

import numpy as np
import pytest

from omnitrack.camera import load
from omnitrack.camera.presets import get_preset
from omnitrack.config.synth import SynthConfig
from omnitrack.errors import ConfigError, InputDataError
from omnitrack.io.annotations import Annotations
from omnitrack.stages.synth import run
from omnitrack.synth.dataset import make_specs
from omnitrack.synth.render import point_in_polar_box
from omnitrack.workspace import read_yaml

TINY = dict(sequences=1, frames=3, size=96, write_video=False)


def _digests(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != "preview.png"}


def test_same_seed_identical_files_different_seed_different_content(tmp_path):
    cfg = SynthConfig(preset="visible", seed=5, **TINY)
    a = run(None, cfg, tmp_path / "a", progress=False)
    b = run(None, cfg, tmp_path / "b", progress=False, jobs=2)
    da, db = _digests(a), _digests(b)
    assert da == db and any(k.endswith(".png") for k in da)
    c = run(None, cfg, tmp_path / "c", seed=6, progress=False)
    sa = read_yaml(a / "dataset.yaml", "omnitrack-dataset")["sequences"]
    sc = read_yaml(c / "dataset.yaml", "omnitrack-dataset")["sequences"]
    assert [s["seed"] for s in sa] != [s["seed"] for s in sc]
    fa = (a / "frames" / sa[0]["name"] / "000000.png").read_bytes()
    fc = (c / "frames" / sc[0]["name"] / "000000.png").read_bytes()
    assert fa != fc
    # train and test of one dataset differ in seed, hence in people and layout
    assert len({s["seed"] for s in sa}) == len(sa) == 2
    assert {s["split"] for s in sa} == {"train", "test"}


def test_different_seeds_give_different_people_paths_layouts():
    from omnitrack.synth.sequence import build_world

    cam = get_preset("hyperbolic", 96, "ceiling", 2.8)
    spec = dict(name="x", seed=1, modality="visible", switched=False, frames=20, fps=10.0, people=3)
    w1 = build_world(spec, cam, SynthConfig())
    w1b = build_world(spec, cam, SynthConfig())
    w2 = build_world({**spec, "seed": 2}, cam, SynthConfig())
    assert [b.height for b in w1.bodies] == [b.height for b in w1b.bodies]
    assert [b.height for b in w1.bodies] != [b.height for b in w2.bodies]
    assert not np.allclose(w1.scene.room.bounds, w2.scene.room.bounds)
    p1 = np.array([[p.x, p.y] for p in w1.poses[-1]])
    p2 = np.array([[p.x, p.y] for p in w2.poses[-1]])
    assert not np.allclose(p1, p2)
    for b in w1.bodies + w2.bodies:
        assert 1.5 <= b.height <= 1.95


def test_layout_annotations_and_camera(tmp_path):
    out = run(None, SynthConfig(preset="demo", frames=4, size=128, sequences=1), tmp_path / "d", progress=False,
              preview=True)
    meta = read_yaml(out / "dataset.yaml", "omnitrack-dataset")
    assert meta["preset"] == "demo" and meta["camera"] == "camera.yaml"
    cam = load(out / "camera.yaml")
    assert cam.image_size == (128, 128)
    for s in meta["sequences"]:
        assert (out / s["video"]).stat().st_size > 0
        assert len(list((out / s["frames_dir"]).glob("*.png"))) == 4
        ann = Annotations.load(out / s["annotations"])
        assert len(ann.frames) == 4 and tuple(ann.centre) == tuple(cam.centre)
        for f in ann.frames:
            for p in f.people:
                assert 0.0 <= p.visibility <= 1.0 and p.rbox is not None and p.world[2] == 0.0
    assert (out / "preview.png").stat().st_size > 1000


def test_thermal_polarity_switch_inverts_contrast(tmp_path):
    import cv2

    cfg = SynthConfig(preset="thermal", sequences=6, frames=2, size=160, write_video=False, people=(4, 4),
                      polarity_fraction=0.5, blur=(0.0, 0.0), noise=(0.0, 0.0), seed=3)
    out = run(None, cfg, tmp_path / "t", progress=False, split=False)
    meta = read_yaml(out / "dataset.yaml", "omnitrack-dataset")
    seen = set()
    for s in meta["sequences"]:
        ann = Annotations.load(out / s["annotations"])
        cam = load(out / s["camera"])
        ins, outs = [], []
        for f in ann.frames:
            if not f.people:
                continue
            img = cv2.imread(str(out / s["frames_dir"] / f"{f.frame:06d}.png"), cv2.IMREAD_GRAYSCALE)
            yy, xx = np.mgrid[0:160, 0:160]
            pix = np.stack([xx.ravel(), yy.ravel()], 1).astype(float)
            valid = cam.in_annulus(pix)
            inbox = np.zeros(len(pix), bool)
            for p in f.people:
                inbox |= point_in_polar_box(pix, p.polar, cam.centre)
            ins.append(img.ravel()[inbox & valid].mean())
            outs.append(img.ravel()[~inbox & valid].mean())
        if not ins:
            continue
        diff = np.mean(ins) - np.mean(outs)
        seen.add(s["switched"])
        if s["switched"]:
            assert diff < -3, (s["name"], diff)
        else:
            assert diff > 3, (s["name"], diff)
    assert seen == {True, False}


def test_boards_detectable_with_true_corners(tmp_path):
    import cv2

    cfg = SynthConfig(preset="boards", boards=3, size=480)
    out = run(None, cfg, tmp_path / "b", progress=False)
    corners = json.loads((out / "boards" / "corners.json").read_text())
    boards = json.loads((out / "boards" / "boards.json").read_text())
    assert corners["format"] == "omnitrack-corners" and boards["format"] == "omnitrack-boards"
    cam = load(out / "boards" / "camera.yaml")
    found = 0
    for v, e in zip(corners["views"], boards["views"]):
        # the extrinsics reproduce the corner pixels through the camera
        R, t = np.array(e["R"]), np.array(e["tvec"])
        X = np.array(v["object_points"])
        if len(X):
            np.testing.assert_allclose(cam.project(X @ R.T + t), v["image_points"], atol=1e-6)
        if not v["complete"]:
            continue
        g = cv2.imread(str(out / "boards" / v["image"]), cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCornersSB(g, tuple(corners["pattern"]))
        if ok:
            d = np.linalg.norm(c.reshape(-1, 1, 2) - np.array(v["image_points"])[None], axis=2).min(axis=1)
            assert d.max() < 1.0
            found += 1
    assert found >= 1


def test_user_camera_and_errors(tmp_path):
    cam = get_preset("fisheye", 96, "floor", 1.0)
    cam.save(tmp_path / "rig.yaml")
    out = run(None, SynthConfig(preset="visible", **TINY), tmp_path / "u", camera=tmp_path / "rig.yaml",
              progress=False, split=False)
    meta = read_yaml(out / "dataset.yaml", "omnitrack-dataset")
    assert [s["camera_preset"] for s in meta["sequences"]] == ["user"]
    assert load(out / "camera.yaml") == cam
    get_preset("fisheye", 96, "floor", None).save(tmp_path / "noh.yaml")
    with pytest.raises(InputDataError, match="height_m"):
        run(None, SynthConfig(**TINY), tmp_path / "v", camera=tmp_path / "noh.yaml", progress=False)
    with pytest.raises(ConfigError, match="synth.preset"):
        SynthConfig(preset="bogus")
    with pytest.raises(ConfigError, match="synth.people"):
        SynthConfig(people=(5, 2))


def test_mixed_preset_uses_several_rigs():
    specs = make_specs(SynthConfig(preset="mixed", seed=1))
    assert len({(s["camera_preset"], s["mount"]) for s in specs}) >= 3
    assert {s["modality"] for s in specs} == {"visible", "thermal"}
    assert {s["size"] for s in specs} == {640, 1024}


def test_rendered_board_corners_sit_on_the_listed_corners(tmp_path):
    """The printed face of a rendered board lies on the plane of the corners listed in corners.json: detected
    corners agree with them to sub-pixel accuracy, with no systematic offset. (The board is a thin box; when it was
    centred on the corner plane, the face towards the camera sat 2 mm nearer and close boards showed a parallax of
    0.4-0.7 px: seed 1, views 1 and 9 had mean offsets (0.72, -0.38) and (0.53, 0.40) px.)"""
    from omnitrack.camera.calibrate.corners import detect_corners, read_grey

    out = run(None, SynthConfig(preset="boards", seed=1), tmp_path / "b", progress=False)
    corners = json.loads((out / "boards" / "corners.json").read_text())
    checked = 0
    for v in corners["views"]:
        if not v["complete"]:
            continue
        pts, how = detect_corners(read_grey(out / "boards" / v["image"]), tuple(corners["pattern"]))
        if pts is None:
            continue
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        truth = np.array(v["image_points"])
        j = np.linalg.norm(pts[:, None] - truth[None], axis=2).argmin(axis=1)
        d = pts - truth[j]
        assert len(set(j.tolist())) == len(j)  # one detected corner per listed corner
        assert np.linalg.norm(d.mean(axis=0)) < 0.15, (v["image"], d.mean(axis=0))
        assert np.median(np.linalg.norm(d, axis=1)) < 0.25, (v["image"], np.median(np.linalg.norm(d, axis=1)))
        checked += 1
    assert checked >= 2


def test_demo_trains_on_crowded_rooms_and_tests_on_its_own_range():
    """The demo preset's visible training rooms hold 6-12 people, its thermal training rooms 3-7 and every test room
    2-5 ("train_people_<modality>" overrides "people" for the train split only); a user's synth.people applies to
    every sequence."""
    specs = make_specs(SynthConfig(preset="demo", seed=0))
    train_vis = [s["people"] for s in specs if s["split"] == "train" and s["modality"] == "visible"]
    train_th = [s["people"] for s in specs if s["split"] == "train" and s["modality"] == "thermal"]
    test = [s["people"] for s in specs if s["split"] == "test"]
    assert len(train_vis) == 4 and all(6 <= n <= 12 for n in train_vis)
    assert len(train_th) == 2 and all(3 <= n <= 7 for n in train_th)
    assert len(test) == 4 and all(2 <= n <= 5 for n in test)
    user = make_specs(SynthConfig(preset="demo", seed=0, people=(1, 2)))
    assert all(1 <= s["people"] <= 2 for s in user)
