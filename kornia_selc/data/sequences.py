"""Frame sequences from disk: EuRoC (ASL layout), KITTI odometry, any folder of frames, a video file.

Every dataset yields dicts with ``image`` (a ``(C,H,W)`` float32 tensor in [0, 1]; grayscale ``C=1`` by
default, RGB ``C=3`` with ``color=True``), ``index`` (the frame's number in the recording: its row in
``data.csv``, its KITTI frame number, its position in the sorted folder or in the video), ``path`` and, where
the format has them, ``timestamp`` (seconds, float) and more (``timestamp_ns`` for EuRoC, ``pose`` for KITTI
when the poses file is there).

Index semantics: the image files are checked when a dataset is built, cheaply from their headers
(:func:`~kornia_selc.data.photos.image_file_problem`; ``validate="decode"`` decodes every file instead, ``"none"``
skips the check). A missing or corrupt file is skipped with a :func:`warnings.warn` naming it, so dataset
positions ``0 .. len - 1`` run over the valid frames, and ``item["index"]`` still tells the frame's number
in the recording (a gap shows where a frame was skipped). A file that passes the header check but still
fails to decode raises :class:`~kornia_selc.data.DataFormatError` naming it when read. A video is decoded
as it is read: an undecodable frame is skipped with a warning and the next frame is returned (its
``index`` says which).

A missing folder or file raises :class:`~kornia_selc.data.DatasetNotFoundError` (a
:class:`FileNotFoundError`) naming the path and the layout expected.

:class:`ClipDataset` and :func:`iter_clips` turn any of these into clips of consecutive frames for training.
"""

from __future__ import annotations

import os
import warnings
from collections import deque
from pathlib import Path
from typing import Any, Iterable, Iterator, Optional, Sequence, Union

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from .._checks import check_bool, check_choice, check_path
from ..errors import DTypeError, ShapeError, ValueRangeError
from ..frames import as_image
from .common import check_index
from .photos import (
    IMAGE_EXTENSIONS,
    DataFormatError,
    DatasetNotFoundError,
    convert_image,
    image_file_problem,
    list_images,
    read_image,
)

__all__ = [
    "ClipDataset",
    "EuRoCDataset",
    "FrameFolderDataset",
    "ImageFolderDataset",
    "KITTIOdometryDataset",
    "VideoDataset",
    "iter_clips",
]

PathLike = Union[str, "os.PathLike[str]"]
_VALIDATE = ("header", "decode", "none")


class FrameFolderDataset(Dataset):
    """Frames stored as image files, one record per frame (the base of the file-based loaders).

    Args:
        records: one dict per frame with at least ``path`` and ``index``; other keys (``timestamp``, ...)
            are passed through to the items.
        color: RGB instead of grayscale.
        validate: ``"header"`` (cheap header check), ``"decode"`` (decode every file) or ``"none"``.
        description: what the frames are, for error messages.

    Example:
        >>> import tempfile, os, cv2, numpy as np
        >>> from kornia_selc.data import FrameFolderDataset
        >>> folder = tempfile.mkdtemp()
        >>> _ = cv2.imwrite(os.path.join(folder, "a.png"), np.zeros((4, 6), np.uint8))
        >>> frames = FrameFolderDataset([{"path": os.path.join(folder, "a.png"), "index": 0}])
        >>> frames[0]["image"].shape
        torch.Size([1, 4, 6])
    """

    def __init__(
        self,
        records: Sequence[dict[str, Any]],
        color: bool = False,
        validate: str = "header",
        description: str = "frames",
    ) -> None:
        check_choice(validate, "validate", _VALIDATE)
        self.color = check_bool(color, "color")
        _check_text(description, "description")
        if isinstance(records, (str, bytes, dict, torch.Tensor, np.ndarray)) or not isinstance(records, Iterable):
            raise DTypeError(
                f"records must be a sequence of dicts with 'path' and 'index', got {type(records).__name__}"
            )
        self.validate = validate
        self.records: list[dict[str, Any]] = []
        for k, record in enumerate(records):
            if not isinstance(record, dict) or "path" not in record:
                raise DTypeError(f"records[{k}] must be a dict with 'path' and 'index', got {type(record).__name__}")
            path = check_path(record["path"], f"records[{k}]['path']")
            problem = None
            if validate == "header":
                problem = image_file_problem(path)
            elif validate == "decode":
                problem = image_file_problem(path) or self._decode_problem(path)
            elif not path.is_file():
                problem = "file not found"
            if problem is not None:
                warnings.warn(f"skipping frame {path}: {problem}", stacklevel=3)
                continue
            self.records.append({**record, "path": str(path)})
        if not self.records:
            raise DatasetNotFoundError(f"no readable frame in {description}")

    @staticmethod
    def _decode_problem(path: Path) -> Optional[str]:
        return None if cv2.imread(str(path), cv2.IMREAD_UNCHANGED) is not None else "OpenCV cannot decode it"

    @property
    def paths(self) -> list[str]:
        """Paths of the frames, in order."""
        return [r["path"] for r in self.records]

    def __len__(self) -> int:
        return len(self.records)

    def __getitem__(self, index: int) -> dict[str, Any]:
        record = self.records[check_index(index, len(self.records), "frames")]
        try:
            image = read_image(record["path"], self.color)
        except DataFormatError:
            raise DataFormatError(
                f"cannot decode frame {record['path']} (its header looked valid; build the dataset with "
                "validate='decode' to skip such files)"
            ) from None
        return {"image": as_image(image, "image")[0], **record}


def _read_lines(path: Path) -> list[str]:
    """Lines of a UTF-8 text file; undecodable bytes raise :class:`DataFormatError` naming the file and line."""
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise DataFormatError(f"{path}, line {line}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    return text.splitlines()


def _read_table(path: Path, columns: int, what: str) -> np.ndarray:
    """``(R, columns)`` float64: the whitespace-separated numbers of each non-empty line of a text file.

    Raises:
        DataFormatError: a line that does not hold ``columns`` finite numbers (naming the file and line).
    """
    rows = []
    for number, line in enumerate(_read_lines(path), start=1):
        parts = line.split()
        if not parts:
            continue
        shown = line.strip()[:80]
        if len(parts) != columns:
            raise DataFormatError(
                f"{path}, line {number}: {what} must be {columns} number(s), got {len(parts)}: {shown!r}"
            )
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise DataFormatError(f"{path}, line {number}: {what} must be numbers, got {shown!r}") from None
        if not all(np.isfinite(values)):
            raise DataFormatError(f"{path}, line {number}: {what} must be finite, got {shown!r}")
        rows.append(values)
    return np.array(rows, np.float64).reshape(-1, columns)


def _check_text(value: object, name: str) -> str:
    """Check a non-empty ``str`` argument (a camera or sequence name, a description)."""
    if not isinstance(value, str):
        raise DTypeError(f"{name} must be a str, got {type(value).__name__}")
    if not value:
        raise ValueRangeError(f"{name} must not be empty")
    return value


def _find_euroc(root: Path, camera: str) -> Path:
    for base in (root / "mav0", root):
        if (base / camera / "data.csv").is_file():
            return base / camera
    expected = root / "mav0" / camera / "data.csv"
    raise DatasetNotFoundError(
        f"EuRoC camera list not found: {expected} (expected the ASL layout: "
        f"<root>/mav0/{camera}/data.csv with lines '#timestamp [ns],filename' and the images in "
        f"<root>/mav0/{camera}/data/)"
    )


class EuRoCDataset(FrameFolderDataset):
    """A camera of a EuRoC MAV sequence, in the ASL layout.

    ``<root>/mav0/<camera>/data.csv`` lists ``#timestamp [ns],filename`` and the images are
    ``<root>/mav0/<camera>/data/<filename>``; ``root`` may also be the ``mav0`` folder itself. Items carry
    ``timestamp`` (seconds, float), ``timestamp_ns`` (int, exact), ``index`` (row in ``data.csv``) and
    ``path``. Malformed lines of ``data.csv`` and missing or corrupt images are skipped with a warning.

    Args:
        root: the sequence folder (e.g. ``MH_01_easy``).
        camera: ``"cam0"`` (left) or ``"cam1"`` (right).
        color: RGB instead of grayscale (EuRoC images are grayscale; RGB repeats them).
        validate: as for :class:`FrameFolderDataset`.

    Raises:
        DatasetNotFoundError: ``data.csv`` is missing, or no listed image is readable.
        DataFormatError: ``data.csv`` is not UTF-8 text (the message names the file and line).

    Example:
        >>> import tempfile, os, cv2, numpy as np
        >>> from kornia_selc.data import EuRoCDataset
        >>> root = tempfile.mkdtemp(); data = os.path.join(root, "mav0", "cam0", "data")
        >>> os.makedirs(data)
        >>> _ = cv2.imwrite(os.path.join(data, "1403636579763555584.png"), np.zeros((4, 6), np.uint8))
        >>> with open(os.path.join(root, "mav0", "cam0", "data.csv"), "w") as f:
        ...     _ = f.write("#timestamp [ns],filename\\n1403636579763555584,1403636579763555584.png\\n")
        >>> item = EuRoCDataset(root)[0]
        >>> item["timestamp_ns"], item["image"].shape
        (1403636579763555584, torch.Size([1, 4, 6]))
    """

    def __init__(self, root: PathLike, camera: str = "cam0", color: bool = False, validate: str = "header") -> None:
        base = check_path(root, "root")
        _check_text(camera, "camera")
        check_choice(validate, "validate", _VALIDATE)
        check_bool(color, "color")
        folder = _find_euroc(base, camera)
        csv = folder / "data.csv"
        records: list[dict[str, Any]] = []
        row = 0
        for number, line in enumerate(_read_lines(csv), start=1):
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            parts = [p.strip() for p in text.split(",")]
            if len(parts) < 2 or not (parts[0].isascii() and parts[0].isdigit()) or not parts[1]:
                warnings.warn(f"skipping malformed line {number} of {csv}: {text!r}", stacklevel=2)
                continue
            stamp = int(parts[0])
            records.append(
                {
                    "path": folder / "data" / parts[1],
                    "index": row,
                    "timestamp": stamp * 1e-9,
                    "timestamp_ns": stamp,
                }
            )
            row += 1
        self.root = folder
        super().__init__(records, color, validate, description=f"{csv} (ASL layout, images in {folder / 'data'})")


class KITTIOdometryDataset(FrameFolderDataset):
    """A camera of a KITTI odometry sequence.

    Images are ``<root>/sequences/<NN>/<camera>/<frame>.png`` and ``<root>/sequences/<NN>/times.txt`` holds
    one timestamp (seconds) per frame; ``root`` may also be the sequence folder itself. When
    ``<root>/poses/<NN>.txt`` exists (sequences 00-10), items also carry ``pose``, the ``(3,4)`` float64
    camera-to-world matrix of the left camera. Items carry ``timestamp``, ``index`` (the frame number) and
    ``path``.

    Args:
        root: the dataset folder (holding ``sequences/``).
        sequence: ``"00"`` ... ``"21"`` (an int is zero-padded).
        camera: ``"image_0"``, ``"image_1"`` (grayscale), ``"image_2"``, ``"image_3"`` (colour).
        color: RGB instead of grayscale.
        validate: as for :class:`FrameFolderDataset`.

    Raises:
        DatasetNotFoundError: the image folder or ``times.txt`` is missing, or no image is readable.
        DataFormatError: a line of ``times.txt`` is not one finite number, or a line of the poses file not
            12 (the message names the file and line).

    Example:
        >>> import tempfile, os, cv2, numpy as np
        >>> from kornia_selc.data import KITTIOdometryDataset
        >>> root = tempfile.mkdtemp(); images = os.path.join(root, "sequences", "00", "image_0")
        >>> os.makedirs(images)
        >>> for k in range(2):
        ...     _ = cv2.imwrite(os.path.join(images, f"{k:06d}.png"), np.zeros((4, 6), np.uint8))
        >>> _ = open(os.path.join(root, "sequences", "00", "times.txt"), "w").write("0.0\\n0.1\\n")
        >>> frames = KITTIOdometryDataset(root, sequence=0)
        >>> len(frames), frames[1]["timestamp"]
        (2, 0.1)
    """

    def __init__(
        self,
        root: PathLike,
        sequence: Union[str, int] = "00",
        camera: str = "image_0",
        color: bool = False,
        validate: str = "header",
    ) -> None:
        base = check_path(root, "root")
        if isinstance(sequence, (int, np.integer)) and not isinstance(sequence, bool):
            name = f"{int(sequence):02d}"
            if int(sequence) < 0:
                raise ValueRangeError(f"sequence must be a non-negative int or a name such as '00', got {sequence}")
        else:
            name = _check_text(sequence, "sequence")
        _check_text(camera, "camera")
        check_choice(validate, "validate", _VALIDATE)
        check_bool(color, "color")
        folder = base / "sequences" / name
        if not (folder / camera).is_dir() and (base / camera).is_dir():
            folder = base
        layout = (
            f"expected the KITTI odometry layout: <root>/sequences/{name}/{camera}/000000.png ... and "
            f"<root>/sequences/{name}/times.txt"
        )
        images, times_file = folder / camera, folder / "times.txt"
        if not images.is_dir():
            raise DatasetNotFoundError(f"KITTI image folder not found: {images} ({layout})")
        if not times_file.is_file():
            raise DatasetNotFoundError(f"KITTI timestamps not found: {times_file} ({layout})")
        times = _read_table(times_file, 1, "a timestamp")[:, 0]
        poses_file = folder.parent.parent / "poses" / f"{name}.txt"
        poses = None
        if poses_file.is_file():
            poses = _read_table(poses_file, 12, "a pose (a 3x4 matrix, row by row)").reshape(-1, 3, 4)
        files = list_images(images, (".png",))
        records: list[dict[str, Any]] = []
        short = False
        for position, file in enumerate(files):
            frame = int(file.stem) if file.stem.isdigit() else position
            if frame >= len(times):
                short = True
                continue
            record: dict[str, Any] = {"path": file, "index": frame, "timestamp": float(times[frame])}
            if poses is not None and frame < len(poses):
                record["pose"] = torch.from_numpy(poses[frame].copy())
            records.append(record)
        if short:
            warnings.warn(
                f"{times_file} has fewer lines than frames; frames without a timestamp are skipped",
                stacklevel=2,
            )
        if poses is not None and any("pose" not in r for r in records):
            for r in records:
                r.pop("pose", None)
            warnings.warn(f"{poses_file} has fewer lines than frames; poses are left out", stacklevel=2)
        self.root = folder
        super().__init__(records, color, validate, description=f"{images} ({layout})")


class ImageFolderDataset(FrameFolderDataset):
    """Any folder of frames, in natural order (``frame2.png`` before ``frame10.png``).

    Items carry ``index`` (position in the sorted folder, counting skipped files) and ``path``.

    Args:
        root: the folder.
        color: RGB instead of grayscale.
        extensions: file name endings to read (case-insensitive).
        validate: as for :class:`FrameFolderDataset`.

    Raises:
        DatasetNotFoundError: the folder is missing or holds no readable image.

    Example:
        >>> import tempfile, os, cv2, numpy as np
        >>> from kornia_selc.data import ImageFolderDataset
        >>> folder = tempfile.mkdtemp()
        >>> for name in ("frame10.png", "frame2.png"):
        ...     _ = cv2.imwrite(os.path.join(folder, name), np.zeros((4, 6), np.uint8))
        >>> [os.path.basename(p) for p in ImageFolderDataset(folder).paths]
        ['frame2.png', 'frame10.png']
    """

    def __init__(
        self,
        root: PathLike,
        color: bool = False,
        extensions: Sequence[str] = IMAGE_EXTENSIONS,
        validate: str = "header",
    ) -> None:
        folder = check_path(root, "root")
        if isinstance(extensions, str):
            extensions = (extensions,)
        if not isinstance(extensions, (tuple, list)) or not all(isinstance(e, str) and e for e in extensions):
            raise DTypeError(f"extensions must be a sequence of file name endings such as '.png', got {extensions!r}")
        check_choice(validate, "validate", _VALIDATE)
        check_bool(color, "color")
        if not folder.is_dir():
            raise DatasetNotFoundError(
                f"frame folder not found: {folder} (expected a folder of image files {tuple(extensions)})"
            )
        files = list_images(folder, extensions)
        if not files:
            raise DatasetNotFoundError(f"no image files {tuple(extensions)} in {folder}")
        self.root = folder
        records = [{"path": file, "index": k} for k, file in enumerate(files)]
        super().__init__(records, color, validate, description=f"{folder} (image files {tuple(extensions)})")


class VideoDataset(Dataset):
    """Frames of a video file, decoded with OpenCV's :class:`cv2.VideoCapture`.

    Items carry ``image``, ``index`` (frame number), ``timestamp`` (``index / fps`` in seconds, or the
    container's time stamp when the frame rate is unknown) and ``path``. Reading consecutive indices decodes
    sequentially (fast); other indices seek. An undecodable frame in the middle is skipped with a warning and
    the next one returned. Each DataLoader worker opens its own capture.

    Length: ``len(video)`` is the number of frames that can be read. The container's frame count is trusted
    only once its last frame has been read back; when that fails (a truncated or damaged file: the header
    still announces every frame), the frames are counted by reading them, with a warning naming the file and
    both counts, so that no index past the real end exists (it raises :class:`IndexError`, as any index
    out of range).

    Args:
        path: the video file.
        color: RGB instead of grayscale.
        exact_length: always count the frames by reading the whole video once.

    Raises:
        DatasetNotFoundError: the file does not exist.
        DataFormatError: OpenCV cannot open it, or it has no frame.

    Example:
        >>> import tempfile, os, cv2, numpy as np
        >>> from kornia_selc.data import VideoDataset
        >>> path = os.path.join(tempfile.mkdtemp(), "clip.avi")
        >>> writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (32, 24))
        >>> for k in range(3):
        ...     _ = writer.write(np.full((24, 32, 3), 80 * k, np.uint8))
        >>> writer.release()
        >>> video = VideoDataset(path)
        >>> len(video), video[2]["image"].shape, video[2]["timestamp"]
        (3, torch.Size([1, 24, 32]), 0.2)
    """

    def __init__(self, path: PathLike, color: bool = False, exact_length: bool = False) -> None:
        file = check_path(path, "path")
        check_bool(color, "color")
        check_bool(exact_length, "exact_length")
        if not file.is_file():
            raise DatasetNotFoundError(f"video file not found: {file} (expected a video file OpenCV can read)")
        self.path = file
        self.color = bool(color)
        capture = self._open()
        self.fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
        declared = int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        count = declared
        if not exact_length and declared > 0:
            capture.set(cv2.CAP_PROP_POS_FRAMES, declared - 1)
            exact_length = not capture.grab()
        if exact_length or declared <= 0:
            capture.release()
            capture = self._open()
            count = 0
            while capture.grab():
                count += 1
            if 0 < declared != count:
                warnings.warn(
                    f"video {file} declares {declared} frames but only {count} can be read (truncated or damaged); "
                    f"its length is {count}",
                    stacklevel=2,
                )
        capture.release()
        if count <= 0:
            raise DataFormatError(f"video {file} has no frame OpenCV can read")
        self.num_frames = count
        self._capture: Optional[cv2.VideoCapture] = None
        self._next = 0

    def _open(self) -> cv2.VideoCapture:
        capture = cv2.VideoCapture(str(self.path))
        if not capture.isOpened():
            raise DataFormatError(f"OpenCV cannot open video {self.path} (unknown container or codec)")
        return capture

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_capture"], state["_next"] = None, 0
        return state

    def __del__(self) -> None:
        capture = getattr(self, "_capture", None)
        if capture is not None:
            capture.release()

    def __len__(self) -> int:
        return self.num_frames

    def _item(self, frame: np.ndarray, index: int, stamp_ms: float) -> dict[str, Any]:
        rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB) if frame.ndim == 3 else frame
        timestamp = index / self.fps if self.fps > 0 else stamp_ms * 1e-3
        return {
            "image": as_image(convert_image(rgb, self.color), "image")[0],
            "index": index,
            "timestamp": timestamp,
            "path": str(self.path),
        }

    def __getitem__(self, index: int) -> dict[str, Any]:
        i = check_index(index, self.num_frames, "frames")
        if self._capture is None:
            self._capture, self._next = self._open(), 0
        capture = self._capture
        if i != self._next:
            capture.set(cv2.CAP_PROP_POS_FRAMES, i)
        for k in range(i, self.num_frames):
            ok, frame = capture.read()
            if ok and frame is not None:
                self._next = k + 1
                return self._item(frame, k, float(capture.get(cv2.CAP_PROP_POS_MSEC)))
            warnings.warn(f"skipping undecodable frame {k} of {self.path}", stacklevel=2)
            capture.set(cv2.CAP_PROP_POS_FRAMES, k + 1)
        self._next = -1
        raise DataFormatError(f"no decodable frame from frame {i} to the end of {self.path}")

    def __iter__(self) -> Iterator[dict[str, Any]]:
        """Every frame in order, decoded sequentially with a capture of its own."""
        capture = self._open()
        try:
            for k in range(self.num_frames):
                ok, frame = capture.read()
                if not ok or frame is None:
                    warnings.warn(f"skipping undecodable frame {k} of {self.path}", stacklevel=2)
                    continue
                yield self._item(frame, k, float(capture.get(cv2.CAP_PROP_POS_MSEC)))
        finally:
            capture.release()


def _stack_clip(items: Sequence[dict[str, Any]], start: int) -> dict[str, Any]:
    shapes = {tuple(item["image"].shape) for item in items}
    if len(shapes) != 1:
        where = ", ".join(f"{item.get('path', '?')}: {tuple(item['image'].shape)}" for item in items)
        raise ShapeError(f"frames of a clip must share one size, got {where}")
    clip: dict[str, Any] = {
        "frames": torch.stack([item["image"] for item in items]),
        "index": torch.tensor([int(item["index"]) for item in items], dtype=torch.long),
        "start": start,
    }
    if all("timestamp" in item for item in items):
        clip["timestamp"] = torch.tensor([float(item["timestamp"]) for item in items], dtype=torch.float64)
    if all("path" in item for item in items):
        clip["path"] = [str(item["path"]) for item in items]
    if all("pose" in item for item in items):
        clip["pose"] = torch.stack([item["pose"] for item in items])
    return clip


def _check_clip_args(clip_length: object, stride: object) -> tuple[int, int]:
    for value, name in ((clip_length, "clip_length"), (stride, "stride")):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < 1:
            raise ValueRangeError(f"{name} must be an int >= 1, got {value!r}")
    return int(clip_length), int(stride)  # type: ignore[call-overload]


class ClipDataset(Dataset):
    """Clips of ``clip_length`` consecutive frames of any frame dataset of this module, for training.

    Clip ``i`` holds frames ``i * stride .. i * stride + clip_length - 1`` (dataset positions). Items are
    dicts with ``frames`` ``(T,C,H,W)``, ``index`` ``(T,)`` int64 (frame numbers, see the module notes),
    ``start`` (position of the first frame), and when every frame has them ``timestamp`` ``(T,)`` float64,
    ``path`` (list) and ``pose`` ``(T,3,4)``.

    Args:
        frames: a dataset whose items are dicts with ``image`` and ``index`` (any loader of this module).
        clip_length: frames per clip.
        stride: step between the first frames of consecutive clips (1: every start).

    Example:
        >>> import tempfile, os, cv2, numpy as np
        >>> from kornia_selc.data import ClipDataset, ImageFolderDataset
        >>> folder = tempfile.mkdtemp()
        >>> for k in range(5):
        ...     _ = cv2.imwrite(os.path.join(folder, f"{k}.png"), np.full((4, 6), k, np.uint8))
        >>> clips = ClipDataset(ImageFolderDataset(folder), clip_length=3, stride=2)
        >>> len(clips), clips[1]["frames"].shape, clips[1]["index"].tolist()
        (2, torch.Size([3, 1, 4, 6]), [2, 3, 4])
    """

    def __init__(self, frames: Dataset, clip_length: int, stride: int = 1) -> None:
        self.clip_length, self.stride = _check_clip_args(clip_length, stride)
        if not hasattr(frames, "__len__"):
            raise DTypeError("frames must be a map-style dataset with __len__ (use iter_clips for streams)")
        self.frames = frames
        count = len(frames)  # type: ignore[arg-type]
        if count < self.clip_length:
            raise ValueRangeError(f"clip_length={clip_length} exceeds the {count} frames of the dataset")
        self.num_clips = (count - self.clip_length) // self.stride + 1

    def __len__(self) -> int:
        return self.num_clips

    def __getitem__(self, index: int) -> dict[str, Any]:
        start = check_index(index, self.num_clips, "clips") * self.stride
        return _stack_clip([self.frames[start + k] for k in range(self.clip_length)], start)


def iter_clips(frames: Iterable[dict[str, Any]], clip_length: int, stride: int = 1) -> Iterator[dict[str, Any]]:
    """Clips of consecutive frames from any iterable of frame dicts, reading each frame once.

    Suits streams (a :class:`VideoDataset` iterated in order, a camera). Items are as for
    :class:`ClipDataset`, with ``start`` the position of the clip's first frame in the stream.

    Args:
        frames: iterable of dicts with ``image`` and ``index``.
        clip_length: frames per clip.
        stride: step between the first frames of consecutive clips.

    Example:
        >>> from kornia_selc.data import iter_clips
        >>> stream = ({"image": torch.zeros(1, 4, 6), "index": k} for k in range(6))
        >>> [clip["index"].tolist() for clip in iter_clips(stream, clip_length=2, stride=3)]
        [[0, 1], [3, 4]]
    """
    length, step = _check_clip_args(clip_length, stride)
    window: deque[dict[str, Any]] = deque(maxlen=length)
    for position, item in enumerate(frames):
        window.append(item)
        start = position - length + 1
        if start >= 0 and start % step == 0:
            yield _stack_clip(list(window), start)
