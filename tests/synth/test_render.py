"""Renderer geometry: kernel intersections vs a naive ray march, culling invariance, GT vs the camera."""

import math

import numpy as np
import pytest

from omnitrack.camera.presets import get_preset
from omnitrack.config.synth import SynthConfig
from omnitrack.kernels import render as K
from omnitrack.synth import appearance, people, scene as S, sequence
from omnitrack.synth.render import (RayTable, point_in_polar_box, polar_box_of_points, project_world,
                                    render_tables)


def _naive_t(inside, o, d, tmax=10.0, n=20001):
    """First t where the implicit 'inside' test flips, by dense sampling + bisection (the naive reference)."""
    ts = np.linspace(1e-4, tmax, n)
    pts = o + ts[:, None] * d
    ins = inside(pts)
    if not ins.any():
        return -1.0
    k = int(np.argmax(ins))
    lo, hi = ts[k - 1], ts[k]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if inside((o + mid * d)[None])[0]:
            hi = mid
        else:
            lo = mid
    return hi


def _prim_row(p):
    return S.pack([([p], 0, -1)], False)[0]


@pytest.mark.parametrize("kind", ["ellipsoid", "capsule", "cylinder", "box"])
def test_intersections_match_naive_march(kind, rng):
    mat = S.Material((1, 1, 1))
    axes = np.linalg.qr(rng.normal(size=(3, 3)))[0].T
    c = np.array([0.3, -0.2, 1.5])
    if kind == "ellipsoid":
        radii = np.array([0.3, 0.2, 0.5])
        p = S.ellipsoid(c, axes, radii, mat)
        inside = lambda x: np.sum((((x - c) @ axes.T) / radii) ** 2, axis=1) <= 1
    elif kind in ("capsule", "cylinder"):
        a, b, r = c + np.array([-0.3, 0.1, -0.4]), c + np.array([0.2, 0.0, 0.5]), 0.15
        p = S.capsule(a, b, r, mat, flat=kind == "cylinder")

        def inside(x, a=a, b=b, r=r, flat=kind == "cylinder"):
            ba = b - a
            h = ((x - a) @ ba) / (ba @ ba)
            if flat:
                q = x - a - np.outer(h, ba)
                return (np.linalg.norm(q, axis=1) <= r) & (h >= 0) & (h <= 1)
            q = x - a - np.outer(np.clip(h, 0, 1), ba)
            return np.linalg.norm(q, axis=1) <= r
    else:
        half = np.array([0.3, 0.15, 0.45])
        p = S.box(c, half, mat, axes=axes)
        inside = lambda x: np.all(np.abs((x - c) @ axes.T) <= half, axis=1)
    row = _prim_row(p)
    o = np.zeros(3)
    nrm = np.zeros(3)
    loc = np.zeros(2)
    hits = 0
    for _ in range(60):
        target = c + rng.normal(0, 0.35, 3)
        d = target / np.linalg.norm(target)
        t = K._hit_prim(row, o[0], o[1], o[2], d[0], d[1], d[2], nrm, loc)
        tn = _naive_t(inside, o, d, tmax=4.0)
        if tn < 0:
            assert t < 0, f"kernel hit at t={t} where the naive march finds nothing"
        else:
            hits += 1
            assert abs(t - tn) < 2e-3, (t, tn)
            # the normal points back toward the ray origin side
            assert nrm @ d < 1e-9
    assert hits > 10


def _random_points(p, rng, n=300):
    """Random 3-D points on and inside a body part (any kind: ellipsoid, capsule, flat cylinder, box)."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    s = rng.uniform(0, 1, (n, 1)) ** (1 / 3)
    if p.kind == "ellipsoid":
        return np.concatenate([p.a + (u * p.radii) @ p.axes, p.a + (s * u * p.radii) @ p.axes])
    if p.kind == "box":
        c = rng.uniform(-1, 1, (n, 3))
        face = rng.integers(0, 3, n)
        c[np.arange(n), face] = np.sign(c[np.arange(n), face])  # half on the faces
        c = np.concatenate([c, rng.uniform(-1, 1, (n, 3))])
        return p.a + (c * p.radii) @ p.axes
    t = rng.uniform(0, 1, (n, 1))
    if p.kind == "cylinder":
        e = (p.b - p.a) / np.linalg.norm(p.b - p.a)
        v = u - (u @ e)[:, None] * e  # radial directions
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        rad = np.sqrt(rng.uniform(0, 1, (n, 1))) * p.radius
        rad[: n // 2] = p.radius
        t[n // 2:: 2] = np.round(t[n // 2:: 2])  # some on the caps
        return p.a + t * (p.b - p.a) + v * rad
    return p.a + t * (p.b - p.a) + u * p.radius


def _world(size=160, people_n=4, seed=11, frames=3, modality="visible", mount="ceiling", switched=False):
    cam = get_preset("hyperbolic", size, mount, 2.8 if mount == "ceiling" else 1.0)
    spec = dict(name="t", seed=seed, modality=modality, switched=switched, frames=frames, fps=10.0,
                people=people_n)
    return cam, spec


def test_tile_culling_changes_nothing():
    cam, spec = _world(size=128, people_n=5)
    cfg = SynthConfig()
    w = sequence.build_world(spec, cam, cfg)
    prims, n, blobs, _ = S.frame_tables(w.scene, w.bodies, w.poses[1], False)
    room, rm = S.pack_room(w.scene.room, False)
    shade = appearance.shade_params(w.look)
    t1 = RayTable.build(cam, tile=8)
    t2 = RayTable.build(cam, tile=8)
    t2.thalf[t2.thalf >= 0] = 4.0  # a cone wider than the sphere: no tile culling at all
    a = render_tables(t1, prims, n, room, rm, w.scene.lights, shade, blobs)
    b = render_tables(t2, prims, n, room, rm, w.scene.lights, shade, blobs)
    assert np.array_equal(a.pid, b.pid) and np.array_equal(a.obj, b.obj)
    assert np.array_equal(a.unocc, b.unocc)
    np.testing.assert_array_equal(a.img, b.img)
    assert (a.pid >= 0).sum() > 50


@pytest.mark.parametrize("mount", ["ceiling", "floor"])
def test_ground_truth_consistent_with_camera(mount, rng):
    cam, spec = _world(size=160, people_n=5, mount=mount)
    cfg = SynthConfig(min_pixels=5)
    w = sequence.build_world(spec, cam, cfg)
    table = RayTable.build(cam, tile=cfg.tile)
    room, rm = S.pack_room(w.scene.room, False)
    shade = appearance.shade_params(w.look)
    checked = 0
    for f, img, gt, out in sequence.iter_frames(spec, cam, cfg, table):
        by_id = {p.id: p for p in gt}
        parts_list = [people.pose_parts(b, pz) for b, pz in zip(w.bodies, w.poses[f])]
        for k, (body, parts) in enumerate(zip(w.bodies, parts_list)):
            if body.pid not in by_id:
                continue
            box = by_id[body.pid]
            # random 3-D points of the body (surface, by random directions, and interior)
            pts = [_random_points(p, rng) for p in parts]
            pix = project_world(cam, np.concatenate(pts))
            pix = pix[np.all(np.isfinite(pix), axis=1)]
            # the box bounds what the image shows: every body point imaged inside the annulus, and nothing beyond it
            pix = pix[cam.in_annulus(pix)]
            inside = point_in_polar_box(pix, box.polar, cam.centre)
            assert inside.all(), f"frame {f} person {body.pid}: {np.count_nonzero(~inside)} points outside the box"
            assert cam.annulus[0] - 1e-9 <= box.r_in < box.r_out <= cam.annulus[1] + 1e-9
            # visibility from the id buffer; the unoccluded count equals a render of this person alone
            vis_px = int(np.count_nonzero(out.pid == k))
            alone = render_tables(table, S.pack([(S.person_prims(body, parts), 0, 0)], False), 1, room, rm,
                                  w.scene.lights, shade, np.zeros((0, 3)))
            n_alone = int(np.count_nonzero(alone.pid == 0))
            assert n_alone == out.unocc[k]
            assert box.visibility == pytest.approx(vis_px / n_alone, abs=1e-6)
            # every pixel of the person lies inside its box
            yy, xx = np.nonzero(alone.pid == 0)
            assert point_in_polar_box(np.stack([xx, yy], 1).astype(float), box.polar, cam.centre, tol=0.75).all()
            checked += 1
    assert checked >= 6


def test_marker_lands_on_projected_pixel():
    cam = get_preset("parabolic", 480, "ceiling", 2.8)
    cfg = SynthConfig()
    spec = dict(name="m", seed=3, modality="visible", switched=False, frames=1, fps=10.0, people=0)
    w = sequence.build_world(spec, cam, cfg)
    table = RayTable.build(cam)
    room, rm = S.pack_room(w.scene.room, False)
    for X in ([1.2, 0.4, 0.05], [-0.7, -1.6, 1.0], [2.0, -0.3, 0.6]):
        X = np.asarray(X)
        marker = S.ellipsoid(X, np.eye(3), np.full(3, 0.05), S.Material((1.0, 0.0, 0.0)))
        prims = S.pack([([marker], 99, -1)], False)
        out = render_tables(table, prims, 0, room, rm, w.scene.lights, appearance.shade_params(w.look),
                            np.zeros((0, 3)))
        yy, xx = np.nonzero(out.obj == 99)
        assert len(xx) >= 9
        centroid = np.array([xx.mean(), yy.mean()])
        expect = project_world(cam, X[None])[0]
        assert np.linalg.norm(centroid - expect) <= 0.5, (centroid, expect)


def test_polar_box_wraps_and_encloses_centre():
    c = (50.0, 50.0)
    # points on both sides of the θ = 0 seam
    a = np.array([-0.2, -0.1, 0.05, 0.15])
    pts = np.stack([c[0] + 30 * np.cos(a), c[1] + 30 * np.sin(a)], 1)
    th, dth, rin, rout = polar_box_of_points(pts, c, margin_px=0.0)
    assert dth == pytest.approx(0.35)
    assert math.cos(th - (-0.025)) == pytest.approx(1.0)
    ring = np.stack([c[0] + 5 * np.cos(np.linspace(0, 6.2, 40)), c[1] + 5 * np.sin(np.linspace(0, 6.2, 40))], 1)
    box = polar_box_of_points(ring, c)
    assert box[1] == pytest.approx(2 * math.pi) and box[2] == 0.0
    assert polar_box_of_points(np.full((3, 2), np.nan), c) is None
