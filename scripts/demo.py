#!/usr/bin/env python
"""`make demo`: synthetic omni scenes → every stage of the pipeline → a metrics table, overlays and plots.

Runs each stage through the real CLI (`python -m omnitrack`), exactly as a user would, in a demo workspace.
Stages that are not built yet in this version are reported and skipped, with the stages that depend on them.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="demo-work", help="demo folder (dataset + workspace)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    out = Path(args.out)
    data = out / "data"
    ws = out / "workspace"
    env = dict(os.environ)
    env.setdefault("MPLBACKEND", "Agg")
    base = [sys.executable, "-m", "omnitrack", "-w", str(ws)]
    steps = [
        ("synth", ["synth", str(data), "--preset", "demo", "--seed", str(args.seed), "--jobs", str(args.jobs),
                   "--preview"], []),
        ("extract-features", ["extract-features", str(data), "--jobs", str(args.jobs)], ["synth"]),
        ("train-svm", ["train-svm", "--jobs", str(args.jobs)], ["extract-features"]),
        ("detect", ["detect", str(data), "--split", "test", "--model", "ram-hog", "--jobs", str(args.jobs),
                    "--overlay"], ["train-svm"]),
        ("track", ["track", str(data), "--split", "test", "--jobs", str(args.jobs), "--overlay"], ["detect"]),
        ("evaluate", ["evaluate", str(data)], ["detect"]),
    ]
    status: dict[str, str] = {}
    timings: dict[str, float] = {}
    for name, argv, needs in steps:
        blocked = [n for n in needs if status.get(n) != "ok"]
        if blocked:
            status[name] = f"skipped (needs {', '.join(blocked)})"
            continue
        print(f"\n=== omnitrack {' '.join(argv)}", flush=True)
        t0 = time.perf_counter()
        res = subprocess.run(base + argv, env=env, capture_output=name == "evaluate", text=True)
        timings[name] = time.perf_counter() - t0
        if name == "evaluate":
            sys.stdout.write(res.stdout)
            sys.stderr.write(res.stderr)
        if res.returncode == 0:
            status[name] = "ok"
        elif res.returncode == 2 and "not built yet" in (res.stderr or "") + _last_log(ws, name):
            status[name] = "not built yet"
        else:
            status[name] = f"FAILED (exit {res.returncode})"
    print("\n=== demo summary")
    for name, _, _ in steps:
        t = f"{timings[name]:7.1f} s" if name in timings else " " * 9
        print(f"  {name:18s} {t}  {status[name]}")
    print(f"\n  dataset:   {data}\n  workspace: {ws}  (eval/report.md, eval/*.png, overlays/)")
    failed = [n for n, s in status.items() if s.startswith("FAILED")]
    return 1 if failed else 0


def _last_log(ws: Path, stage: str) -> str:
    p = ws / "logs" / f"{stage.replace('-', '_')}.log"
    return p.read_text(errors="replace")[-2000:] if p.exists() else ""


if __name__ == "__main__":
    sys.exit(main())
