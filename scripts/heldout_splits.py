"""Held-out robustness of one trained model: detection and tracking on several freshly drawn demo-rig test splits.

    python scripts/heldout_splits.py --workspace demo-work/workspace [--model ram-hog] [--seeds 7 8 9]
        [--dataset demo-work/data ...] [--root build/heldout] [--out bench-results/heldout.md] [--jobs 2]

One test split (``make demo``'s own, say) says little on its own: on the demo rig, the same model scores AP50 0.79–0.87
and MOTA 0.53–0.81 across five splits, and a single room can fail outright (a chequered floor: AP50 0.08 while
that split's other rooms score 0.92–0.99). This script draws the test split of ``omnitrack synth --preset demo
--seed S`` for each seed (rendered once into ``ROOT/demo-S``, test split only: other rooms, people and paths than
any training split), runs the model through ``omnitrack detect`` / ``track`` / ``evaluate`` exactly as a user
would (one workspace per split under ``ROOT``), adds any ``--dataset`` given (its test split), and writes one table:
per split AP50 (all, visible, thermal), precision / recall at the operating point, MOTA, IDF1, HOTA and its worst
room, then the mean and the minimum over the splits, and every room whose AP50 is below ``--fail-ap``. A split
whose run fails is reported in one line and left out; the others are still scored, and the exit code is then 1.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
COLUMNS = ("AP50", "AP50 visible", "AP50 thermal", "precision", "recall", "MOTA", "IDF1", "HOTA")


def render_test_split(seed: int, out: Path, jobs: int) -> Path:
    """``omnitrack synth --preset demo --seed SEED``'s test split in ``out`` (kept when already there)."""
    if (out / "dataset.yaml").exists():
        return out
    from omnitrack.config.synth import SynthConfig
    from omnitrack.synth.dataset import build_dataset

    build_dataset(SynthConfig(preset="demo", seed=seed), out, jobs=jobs, progress=False, splits=("test",))
    return out


def run_model(data: Path, ws: Path, model: str, jobs: int) -> dict:
    """detect / track / evaluate ``data``'s test split in workspace ``ws``; its ``eval/metrics.json``."""
    ws.mkdir(parents=True, exist_ok=True)
    base = [sys.executable, "-m", "omnitrack", "-q", "-w", str(ws)]
    for cmd in (["detect", str(data), "--split", "test", "--model", model, "--jobs", str(jobs), "--force"],
                ["track", str(data), "--split", "test", "--jobs", str(jobs), "--force"],
                ["evaluate", str(data)]):
        subprocess.run(base + cmd, check=True, stdout=subprocess.DEVNULL)
    return json.loads((ws / "eval" / "metrics.json").read_text())


def modalities(data: Path) -> dict:
    """``{sequence: modality}`` from a dataset folder's ``dataset.yaml`` (switched thermal rooms are thermal)."""
    from omnitrack.workspace import read_yaml

    doc = read_yaml(data / "dataset.yaml", "omnitrack-dataset")
    return {s["name"]: str(s.get("modality", "visible")) for s in doc.get("sequences", [])}


def split_row(label: str, metrics: dict, modality: dict | None = None) -> dict:
    """One table row from an ``omnitrack evaluate`` metrics document: the overall figures, AP50 per modality (the
    mean over that modality's rooms; ``modality`` maps room names to "visible" / "thermal", by default a room is
    thermal when its name says so) and the worst room by AP50."""
    modality = modality or {}
    ov = metrics["overall"]
    seqs = {n: s["detection"]["AP50"] for n, s in metrics["sequences"].items()}
    row = {"split": label, "AP50": ov["detection"]["AP50"], "precision": ov["detection"]["precision"],
           "recall": ov["detection"]["recall"], "MOTA": ov["tracking"]["MOTA"], "IDF1": ov["tracking"]["IDF1"],
           "HOTA": ov["tracking"]["HOTA"], "rooms": seqs}
    for mod in ("visible", "thermal"):
        v = [ap for n, ap in seqs.items() if modality.get(n, "thermal" if "thermal" in n else "visible") == mod]
        row[f"AP50 {mod}"] = sum(v) / len(v) if v else float("nan")
    worst = min(seqs, key=seqs.get) if seqs else None
    row["worst"] = (worst, seqs[worst]) if worst else None
    return row


def summary(rows: list[dict]) -> dict:
    """Mean and minimum over the splits of every column."""
    out = {}
    for c in COLUMNS:
        v = [r[c] for r in rows if r[c] == r[c]]
        out[c] = (sum(v) / len(v), min(v)) if v else (float("nan"), float("nan"))
    return out


def table(rows: list[dict], fail_ap: float) -> str:
    lines = ["| split | " + " | ".join(COLUMNS) + " | worst room (AP50) |",
             "|---|" + "---|" * (len(COLUMNS) + 1)]
    for r in rows:
        w = f"{r['worst'][0]} ({r['worst'][1]:.3f})" if r["worst"] else ""
        lines.append(f"| {r['split']} | " + " | ".join(f"{r[c]:.3f}" for c in COLUMNS) + f" | {w} |")
    s = summary(rows)
    lines.append("| **mean** | " + " | ".join(f"**{s[c][0]:.3f}**" for c in COLUMNS) + " | |")
    lines.append("| min | " + " | ".join(f"{s[c][1]:.3f}" for c in COLUMNS) + " | |")
    bad = [(r["split"], n, ap) for r in rows for n, ap in r["rooms"].items() if ap < fail_ap]
    lines.append("")
    lines.append(f"Rooms with AP50 below {fail_ap}: " + (", ".join(f"{s} {n} {ap:.3f}" for s, n, ap in bad)
                                                        if bad else "none") + ".")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workspace", type=Path, required=True, help="workspace whose models/<model> is scored")
    ap.add_argument("--model", default="ram-hog", help="model name in the workspace, or a model folder")
    ap.add_argument("--seeds", type=int, nargs="*", default=[7, 8, 9])
    ap.add_argument("--dataset", type=Path, action="append", default=[],
                    help="also score this dataset's test split (repeatable), e.g. demo-work/data")
    ap.add_argument("--root", type=Path, default=REPO / "build" / "heldout")
    ap.add_argument("--out", type=Path, default=REPO / "bench-results" / "heldout.md")
    ap.add_argument("--fail-ap", type=float, default=0.5)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    model = Path(a.model) if Path(a.model).is_dir() else a.workspace / "models" / a.model
    if not (model / "svm.npz").exists():
        print(f"heldout_splits: no model at {model}; train one (omnitrack train-svm) or give --model DIR",
              file=sys.stderr)
        return 1
    t0 = time.time()
    rows = []
    sets = [(str(d), d.resolve()) for d in a.dataset]
    for s in a.seeds:
        sets.append((f"demo seed {s}", render_test_split(s, a.root / f"demo-{s}", a.jobs)))
    failed = []
    for i, (label, data) in enumerate(sets):
        try:
            m = run_model(data, a.root / f"ws-{i}-{data.name}", str(model.resolve()), a.jobs)
        except (subprocess.CalledProcessError, OSError, ValueError) as exc:  # one split fails, the others go on
            print(f"heldout_splits: {label} ({data}) failed: {exc}; see the omnitrack message above", file=sys.stderr)
            failed.append(label)
            continue
        rows.append(split_row(label, m, modalities(data)))
        print(f"{label}: AP50 {rows[-1]['AP50']:.3f}  MOTA {rows[-1]['MOTA']:.3f}  IDF1 {rows[-1]['IDF1']:.3f}",
              flush=True)
    if not rows:
        print("heldout_splits: no split could be scored", file=sys.stderr)
        return 1
    doc = (f"# Held-out splits of the demo rig\n\nCommand: `python scripts/heldout_splits.py --workspace {a.workspace}"
           f" --model {a.model} --seeds {' '.join(map(str, a.seeds))}"
           + "".join(f" --dataset {d}" for d in a.dataset) + f"` ({time.time() - t0:.0f} s)\n\n"
           f"Model: `{model}`. Each split: the 4 test rooms of `omnitrack synth --preset demo --seed S` (2 visible, a "
           f"thermal and a polarity-switched thermal room, 100 frames each), scored by `omnitrack evaluate` (polar IoU "
           f"≥ 0.5); AP50 visible / thermal are the means over those rooms.\n\n" + table(rows, a.fail_ap)
           + ("\nFailed (left out): " + ", ".join(failed) + ".\n" if failed else ""))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.out.with_suffix(".tmp")
    tmp.write_text(doc, encoding="utf-8")
    tmp.replace(a.out)
    print(f"wrote {a.out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
