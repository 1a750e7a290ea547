"""Reading annotated datasets (``dataset.yaml`` from ``omnitrack synth``, or a plain folder with ``annotations/``
and ``videos/`` or ``frames/``) and finding each sequence's camera."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import InputDataError, MissingArtefactError
from ..io.frames import is_source, sequence_name
from ..workspace import read_yaml


@dataclass(frozen=True)
class SequenceRef:
    name: str
    source: Path  # video file or frame folder
    annotations: Path | None
    camera: Path | None
    split: str | None = None
    modality: str | None = None


def _pick_source(root: Path, s: dict) -> Path | None:
    for key in ("frames_dir", "video"):  # lossless frames first
        if s.get(key) and (root / s[key]).exists():
            return root / s[key]
    return None


def read_dataset(root, split: str | None = "train") -> list[SequenceRef]:
    """The sequences of a dataset folder. With a ``dataset.yaml`` that labels splits, only ``split`` (None = all);
    without one, every sequence that has ``annotations/<name>.json``, with ``camera.yaml`` beside."""
    root = Path(root)
    if not root.is_dir():
        raise InputDataError(f"dataset {root} is not a folder; give a folder made by omnitrack synth or with "
                             f"annotations/ and videos/ or frames/")
    meta_path = root / "dataset.yaml"
    out: list[SequenceRef] = []
    if meta_path.exists():
        meta = read_yaml(meta_path, "omnitrack-dataset")
        seqs = meta.get("sequences") or []
        has_split = any(s.get("split") for s in seqs)
        for s in seqs:
            if split is not None and has_split and s.get("split") != split:
                continue
            src = _pick_source(root, s)
            if src is None:
                raise InputDataError(f"{meta_path}: sequence {s.get('name')!r} has no frames or video on disk; "
                                     f"re-run omnitrack synth")
            cam = s.get("camera") or meta.get("camera")
            ann = s.get("annotations") or f"annotations/{s['name']}.json"
            out.append(SequenceRef(str(s["name"]), src, root / ann if (root / ann).exists() else None,
                                   root / cam if cam else None, s.get("split"),
                                   s.get("modality") + ("-switched" if s.get("switched") else "")
                                   if s.get("modality") else None))
        return out
    ann_dir = root / "annotations"
    if not ann_dir.is_dir():
        raise InputDataError(f"dataset {root} has neither dataset.yaml nor annotations/; give an annotated dataset")
    cam = root / "camera.yaml" if (root / "camera.yaml").exists() else None
    for a in sorted(ann_dir.glob("*.json")):
        name = a.stem
        src = next((p for p in (root / "frames" / name, root / "videos" / f"{name}.mp4") if p.exists()), None)
        if src is None:
            cands = [p for p in (root / "videos").glob(f"{name}.*")] if (root / "videos").is_dir() else []
            src = cands[0] if cands else None
        if src is None:
            raise InputDataError(f"{a}: no frames/{name}/ or videos/{name}.* for these annotations")
        out.append(SequenceRef(name, src, a, cam))
    return out


def camera_path_for(source: Path, camera: Path | None, workspace_camera: Path) -> Path:
    """The camera of a detection input: ``--camera``, else the dataset's camera recorded in dataset.yaml for that
    sequence, else the workspace's camera.yaml. Raises MissingArtefactError when there is none."""
    if camera is not None:
        return Path(camera)
    source = Path(source)
    name = sequence_name(source)
    for root in (source.parent.parent, source.parent):
        meta_path = root / "dataset.yaml"
        if meta_path.exists():
            meta = read_yaml(meta_path, "omnitrack-dataset")
            for s in meta.get("sequences") or []:
                if s.get("name") == name:
                    cam = s.get("camera") or meta.get("camera")
                    if cam and (root / cam).exists():
                        return root / cam
            if meta.get("camera") and (root / meta["camera"]).exists():
                return root / meta["camera"]
    if Path(workspace_camera).exists():
        return Path(workspace_camera)
    raise MissingArtefactError(f"no camera for {source}: run omnitrack calibrate (writes {workspace_camera}), give "
                               f"--camera camera.yaml, or write an annulus camera.yaml (model: annulus, centre, "
                               f"annulus [r_min, r_max]) into the workspace")


__all__ = ["SequenceRef", "read_dataset", "camera_path_for", "is_source"]
