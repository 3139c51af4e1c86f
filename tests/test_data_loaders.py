"""Dataset loaders on tiny folders built in each layout: HPatches, EuRoC, KITTI, frame folders, videos."""

from __future__ import annotations

import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from kornia_selc import DTypeError
from kornia_selc.data import (
    ClipDataset,
    DataFormatError,
    DatasetNotFoundError,
    EuRoCDataset,
    HPatchesDataset,
    ImageFolderDataset,
    KITTIOdometryDataset,
    VideoDataset,
    iter_clips,
    load_photo,
    read_homography,
    write_hpatches,
)
from kornia_selc.data.homographies import homography_overlap, warp_image
from kornia_selc.data.hpatches import OVERSIZE_SEQUENCES
from kornia_selc.data.photos import image_file_problem
from kornia_selc.errors import SELCError, ShapeError, ValueRangeError


def gray_frame(k: int, size: tuple[int, int] = (24, 32)) -> np.ndarray:
    """A distinct uint8 frame: a crop of a real photo, brightened by ``k``."""
    photo = (load_photo("camera")[100 : 100 + size[0], 100 : 100 + size[1]] * 200).astype(np.uint8)
    return photo + np.uint8(10 * (k % 5))


def truncate(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def ncc(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))


# ----------------------------------------------------------------------------------------------- HPatches


def test_write_and_read_hpatches(tmp_path: Path) -> None:
    folders = write_hpatches(tmp_path, photos=["coins", "gravel"], image_size=(96, 128), seed=1)
    assert [f.name for f in folders] == ["i_coins", "i_gravel", "l_coins", "l_gravel", "v_coins", "v_gravel"]
    for folder in folders:
        names = sorted(p.name for p in folder.iterdir())
        assert names == [
            "1.ppm",
            "2.ppm",
            "3.ppm",
            "4.ppm",
            "5.ppm",
            "6.ppm",
            "H_1_2",
            "H_1_3",
            "H_1_4",
            "H_1_5",
            "H_1_6",
        ]
        assert (folder / "1.ppm").read_bytes()[:2] == b"P6"  # colour PPM like HPatches
    data = HPatchesDataset(tmp_path)
    assert len(data) == 6 and data.names[0] == "i_coins"
    assert [len(HPatchesDataset(tmp_path, split=s)) for s in ("i", "v", "l")] == [2, 2, 2]
    item = HPatchesDataset(tmp_path, split="v")[1]
    assert item["name"] == "v_gravel" and item["split"] == "v"
    assert len(item["images"]) == 6 and all(im.shape == (1, 96, 128) for im in item["images"])
    assert item["images"][0].dtype == torch.float32
    assert item["homographies"].shape == (5, 3, 3) and item["homographies"].dtype == torch.float64
    assert np.allclose(item["homographies"][2].numpy(), read_homography(tmp_path / "v_gravel" / "H_1_4"))
    # the stored homographies relate the stored images (viewpoint images only differ mildly in light)
    images = [im[0].numpy() for im in item["images"]]
    for k in range(1, 6):
        H = item["homographies"][k - 1].numpy()
        warped = warp_image(images[0], H)
        mask = cv2.erode(warp_image(np.ones_like(images[0]), H, interpolation="nearest"), np.ones((5, 5))) > 0.5
        good = ncc(warped[mask], images[k][mask])
        bad = ncc(warp_image(images[0], np.array([[1.0, 0, 3], [0, 1, 3], [0, 0, 1]]) @ H)[mask], images[k][mask])
        assert good > 0.8 and good > bad + 0.1
    overlaps = [homography_overlap(h.numpy(), (96, 128)) for h in item["homographies"]]
    assert overlaps == sorted(overlaps, reverse=True)  # viewpoint change grows along the sequence
    illum = HPatchesDataset(tmp_path, split="i", color=True)[0]
    assert torch.equal(illum["homographies"], torch.eye(3, dtype=torch.float64).expand(5, 3, 3))
    assert illum["images"][0].shape == (3, 96, 128)


def test_write_hpatches_determinism_and_overwrite(tmp_path: Path) -> None:
    a = write_hpatches(tmp_path / "a", photos=["coins"], splits=["low_quality"], image_size=(48, 64), seed=3)
    b = write_hpatches(tmp_path / "b", photos=["coins"], splits=["low_quality"], image_size=(48, 64), seed=3)
    for name in ("1.ppm", "4.ppm", "H_1_5"):
        assert (a[0] / name).read_bytes() == (b[0] / name).read_bytes()
    with pytest.raises(FileExistsError, match="l_coins"):
        write_hpatches(tmp_path / "a", photos=["coins"], splits=["low_quality"], image_size=(48, 64))
    write_hpatches(
        tmp_path / "a", photos=["coins"], splits=["low_quality"], image_size=(48, 64), seed=4, overwrite=True
    )
    assert (a[0] / "1.ppm").read_bytes() != (b[0] / "1.ppm").read_bytes()
    assert not list((tmp_path / "a" / "l_coins").glob("*.tmp"))
    with pytest.raises(ValueRangeError, match="splits"):
        write_hpatches(tmp_path / "c", splits=["night"])


def _official_sequence(root: Path, name: str, size: tuple[int, int] = (20, 30)) -> Path:
    folder = root / name
    folder.mkdir(parents=True)
    for k in range(1, 7):
        cv2.imwrite(str(folder / f"{k}.ppm"), cv2.cvtColor(gray_frame(k, size), cv2.COLOR_GRAY2BGR))
    for k in range(2, 7):
        (folder / f"H_1_{k}").write_text(f"1 0 {k}\n0 1 0\n0 0 1\n")
    return folder


def test_hpatches_official_layout_oversize_and_corrupt(tmp_path: Path) -> None:
    root = tmp_path / "hpatches-sequences-release"
    for name in ("i_ajuntament", "i_dc", "v_boat", "v_talent", "v_wall"):
        _official_sequence(root, name)
    (root / "not_a_sequence_folder").mkdir()
    assert len(HPatchesDataset(tmp_path)) == 5  # found under hpatches-sequences-release
    kept = HPatchesDataset(tmp_path, exclude_oversize=True)
    assert kept.names == ["i_ajuntament", "v_boat", "v_wall"]
    assert set(OVERSIZE_SEQUENCES) >= {"i_dc", "v_talent"} and len(OVERSIZE_SEQUENCES) == 8
    assert HPatchesDataset(root, split="v")[0]["homographies"][3, 0, 2] == 5.0
    truncate(root / "v_boat" / "3.ppm")
    (root / "v_wall" / "H_1_4").unlink()
    with pytest.warns(UserWarning) as record:
        data = HPatchesDataset(root, split="v")
    messages = " ".join(str(w.message) for w in record)
    assert "3.ppm" in messages and "v_boat" in messages and "H_1_4" in messages
    assert data.names == ["v_talent"]
    (root / "v_talent" / "H_1_2").write_text("1 0 0\n0 1\n")
    with pytest.raises(DataFormatError, match="H_1_2"):
        data[0]


def test_hpatches_missing_and_empty(tmp_path: Path) -> None:
    with pytest.raises(DatasetNotFoundError, match="nowhere") as info:
        HPatchesDataset(tmp_path / "nowhere")
    assert isinstance(info.value, FileNotFoundError) and isinstance(info.value, SELCError)
    assert "1.ppm" in str(info.value)  # names the layout expected
    with pytest.raises(DatasetNotFoundError, match="no valid HPatches sequence"):
        HPatchesDataset(tmp_path)
    with pytest.raises(ValueRangeError, match="split"):
        HPatchesDataset(tmp_path, split="x")


# ----------------------------------------------------------------------------------------------- EuRoC


def _euroc(root: Path, count: int = 5, t0: int = 1403636579763555584) -> list[int]:
    data = root / "mav0" / "cam0" / "data"
    data.mkdir(parents=True)
    stamps = [t0 + 50_000_000 * k for k in range(count)]
    lines = ["#timestamp [ns],filename"]
    for k, stamp in enumerate(stamps):
        cv2.imwrite(str(data / f"{stamp}.png"), gray_frame(k))
        lines.append(f"{stamp},{stamp}.png")
    (root / "mav0" / "cam0" / "data.csv").write_text("\n".join(lines) + "\n")
    return stamps


def test_euroc_reads_frames_and_timestamps(tmp_path: Path) -> None:
    stamps = _euroc(tmp_path)
    data = EuRoCDataset(tmp_path)
    assert len(data) == 5
    item = data[3]
    assert item["timestamp_ns"] == stamps[3] and item["timestamp"] == pytest.approx(stamps[3] * 1e-9)
    assert item["index"] == 3 and item["path"].endswith(f"{stamps[3]}.png")
    assert item["image"].shape == (1, 24, 32) and item["image"].dtype == torch.float32
    assert np.allclose(item["image"][0].numpy() * 255, gray_frame(3), atol=1e-3)
    assert EuRoCDataset(tmp_path / "mav0", color=True)[0]["image"].shape == (3, 24, 32)
    batch = next(iter(DataLoader(data, batch_size=2)))
    assert batch["image"].shape == (2, 1, 24, 32) and batch["timestamp_ns"].tolist() == stamps[:2]


def test_euroc_corrupt_frame_and_bad_line_are_skipped(tmp_path: Path) -> None:
    stamps = _euroc(tmp_path)
    bad = tmp_path / "mav0" / "cam0" / "data" / f"{stamps[2]}.png"
    bad.write_bytes(b"this is not an image")
    csv = tmp_path / "mav0" / "cam0" / "data.csv"
    csv.write_text(csv.read_text() + "garbage line\n")
    with pytest.warns(UserWarning) as record:
        data = EuRoCDataset(tmp_path)
    messages = [str(w.message) for w in record]
    assert any(str(bad) in m for m in messages)
    assert any("malformed line 7" in m for m in messages)
    assert len(data) == 4 and [data[k]["index"] for k in range(4)] == [0, 1, 3, 4]
    assert data[2]["timestamp_ns"] == stamps[3]


def test_euroc_malformed_csv_raises_a_typed_error_naming_file_and_line(tmp_path: Path) -> None:
    stamps = _euroc(tmp_path, count=3)
    csv = tmp_path / "mav0" / "cam0" / "data.csv"
    csv.write_bytes(csv.read_bytes() + b"1403636580000000000,\xff\xfe.png\n")
    with pytest.raises(DataFormatError, match=r"data\.csv, line 5: not UTF-8") as info:
        EuRoCDataset(tmp_path)
    assert isinstance(info.value, SELCError) and not isinstance(info.value, UnicodeDecodeError)
    csv.write_text(f"#timestamp [ns],filename\n{stamps[0]},{stamps[0]}.png\n\u00b2\u00b3,x.png\n")  # digits, not ASCII
    with pytest.warns(UserWarning, match="malformed line 3"):
        assert len(EuRoCDataset(tmp_path)) == 1


def test_euroc_missing(tmp_path: Path) -> None:
    with pytest.raises(DatasetNotFoundError, match="mav0/cam0/data.csv") as info:
        EuRoCDataset(tmp_path)
    assert "#timestamp [ns],filename" in str(info.value)
    _euroc(tmp_path, count=2)
    with pytest.raises(DatasetNotFoundError, match="cam1"):
        EuRoCDataset(tmp_path, camera="cam1")


# ----------------------------------------------------------------------------------------------- KITTI


def _kitti(root: Path, count: int = 5, poses: bool = True) -> Path:
    images = root / "sequences" / "03" / "image_0"
    images.mkdir(parents=True)
    for k in range(count):
        cv2.imwrite(str(images / f"{k:06d}.png"), gray_frame(k))
    (root / "sequences" / "03" / "times.txt").write_text("".join(f"{0.1 * k:.6e}\n" for k in range(count)))
    if poses:
        (root / "poses").mkdir()
        rows = [np.hstack([np.eye(3), [[0.0], [0.0], [float(k)]]]).reshape(-1) for k in range(count)]
        np.savetxt(root / "poses" / "03.txt", np.stack(rows))
    return images


def test_kitti_reads_frames_times_poses(tmp_path: Path) -> None:
    images = _kitti(tmp_path)
    truncate(images / "000002.png")
    with pytest.warns(UserWarning, match="000002.png"):
        data = KITTIOdometryDataset(tmp_path, sequence=3)
    assert len(data) == 4
    item = data[2]
    assert item["index"] == 3 and item["timestamp"] == pytest.approx(0.3)
    assert item["pose"].shape == (3, 4) and item["pose"][2, 3] == 3.0
    assert np.allclose(item["image"][0].numpy() * 255, gray_frame(3), atol=1e-3)
    with pytest.warns(UserWarning, match="000002.png"):  # the sequence folder itself, decoding every file
        same = KITTIOdometryDataset(tmp_path / "sequences" / "03", validate="decode")
    assert same.paths == data.paths


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("times", b"0.0\n0.1\nabc\n0.3\n0.4\n", r"times\.txt, line 3: a timestamp must be numbers"),
        ("times", b"0.0\n0.1 0.2\n", r"times\.txt, line 2: a timestamp must be 1 number"),
        ("times", b"0.0\n\xff\n", r"times\.txt, line 2: not UTF-8"),
        ("times", b"0.0\nnan\n", r"times\.txt, line 2: a timestamp must be finite"),
        ("poses", b"1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0\n", r"03\.txt, line 2: a pose .* must be 12 number"),
        ("poses", b"1 0 0 0 0 1 0 0 0 0 1 x\n", r"03\.txt, line 1: a pose .* must be numbers"),
    ],
)
def test_kitti_malformed_files_raise_a_typed_error_naming_file_and_line(
    tmp_path: Path, name: str, content: bytes, message: str
) -> None:
    images = _kitti(tmp_path)
    target = images.parent / "times.txt" if name == "times" else tmp_path / "poses" / "03.txt"
    target.write_bytes(content)
    with pytest.raises(DataFormatError, match=message):
        KITTIOdometryDataset(tmp_path, "03")


def test_kitti_missing(tmp_path: Path) -> None:
    with pytest.raises(DatasetNotFoundError, match="image_0") as info:
        KITTIOdometryDataset(tmp_path, "00")
    assert "times.txt" in str(info.value)
    images = _kitti(tmp_path, poses=False)
    (images.parent / "times.txt").unlink()
    with pytest.raises(DatasetNotFoundError, match="times.txt"):
        KITTIOdometryDataset(tmp_path, "03")


# ------------------------------------------------------------------------------------------ frame folders


def test_image_folder_natural_order_and_corrupt_jpeg(tmp_path: Path) -> None:
    for k in (10, 2, 1, 33):
        cv2.imwrite(str(tmp_path / f"frame{k}.jpg"), gray_frame(k))
    (tmp_path / "notes.txt").write_text("not a frame")
    truncate(tmp_path / "frame10.jpg")
    with pytest.warns(UserWarning, match="frame10.jpg"):
        data = ImageFolderDataset(tmp_path)
    assert [Path(p).name for p in data.paths] == ["frame1.jpg", "frame2.jpg", "frame33.jpg"]
    assert [data[k]["index"] for k in range(3)] == [0, 1, 3]
    assert data[-1]["path"].endswith("frame33.jpg")
    with pytest.raises(IndexError):
        data[3]


def test_image_folder_validate_modes(tmp_path: Path) -> None:
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"{k}.png"), gray_frame(k))
    good = (tmp_path / "1.png").read_bytes()
    # valid signature, header and end chunk, but the pixel data is garbage
    (tmp_path / "1.png").write_bytes(good[:33] + bytes(len(good) - 45) + good[-12:])
    assert image_file_problem(tmp_path / "1.png") is None
    lenient = ImageFolderDataset(tmp_path)
    assert len(lenient) == 3
    with pytest.raises(DataFormatError, match="1.png"):
        lenient[1]
    with pytest.warns(UserWarning, match="1.png"):
        strict = ImageFolderDataset(tmp_path, validate="decode")
    assert len(strict) == 2
    with pytest.raises(ValueRangeError, match="validate"):
        ImageFolderDataset(tmp_path, validate="maybe")


def test_image_folder_missing_and_empty(tmp_path: Path) -> None:
    with pytest.raises(DatasetNotFoundError, match="missing"):
        ImageFolderDataset(tmp_path / "missing")
    with pytest.raises(DatasetNotFoundError, match="no image files"):
        ImageFolderDataset(tmp_path)


def test_image_file_problem_formats(tmp_path: Path) -> None:
    image = gray_frame(1)
    for ext in (".png", ".jpg", ".ppm", ".pgm", ".bmp", ".tif"):
        path = tmp_path / f"a{ext}"
        assert cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if ext == ".ppm" else image)
        assert image_file_problem(path) is None, ext
        truncate(path, 0.6)
        if ext != ".tif":  # TIFF is checked by signature only
            assert image_file_problem(path) is not None, ext
    (tmp_path / "empty.png").write_bytes(b"")
    assert image_file_problem(tmp_path / "empty.png") == "empty file"
    assert "unreadable" in str(image_file_problem(tmp_path / "none.png"))


# ----------------------------------------------------------------------------------------------- video


def _video(path: Path, count: int = 6, fps: float = 15.0) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (32, 24))
    assert writer.isOpened()
    for k in range(count):
        writer.write(cv2.cvtColor(np.full((24, 32), 30 * k + 20, np.uint8), cv2.COLOR_GRAY2BGR))
    writer.release()


def test_video_reads_in_any_order(tmp_path: Path) -> None:
    path = tmp_path / "clip.avi"
    _video(path)
    video = VideoDataset(path)
    assert len(video) == 6 and video.fps == pytest.approx(15.0)
    for k in (0, 1, 4, 2, 5):  # sequential and seeking
        item = video[k]
        assert item["index"] == k and item["timestamp"] == pytest.approx(k / 15.0)
        assert float(item["image"].mean()) * 255 == pytest.approx(30 * k + 20, abs=3)
    assert video[1]["image"].shape == (1, 24, 32)
    assert VideoDataset(path, color=True, exact_length=True)[3]["image"].shape == (3, 24, 32)
    items = list(iter(video))
    assert [it["index"] for it in items] == list(range(6))
    copy = pickle.loads(pickle.dumps(video))  # what DataLoader workers get
    assert torch.equal(copy[4]["image"], video[4]["image"])
    batch = next(iter(DataLoader(video, batch_size=3, num_workers=0)))
    assert batch["image"].shape == (3, 1, 24, 32)


def test_truncated_video_reports_the_frames_it_can_read(tmp_path: Path) -> None:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    rng = np.random.default_rng(0)
    for _ in range(30):
        writer.write((rng.random((48, 64, 3)) * 255).astype(np.uint8))  # noise: large, even JPEG frames
    writer.release()
    assert len(VideoDataset(path)) == 30
    truncate(path, keep=0.5)
    assert cv2.VideoCapture(str(path)).get(cv2.CAP_PROP_FRAME_COUNT) == 30  # the header still says 30
    with pytest.warns(UserWarning, match="declares 30 frames but only 1[0-9] can be read"):
        video = VideoDataset(path)
    count = len(video)
    assert 10 <= count < 30
    assert len(list(iter(video))) == count and video[count - 1]["index"] == count - 1
    with pytest.raises(IndexError):
        video[count]


def test_video_missing_and_unreadable(tmp_path: Path) -> None:
    with pytest.raises(DatasetNotFoundError, match="nothing.avi"):
        VideoDataset(tmp_path / "nothing.avi")
    (tmp_path / "fake.avi").write_text("not a video")
    with pytest.raises(DataFormatError, match="fake.avi"):
        VideoDataset(tmp_path / "fake.avi")


# ----------------------------------------------------------------------------------------------- clips


def test_clip_dataset_and_iter_clips(tmp_path: Path) -> None:
    stamps = _euroc(tmp_path / "euroc", count=7)
    frames = EuRoCDataset(tmp_path / "euroc")
    clips = ClipDataset(frames, clip_length=3, stride=2)
    assert len(clips) == 3
    clip = clips[2]
    assert clip["frames"].shape == (3, 1, 24, 32) and clip["start"] == 4
    assert clip["index"].tolist() == [4, 5, 6]
    assert torch.allclose(clip["timestamp"], torch.tensor(stamps[4:7], dtype=torch.float64) * 1e-9)
    assert torch.equal(clip["frames"][1], frames[5]["image"])
    path = tmp_path / "clip.avi"
    _video(path, count=5)
    streamed = list(iter_clips(VideoDataset(path), clip_length=2, stride=2))
    assert [c["index"].tolist() for c in streamed] == [[0, 1], [2, 3]]
    assert list(iter_clips(iter(VideoDataset(path)), 5))[0]["frames"].shape == (5, 1, 24, 32)
    with pytest.raises(ValueRangeError, match="clip_length"):
        ClipDataset(frames, clip_length=8)
    with pytest.raises(ValueRangeError, match="stride"):
        ClipDataset(frames, clip_length=2, stride=0)
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    cv2.imwrite(str(mixed / "0.png"), gray_frame(0))
    cv2.imwrite(str(mixed / "1.png"), gray_frame(1, size=(30, 32)))
    with pytest.raises(ShapeError, match="1.png"):
        ClipDataset(ImageFolderDataset(mixed), clip_length=2)[0]


def test_truncated_jpeg_is_refused_with_its_name(tmp_path: Path) -> None:
    from kornia_selc.data import read_image

    path = tmp_path / "cut.jpg"
    rng = np.random.default_rng(0)
    cv2.imwrite(str(path), (rng.random((120, 160, 3)) * 255).astype(np.uint8))
    whole = path.read_bytes()
    assert read_image(path).shape == (120, 160)
    path.write_bytes(whole[: len(whole) * 2 // 3])  # OpenCV decodes this with grey for the lost part
    with pytest.raises(DataFormatError, match="cut.jpg.*truncated"):
        read_image(path)
    path.write_bytes(whole + b"appended after the end marker")  # still a whole image
    assert read_image(path, color=True).shape == (120, 160, 3)
    with pytest.raises(DTypeError, match="path"):
        read_image(3)  # type: ignore[arg-type]
