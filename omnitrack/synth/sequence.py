"""One synthetic sequence: a pure function of (spec, camera, config) — the scene, people, paths and look are drawn
from ``spec["seed"]`` only, so sequences render independently (``--jobs N``) and reproducibly.

Ground truth per frame and person (DESIGN §4):
- **polar box**: the tight annular sector about the camera centre containing the projection (``CameraModel.project``)
  of dense samples of every body part's *surface* (visible and occluded alike), widened by 0.5 px; the projection
  of any 3-D point of the body lies inside it (the image of a solid is the image of its surface). The body includes
  everything the person wears or carries: hair, hat, coat, skirt, hands, backpack, bags (and strap), carried
  folder/box, phone; floor shadows and sunlight patches are shading only and never enter any buffer but the image;
- **visibility**: pixels whose nearest surface is this person ÷ pixels whose ray hits this person at all (the
  kernel counts both in one pass, so occlusion by people and clutter counts);
- **world**: the feet position (x, y, 0) in metres in the world frame of :mod:`omnitrack.synth.render`;
- a person's box bounds the part of the body imaged inside the annulus (a low rig cuts legs off at the rim);
- people with fewer than ``min_pixels`` unoccluded pixels or less than ``min_in_annulus`` of their body inside the
  annulus are left out; fully occluded people stay, with visibility 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from .. import geometry
from ..io.annotations import Annotations, FrameAnnotation, PersonBox
from . import appearance, people, scene as S
from .render import RayTable, noise_texture, polar_box_of_points, project_world, render_tables


@dataclass
class SequenceWorld:
    spec: dict
    scene: S.Scene
    bodies: list
    poses: list  # [frame][person] Pose
    look: appearance.Look
    behaviours: list


def visible_floor_radius(camera) -> float:
    """Horizontal radius (m) of the floor ring a person can stand in and be seen (head or feet in the annulus)."""
    h = float(camera.height_m)
    ang = float(np.asarray(camera.ray_angle(np.array([camera.annulus[1]]))).ravel()[0])
    if camera.mount == "ceiling":
        # feet on the floor at angle ang from the downward axis; heads reach further
        if ang >= math.pi / 2 - 0.05:
            return 8.0
        return min(8.0, h * math.tan(ang) + 0.5)
    # floor mount: the head (≈1.7 m) at angle ang from the upward axis (feet only beyond 90°)
    dz = max(1.7 - h, 0.3)
    if ang >= math.pi / 2 - 0.05:
        return 8.0
    return min(8.0, dz * math.tan(ang) + 0.5)


def room_exits(rng: np.random.Generator, room, objects) -> list[tuple[float, float, float, float]]:
    """Wall openings people enter and leave by: the doors, else two random points on the walls; (x, y, nx, ny)
    with the outward wall normal."""
    b = room.bounds
    pts = [(ob.prims[0].a[0], ob.prims[0].a[1]) for ob in objects if ob.kind == "door"]
    while len(pts) < 2:
        side = int(rng.integers(4))
        if side < 2:
            pts.append((b[side], rng.uniform(b[2] + 0.8, b[3] - 0.8)))
        else:
            pts.append((rng.uniform(b[0] + 0.8, b[1] - 0.8), b[side]))
    out = []
    for x, y in pts:
        d = [abs(x - b[0]), abs(x - b[1]), abs(y - b[2]), abs(y - b[3])]
        k = int(np.argmin(d))
        n = [(-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0)][k]
        wx = b[k] if k < 2 else x
        wy = b[k] if k >= 2 else y
        out.append((float(wx), float(wy), n[0], n[1]))
    return out


def build_world(spec: dict, camera, cfg) -> SequenceWorld:
    rng = np.random.default_rng(int(spec["seed"]))
    thermal = spec["modality"] == "thermal"
    look = appearance.random_look(rng, spec["modality"], bool(spec.get("switched", False)), cfg)
    room = S.random_room(rng, float(camera.height_m), camera.mount, look.t_bg)
    clo, chi = spec.get("clutter") or cfg.clutter  # a preset may ask for busier rooms
    n_clutter = int(rng.integers(clo, chi + 1))
    objects = S.random_clutter(rng, room, n_clutter, look.t_bg)
    lights = S.random_lights(rng, room) if not thermal else np.zeros((0, 8))
    sc = S.Scene(room, objects, lights, look.ambient, look.falloff, np.array([0.0, 0.0, camera.height_m]))
    if not thermal:
        sc.sun, sc.patches, sc.shadow = S.random_sun(rng, room)
    n_frames = int(spec["frames"])
    fps = float(spec["fps"])
    view_r = visible_floor_radius(camera)
    b = room.bounds
    half = np.array([min(-b[0], b[1]), min(-b[2], b[3])])
    keep = [ob.footprint for ob in objects if ob.footprint[2] > 0]
    # nobody walks through the camera's own stand (floor rig) or right under a low ceiling rig
    keep.append((0.0, 0.0, 0.9 if camera.mount == "floor" else 0.15))
    exits = room_exits(rng, room, objects)
    n_people = int(spec["people"])
    bodies, poses, behaviours = [], [], []
    for k in range(n_people):
        body = people.random_body(rng, k + 1, t_bg=look.t_bg if thermal else None)
        r = rng.random()
        if r < cfg.rapid_fraction:
            beh = "rush"
        else:
            beh = str(rng.choice(["wander", "wander", "orbit", "seam", "cross", "stand"]))
        plan = people.plan_path(rng, beh, half, min(view_r, float(half.min())), n_frames / fps, keep, exits)
        poses.append(people.simulate_path(rng, plan, n_frames, fps, stride=0.75 * body.height))
        bodies.append(body)
        behaviours.append(beh)
    per_frame = [[poses[k][f] for k in range(n_people)] for f in range(n_frames)]
    return SequenceWorld(spec, sc, bodies, per_frame, look, behaviours)


def people_boxes(camera, parts_list, in_annulus_min: float):
    """Per person: (polar box or None, fraction of surface samples inside the annulus); one projection call."""
    pts = [people.surface_samples(parts) for parts in parts_list]
    if not pts:
        return []
    pix_all = project_world(camera, np.concatenate(pts))
    out = []
    start = 0
    for p in pts:
        pix = pix_all[start:start + len(p)]
        start += len(p)
        fin = np.all(np.isfinite(pix), axis=1)
        if not fin.any():
            out.append((None, 0.0))
            continue
        inside = camera.in_annulus(pix[fin])
        frac = float(np.count_nonzero(inside)) / len(p)
        if frac < in_annulus_min:
            out.append((None, frac))
            continue
        # the part of the person the image shows: an annotator boxes what is inside the mirror ring / image circle,
        # not the legs a low upward-looking rig cannot see
        box = polar_box_of_points(pix[fin][inside], camera.centre)
        if box is not None:
            r_lo, r_hi = (float(v) for v in camera.annulus)
            box = (box[0], box[1], max(box[2], r_lo), min(box[3], r_hi))
        out.append((box, frac))
    return out


def iter_frames(spec: dict, camera, cfg, table: RayTable | None = None
                ) -> Iterator[tuple[int, np.ndarray, list[PersonBox], object]]:
    """Yield (frame index, uint8 BGR image, people, RenderOut) for every frame of the sequence."""
    world = build_world(spec, camera, cfg)
    table = table or RayTable.build(camera, tile=cfg.tile)
    thermal = world.look.modality == "thermal"
    room, room_mat = S.pack_room(world.scene.room, thermal)
    shade = S.scene_shade(world.scene, world.look)
    noise_rng = np.random.default_rng([int(spec["seed"]), 1])
    ntex = noise_texture(np.random.default_rng([int(spec["seed"]), 2]))
    degrade = (appearance.random_degrade(np.random.default_rng([int(spec["seed"]), 3]), world.look.modality,
                                         int(max(camera.image_size))) if spec.get("degrade") else appearance.NO_DEGRADE)
    for f, poses in enumerate(world.poses):
        prims, n_p, blobs, parts_list = S.frame_tables(world.scene, world.bodies, poses, thermal)
        out = render_tables(table, prims, n_p, room, room_mat, world.scene.lights, shade, blobs, ntex)
        img = appearance.finish(out.img, table.valid, world.look, camera, noise_rng, degrade)
        gt = []
        boxes = people_boxes(camera, parts_list, cfg.min_in_annulus)
        for k, (body, parts) in enumerate(zip(world.bodies, parts_list)):
            unocc = int(out.unocc[k]) if k < len(out.unocc) else 0
            if unocc < cfg.min_pixels:
                continue
            box, _frac = boxes[k]
            if box is None:
                continue
            vis = float(np.count_nonzero(out.pid == k)) / unocc
            rb = geometry.polar_to_rotated(np.asarray(box)[None], camera.centre)[0]
            gt.append(PersonBox(id=body.pid, theta=float(box[0]), dtheta=float(box[1]), r_in=float(box[2]),
                                r_out=float(box[3]), visibility=float(round(min(1.0, vis), 6)),
                                rbox=[round(float(v), 4) for v in rb],
                                world=[round(poses[k].x, 4), round(poses[k].y, 4), 0.0]))
        yield f, img, gt, out


def render_sequence(spec: dict, camera, cfg, on_frame: Callable[[int, np.ndarray], None] | None = None,
                    progress: Callable[[int], None] | None = None) -> Annotations:
    """Render every frame; call ``on_frame(i, bgr)`` per frame; return the sequence's annotations."""
    frames = []
    fps = float(spec["fps"])
    for f, img, gt, _out in iter_frames(spec, camera, cfg):
        if on_frame is not None:
            on_frame(f, img)
        frames.append(FrameAnnotation(frame=f, time=round(f / fps, 6), people=gt))
        if progress is not None:
            progress(1)
    extra = {"modality": spec["modality"], "polarity": "switched" if spec.get("switched") else "normal",
             "generator": "omnitrack synth", "seed": int(spec["seed"]),
             "box_rule": "projected body surface samples inside the annulus (incl. hair, hat, coat, skirt, bags, "
                         "carried items), +0.5 px, clipped to the annulus"}
    return Annotations(sequence=spec["name"], image_size=tuple(camera.image_size), centre=tuple(camera.centre),
                       fps=fps, frames=frames, extra=extra)
