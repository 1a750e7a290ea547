"""Issue 6's synthetic tracking figures: our own detections on a synthetic dataset's test split, tracked with the
polar particle filter (with the appearance term, and from detections only) and with the kalman-xy baseline, scored by
``omnitrack evaluate`` (CLEAR MOT, IDF1, HOTA) plus identity switches at the θ = 0 seam
(:func:`omnitrack.track.diagnostics.seam_switches`). Writes a markdown table.

    python scripts/track_figures.py --dataset DATA --workspace WS [--split test] [--out bench-results/tracking.md]

Every step runs the CLI (printed, so each figure has its command). Missing artefacts are made first:
``extract-features DATA`` + ``train-svm`` when WS has no model, ``detect`` of the split when WS has no detections
for it (``--redetect`` forces it, e.g. after the detector changed). A dataset is made with
``omnitrack synth DATA --preset demo``. Use ``--split train`` to tune the tracker without looking at the test split.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OMNITRACK = [sys.executable, "-m", "omnitrack"]
# Tracker settings beyond the config defaults. The defaults themselves are tuned on the synthetic demo's TRAIN split
# (scripts/track_figures.py --split train and a seeded grid there), never on the test split, so nothing is added.
TUNED: dict = {}
VARIANTS = [  # (name, extra track options)
    ("polar-pf, detections + appearance", []),
    ("polar-pf, detections only", ["--detections-only"]),
    ("kalman-xy (SORT-like baseline)", ["--tracker", "kalman-xy", "--detections-only"]),
]


def sh(args: list[str], log: list[str]) -> None:
    shown = "omnitrack " + " ".join(str(a) for a in args)
    print(f"$ {shown}", flush=True)
    log.append(shown)
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", "/tmp/nbcache")
    t0 = time.perf_counter()
    r = subprocess.run(OMNITRACK + [str(a) for a in args], env=env, capture_output=True, text=True)
    if r.returncode != 0:
        sys.stderr.write(r.stdout + r.stderr)
        raise SystemExit(f"failed ({r.returncode}): {shown}")
    print(f"  ({time.perf_counter() - t0:.1f} s)", flush=True)


def split_sequences(dataset: Path, split: str) -> list[dict]:
    import yaml

    doc = yaml.safe_load((dataset / "dataset.yaml").read_text(encoding="utf-8"))
    return [s for s in doc["sequences"] if s.get("split") == split]


def seam_counts(dataset: Path, tracks_dir: Path, seqs: list[str], min_visibility: float, max_angle: float) -> dict:
    from omnitrack.io import external, tables
    from omnitrack.track.diagnostics import seam_switches

    gt_all = external.read_ground_truth(dataset / "annotations")
    out = {}
    for s in seqs:
        gt = gt_all[s]
        tr = external.from_tracks_table(s, tables.read_tracks(tracks_dir / f"{s}.csv"), gt.n_frames, gt.centre)
        out[s] = seam_switches(gt, tr, gt.centre, max_angle_deg=max_angle, n_frames=gt.n_frames,
                               min_visibility=min_visibility)
    return out


def seam_caused_counts(dataset: Path, wsp: Path, seqs: list[dict], opts: list[str], cfg_path, min_visibility: float,
                       max_angle: float) -> dict:
    """Per sequence, the identity switches *caused* by the seam (:func:`omnitrack.track.diagnostics.
    seam_caused_switches`): the variant's tracker rerun in-process on the sequence's detections rotated by π (and,
    for the appearance variant, its frames rotated by 180°, exact about a camera centre at the image middle);
    switches at the seam that the rotated run does not make. None for a sequence whose camera centre is not the
    image middle (the frames cannot be rotated exactly) when the variant reads frames."""
    import numpy as np

    from omnitrack import camera as cam_mod
    from omnitrack.config import load as load_config
    from omnitrack.io import external, tables
    from omnitrack.track.diagnostics import seam_caused_switches
    from omnitrack.track.tracker import track_sequence
    from omnitrack.workspace import Workspace

    cfg = load_config(cfg_path).track
    if "--tracker" in opts:
        import dataclasses

        cfg = dataclasses.replace(cfg, tracker=opts[opts.index("--tracker") + 1])
    reads_frames = "--detections-only" not in opts and cfg.tracker == "polar-pf"
    ws = Workspace(wsp)
    gt_all = external.read_ground_truth(dataset / "annotations")
    out = {}
    for s in seqs:
        n = s["name"]
        gt = gt_all[n]
        det = tables.read_detections(ws.detections(n))
        camera = cam_mod.load(dataset / s.get("camera", "camera.yaml"))
        centre = tuple(camera.centre)
        w, h = camera.image_size
        if reads_frames and not (abs(centre[0] - (w - 1) / 2) < 1e-9 and abs(centre[1] - (h - 1) / 2) < 1e-9):
            out[n] = None
            continue
        frames = range(gt.n_frames)
        calls = []

        def track(d, _n=n, _camera=camera, _centre=centre):
            import zlib

            rotated = len(calls) == 1  # seam_caused_switches tracks the original first, then the rotated input
            calls.append(rotated)
            appearance = None
            if reads_frames:
                from omnitrack.detect.model import Detector
                from omnitrack.features.descriptors import DescriptorSpec
                from omnitrack.features.sampling import gray_of
                from omnitrack.io.frames import open_source
                from omnitrack.track.appearance import SequentialFrames, appearance_for_camera

                # the model and frames the track stage's appearance term uses: those the detections name
                meta = json.loads(ws.detections_meta(_n).read_text())
                model = Detector.load(meta.get("model") or wsp / "models" / "ram-hog")
                fspec = DescriptorSpec.from_dict(model.spec_doc["feature_spec"])
                src = open_source(meta.get("source") or dataset / s["frames_dir"])

                def gray(im, _r=rotated):
                    g = gray_of(im, fspec)
                    return np.ascontiguousarray(np.rot90(g, 2)) if _r else g

                appearance = appearance_for_camera(model, _camera, SequentialFrames(src.frames(), name=_n,
                                                                                    to_gray=gray))
            rng = np.random.default_rng([cfg.seed, zlib.crc32(_n.encode())])
            return track_sequence(d, cfg, _centre, camera=_camera if cfg.tracker == "polar-pf" else None,
                                  frames=frames, rng=rng, appearance=appearance)

        r = seam_caused_switches(gt, det, track, centre, angle=math.pi, max_angle_deg=max_angle,
                                 n_frames=gt.n_frames, min_visibility=min_visibility)
        r.pop("events")
        out[n] = r
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, required=True, help="a synthetic dataset (omnitrack synth --preset demo)")
    ap.add_argument("--workspace", type=Path, required=True)
    ap.add_argument("--split", default="test", choices=["train", "test"])
    ap.add_argument("--redetect", action="store_true", help="rerun detect even when detections exist")
    ap.add_argument("--seam-deg", type=float, default=10.0, help="a switch within this angle of θ = 0 is a seam one")
    ap.add_argument("--config", type=Path, default=None,
                    help="omnitrack config YAML passed to every stage (default: TUNED, written to WS/figures/)")
    ap.add_argument("--defaults", action="store_true", help="use the config defaults instead of TUNED")
    ap.add_argument("--out", type=Path, default=REPO / "bench-results" / "tracking.md")
    args = ap.parse_args(argv)
    from omnitrack.config.evaluate import EvaluateConfig
    from omnitrack.workspace import Workspace

    ds, wsp = args.dataset.resolve(), args.workspace.resolve()
    ws = Workspace(wsp)
    cfg_path = args.config
    if cfg_path is None and not args.defaults and TUNED:
        import yaml

        cfg_path = wsp / "figures" / "track-tuned.yaml"
        cfg_path.parent.mkdir(parents=True, exist_ok=True)
        cfg_path.write_text(yaml.safe_dump(TUNED, sort_keys=True), encoding="utf-8")
    pre = ["-w", wsp] + (["--config", cfg_path] if cfg_path else [])
    log: list[str] = []
    seqs = split_sequences(ds, args.split)
    names = [s["name"] for s in seqs]
    if not names:
        raise SystemExit(f"{ds}/dataset.yaml has no {args.split} sequences")
    have_dets = all(ws.detections(n).exists() for n in names)
    # a model is trained only when detect has to run and the workspace has none (detections made elsewhere name
    # their own model, which the appearance variant then uses)
    if (args.redetect or not have_dets) and not (ws.models_dir / "ram-hog" / "svm.npz").exists():
        sh(pre + ["extract-features", ds], log)
        sh(pre + ["train-svm"], log)
    if args.redetect or not all(ws.detections(n).exists() for n in names):
        sh(pre + ["detect", ds, "--split", args.split, "--camera", ds / "camera.yaml"] +
           (["--force"] if args.redetect else []), log)
    det_meta = json.loads(ws.detections_meta(names[0]).read_text())
    figs = wsp / "figures" / args.split
    rows = []
    for name, opts in VARIANTS:
        slug = name.split(",")[0].split(" ")[0] + ("-app" if not opts else "-det" if "polar" in name else "")
        sh(pre + ["track", ds, "--split", args.split, "--force"] + opts, log)
        tdir = figs / slug / "tracks"
        if tdir.exists():
            shutil.rmtree(tdir)
        tdir.mkdir(parents=True)
        for n in names:
            for suffix in (".csv", ".json"):
                shutil.copy(ws.tracks_dir / f"{n}{suffix}", tdir / f"{n}{suffix}")
        obs = {json.loads((tdir / f"{n}.json").read_text())["observation"] for n in names}
        sh(pre + ["evaluate", ds, "--predictions", tdir, "-o", figs / slug / "eval"], log)
        m = json.loads((figs / slug / "eval" / "metrics.json").read_text())
        seam = seam_counts(ds, tdir, names, EvaluateConfig().min_visibility, args.seam_deg)
        caused = seam_caused_counts(ds, wsp, seqs, opts, cfg_path, EvaluateConfig().min_visibility, args.seam_deg)
        rows.append({"name": name, "observation": "/".join(sorted(obs)), "overall": m["overall"]["tracking"],
                     "per_seq": {n: m["sequences"][n].get("tracking", {}) for n in names},
                     "seam": sum(v["IDSW_seam"] for v in seam.values()),
                     "idsw_check": sum(v["IDSW"] for v in seam.values()),
                     "seam_seq": {n: v["IDSW_seam"] for n, v in seam.items()},
                     "caused": sum(v["IDSW_seam_caused"] for v in caused.values() if v),
                     "caused_seq": {n: (v["IDSW_seam_caused"] if v else None) for n, v in caused.items()},
                     "equivariant": all(v["equivariant"] for v in caused.values() if v),
                     "caused_checked": sum(1 for v in caused.values() if v)})
        o = rows[-1]["overall"]
        print(f"  {name}: MOTA {o['MOTA']:.3f} IDF1 {o['IDF1']:.3f} HOTA {o['HOTA']:.3f} IDSW {o['IDSW']:.0f} "
              f"seam IDSW {rows[-1]['seam']} (caused by the seam {rows[-1]['caused']}, "
              f"rotation-equivariant {rows[-1]['equivariant']})", flush=True)
    lines = [f"# Tracking on the synthetic {args.split} split, our own detections", "",
             f"Command: `python scripts/track_figures.py --dataset {args.dataset} --workspace {args.workspace} "
             f"--split {args.split}{' --defaults' if args.defaults else ''}`  ",
             f"Config: {'defaults' if cfg_path is None else (TUNED if args.config is None else str(cfg_path))} "
             f"(tuned on the train split).  ",
             f"Dataset: {ds.name} ({', '.join(names)}); detector model {det_meta.get('model')} "
             f"(digest {det_meta.get('model_digest')}). Matching: polar-box IoU ≥ 0.5 (`omnitrack evaluate`, "
             f"TrackEval definitions). Seam IDSW: identity switches whose person is within {args.seam_deg:g}° of "
             f"θ = 0 at the switch, or crossed θ = 0 since it was last matched. Caused by the seam: those seam "
             f"switches that the same tracker does not make when its input (detections; frames rotated by 180°) "
             f"is rotated by π, which moves the seam away from the people involved "
             f"(`omnitrack.track.diagnostics.seam_caused_switches`); 'equivariant': the rotated run's tracks are "
             f"the original ones rotated.", "",
             "Commands run:", ""] + [f"    omnitrack {c[len('omnitrack '):]}" for c in log] + [
             "", "| tracker | observation | MOTA | IDF1 | HOTA | DetA | AssA | MOTP | IDSW | seam IDSW | caused by the seam "
             "| equivariant | Frag | FP | FN |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        o = r["overall"]
        assert r["idsw_check"] == int(o["IDSW"]), (r["idsw_check"], o["IDSW"])  # the seam replay matches evaluate

        def g(k, fmt="{:.3f}"):
            v = o.get(k)
            return fmt.format(v) if isinstance(v, (int, float)) and math.isfinite(v) else "—"
        lines.append(f"| {r['name']} | {r['observation']} | {g('MOTA')} | {g('IDF1')} | {g('HOTA')} | {g('DetA')} | "
                     f"{g('AssA')} | {g('MOTP')} | {g('IDSW', '{:.0f}')} | {r['seam']} | "
                     f"{r['caused']} ({r['caused_checked']}/{len(names)} seq) | {'yes' if r['equivariant'] else 'no'} | "
                     f"{g('Frag', '{:.0f}')} | "
                     f"{g('FP', '{:.0f}')} | {g('FN', '{:.0f}')} |")
    lines += ["", "Per sequence (MOTA / IDF1 / HOTA / IDSW / seam IDSW):", "",
              "| sequence | " + " | ".join(r["name"] for r in rows) + " |", "|---|" + "---|" * len(rows)]
    for n in names:
        cells = []
        for r in rows:
            t = r["per_seq"][n]
            cells.append(f"{t.get('MOTA', math.nan):.3f} / {t.get('IDF1', math.nan):.3f} / "
                         f"{t.get('HOTA', math.nan):.3f} / {t.get('IDSW', math.nan):.0f} / {r['seam_seq'][n]}")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    pf, kf = rows[0]["overall"], rows[2]["overall"]
    lines += ["", f"Targets: MOTA ≥ 0.85 ({pf['MOTA']:.3f}), IDF1 ≥ 0.85 ({pf['IDF1']:.3f}), zero seam IDSW "
                  f"(at the seam {rows[0]['seam']}, caused by it {rows[0]['caused']}), polar PF IDF1 > kalman-xy IDF1 ({pf['IDF1']:.3f} vs {kf['IDF1']:.3f})."]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines[-len(rows) - 8 - len(names):]))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
