"""Frame sources: video files (any container cv2 reads) and folders of images, streamed in constant memory.

``open_source(path)`` → a :class:`FrameSource`; iterating it yields :class:`Frame` (index, time in seconds, image as
a numpy array: uint8/uint16, grayscale (H, W) or BGR (H, W, 3)). A corrupt, truncated or unreadable input raises
:class:`~omnitrack.errors.InputDataError` naming the file and the frame.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import InputDataError

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
VIDEO_EXTS = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".mpg", ".mpeg", ".webm", ".wmv", ".ts")


@dataclass
class Frame:
    index: int
    time: float
    image: np.ndarray


def _natural_key(p: Path):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)]


def list_images(folder: Path) -> list[Path]:
    return sorted((p for p in Path(folder).iterdir() if p.suffix.lower() in IMAGE_EXTS and p.is_file()),
                  key=_natural_key)


def sequence_name(path: str | Path) -> str:
    """The sequence name of an input: the video's stem or the folder's name."""
    p = Path(path)
    return p.stem if p.is_file() else p.name


def is_source(path: Path) -> bool:
    return (path.is_file() and path.suffix.lower() in VIDEO_EXTS) or (path.is_dir() and bool(list_images(path)))


def _split_names(dataset: Path, split: str | None) -> set[str] | None:
    """Names of the sequences of ``split`` in ``dataset/dataset.yaml`` (None = no filter)."""
    if split is None or not (dataset / "dataset.yaml").exists():
        return None
    from ..workspace import read_yaml

    meta = read_yaml(dataset / "dataset.yaml", "omnitrack-dataset")
    seqs = meta.get("sequences") or []
    names = {str(s.get("name")) for s in seqs if s.get("split") == split}
    if not names:
        known = sorted({str(s.get("split")) for s in seqs if s.get("split")})
        raise InputDataError(f"dataset {dataset} has no '{split}' sequences"
                             + (f" (its splits: {', '.join(known)})" if known else " (it has no splits)"))
    return names


def discover_sources(inputs, split: str | None = None) -> list[Path]:
    """Expand CLI inputs into sources: a video file, a frame folder, or a folder of videos / frame folders.

    A dataset folder (with ``videos/`` or ``frames/``) expands to the sequences inside it; with ``split``, only the
    sequences its ``dataset.yaml`` labels with that split (``train`` / ``test``).
    """
    out: list[Path] = []
    for raw in inputs:
        p = Path(raw)
        if not p.exists():
            raise InputDataError(f"input {p} does not exist; give a video file, a folder of frames or a folder of videos")
        if p.is_file():
            if p.suffix.lower() not in VIDEO_EXTS:
                raise InputDataError(f"input {p}: '{p.suffix}' is not a video extension "
                                     f"({', '.join(VIDEO_EXTS)}); give a video or a folder of frames")
            out.append(p)
            continue
        sub = [d for d in (p / "frames", p / "videos") if d.is_dir()]  # lossless frames first
        if sub:
            wanted = _split_names(p, split)
            seen = set()
            for d in sub:
                for q in sorted(d.iterdir(), key=_natural_key):
                    name = sequence_name(q)
                    if wanted is not None and name not in wanted:
                        continue
                    if name not in seen and is_source(q):
                        seen.add(name)
                        out.append(q)
            continue
        if list_images(p):
            out.append(p)
            continue
        children = [q for q in sorted(p.iterdir(), key=_natural_key) if is_source(q)]
        if not children:
            raise InputDataError(f"input {p}: no videos or image frames found inside; "
                                 f"expected *.mp4/*.avi/... files or folders of *.png/*.jpg")
        out.extend(children)
    return out


class FrameSource:
    """Streams the frames of one video file or image folder."""

    def __init__(self, path: str | Path, fps: float | None = None):
        self.path = Path(path)
        self.name = sequence_name(self.path)
        if not self.path.exists():
            raise InputDataError(f"{self.path}: no such video or frame folder")
        self.is_video = self.path.is_file()
        self._fps_arg = fps
        if self.is_video:
            import cv2

            cap = cv2.VideoCapture(str(self.path))
            if not cap.isOpened():
                raise InputDataError(f"{self.path}: cannot open as a video (unknown container or codec, or not a "
                                     f"video); convert it with ffmpeg or give a folder of frames")
            self._count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
            vfps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
            self.size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
            cap.release()
            self.fps = fps or (vfps if vfps > 0 else 10.0)
            self._files: list[Path] = []
        else:
            self._files = list_images(self.path)
            if not self._files:
                raise InputDataError(f"{self.path}: folder holds no image frames ({', '.join(IMAGE_EXTS)})")
            self._count = len(self._files)
            self.fps = fps or 10.0
            self.size = None

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[Frame]:
        return self.frames()

    def frames(self, step: int = 1, start: int = 0, stop: int | None = None) -> Iterator[Frame]:
        if self.is_video:
            yield from self._video_frames(step, start, stop)
        else:
            yield from self._image_frames(step, start, stop)

    def _image_frames(self, step, start, stop):
        import cv2

        files = self._files[start:stop]
        for k, f in enumerate(files):
            idx = start + k
            if k % step:
                continue
            img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise InputDataError(f"{f}: frame {idx} of {self.path} cannot be decoded (corrupt or not an image)")
            if img.ndim == 3 and img.shape[2] == 4:
                img = img[:, :, :3]
            if self.size is None:
                self.size = (img.shape[1], img.shape[0])
            elif (img.shape[1], img.shape[0]) != self.size:
                raise InputDataError(f"{f}: frame {idx} is {img.shape[1]}x{img.shape[0]}, earlier frames are "
                                     f"{self.size[0]}x{self.size[1]}; all frames of a sequence must share one size")
            yield Frame(idx, idx / self.fps, img)

    def _video_frames(self, step, start, stop):
        import cv2

        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise InputDataError(f"{self.path}: cannot open as a video")
        try:
            if start:
                cap.set(cv2.CAP_PROP_POS_FRAMES, start)
            idx = start
            while stop is None or idx < stop:
                ok = cap.grab()
                if not ok:
                    if self._count and idx < self._count - 1:
                        raise InputDataError(f"{self.path}: cannot decode frame {idx} of {self._count} "
                                             f"(file truncated or corrupt); frames before it were read")
                    if idx == 0:
                        raise InputDataError(f"{self.path}: no decodable frames (corrupt video or missing codec)")
                    break
                if (idx - start) % step == 0:
                    ok, img = cap.retrieve()
                    if not ok or img is None:
                        raise InputDataError(f"{self.path}: cannot decode frame {idx} (corrupt data)")
                    yield Frame(idx, idx / self.fps, img)
                idx += 1
        finally:
            cap.release()


def open_source(path: str | Path, fps: float | None = None) -> FrameSource:
    return FrameSource(path, fps=fps)


def to_gray(img: np.ndarray) -> np.ndarray:
    """Any frame → single-channel array of the same dtype (BGR → luminance)."""
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] == 1:
        return img[:, :, 0]
    import cv2

    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


def to_gray_float(img: np.ndarray) -> np.ndarray:
    """Any frame → float32 gray in [0, 255] (16-bit thermal is rescaled by its own range)."""
    g = to_gray(img)
    if g.dtype == np.uint8:
        return g.astype(np.float32)
    g = g.astype(np.float32)
    lo, hi = float(g.min()), float(g.max())
    return (g - lo) * (255.0 / (hi - lo)) if hi > lo else np.zeros_like(g)
