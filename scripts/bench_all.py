#!/usr/bin/env python
"""`make bench`: run every scripts/bench_*.py, each writing a markdown table, and collect them in BENCH.md."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DETECT_METHODS = ("ram-hog", "ram-gradcode", "unwrap-hog")


def prepare_detect(work: Path, env: dict) -> list[str]:
    """The detection benchmark compares trained models on the same frames: render the demo dataset and train each
    method on its train split once (reused by later runs); return the extra arguments of bench_detect.py."""
    data, ws = work / "data", work / "ws"
    omni = [sys.executable, "-m", "omnitrack", "-q", "-w", str(ws)]
    if not (data / "dataset.yaml").exists():
        subprocess.run(omni + ["synth", str(data), "--preset", "demo", "--jobs", "2"], env=env, check=True)
    for m in DETECT_METHODS:
        if not (ws / "models" / m / "svm.npz").exists():
            subprocess.run(omni + ["extract-features", str(data), "--descriptor", m], env=env, check=True)
            subprocess.run(omni + ["train-svm", "--features", m], env=env, check=True)
    return ["--dataset", str(data), "--workspace", str(ws), "--methods", ",".join(DETECT_METHODS)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="bench-results")
    ap.add_argument("--only", nargs="*", help="bench names (e.g. synth detect) to run")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, MPLBACKEND="Agg")
    scripts = sorted(p for p in HERE.glob("bench_*.py") if p.name != "bench_all.py")
    if args.only:
        scripts = [p for p in scripts if p.stem.removeprefix("bench_") in args.only]
    parts = [f"# omnitrack benchmarks\n\n{time.strftime('%Y-%m-%d %H:%M')} · {os.cpu_count()} cores · "
             f"python {sys.version.split()[0]}\n"]
    rc = 0
    for s in scripts:
        name = s.stem.removeprefix("bench_")
        table = out / f"{name}.md"
        print(f"=== {s.name}", flush=True)
        extra = prepare_detect(out / "_work", env) if name == "detect" else []
        res = subprocess.run([sys.executable, str(s), "--out", str(table), *extra], env=env)
        if res.returncode != 0:
            rc = 1
            parts.append(f"\n## {name}\n\nFAILED (exit {res.returncode})\n")
        elif table.exists():
            parts.append("\n" + table.read_text())
    (out / "BENCH.md").write_text("".join(parts))
    print(f"\nwrote {out / 'BENCH.md'}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
