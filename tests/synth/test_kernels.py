"""Kernel-level checks: JIT-off agreement, noise statistics, tile cones, people outside the view."""

import os
import subprocess
import sys
import textwrap

import numpy as np

from omnitrack.camera.presets import get_preset
from omnitrack.config.synth import SynthConfig
from omnitrack.kernels import render as K
from omnitrack.synth import people, sequence
from omnitrack.synth.render import RayTable

_SCRIPT = textwrap.dedent("""
    import sys, numpy as np
    from omnitrack.camera.presets import get_preset
    from omnitrack.config.synth import SynthConfig
    from omnitrack.synth import appearance, scene as S, sequence
    from omnitrack.synth.render import RayTable, render_tables
    cam = get_preset("hyperbolic", 40, "ceiling", 2.8)
    spec = dict(name="j", seed=4, modality="visible", switched=False, frames=1, fps=10.0, people=3)
    w = sequence.build_world(spec, cam, SynthConfig())
    room, rm = S.pack_room(w.scene.room, False)
    prims, n, blobs, _ = S.frame_tables(w.scene, w.bodies, w.poses[0], False)
    rm[:, 6] = 0  # flat room textures: the tile hash wraps differently in pure Python
    out = render_tables(RayTable.build(cam, tile=8), prims, n, room, rm, w.scene.lights,
                        appearance.shade_params(w.look), blobs)
    np.savez(sys.argv[1], pid=out.pid, obj=out.obj, depth=out.depth, img=out.img, unocc=out.unocc)
""")


def test_kernel_jit_off_matches_jit(tmp_path):
    env = dict(os.environ)
    res = {}
    for flag in ("0", "1"):
        env["NUMBA_DISABLE_JIT"] = flag
        path = tmp_path / f"r{flag}.npz"
        subprocess.run([sys.executable, "-c", _SCRIPT, str(path)], check=True, env=env, timeout=300)
        res[flag] = np.load(path)
    a, b = res["0"], res["1"]
    assert np.array_equal(a["pid"], b["pid"]) and np.array_equal(a["obj"], b["obj"])
    assert np.array_equal(a["unocc"], b["unocc"])
    np.testing.assert_allclose(a["depth"], b["depth"], rtol=1e-6)
    np.testing.assert_allclose(a["img"], b["img"], rtol=1e-5, atol=1e-6)


def test_quantize_noise_statistics_and_determinism():
    val = np.full((200, 200, 3), 0.5, np.float32)
    out1 = np.empty((200, 200, 3), np.uint8)
    out2 = np.empty_like(out1)
    out3 = np.empty_like(out1)
    K.quantize(val, 123, 0.02, np.zeros(200), 0.0, out1)
    K.quantize(val, 123, 0.02, np.zeros(200), 0.0, out2)
    K.quantize(val, 124, 0.02, np.zeros(200), 0.0, out3)
    assert np.array_equal(out1, out2) and not np.array_equal(out1, out3)
    g = out1[..., 0].astype(float)
    assert abs(g.mean() - 0.5 * 255) < 0.3
    assert abs(g.std() - 0.02 * 255) < 0.3
    # neighbouring pixels are uncorrelated
    assert abs(np.corrcoef(g[:, :-1].ravel(), g[:, 1:].ravel())[0, 1]) < 0.03
    # channels equal without chroma noise; BGR order: channel 2 carries the red input
    assert np.array_equal(out1[..., 0], out1[..., 2])
    val[..., 0] = 1.0
    K.quantize(val, 1, 0.0, np.zeros(200), 0.0, out1)
    assert out1[0, 0, 2] == 255 and out1[0, 0, 0] == 128


def test_tile_cones_contain_their_rays():
    cam = get_preset("fisheye", 64, "ceiling", 2.8)
    t = RayTable.build(cam, tile=8)
    for ti in range(t.thalf.shape[0]):
        for tj in range(t.thalf.shape[1]):
            v = t.valid[ti * 8:(ti + 1) * 8, tj * 8:(tj + 1) * 8]
            if not v.any():
                assert t.thalf[ti, tj] < 0
                continue
            r = t.rays[ti * 8:(ti + 1) * 8, tj * 8:(tj + 1) * 8][v]
            ang = np.arccos(np.clip(r @ t.tdirs[ti, tj], -1, 1))
            assert ang.max() <= t.thalf[ti, tj]


def test_people_outside_the_room_or_view_are_omitted():
    from omnitrack.synth import appearance, scene as S
    from omnitrack.synth.render import render_tables

    cam = get_preset("hyperbolic", 96, "ceiling", 2.8)
    cfg = SynthConfig()
    spec = dict(name="o", seed=2, modality="visible", switched=False, frames=1, fps=10.0, people=0)
    w = sequence.build_world(spec, cam, cfg)
    b = w.scene.room.bounds
    body = people.random_body(np.random.default_rng(0), 1)
    outside = people.pose_parts(body, people.Pose(b[1] + 1.0, 0.0, 0.0, 1.0, 0.0))  # behind a wall
    inside = people.pose_parts(body, people.Pose(1.2, 0.5, 1.0, 1.0, 0.0))
    room, rm = S.pack_room(w.scene.room, False)
    groups = [(S.person_prims(body, outside), 0, 0), (S.person_prims(body, inside), 1, 1)]
    out = render_tables(RayTable.build(cam), S.pack(groups, False), 2, room, rm, w.scene.lights,
                        appearance.shade_params(w.look), np.zeros((0, 3)))
    assert out.unocc[0] == 0 and out.unocc[1] > 10
    # a person projecting (almost) entirely outside the annulus: no box
    body_low = people.pose_parts(body, people.Pose(0.0, 0.0, 0.0, 0.0, 0.0))  # right under the camera
    boxes = sequence.people_boxes(cam, [body_low, inside], cfg.min_in_annulus)
    assert boxes[1][0] is not None and boxes[1][1] > 0.9
    assert boxes[0][1] < 1.0


def test_cross_paths_enter_and_leave_the_room():
    cam = get_preset("hyperbolic", 96, "ceiling", 2.8)
    rng = np.random.default_rng(5)
    spec = dict(name="c", seed=9, modality="visible", switched=False, frames=1, fps=10.0, people=0)
    w = sequence.build_world(spec, cam, SynthConfig())
    b = w.scene.room.bounds
    exits = sequence.room_exits(rng, w.scene.room, w.scene.objects)
    plan = people.plan_path(rng, "cross", np.array([-b[0], -b[2]]), 3.0, 40.0, [], exits)
    poses = people.simulate_path(rng, plan, 400, 10.0, 1.3)
    inside = np.array([(b[0] < p.x < b[1]) and (b[2] < p.y < b[3]) for p in poses])
    assert not inside[0] and inside.any() and not inside[-1]
