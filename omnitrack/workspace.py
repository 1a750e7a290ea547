"""The workspace: every artefact path, versioned headers, atomic writes and the per-stage manifest.

Rules (DESIGN §3):
- every JSON / NPZ / YAML artefact carries ``format`` and ``version``; loaders reject what they do not know;
- writes go to a temp file in the same folder, then ``os.replace``: a killed run never leaves a half file;
- nothing is ever loaded in a way that can execute code (JSON, ``yaml.safe_load``, ``np.load(allow_pickle=False)``);
- a stage skips a sequence whose manifest key (input digests + config section digest + versions) is unchanged.

This module imports only numpy and yaml, never cv2 or numba.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import tempfile
import threading
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import numpy as np
import yaml

from .errors import ArtefactError, InputDataError, MissingArtefactError

# --------------------------------------------------------------------------------------------------------------
# Format registry: the artefact formats this build writes, and the versions its loaders accept.
# --------------------------------------------------------------------------------------------------------------
FORMATS: dict[str, int] = {
    "omnitrack-camera": 1,
    "omnitrack-annotations": 1,
    "omnitrack-dataset": 1,
    "omnitrack-corners": 1,
    "omnitrack-calibration-report": 1,
    "omnitrack-features": 1,
    "omnitrack-feature-spec": 1,
    "omnitrack-svm": 1,
    "omnitrack-model-spec": 1,
    "omnitrack-detections-meta": 1,
    "omnitrack-tracks-meta": 1,
    "omnitrack-metrics": 1,
    "omnitrack-manifest": 1,
    "omnitrack-boards": 1,
    "omnitrack-config": 1,
    "omnitrack-contour": 1,
    "omnitrack-boxreg": 1,
}
_ACCEPTED: dict[str, frozenset[int]] = {k: frozenset({v}) for k, v in FORMATS.items()}


def header(fmt: str) -> dict[str, Any]:
    """The ``{"format", "version"}`` header a writer of ``fmt`` puts first."""
    if fmt not in FORMATS:
        raise KeyError(f"unknown artefact format {fmt!r}")
    return {"format": fmt, "version": FORMATS[fmt]}


def check_header(obj: Any, fmt: str, path: str | os.PathLike | None = None) -> int:
    """Validate an artefact's ``format``/``version`` header; return the version. Raises ArtefactError."""
    where = f"{path}: " if path is not None else ""
    if not isinstance(obj, Mapping):
        raise ArtefactError(f"{where}expected a mapping with 'format: {fmt}', got {type(obj).__name__}")
    got = obj.get("format")
    if got != fmt:
        raise ArtefactError(f"{where}format is {got!r}, expected {fmt!r}; is this the right file?")
    ver = obj.get("version")
    if not isinstance(ver, int) or isinstance(ver, bool):
        raise ArtefactError(f"{where}'version' must be an integer, got {ver!r}")
    if ver not in _ACCEPTED[fmt]:
        known = ", ".join(str(v) for v in sorted(_ACCEPTED[fmt]))
        raise ArtefactError(
            f"{where}{fmt} version {ver} is not supported by this omnitrack (knows {known}); "
            f"upgrade omnitrack or regenerate the file"
        )
    return ver


# --------------------------------------------------------------------------------------------------------------
# Atomic writes and safe reads
# --------------------------------------------------------------------------------------------------------------
@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temp path in the target's folder; on success it is ``os.replace``d onto ``path``.

    Use for writers that need a filename (cv2.VideoWriter, savefig): ``with atomic_path(p) as tmp: write(tmp)``.
    ``suffix`` defaults to the target's own suffix so format-sniffing writers still work.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sfx = path.suffix if suffix is None else suffix
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{sfx}", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def dumps_json(obj: Any, indent: int | None = 2) -> str:
    return json.dumps(obj, indent=indent, default=_json_default, allow_nan=True) + "\n"


def write_json(path: str | os.PathLike, obj: Any, indent: int | None = 2) -> Path:
    return atomic_write_text(path, dumps_json(obj, indent=indent))


def read_json(path: str | os.PathLike, fmt: str | None = None) -> Any:
    path = Path(path)
    if not path.exists():
        raise MissingArtefactError(f"{path}: file not found")
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ArtefactError(f"{path}: not valid JSON ({exc}); regenerate it or fix the file") from None
    if fmt is not None:
        check_header(obj, fmt, path)
    return obj


class _Dumper(yaml.SafeDumper):
    pass


def _repr_ndarray(dumper: yaml.SafeDumper, data: np.ndarray):
    return dumper.represent_list(data.tolist())


def _repr_npscalar(dumper: yaml.SafeDumper, data):
    return dumper.represent_data(data.item())


_Dumper.add_representer(np.ndarray, _repr_ndarray)
for _t in (np.float64, np.float32, np.int64, np.int32, np.int8, np.uint8, np.bool_):
    _Dumper.add_representer(_t, _repr_npscalar)
_Dumper.add_representer(tuple, lambda d, t: d.represent_list(list(t)))


def dumps_yaml(obj: Any) -> str:
    return yaml.dump(obj, Dumper=_Dumper, sort_keys=False, default_flow_style=None, width=120)


def write_yaml(path: str | os.PathLike, obj: Any) -> Path:
    return atomic_write_text(path, dumps_yaml(obj))


def read_yaml(path: str | os.PathLike, fmt: str | None = None) -> Any:
    path = Path(path)
    if not path.exists():
        raise MissingArtefactError(f"{path}: file not found")
    try:
        obj = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        msg = str(exc).replace("\n", " ")
        raise ArtefactError(f"{path}: not valid YAML ({msg})") from None
    if fmt is not None:
        check_header(obj, fmt, path)
    return obj


def save_npz(path: str | os.PathLike, fmt: str, meta: Mapping[str, Any] | None = None, **arrays: np.ndarray) -> Path:
    """Save plain arrays + a JSON ``__meta__`` string (format, version, ``meta``) atomically, uncompressed.

    Object arrays are refused (they would need pickle to load).
    """
    head = header(fmt)
    head.update(meta or {})
    out: dict[str, np.ndarray] = {"__meta__": np.array(dumps_json(head, indent=None))}
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype == object:
            raise TypeError(f"array {k!r} has dtype object; artefacts hold plain numeric arrays only")
        out[k] = a
    buf = io.BytesIO()
    np.savez(buf, **out)
    return atomic_write_bytes(path, buf.getvalue())


def load_npz(path: str | os.PathLike, fmt: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Load an NPZ written by :func:`save_npz` without pickle; return ``(meta, arrays)``."""
    path = Path(path)
    if not path.exists():
        raise MissingArtefactError(f"{path}: file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:  # a truncated file is a BadZipFile
        raise ArtefactError(f"{path}: not a readable NPZ artefact ({exc})") from None
    if "__meta__" not in arrays:
        raise ArtefactError(f"{path}: no __meta__ header; not an omnitrack artefact")
    try:
        meta = json.loads(str(arrays.pop("__meta__")))
    except json.JSONDecodeError as exc:
        raise ArtefactError(f"{path}: corrupt __meta__ header ({exc})") from None
    check_header(meta, fmt, path)
    return meta, arrays


# --------------------------------------------------------------------------------------------------------------
# Digests
# --------------------------------------------------------------------------------------------------------------
def digest_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def digest_obj(obj: Any) -> str:
    """Digest of a JSON-able object, independent of key order."""
    return digest_bytes(json.dumps(obj, sort_keys=True, default=_json_default).encode())


def digest_file(path: str | os.PathLike, quick: bool = False) -> str:
    """SHA-256 (16 hex) of a file. ``quick`` hashes size + mtime + the first and last MiB (large videos)."""
    path = Path(path)
    h = hashlib.sha256()
    try:
        st = path.stat()
        if quick and st.st_size > 4 << 20:
            h.update(f"{st.st_size}:{st.st_mtime_ns}".encode())
            with open(path, "rb") as fh:
                h.update(fh.read(1 << 20))
                fh.seek(-(1 << 20), os.SEEK_END)
                h.update(fh.read(1 << 20))
        else:
            with open(path, "rb") as fh:
                for chunk in iter(lambda: fh.read(1 << 20), b""):
                    h.update(chunk)
    except OSError as exc:
        raise InputDataError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return h.hexdigest()[:16]


def digest_path(path: str | os.PathLike) -> str:
    """Digest of a file, or of a folder (names + quick digests of its files, sorted)."""
    path = Path(path)
    if path.is_dir():
        parts = [(p.relative_to(path).as_posix(), digest_file(p, quick=True))
                 for p in sorted(path.rglob("*")) if p.is_file()]
        return digest_obj(parts)
    return digest_file(path, quick=True)


# --------------------------------------------------------------------------------------------------------------
# Workspace
# --------------------------------------------------------------------------------------------------------------
DEFAULT_WORKSPACE = "omnitrack-work"


def default_workspace_root() -> Path:
    return Path(os.environ.get("OMNITRACK_WORKSPACE", DEFAULT_WORKSPACE))


@dataclass(frozen=True)
class Workspace:
    """Every artefact path of one project/rig (DESIGN §3)."""

    root: Path

    def __post_init__(self):
        object.__setattr__(self, "root", Path(self.root))

    # --- paths -------------------------------------------------------------------------------------------------
    @property
    def config(self) -> Path:
        return self.root / "config.yaml"

    @property
    def config_resolved(self) -> Path:
        return self.root / "config.resolved.yaml"

    @property
    def camera(self) -> Path:
        return self.root / "camera.yaml"

    @property
    def calibration_dir(self) -> Path:
        return self.root / "calibration"

    @property
    def features_dir(self) -> Path:
        return self.root / "features"

    def features(self, name: str) -> Path:
        return self.features_dir / f"{name}.npz"

    def features_spec(self, name: str) -> Path:
        return self.features_dir / f"{name}.spec.json"

    @property
    def models_dir(self) -> Path:
        return self.root / "models"

    def model_dir(self, name: str) -> Path:
        return self.models_dir / name

    @property
    def detections_dir(self) -> Path:
        return self.root / "detections"

    def detections(self, seq: str) -> Path:
        return self.detections_dir / f"{seq}.csv"

    def detections_meta(self, seq: str) -> Path:
        return self.detections_dir / f"{seq}.json"

    @property
    def tracks_dir(self) -> Path:
        return self.root / "tracks"

    def tracks(self, seq: str) -> Path:
        return self.tracks_dir / f"{seq}.csv"

    def tracks_mot(self, seq: str) -> Path:
        return self.tracks_dir / f"{seq}.mot.txt"

    def tracks_meta(self, seq: str) -> Path:
        return self.tracks_dir / f"{seq}.json"

    @property
    def eval_dir(self) -> Path:
        return self.root / "eval"

    @property
    def overlays_dir(self) -> Path:
        return self.root / "overlays"

    @property
    def manifest_path(self) -> Path:
        return self.root / "manifest.json"

    @property
    def logs_dir(self) -> Path:
        return self.root / "logs"

    def log(self, stage: str) -> Path:
        return self.logs_dir / f"{stage}.log"

    def ensure(self) -> "Workspace":
        self.root.mkdir(parents=True, exist_ok=True)
        return self

    def require(self, path: Path, what: str, hint: str) -> Path:
        """Return ``path`` if it exists, else raise MissingArtefactError naming ``what`` and how to make it."""
        if not Path(path).exists():
            raise MissingArtefactError(f"{what} not found at {path}; {hint}")
        return Path(path)

    # --- manifest ----------------------------------------------------------------------------------------------
    def manifest(self) -> "Manifest":
        return Manifest(self.manifest_path)


_MANIFEST_LOCK = threading.Lock()


class Manifest:
    """``manifest.json``: per stage and per sequence, the key (digests + versions) of the last completed run.

    A stage calls :meth:`is_current` before the work and :meth:`record` after it. Records are written one at a
    time (atomically), so a killed batch keeps every sequence it finished and a rerun resumes from there.
    Safe across processes for our use: each record re-reads the file under an advisory lock file.
    """

    def __init__(self, path: Path):
        self.path = Path(path)

    def _load(self) -> dict[str, Any]:
        if not self.path.exists():
            return {**header("omnitrack-manifest"), "stages": {}}
        obj = read_json(self.path, "omnitrack-manifest")
        obj.setdefault("stages", {})
        return obj

    @contextlib.contextmanager
    def _locked(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = self.path.with_suffix(".lock")
        with _MANIFEST_LOCK:
            fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
            try:
                try:
                    import fcntl

                    fcntl.flock(fd, fcntl.LOCK_EX)
                except ImportError:  # pragma: no cover - non-POSIX
                    pass
                yield
            finally:
                os.close(fd)

    @staticmethod
    def make_key(inputs: Mapping[str, str], config_section: Any, versions: Mapping[str, Any] | None = None) -> str:
        """A key from input digests, the config section (as a dict) and format/code versions."""
        from . import __version__

        return digest_obj({"inputs": dict(inputs), "config": config_section,
                           "versions": dict(versions or {}), "omnitrack": __version__.split(".")[0]})

    def entry(self, stage: str, item: str) -> dict[str, Any] | None:
        return self._load()["stages"].get(stage, {}).get(item)

    def is_current(self, stage: str, item: str, key: str, outputs: Iterable[Path] = ()) -> bool:
        """True when the last run of ``stage`` on ``item`` had this key, succeeded, and its outputs still exist."""
        e = self.entry(stage, item)
        if not e or e.get("key") != key or e.get("status") != "done":
            return False
        return all(Path(p).exists() for p in outputs)

    def record(self, stage: str, item: str, key: str, status: str = "done", **info: Any) -> None:
        with self._locked():
            obj = self._load()
            obj["stages"].setdefault(stage, {})[item] = {
                "key": key, "status": status, "time": time.strftime("%Y-%m-%dT%H:%M:%S"), **info}
            write_json(self.path, obj)
