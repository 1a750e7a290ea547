"""``make model``: rebuild the default detector shipped in omnitrack/data/default_model/ (svm.npz, spec.json).

    python scripts/make_model.py [--work build/default-model] [--sequences 5] [--frames 60] [--seed 11]

Steps, all through the CLI so the recipe is exactly what a user would run:
1. ``omnitrack synth`` a varied training set: the ``mixed`` preset (hyperbolic / parabolic / fisheye rigs, ceiling
   and floor mounts, 640 and 1024 px, visible, thermal and polarity-switched thermal), train split only;
2. ``omnitrack extract-features`` (ram-hog) and ``omnitrack train-svm`` (C by CV, hard-negative mining, Platt);
3. copy ``models/ram-hog/{svm.npz, spec.json}`` into the package. The spec records the dataset path; the shipped
   copy keeps it as provenance (detect never reads it).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEST = REPO / "omnitrack" / "data" / "default_model"


def sh(*args, env=None):
    print("+", " ".join(str(a) for a in args), flush=True)
    subprocess.run([sys.executable, "-m", "omnitrack", *map(str, args)], check=True, env=env)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=REPO / "build" / "default-model")
    ap.add_argument("--sequences", type=int, default=5)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-copy", action="store_true", help="train only; leave the shipped model alone")
    args = ap.parse_args(argv)
    ws = args.work
    ws.mkdir(parents=True, exist_ok=True)
    (ws / "config.yaml").write_text(
        f"synth:\n  preset: mixed\n  sequences: {args.sequences}\n  frames: {args.frames}\n  seed: {args.seed}\n"
        f"  write_video: false\n"
        f"extract_features:\n  descriptor: ram-hog\n  frame_step: 3\n")
    env = dict(os.environ)
    data = ws / "data"
    if not (data / "dataset.yaml").exists():
        sh("-w", ws, "synth", data, "--preset", "mixed", "--jobs", args.jobs, env=env)
    sh("-w", ws, "extract-features", data, "--descriptor", "ram-hog", "--jobs", args.jobs, env=env)
    sh("-w", ws, "train-svm", "--features", "ram-hog", env=env)
    if not args.no_copy:
        DEST.mkdir(parents=True, exist_ok=True)
        for f in ("svm.npz", "spec.json"):
            shutil.copy2(ws / "models" / "ram-hog" / f, DEST / f)
        print(f"default model written to {DEST}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
