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
        res = subprocess.run([sys.executable, str(s), "--out", str(table)], env=env)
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
