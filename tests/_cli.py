"""Running the real CLI in a subprocess, as a user would (shared by the end-to-end tests)."""

from __future__ import annotations

import os
import subprocess
import sys


def omni(ws, *args, check: bool = True, timeout: float = 600):
    """``python -m omnitrack -w WS ARGS...``; raises with the stderr tail when ``check`` and the exit code is not 0."""
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", "/tmp/nbcache")
    env["MPLBACKEND"] = "Agg"
    p = subprocess.run([sys.executable, "-m", "omnitrack", "-w", str(ws), *map(str, args)], capture_output=True,
                       text=True, env=env, timeout=timeout)
    if check and p.returncode != 0:
        raise AssertionError(f"omnitrack {' '.join(map(str, args))} exited {p.returncode}:\n{p.stderr[-3000:]}")
    return p
