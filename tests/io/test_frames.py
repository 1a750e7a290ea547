"""Frame sources: image folders and videos stream with index/time; corrupt input names file and frame."""

import cv2
import numpy as np
import pytest

from omnitrack.errors import InputDataError
from omnitrack.io.frames import discover_sources, open_source, to_gray_float


def _frames(n=6, size=(48, 40)):
    out = []
    for i in range(n):
        img = np.zeros((size[1], size[0], 3), np.uint8)
        img[:, :, 1] = 20 * i
        cv2.circle(img, (10 + 4 * i, 20), 5, (255, 255, 255), -1)
        out.append(img)
    return out


def _write_video(path, frames, fps=10):
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    assert vw.isOpened()
    for f in frames:
        vw.write(f)
    vw.release()


def test_image_folder_streams_in_natural_order(tmp_path):
    d = tmp_path / "seq"
    d.mkdir()
    for i, f in enumerate(_frames(12)):
        cv2.imwrite(str(d / f"frame{i}.png"), f)  # frame10 must come after frame9
    src = open_source(d, fps=5)
    got = list(src)
    assert [f.index for f in got] == list(range(12))
    assert got[10].time == pytest.approx(2.0)
    assert got[10].image[0, 0, 1] == 200
    assert [f.index for f in src.frames(step=4)] == [0, 4, 8]


def test_video_streams(tmp_path):
    p = tmp_path / "v.mp4"
    _write_video(p, _frames(8))
    src = open_source(p)
    assert len(src) == 8 and src.size == (48, 40) and src.fps == pytest.approx(10)
    frames = list(src)
    assert [f.index for f in frames] == list(range(8))
    assert frames[3].time == pytest.approx(0.3)


def test_truncated_video_names_frame(tmp_path):
    p = tmp_path / "v.mp4"
    _write_video(p, [np.random.default_rng(i).integers(0, 255, (120, 160, 3), dtype=np.uint8) for i in range(30)])
    data = p.read_bytes()
    # keep the header/index (moov is written at the end by mp4v: cut the middle of the media data)
    cut = bytearray(data)
    mid = len(cut) // 2
    cut[mid - len(cut) // 4: mid + len(cut) // 4] = b"\0" * (2 * (len(cut) // 4))
    p.write_bytes(bytes(cut))
    with pytest.raises(InputDataError, match=r"v\.mp4.*frame"):
        for _ in open_source(p):
            pass


def test_corrupt_image_names_file_and_frame(tmp_path):
    d = tmp_path / "seq"
    d.mkdir()
    for i, f in enumerate(_frames(3)):
        cv2.imwrite(str(d / f"{i:03d}.png"), f)
    (d / "001.png").write_bytes(b"garbage")
    with pytest.raises(InputDataError, match=r"001\.png: frame 1"):
        list(open_source(d))


def test_not_a_video(tmp_path):
    p = tmp_path / "x.mp4"
    p.write_bytes(b"nope")
    with pytest.raises(InputDataError, match="cannot open as a video"):
        open_source(p)


def test_discover_dataset_and_errors(tmp_path):
    ds = tmp_path / "ds"
    (ds / "frames" / "a").mkdir(parents=True)
    (ds / "videos").mkdir()
    cv2.imwrite(str(ds / "frames" / "a" / "0.png"), _frames(1)[0])
    _write_video(ds / "videos" / "b.mp4", _frames(2))
    assert sorted(p.name for p in discover_sources([ds])) == ["a", "b.mp4"]
    with pytest.raises(InputDataError, match="does not exist"):
        discover_sources([tmp_path / "missing"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputDataError, match="no videos or image frames"):
        discover_sources([tmp_path / "empty"])


def test_gray_float_handles_16bit():
    img = np.array([[1000, 2000], [3000, 5000]], np.uint16)
    g = to_gray_float(img)
    assert g.dtype == np.float32 and g.min() == 0 and g.max() == pytest.approx(255)


def test_discover_dataset_split(tmp_path):
    import yaml

    ds = tmp_path / "ds"
    for name in ("train_000_visible", "test_000_visible", "test_001_thermal"):
        (ds / "frames" / name).mkdir(parents=True)
        cv2.imwrite(str(ds / "frames" / name / "000000.png"), _frames(1)[0])
    seqs = [{"name": n, "split": n.split("_")[0]} for n in ("train_000_visible", "test_000_visible",
                                                            "test_001_thermal")]
    (ds / "dataset.yaml").write_text(yaml.safe_dump({"format": "omnitrack-dataset", "version": 1,
                                                     "sequences": seqs}))
    assert [p.name for p in discover_sources([ds], split="test")] == ["test_000_visible", "test_001_thermal"]
    assert [p.name for p in discover_sources([ds], split="train")] == ["train_000_visible"]
    assert len(discover_sources([ds])) == 3
    seqs[0]["split"] = "test"
    (ds / "dataset.yaml").write_text(yaml.safe_dump({"format": "omnitrack-dataset", "version": 1,
                                                     "sequences": seqs}))
    with pytest.raises(InputDataError, match="no 'train' sequences"):
        discover_sources([ds], split="train")
