"""Benchmark of the synthetic renderer: frames per second at 640×640 with 6 people on ONE core.

Measures (median and best over frames, after a warm-up frame that includes numba compilation/cache load):
- kernel: the numba ray cast alone (tile culling + intersections + shading);
- frame: kernel + image finish (tone map, blur, noise, quantise) + exact ground truth (surface-sample projection);
for the hyperbolic preset, visible and thermal. Writes a markdown table to --out and prints it.
Run with NUMBA_NUM_THREADS=1 (set here before numba is imported); the kernels are not parallel anyway.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-results/synth.md")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--size", type=int, default=640)
    ap.add_argument("--people", type=int, default=6)
    ap.add_argument("--cpu", action="store_true", help="time with process CPU time (robust to other load)")
    ap.add_argument("--degrade", action="store_true", help="also apply a drawn appearance.Degrade in the finish")
    args = ap.parse_args(argv)

    import cv2
    import numpy as np

    clock = time.process_time if args.cpu else time.perf_counter

    cv2.setNumThreads(1)
    from omnitrack.camera.presets import get_preset
    from omnitrack.config.synth import SynthConfig
    from omnitrack.synth import appearance, scene as S, sequence
    from omnitrack.synth.render import RayTable, noise_texture, render_tables

    rows = []
    for preset in ("hyperbolic", "fisheye"):
        cam = get_preset(preset, args.size, "ceiling", 2.9)
        cfg = SynthConfig()
        t0 = clock()
        table = RayTable.build(cam, tile=cfg.tile)
        t_table = clock() - t0
        for modality in ("visible", "thermal"):
            spec = dict(name="bench", seed=7, modality=modality, switched=False, frames=args.frames + 1, fps=10.0,
                        people=args.people)
            w = sequence.build_world(spec, cam, cfg)
            thermal = modality == "thermal"
            room, rm = S.pack_room(w.scene.room, thermal)
            # (the fallback lets this script time an older checkout: PYTHONPATH=<old tree>)
            shade = S.scene_shade(w.scene, w.look) if hasattr(S, "scene_shade") else appearance.shade_params(w.look)
            ntex = noise_texture(np.random.default_rng(1))
            rng = np.random.default_rng(0)
            degrade = appearance.random_degrade(np.random.default_rng(3), modality, args.size) if args.degrade \
                else appearance.NO_DEGRADE
            tk, tf = [], []
            for f, poses in enumerate(w.poses):
                a = clock()
                prims, n, blobs, parts = S.frame_tables(w.scene, w.bodies, poses, thermal)
                b = clock()
                out = render_tables(table, prims, n, room, rm, w.scene.lights, shade, blobs, ntex)
                c = clock()
                appearance.finish(out.img, table.valid, w.look, cam, rng, degrade)
                sequence.people_boxes(cam, parts, cfg.min_in_annulus)
                d = clock()
                if f:
                    tk.append(c - b)
                    tf.append(d - a)
            mk, mf = statistics.median(tk), statistics.median(tf)
            rows.append((preset, modality, len(prims), 1 / mk, 1 / min(tk), 1 / mf, 1 / min(tf), t_table))
    md = [f"# synth renderer benchmark ({args.size}×{args.size}, {args.people} people, one core"
          f"{', CPU time' if args.cpu else ''}{', with Degrade' if args.degrade else ''})", "",
          f"python {platform.python_version()} · {platform.machine()} · load average "
          f"{os.getloadavg()[0]:.2f} (other processes share the cores; figures are lower bounds)", "",
          "| camera | modality | primitives | kernel fps (median) | kernel fps (best) | full frame fps (median) "
          "| full frame fps (best) | ray table s |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.1f} | {r[4]:.1f} | {r[5]:.1f} | {r[6]:.1f} | {r[7]:.2f} |")
    md.append("")
    md.append("kernel = numba ray cast + shading; full frame = scene posing + kernel + finish (tone map, blur, noise, "
              "uint8) + exact ground truth. Ray table = one-off per camera (unproject of every pixel + tile cones).")
    text = "\n".join(md) + "\n"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
