"""Detections and tracks CSV tables (DESIGN §4), as structured numpy arrays.

- detections: ``frame,theta,dtheta,r_in,r_out,x,y,score,prob``
- tracks:     ``frame,track_id,theta,dtheta,r_in,r_out,x,y,score``

Written atomically with a fixed float format so identical results give identical files.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..errors import ArtefactError, MissingArtefactError
from ..workspace import atomic_write_text

DETECTION_COLUMNS = ("frame", "theta", "dtheta", "r_in", "r_out", "x", "y", "score", "prob")
TRACK_COLUMNS = ("frame", "track_id", "theta", "dtheta", "r_in", "r_out", "x", "y", "score")
_INT_COLUMNS = {"frame", "track_id"}


def _dtype(columns) -> np.dtype:
    return np.dtype([(c, np.int64 if c in _INT_COLUMNS else np.float64) for c in columns])


DETECTION_DTYPE = _dtype(DETECTION_COLUMNS)
TRACK_DTYPE = _dtype(TRACK_COLUMNS)


def empty(columns=DETECTION_COLUMNS, n: int = 0) -> np.ndarray:
    return np.zeros(n, dtype=_dtype(columns))


def _write(path: str | Path, table: np.ndarray, columns) -> Path:
    buf = io.StringIO()
    buf.write(",".join(columns) + "\n")
    fmts = ["%d" if c in _INT_COLUMNS else "%.6f" for c in columns]
    for row in table:
        buf.write(",".join(f % row[c] for f, c in zip(fmts, columns)) + "\n")
    return atomic_write_text(path, buf.getvalue())


def _read(path: str | Path, columns) -> np.ndarray:
    path = Path(path)
    if not path.exists():
        raise MissingArtefactError(f"{path}: file not found")
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    if not lines:
        raise ArtefactError(f"{path}: empty file; expected header {','.join(columns)}")
    head = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in columns if c not in head]
    if missing:
        raise ArtefactError(f"{path}: header lacks column(s) {', '.join(missing)}; expected {','.join(columns)}")
    idx = [head.index(c) for c in columns]
    body = [ln for ln in lines[1:] if ln.strip()]
    if body:
        try:  # fast path: one vectorised parse
            arr = np.loadtxt(io.StringIO("\n".join(body)), delimiter=",", ndmin=2, dtype=np.float64)
            if arr.shape[1] >= len(head):
                out = np.zeros(len(arr), dtype=_dtype(columns))
                for c, i in zip(columns, idx):
                    out[c] = arr[:, i].astype(np.int64) if c in _INT_COLUMNS else arr[:, i]
                return out
        except ValueError:
            pass  # the slow path below names the bad line
    out = np.zeros(len(lines) - 1, dtype=_dtype(columns))
    n = 0
    for ln, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split(",")
        if len(parts) < len(head):
            raise ArtefactError(f"{path}: line {ln} has {len(parts)} fields, the header has {len(head)}")
        try:
            for c, i in zip(columns, idx):
                out[n][c] = int(float(parts[i])) if c in _INT_COLUMNS else float(parts[i])
        except (ValueError, IndexError):
            raise ArtefactError(f"{path}: line {ln} is malformed: {line[:80]!r}") from None
        n += 1
    return out[:n]


def write_detections(path: str | Path, table: np.ndarray) -> Path:
    return _write(path, table, DETECTION_COLUMNS)


def read_detections(path: str | Path) -> np.ndarray:
    return _read(path, DETECTION_COLUMNS)


def write_tracks(path: str | Path, table: np.ndarray) -> Path:
    return _write(path, table, TRACK_COLUMNS)


def read_tracks(path: str | Path) -> np.ndarray:
    return _read(path, TRACK_COLUMNS)
