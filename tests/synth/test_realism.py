"""Realism additions: clothing/accessory parts stay inside the ground truth, shadows/lights never touch the id
buffers, new textures and camera degradations do what they say, and the draws span their ranges under a seed."""

import numpy as np
import pytest

from omnitrack.camera.presets import get_preset
from omnitrack.config.synth import SynthConfig
from omnitrack.kernels import render as K
from omnitrack.synth import appearance, people, scene as S, sequence
from omnitrack.synth.render import RayTable, point_in_polar_box, polar_box_of_points, project_world, render_tables

from .test_render import _random_points


def _body(**kw):
    b = people.random_body(np.random.default_rng(4), 1)
    for k, v in kw.items():
        setattr(b, k, v)
    return b


@pytest.mark.parametrize("outfit,hair,arms,bag", [("coat", "hat", "phone", "backpack"),
                                                  ("dress", "long", "carry", "shoulder"),
                                                  ("skirt", "bun", "swing", "hand"),
                                                  ("plain", "big", "sides", "none")])
def test_accessories_are_part_of_the_person_and_inside_the_box(outfit, hair, arms, bag, rng):
    cam = get_preset("fisheye", 200, "ceiling", 2.6)
    world = sequence.build_world(dict(name="a", seed=1, modality="visible", switched=False, frames=1, fps=10.0,
                                      people=0), cam, SynthConfig())
    body = _body(outfit=outfit, hair_style=hair, arms=arms, bag=bag, bend=0.5)
    table = RayTable.build(cam, tile=8)
    room, rm = S.pack_room(world.scene.room, False)
    names = set()
    for pose in (people.Pose(1.1, 0.4, 0.3, 1.2, 0.7), people.Pose(-0.8, -1.3, 2.5, 0.0, 2.0)):
        parts = people.pose_parts(body, pose)
        names |= {p.name for p in parts}
        prims = S.person_prims(body, parts)
        assert len(prims) == len(parts)
        box = sequence.people_boxes(cam, [parts], 0.25)[0][0]
        assert box is not None
        pix = project_world(cam, np.concatenate([_random_points(p, rng) for p in parts]))
        pix = pix[np.all(np.isfinite(pix), axis=1)]
        assert point_in_polar_box(pix, box, cam.centre).all()
        out = render_tables(table, S.pack([(prims, 0, 0)], False), 1, room, rm, world.scene.lights,
                            S.scene_shade(world.scene, world.look), np.zeros((0, 6)))
        yy, xx = np.nonzero(out.pid == 0)
        assert len(xx) > 20
        assert point_in_polar_box(np.stack([xx, yy], 1).astype(float), box, cam.centre, tol=0.75).all()
    expect = {"coat": {"coat"}, "dress": {"skirt"}, "skirt": {"skirt"}, "plain": set()}[outfit]
    expect |= {"hat": {"hat", "hat_brim"}, "long": {"hair"}, "bun": {"hair"}, "big": {"hair"}}[hair]
    expect |= {"phone": {"phone"}, "carry": {"item"}, "swing": set(), "sides": set()}[arms]
    expect |= {"backpack": {"backpack"}, "shoulder": {"bag", "strap"}, "hand": {"bag"}, "none": set()}[bag]
    assert expect <= names and set(people.PARTS) <= names


def test_shadows_lights_and_sun_never_change_ids_or_visibility():
    cam = get_preset("hyperbolic", 160, "ceiling", 2.8)
    spec = dict(name="s", seed=21, modality="visible", switched=False, frames=2, fps=10.0, people=6)
    w = sequence.build_world(spec, cam, SynthConfig())
    w.scene.sun = np.array([0.6, 0.3, 0.74, 0.8])
    w.scene.shadow = 0.9
    w.scene.patches = [(1.0, 0.5, 0.5, 1.5, 0.0, -1.0)]
    prims, n, blobs, _ = S.frame_tables(w.scene, w.bodies, w.poses[1], False)
    assert (blobs[:, 3:5] != 0).any() and (blobs[:, 5] < 0).any()  # cast shadows and a sunlight patch
    table = RayTable.build(cam, tile=8)
    room, rm = S.pack_room(w.scene.room, False)
    lit = render_tables(table, prims, n, room, rm, w.scene.lights, S.scene_shade(w.scene, w.look), blobs)
    dark = render_tables(table, prims, n, room, rm, np.zeros((0, 8)), appearance.shade_params(w.look),
                         np.zeros((0, 6)))
    assert np.array_equal(lit.pid, dark.pid) and np.array_equal(lit.obj, dark.obj)
    assert np.array_equal(lit.unocc, dark.unocc) and np.array_equal(lit.depth, dark.depth)
    assert not np.allclose(lit.img, dark.img)
    # the shadows darken only the floor (and floor-level clutter), never a person
    no_blob = render_tables(table, prims, n, room, rm, w.scene.lights, S.scene_shade(w.scene, w.look),
                            np.zeros((0, 6)))
    person = lit.pid >= 0
    np.testing.assert_array_equal(lit.img[person], no_blob.img[person])
    assert not np.array_equal(lit.img[~person], no_blob.img[~person])


def test_spotlight_lights_a_pool_under_it():
    cam = get_preset("fisheye", 128, "ceiling", 2.8)
    w = sequence.build_world(dict(name="l", seed=2, modality="visible", switched=False, frames=1, fps=10.0,
                                  people=0), cam, SynthConfig(clutter=(0, 0)))
    room, rm = S.pack_room(w.scene.room, False)
    rm[:, 6] = K.TEX_FLAT
    table = RayTable.build(cam)
    spot = np.array([[1.0, 0.0, 2.7, 2.0, 0.0, 0.0, -1.0, 30.0]])
    out = render_tables(table, np.zeros((0, K.NCOL)), 0, room, rm, spot, np.array([0.0, 0.0, 3.0, 0.0]),
                        np.zeros((0, 6)))
    under = project_world(cam, np.array([[1.0, 0.0, 0.0]]))[0]
    away = project_world(cam, np.array([[-1.0, 0.0, 0.0]]))[0]
    v = lambda p: float(out.img[int(round(p[1])), int(round(p[0]))].mean())  # noqa: E731
    assert v(under) > 0.02 and v(away) == pytest.approx(0.0, abs=1e-9)


def _tex(tex, p1, p2, pts, normal=(0.0, 0.0, 1.0)):
    ntex = np.random.default_rng(0).uniform(0, 1, (128, 128))
    out = np.zeros(3)
    vals = []
    for x, y, z in pts:
        K._texture(tex, p1, p2, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, x, y, z, 0.0, 0.0, 0.0, 0.0,
                   np.asarray(normal, float), ntex, out)
        vals.append(out[0])
    return np.array(vals)


def test_plane_textures_have_structure():
    g = np.linspace(0.0, 1.0, 200)
    h = np.random.default_rng(0).uniform(0.0, 1.0, 20)  # rows off the texture's own grid
    floor = [(x, y, 0.0) for x in g for y in h]
    wall = [(0.0, y, z) for y in g for z in h]
    text = _tex(K.TEX_TEXT, 0.05, 0.5, wall, normal=(1.0, 0.0, 0.0))
    assert 0.05 < (text == 1.0).mean() < 0.6 and ((text == 0.0) | (text == 1.0)).all()
    planks = _tex(K.TEX_PLANKS, 0.1, 0.0, floor)
    assert (planks == 1.0).any() and planks.std() > 0.05  # seams and per-plank tones
    checks = _tex(K.TEX_CHECKS, 0.1, 0.8, floor)
    assert set(np.round(checks, 6)) == {0.0, 0.8}
    carpet = _tex(K.TEX_CARPET, 0.01, 1.0, floor)
    assert carpet.std() > 0.05 and np.abs(np.diff(carpet)).mean() > 0.05  # high-frequency speckle
    prt = _tex(K.TEX_PRINT, 0.05, 0.5, [(x, 0.3, z) for x in g for z in h])
    assert 0.2 < prt.mean() < 0.8


def test_new_degradations_do_what_they_say():
    cam = get_preset("hyperbolic", 128, "ceiling", 3.0)
    radiance = np.random.default_rng(0).uniform(0.2, 0.8, (128, 128, 3)).astype(np.float32)
    valid = np.ones((128, 128), bool)
    look = appearance.random_look(np.random.default_rng(1), "visible", False,
                                  SynthConfig(noise=(0.01, 0.01), blur=(0.0, 0.0), vignetting=(0.0, 0.0)))

    def fin(**kw):
        return appearance.finish(radiance, valid, look, cam, np.random.default_rng(2),
                                 appearance.Degrade(**kw)).astype(float)

    ref = fin()
    # motion blur along x smooths horizontal differences far more than vertical ones
    mb = fin(motion=(7.0, 0.0))
    dx = lambda im: np.abs(np.diff(im[20:100, 20:100, 1], axis=1)).mean()  # noqa: E731
    dy = lambda im: np.abs(np.diff(im[20:100, 20:100, 1], axis=0)).mean()  # noqa: E731
    assert dx(mb) < 0.3 * dx(ref) and dx(mb) < 0.6 * dy(mb)
    vert = fin(motion=(7.0, np.pi / 2))
    assert dy(vert) < 0.6 * dx(vert)
    assert fin(exposure=1.8).mean() > ref.mean() + 20 and fin(exposure=0.5).mean() < ref.mean() - 20
    over = fin(exposure=3.0)
    assert (over >= 254).mean() > 0.5  # clipped highlights
    c = fin(cast=(1.2, 1.0, 0.8))  # BGR output: channel 2 = red
    assert c[..., 2].mean() > ref[..., 2].mean() + 5 and c[..., 0].mean() < ref[..., 0].mean() - 5
    clean = fin(noise_gain=0.0)
    assert np.std(fin(noise_gain=3.0) - clean) > 2.5 * np.std(ref - clean) > 0
    ca = fin(chroma_ab=3.0)
    assert np.array_equal(ca[..., 1], ref[..., 1]) and not np.array_equal(ca[..., 2], ref[..., 2])
    k = appearance.motion_kernel(5.0, 0.7)
    assert k.sum() == pytest.approx(1.0) and (k >= 0).all()


def test_people_variety_spans_the_ranges_and_is_seeded():
    rng = np.random.default_rng(3)
    bodies = [people.random_body(rng, k, t_bg=20.0) for k in range(300)]
    assert {b.outfit for b in bodies} == set(people.OUTFITS)
    assert {b.hair_style for b in bodies} == set(people.HAIR_STYLES)
    assert {b.arms for b in bodies} == set(people.ARM_STYLES)
    assert {b.bag for b in bodies} == set(people.BAGS)
    assert any(b.bend > 0 for b in bodies)
    # some people are barely warmer than the background; faces are always warmer than the clothing
    assert any(abs(b.temp_cloth - 20.0) < 3.0 for b in bodies)
    assert all(b.temp_skin > b.temp_cloth for b in bodies)
    # dark clothing is common
    assert np.mean([np.mean(b.top) < 0.2 for b in bodies]) > 0.2
    again = [people.random_body(np.random.default_rng(3), 0, t_bg=20.0)]
    first = people.random_body(np.random.default_rng(3), 0, t_bg=20.0)
    assert again[0].outfit == first.outfit and np.array_equal(again[0].top, first.top)


def test_rooms_and_clutter_span_kinds():
    kinds, floors = set(), set()
    for seed in range(40):
        rng = np.random.default_rng(seed)
        room = S.random_room(rng, 2.8, "ceiling", 20.0)
        floors.add(int(room.floor.tex))
        kinds |= {o.kind for o in S.random_clutter(rng, room, 15, 20.0)}
    assert {K.TEX_TILES, K.TEX_CARPET, K.TEX_PLANKS, K.TEX_NOISE, K.TEX_CHECKS} <= floors
    assert {"desk", "shelf", "counter", "mat", "marking", "screen", "boxes", "poster"} <= kinds


def test_polar_box_of_box_part_matches_dense_reference():
    cam = get_preset("parabolic", 300, "ceiling", 2.8)
    axes = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0].T
    part = people.Part("backpack", "box", np.array([1.2, -0.4, 1.2]), axes=axes, radii=np.array([0.08, 0.15, 0.2]))
    box = polar_box_of_points(project_world(cam, people.surface_samples([part])), cam.centre)
    g = np.linspace(-1, 1, 41)
    dense = np.stack(np.meshgrid(g, g, g), -1).reshape(-1, 3)
    ref = project_world(cam, part.a + (dense * part.radii) @ part.axes)
    assert point_in_polar_box(ref, box, cam.centre).all()
