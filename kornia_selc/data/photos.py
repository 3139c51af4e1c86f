"""Source photos and image files.

The synthetic pairs and sequences of :mod:`kornia_selc.data` are made from real photographs: the ones that
scikit-image ships inside its wheel (no download) or any folder of the user's own photos. Training and
evaluation use disjoint photos (:data:`TRAIN_PHOTOS`, :data:`EVAL_PHOTOS`), so an evaluation never sees a
scene that training saw.

This module also reads image files for the dataset loaders: :func:`read_image` decodes with OpenCV to float
in [0, 1], and :func:`image_file_problem` validates a file's header cheaply, which the loaders use to skip
corrupt files with a warning when they are built.

Photos and files come out as numpy float images, the form the renderers and the effects
(:mod:`kornia_selc.data.effects`) work on; :func:`convert_image` is that one decoding (integers scaled by
their range, colour reduced to OpenCV's luma). They become tensors through :func:`kornia_selc.frames.as_image`,
the package's one image adapter.
"""

from __future__ import annotations

import functools
import io
import os
import re
import warnings
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence, Union

import cv2
import numpy as np
import torch

from .._checks import check_bool, check_path
from ..errors import DTypeError, SELCError, ShapeError, ValueRangeError

__all__ = [
    "EVAL_PHOTOS",
    "IMAGE_EXTENSIONS",
    "PHOTO_NAMES",
    "TRAIN_PHOTOS",
    "DataFormatError",
    "DatasetNotFoundError",
    "PhotoRef",
    "PhotoSource",
    "convert_image",
    "image_file_problem",
    "list_images",
    "load_photo",
    "load_photo_folder",
    "natural_sort_key",
    "photo_refs",
    "read_image",
    "resolve_photos",
]

PathLike = Union[str, "os.PathLike[str]"]

#: One photo for :func:`resolve_photos`: a photo name, a path to an image file or a numpy image.
PhotoSource = Union[str, "os.PathLike[str]", np.ndarray]


class DatasetNotFoundError(SELCError, FileNotFoundError):
    """A dataset folder or file is missing; the message names the path and the layout expected."""


class DataFormatError(SELCError, ValueError):
    """A file exists but cannot be read: an undecodable image or video, or a malformed list file."""


def _motorcycle(index: int) -> Callable[[], np.ndarray]:
    def load() -> np.ndarray:
        from skimage import data

        return data.stereo_motorcycle()[index]

    return load


def _skimage(name: str) -> Callable[[], np.ndarray]:
    def load() -> np.ndarray:
        from skimage import data

        return getattr(data, name)()

    return load


# Photos bundled with scikit-image (>= 0.19) that load without pooch or a network connection. ``cat`` is
# left out: it is the same picture as ``chelsea``. ``clock`` (already motion blurred), the binary and
# synthetic images and the tiny ones are left out too.
_LOADERS: dict[str, Callable[[], np.ndarray]] = {
    "astronaut": _skimage("astronaut"),
    "brick": _skimage("brick"),
    "camera": _skimage("camera"),
    "cell": _skimage("cell"),
    "chelsea": _skimage("chelsea"),
    "coffee": _skimage("coffee"),
    "coins": _skimage("coins"),
    "grass": _skimage("grass"),
    "gravel": _skimage("gravel"),
    "hubble_deep_field": _skimage("hubble_deep_field"),
    "immunohistochemistry": _skimage("immunohistochemistry"),
    "moon": _skimage("moon"),
    "motorcycle_left": _motorcycle(0),
    "motorcycle_right": _motorcycle(1),
    "retina": _skimage("retina"),
    "rocket": _skimage("rocket"),
}

#: Every photo name :func:`load_photo` knows.
PHOTO_NAMES: tuple[str, ...] = tuple(sorted(_LOADERS))

#: Photos for training: people, objects, man-made and natural textures, microscopy, medical.
TRAIN_PHOTOS: tuple[str, ...] = (
    "astronaut",
    "brick",
    "camera",
    "cell",
    "coffee",
    "grass",
    "immunohistochemistry",
    "moon",
    "retina",
    "rocket",
)

#: Photos for evaluation, disjoint from :data:`TRAIN_PHOTOS` (both stereo views of the motorcycle scene are
#: here, so no view of that scene is ever trained on).
EVAL_PHOTOS: tuple[str, ...] = (
    "chelsea",
    "coins",
    "gravel",
    "hubble_deep_field",
    "motorcycle_left",
    "motorcycle_right",
)

#: File extensions that :func:`list_images` and the folder loaders read.
IMAGE_EXTENSIONS: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".pnm", ".bmp", ".tif", ".tiff")


@functools.cache
def _load_uint8(name: str) -> np.ndarray:
    image = _LOADERS[name]()
    image.setflags(write=False)
    return image


def _luma(image: np.ndarray) -> np.ndarray:
    """``(H,W,3)`` RGB / ``(H,W,4)`` RGBA float32 -> ``(H,W)`` luma (ITU-R BT.601, OpenCV); gray passes through."""
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 1:
        return image[..., 0]
    if image.ndim == 3 and image.shape[2] in (3, 4):
        code = cv2.COLOR_RGB2GRAY if image.shape[2] == 3 else cv2.COLOR_RGBA2GRAY
        return cv2.cvtColor(np.ascontiguousarray(image), code)
    raise ShapeError(f"image must have shape (H,W), (H,W,1), (H,W,3) or (H,W,4), got {image.shape}")


def _to_float(image: np.ndarray) -> np.ndarray:
    if image.dtype == np.uint8:
        return image.astype(np.float32) / 255.0
    if image.dtype == np.uint16:
        return image.astype(np.float32) / 65535.0
    if image.dtype == np.bool_:
        return image.astype(np.float32)
    if np.issubdtype(image.dtype, np.floating):
        return np.clip(image.astype(np.float32), 0.0, 1.0)
    raise DTypeError(f"image must be uint8, uint16, bool or floating point, got dtype {image.dtype}")


def convert_image(image: np.ndarray, color: bool = False) -> np.ndarray:
    """A uint8 / uint16 / bool / float numpy image as float32 in [0, 1], ``(H,W)`` or ``(H,W,3)`` RGB.

    Integer images are scaled by their range, float images are clipped to [0, 1]; ``color=True`` repeats a
    grayscale image over three channels and drops an alpha channel, ``color=False`` converts RGB to luma
    (ITU-R BT.601 weights, computed by OpenCV).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.photos import convert_image
        >>> convert_image(np.full((2, 2), 255, np.uint8), color=True).shape
        (2, 2, 3)
    """
    if not isinstance(image, np.ndarray):
        raise DTypeError(f"image must be a numpy array, got {type(image).__name__}")
    check_bool(color, "color")
    image = _to_float(image)
    if color:
        if image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 1):
            gray = image.reshape(image.shape[:2])
            return np.ascontiguousarray(np.repeat(gray[..., None], 3, axis=2))
        if image.ndim == 3 and image.shape[2] in (3, 4):
            return np.ascontiguousarray(image[..., :3])
        raise ShapeError(f"image must have shape (H,W), (H,W,3) or (H,W,4), got {image.shape}")
    return np.ascontiguousarray(_luma(image))


def load_photo(name: str, color: bool = False) -> np.ndarray:
    """One of scikit-image's bundled photos, as float32 in [0, 1].

    Args:
        name: a name from :data:`PHOTO_NAMES` (``"motorcycle_left"`` / ``"motorcycle_right"`` are the two
            views of scikit-image's rectified stereo pair).
        color: ``True`` for ``(H,W,3)`` RGB (grayscale photos are repeated over the channels), ``False`` for
            ``(H,W)`` grayscale.

    Returns:
        A new float32 array (safe to modify).

    Example:
        >>> from kornia_selc.data import load_photo
        >>> load_photo("camera").shape, load_photo("astronaut", color=True).shape
        ((512, 512), (512, 512, 3))
    """
    if not isinstance(name, str) or name not in _LOADERS:
        raise ValueRangeError(f"name must be one of {PHOTO_NAMES}, got {name!r}")
    return convert_image(_load_uint8(name), color)


def natural_sort_key(text: str) -> tuple:
    """Sort key that orders embedded numbers by value: ``frame2.png`` before ``frame10.png``.

    Example:
        >>> from kornia_selc.data.photos import natural_sort_key
        >>> sorted(["frame10.png", "frame2.png", "Frame1.png"], key=natural_sort_key)
        ['Frame1.png', 'frame2.png', 'frame10.png']
    """
    if not isinstance(text, str):
        raise DTypeError(f"text must be a str, got {type(text).__name__}")
    parts = re.split(r"(\d+)", text)
    return tuple((0, int(p), p) if p.isdigit() else (1, p.lower(), p) for p in parts if p)


def list_images(root: PathLike, extensions: Sequence[str] = IMAGE_EXTENSIONS) -> list[Path]:
    """The image files directly inside a folder, in natural order (see :func:`natural_sort_key`).

    Args:
        root: the folder.
        extensions: file name endings to keep (case-insensitive).

    Raises:
        DatasetNotFoundError: the folder does not exist.

    Example:
        >>> import tempfile, pathlib
        >>> from kornia_selc.data.photos import list_images
        >>> with tempfile.TemporaryDirectory() as d:
        ...     for n in ("b10.png", "b2.png", "notes.txt"):
        ...         _ = (pathlib.Path(d) / n).write_bytes(b"")
        ...     [p.name for p in list_images(d)]
        ['b2.png', 'b10.png']
    """
    folder = check_path(root, "root")
    if not folder.is_dir():
        raise DatasetNotFoundError(f"image folder not found: {folder} (expected a folder of image files)")
    ext = tuple(e.lower() for e in extensions)
    files = [p for p in folder.iterdir() if p.is_file() and p.name.lower().endswith(ext)]
    return sorted(files, key=lambda p: natural_sort_key(p.name))


def _ppm_problem(head: bytes, size: int) -> Optional[str]:
    tokens: list[bytes] = []
    pos = 2
    while len(tokens) < 3 and pos < len(head):
        while pos < len(head) and head[pos : pos + 1].isspace():
            pos += 1
        if head[pos : pos + 1] == b"#":
            end = head.find(b"\n", pos)
            pos = len(head) if end < 0 else end + 1
            continue
        start = pos
        while pos < len(head) and not head[pos : pos + 1].isspace():
            pos += 1
        tokens.append(head[start:pos])
    if len(tokens) < 3 or not all(t.isdigit() for t in tokens):
        return "malformed PNM header"
    width, height, maxval = (int(t) for t in tokens)
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        return f"invalid PNM size {width}x{height} or maxval {maxval}"
    if head[1:2] in (b"5", b"6"):  # binary: exactly one whitespace byte after maxval
        channels = 3 if head[1:2] == b"6" else 1
        expected = width * height * channels * (2 if maxval > 255 else 1)
        if size - (pos + 1) < expected:
            return f"truncated: {size - pos - 1} bytes of pixel data, {expected} expected"
    return None


def image_file_problem(path: PathLike) -> Optional[str]:
    """Cheap validation of an image file from its header and end (no decoding).

    PNG: signature, ``IHDR`` and the closing ``IEND`` chunk; JPEG: start and end markers; PNM
    (PGM/PPM): header and pixel data size; BMP: signature and declared size; TIFF: signature. Other formats
    are decoded with OpenCV.

    Args:
        path: the file.

    Returns:
        ``None`` when the file looks valid, else a short reason (empty, truncated, wrong signature, ...).

    Example:
        >>> import tempfile, os
        >>> from kornia_selc.data.photos import image_file_problem
        >>> with tempfile.NamedTemporaryFile(suffix=".png", delete=False) as f:
        ...     _ = f.write(b"not a png")
        >>> image_file_problem(f.name)
        'not a PNG file (bad signature)'
        >>> os.remove(f.name)
    """
    file = check_path(path, "path")
    try:
        size = file.stat().st_size
        with open(file, "rb") as handle:
            head = handle.read(512)
            handle.seek(max(0, size - 1024))
            tail = handle.read()
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    if size == 0:
        return "empty file"
    suffix = file.suffix.lower()
    if suffix == ".png":
        if not head.startswith(b"\x89PNG\r\n\x1a\n"):
            return "not a PNG file (bad signature)"
        if head[12:16] != b"IHDR":
            return "malformed PNG (no IHDR chunk)"
        if b"IEND" not in tail[-12:]:
            return "truncated PNG (no IEND chunk at the end)"
        return None
    if suffix in (".jpg", ".jpeg"):
        if not head.startswith(b"\xff\xd8\xff"):
            return "not a JPEG file (bad signature)"
        if b"\xff\xd9" not in tail:
            return "truncated JPEG (no end-of-image marker)"
        return None
    if suffix in (".ppm", ".pgm", ".pnm", ".pbm"):
        if not (head[:1] == b"P" and head[1:2] in (b"1", b"2", b"3", b"4", b"5", b"6")):
            return "not a PNM file (bad signature)"
        return _ppm_problem(head, size)
    if suffix == ".bmp":
        if not head.startswith(b"BM") or len(head) < 6:
            return "not a BMP file (bad signature)"
        declared = int.from_bytes(head[2:6], "little")
        if declared > size:
            return f"truncated BMP: {size} bytes, {declared} declared"
        return None
    if suffix in (".tif", ".tiff"):
        if not (head.startswith(b"II*\x00") or head.startswith(b"MM\x00*")):
            return "not a TIFF file (bad signature)"
        return None
    if cv2.imread(str(file), cv2.IMREAD_UNCHANGED) is None:
        return "OpenCV cannot decode it"
    return None


def _check_complete_jpeg(file: Path, data: bytes) -> None:
    """Refuse a truncated JPEG, which OpenCV decodes with grey in place of the missing part.

    A JPEG ends with its end-of-image marker; when it does not (some cameras append data after the marker),
    the file is decoded fully by Pillow, which reports a truncated one.
    """
    if data[:2] != b"\xff\xd8" or data.rstrip(b"\x00")[-2:] == b"\xff\xd9":
        return
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as decoded:
            decoded.load()
    except (OSError, SyntaxError, ValueError) as exc:
        raise DataFormatError(f"image file {file} is truncated or corrupt: {exc}") from exc


def read_image(path: PathLike, color: bool = False) -> np.ndarray:
    """Decode an image file with OpenCV to float32 in [0, 1] (8- and 16-bit files).

    Args:
        path: the file.
        color: ``True`` for ``(H,W,3)`` RGB, ``False`` for ``(H,W)`` grayscale.

    Raises:
        DatasetNotFoundError: the file does not exist.
        DataFormatError: OpenCV cannot decode it, or it is a truncated JPEG.

    Example:
        >>> import tempfile, os, cv2, numpy as np
        >>> from kornia_selc.data import read_image
        >>> path = os.path.join(tempfile.mkdtemp(), "a.png")
        >>> _ = cv2.imwrite(path, np.full((4, 6), 255, np.uint8))
        >>> image = read_image(path)
        >>> image.shape, image.dtype, float(image.max())
        ((4, 6), dtype('float32'), 1.0)
    """
    file = check_path(path, "path")
    check_bool(color, "color")
    if not file.is_file():
        raise DatasetNotFoundError(f"image file not found: {file}")
    data = file.read_bytes()
    _check_complete_jpeg(file, data)
    flags = cv2.IMREAD_ANYDEPTH | (cv2.IMREAD_COLOR if color else cv2.IMREAD_GRAYSCALE)
    image = cv2.imdecode(np.frombuffer(data, np.uint8), flags) if data else None
    if image is None:
        raise DataFormatError(f"cannot decode image file {file}")
    if color:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    return convert_image(image, color)


def load_photo_folder(
    root: PathLike, color: bool = False, extensions: Sequence[str] = IMAGE_EXTENSIONS
) -> dict[str, np.ndarray]:
    """Every readable photo of a folder, keyed by file name without extension, in natural order.

    Files that fail :func:`image_file_problem` or do not decode are skipped with a warning naming them.

    Args:
        root: the folder.
        color: ``True`` for ``(H,W,3)`` RGB, ``False`` for ``(H,W)`` grayscale.
        extensions: file name endings to read.

    Raises:
        DatasetNotFoundError: the folder does not exist or holds no readable image.

    Example:
        >>> import tempfile, os, cv2, numpy as np
        >>> from kornia_selc.data import load_photo_folder
        >>> folder = tempfile.mkdtemp()
        >>> _ = cv2.imwrite(os.path.join(folder, "wall.png"), np.zeros((8, 8), np.uint8))
        >>> {name: image.shape for name, image in load_photo_folder(folder).items()}
        {'wall': (8, 8)}
    """
    photos: dict[str, np.ndarray] = {}
    for file in list_images(root, extensions):
        problem = image_file_problem(file)
        if problem is None:
            try:
                photos[file.stem] = read_image(file, color)
                continue
            except DataFormatError:
                problem = "OpenCV cannot decode it"
        warnings.warn(f"skipping photo {file}: {problem}", stacklevel=2)
    if not photos:
        raise DatasetNotFoundError(f"no readable photo in {root} (expected image files {extensions})")
    return photos


class PhotoRef:
    """A photo that is loaded when needed: a scikit-image photo name, an image file or an array in memory.

    Args:
        name: a short name (used in item names).
        source: a name in :data:`PHOTO_NAMES`, a path to an image file, or a numpy image.

    Example:
        >>> from kornia_selc.data.photos import PhotoRef
        >>> PhotoRef("coins", "coins").load().shape
        (303, 384)
    """

    def __init__(self, name: str, source: PhotoSource) -> None:
        self.name = str(name)
        self.source = source

    def load(self, color: bool = False) -> np.ndarray:
        """The photo as float32 in [0, 1], ``(H,W)`` or ``(H,W,3)``."""
        if isinstance(self.source, np.ndarray):
            return convert_image(self.source, color)
        if isinstance(self.source, str) and self.source in _LOADERS:
            return load_photo(self.source, color)
        return read_image(self.source, color)

    def __repr__(self) -> str:
        kind = "array" if isinstance(self.source, np.ndarray) else repr(str(self.source))
        return f"PhotoRef({self.name!r}, {kind})"


def photo_refs(photos: Union[str, os.PathLike[str], Sequence[PhotoSource]]) -> list[PhotoRef]:
    """Turn a photo specification into :class:`PhotoRef` objects, checking that each exists (no decoding).

    Args:
        photos: ``"train"`` (:data:`TRAIN_PHOTOS`), ``"eval"`` (:data:`EVAL_PHOTOS`), one photo name, a
            folder of photos (files failing :func:`image_file_problem` are skipped with a warning), one image
            file, or a sequence whose items are photo names, image file paths or numpy images (uint8, uint16
            or float in [0, 1]).

    Raises:
        DatasetNotFoundError: a folder or file that does not exist, or a folder with no valid image.
        ValueRangeError: an empty sequence.

    Example:
        >>> from kornia_selc.data.photos import photo_refs
        >>> [ref.name for ref in photo_refs("eval")][:2]
        ['chelsea', 'coins']
    """
    if isinstance(photos, str) and photos in ("train", "eval"):
        names = TRAIN_PHOTOS if photos == "train" else EVAL_PHOTOS
        return [PhotoRef(n, n) for n in names]
    if isinstance(photos, str) and photos in _LOADERS:
        return [PhotoRef(photos, photos)]
    if isinstance(photos, (str, os.PathLike)):
        path = Path(photos)
        if path.is_dir():
            refs = []
            for file in list_images(path):
                problem = image_file_problem(file)
                if problem is None:
                    refs.append(PhotoRef(file.stem, file))
                else:
                    warnings.warn(f"skipping photo {file}: {problem}", stacklevel=2)
            if not refs:
                raise DatasetNotFoundError(f"no valid photo in {path} (expected image files {IMAGE_EXTENSIONS})")
            return refs
        if path.is_file():
            return [PhotoRef(path.stem, path)]
        raise DatasetNotFoundError(
            f"photos={str(photos)!r} is neither 'train', 'eval', a photo name {PHOTO_NAMES} nor an existing "
            "folder or image file"
        )
    if not isinstance(photos, Iterable) or isinstance(photos, (torch.Tensor, bytes)):
        raise DTypeError(
            "photos must be 'train', 'eval', a photo name, a folder, an image file or a sequence of photos, "
            f"got {type(photos).__name__}"
        )
    refs = []
    for k, item in enumerate(photos):
        if isinstance(item, np.ndarray):
            if item.ndim not in (2, 3):
                raise ShapeError(f"photos[{k}] must be an (H,W) or (H,W,C) image, got shape {item.shape}")
            refs.append(PhotoRef(f"photo{k}", item))
        elif isinstance(item, str) and item in _LOADERS:
            refs.append(PhotoRef(item, item))
        elif isinstance(item, (str, os.PathLike)):
            file = Path(item)
            if not file.is_file():
                raise DatasetNotFoundError(f"photos[{k}]: {str(item)!r} is neither a photo name nor an image file")
            refs.append(PhotoRef(file.stem, file))
        else:
            raise DTypeError(f"photos[{k}] must be a photo name, a path or a numpy image, got {type(item)}")
    if not refs:
        raise ValueRangeError("photos must name at least one photo")
    return refs


def resolve_photos(
    photos: Union[str, os.PathLike[str], Sequence[PhotoSource]], color: bool = False
) -> list[tuple[str, np.ndarray]]:
    """Load every photo of a specification (see :func:`photo_refs`) as ``(name, float32 image)`` pairs.

    Args:
        photos: as for :func:`photo_refs`.
        color: ``True`` for ``(H,W,3)`` RGB, ``False`` for ``(H,W)`` grayscale.

    Example:
        >>> from kornia_selc.data.photos import resolve_photos
        >>> [(name, image.shape) for name, image in resolve_photos(["coins", "camera"])]
        [('coins', (303, 384)), ('camera', (512, 512))]
    """
    check_bool(color, "color")
    return [(ref.name, ref.load(color)) for ref in photo_refs(photos)]
