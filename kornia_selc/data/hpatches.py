"""HPatches sequences: the official folder layout, a reader, and a synthetic stand-in writer.

The HPatches sequences release has one folder per sequence, named ``i_<name>`` (illumination: same
viewpoint, changing light) or ``v_<name>`` (viewpoint: a planar scene seen from six places). Each holds six
images ``1.ppm`` ... ``6.ppm`` and five text files ``H_1_2`` ... ``H_1_6``, each a 3x3 homography mapping
pixels of image 1 to pixels of image ``k`` (whitespace-separated, one row per line). :func:`write_hpatches`
writes synthetic sequences in exactly that layout, adding a third prefix ``l_`` for low-quality sequences,
so one evaluation command runs on the real HPatches or on the stand-in.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from .._checks import check_bool, check_path
from .._io import atomic_write_bytes
from ..errors import DTypeError, ValueRangeError
from ..frames import as_image
from .common import check_size, item_rngs
from .photos import DataFormatError, DatasetNotFoundError, image_file_problem, read_image
from .synthetic import SPLITS, render_group, split_degradations
from .views import PhotoBank, Photos

__all__ = ["HPATCHES_PREFIXES", "OVERSIZE_SEQUENCES", "HPatchesDataset", "read_homography", "write_hpatches"]

#: Sequence-name prefix of each split of :class:`~kornia_selc.data.SyntheticPairs`.
HPATCHES_PREFIXES: dict[str, str] = {"illumination": "i", "viewpoint": "v", "low_quality": "l"}

#: The eight sequences whose images exceed 1200x1600, left out by the D2-Net evaluation protocol.
OVERSIZE_SEQUENCES: tuple[str, ...] = (
    "i_contruction",
    "i_crownnight",
    "i_dc",
    "i_pencils",
    "i_whitebuilding",
    "v_artisans",
    "v_astronautis",
    "v_talent",
)

_LAYOUT = (
    "expected the HPatches sequences layout: <root>/<prefix>_<name>/1.ppm ... 6.ppm and H_1_2 ... H_1_6 "
    "(prefix i_ illumination, v_ viewpoint, l_ low quality)"
)
_NAME = re.compile(r"^([ivl])_.+")


def _ppm_bytes(image: np.ndarray) -> bytes:
    data = np.round(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)
    data = cv2.cvtColor(data, cv2.COLOR_GRAY2BGR) if data.ndim == 2 else cv2.cvtColor(data, cv2.COLOR_RGB2BGR)
    ok, buffer = cv2.imencode(".ppm", data)
    if not ok:  # pragma: no cover - OpenCV always ships the PNM codec
        raise RuntimeError("OpenCV could not encode PPM")
    return buffer.tobytes()


def _homography_text(homography: np.ndarray) -> bytes:
    rows = ["  ".join(f"{v:.10g}" for v in row) for row in np.asarray(homography, np.float64)]
    return ("\n".join(rows) + "\n").encode()


def write_hpatches(
    root: Union[str, os.PathLike[str]],
    photos: Photos = "eval",
    splits: Sequence[str] = SPLITS,
    image_size: tuple[int, int] = (480, 640),
    color: bool = True,
    seed: int = 0,
    sequences_per_photo: int = 1,
    num_images: int = 6,
    overwrite: bool = False,
) -> list[Path]:
    """Write synthetic sequences in the HPatches folder layout.

    For each split and photo: a reference view ``1.ppm`` and ``num_images - 1`` targets with ``H_1_k``. The
    illumination split keeps the geometry (identity homographies) and changes the light of each target;
    the viewpoint split uses random homographies that grow stronger from ``2.ppm`` to the last image (drawn
    within 40 % to 100 % of the ``"strong"`` preset, ordered by decreasing overlap); the low-quality split
    degrades every image (blur, noise, low light, JPEG) with moderate homographies. Files are written
    atomically.

    Args:
        root: output folder (created if needed).
        photos: as for :class:`~kornia_selc.data.SyntheticPairs`; evaluation photos by default.
        splits: any of ``"illumination"``, ``"viewpoint"``, ``"low_quality"``.
        image_size: ``(H, W)`` of every image.
        color: RGB content; otherwise grayscale content (stored in 3-channel PPM like HPatches).
        seed: any non-negative int; the output is fixed by it.
        sequences_per_photo: sequences per photo and split (named ``<prefix>_<photo>`` for one, else
            ``<prefix>_<photo>-<k>``).
        num_images: images per sequence (6 in HPatches).
        overwrite: replace the files of sequences that already exist; otherwise they raise
            :class:`FileExistsError`.

    Returns:
        The sequence folders written, in order.

    Example:
        >>> import tempfile
        >>> from kornia_selc.data import HPatchesDataset, write_hpatches
        >>> root = tempfile.mkdtemp()
        >>> folders = write_hpatches(root, photos=["coins"], image_size=(60, 80))
        >>> [f.name for f in folders]
        ['i_coins', 'l_coins', 'v_coins']
        >>> item = HPatchesDataset(root, split="v")[0]
        >>> item["name"], len(item["images"]), item["homographies"].shape
        ('v_coins', 6, torch.Size([5, 3, 3]))
    """
    size = check_size(image_size)
    out_root = check_path(root, "root")
    check_bool(color, "color")
    check_bool(overwrite, "overwrite")
    if isinstance(splits, str):
        raise DTypeError(f"splits must be a sequence of split names taken from {SPLITS}, got the str {splits!r}")
    if not isinstance(splits, (tuple, list)):
        raise DTypeError(f"splits must be a sequence of split names taken from {SPLITS}, got {type(splits).__name__}")
    for split in splits:
        if not isinstance(split, str) or split not in HPATCHES_PREFIXES:
            raise ValueRangeError(f"splits must be taken from {SPLITS}, got {split!r}")
    if not isinstance(num_images, int) or num_images < 2:
        raise ValueRangeError(f"num_images must be an int >= 2, got {num_images!r}")
    if not isinstance(sequences_per_photo, int) or sequences_per_photo < 1:
        raise ValueRangeError(f"sequences_per_photo must be an int >= 1, got {sequences_per_photo!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueRangeError(f"seed must be a non-negative int, got {seed!r}")
    bank = PhotoBank(photos, color, size, margin=0.5, cache=2)
    if out_root.exists() and not out_root.is_dir():
        raise ValueRangeError(f"root {out_root} exists and is not a folder")
    try:
        out_root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueRangeError(f"root {out_root} cannot be created: {exc}") from None
    written: list[Path] = []
    factors = np.linspace(0.4, 1.0, num_images - 1).tolist() if num_images > 2 else [1.0]
    for split in sorted(set(splits), key=lambda s: HPATCHES_PREFIXES[s]):
        prefix = HPATCHES_PREFIXES[split]
        degradations = split_degradations(split)
        for p in range(len(bank)):
            for k in range(sequences_per_photo):
                suffix = "" if sequences_per_photo == 1 else f"-{k}"
                folder = out_root / f"{prefix}_{bank.name(p)}{suffix}"
                if folder.exists() and not overwrite:
                    raise FileExistsError(f"{folder} exists; pass overwrite=True to replace it")
                folder.mkdir(exist_ok=True)
                rng_geo, rng_photo = item_rngs(seed, 100 + SPLITS.index(split), p, k)
                _, images, homographies = render_group(
                    bank.base(p), split, factors, rng_geo, rng_photo, size, None, degradations
                )
                for n, image in enumerate(images, start=1):
                    atomic_write_bytes(folder / f"{n}.ppm", _ppm_bytes(image))
                for n, homography in enumerate(homographies, start=2):
                    atomic_write_bytes(folder / f"H_1_{n}", _homography_text(homography))
                written.append(folder)
    return written


def read_homography(path: Union[str, os.PathLike[str]]) -> np.ndarray:
    """Read an HPatches ``H_1_k`` file: three lines of three numbers, as a ``(3,3)`` float64 array.

    Raises:
        DatasetNotFoundError: the file does not exist.
        DataFormatError: it does not hold a finite 3x3 matrix.

    Example:
        >>> import tempfile, os
        >>> from kornia_selc.data import read_homography
        >>> path = os.path.join(tempfile.mkdtemp(), "H_1_2")
        >>> _ = open(path, "w").write("1 0 5\\n0 1 0\\n0 0 1\\n")
        >>> read_homography(path)[0]
        array([1., 0., 5.])
    """
    file = check_path(path, "path")
    if not file.is_file():
        raise DatasetNotFoundError(f"homography file not found: {file}")
    try:
        values = np.array(file.read_text().split(), dtype=np.float64)
    except (ValueError, UnicodeDecodeError) as exc:
        raise DataFormatError(f"{file} does not hold a 3x3 matrix of numbers: {exc}") from None
    if values.size != 9 or not np.isfinite(values).all():
        raise DataFormatError(f"{file} must hold 9 finite numbers (a 3x3 homography), found {values.size}")
    return values.reshape(3, 3)


def _sequence_problem(folder: Path) -> tuple[Optional[str], int]:
    numbers = sorted(int(p.stem) for p in folder.glob("*.ppm") if p.stem.isdigit())
    if not numbers or numbers[0] != 1:
        return "no 1.ppm", 0
    count = numbers[-1]
    missing = sorted(set(range(1, count + 1)) - set(numbers))
    if count < 2 or missing:
        return f"images missing: {missing or [2]}", 0
    for n in range(1, count + 1):
        problem = image_file_problem(folder / f"{n}.ppm")
        if problem is not None:
            return f"{folder / f'{n}.ppm'}: {problem}", 0
    for n in range(2, count + 1):
        if not (folder / f"H_1_{n}").is_file():
            return f"homography file H_1_{n} missing", 0
    return None, count


class HPatchesDataset(Dataset):
    """The HPatches sequences (official layout), or a stand-in written by :func:`write_hpatches`.

    Sequences are found when the dataset is built: folders named ``<prefix>_<name>`` under ``root`` (or
    under ``root/hpatches-sequences-release``), sorted by name. A sequence with a missing or corrupt image
    (checked from the file header) or a missing homography file is skipped with a warning naming it, so
    indices run over the valid sequences only.

    Homographies are read as they are stored, mapping image-1 pixel coordinates to image-``k`` pixel
    coordinates, and used with this package's convention (pixel centres at integers), as the D2-Net
    evaluation does.

    Each item is a dict with ``name`` (the folder name), ``split`` (its prefix), ``images`` (a list of the
    sequence's ``(C,H,W)`` float32 tensors in [0, 1]; sizes may differ within a sequence, so batch with
    ``batch_size=None`` or a list-collating ``collate_fn``), ``homographies`` ``(K-1,3,3)`` float64
    (``H_1_2`` ... ``H_1_K``; ``K = 6`` in HPatches) and ``paths`` (the image files).

    Args:
        root: the folder that holds the sequence folders.
        split: ``"all"``, ``"i"`` (illumination), ``"v"`` (viewpoint) or ``"l"`` (low quality, stand-in only).
        exclude_oversize: leave out :data:`OVERSIZE_SEQUENCES` (the D2-Net protocol: 108 sequences remain of
            the real 116).
        color: RGB ``(3,H,W)`` images instead of grayscale ``(1,H,W)``.

    Raises:
        DatasetNotFoundError: ``root`` does not exist or holds no valid sequence of the split.

    Example:
        >>> import tempfile
        >>> from kornia_selc.data import HPatchesDataset, write_hpatches
        >>> root = tempfile.mkdtemp()
        >>> _ = write_hpatches(root, photos=["coins", "gravel"], splits=["illumination"], image_size=(48, 64))
        >>> dataset = HPatchesDataset(root, split="i")
        >>> dataset.names, dataset[1]["images"][0].shape
        (['i_coins', 'i_gravel'], torch.Size([1, 48, 64]))
    """

    def __init__(
        self,
        root: Union[str, os.PathLike[str]],
        split: str = "all",
        exclude_oversize: bool = False,
        color: bool = False,
    ) -> None:
        if isinstance(split, (torch.Tensor, np.ndarray)) or split not in ("all", "i", "v", "l"):
            raise ValueRangeError(f"split must be 'all', 'i', 'v' or 'l', got {split!r}")
        check_bool(color, "color")
        if not isinstance(exclude_oversize, bool):
            raise DTypeError(f"exclude_oversize must be a bool, got {type(exclude_oversize).__name__}")
        folder = check_path(root, "root")
        if not folder.is_dir():
            raise DatasetNotFoundError(f"HPatches root not found: {folder} ({_LAYOUT})")
        if (folder / "hpatches-sequences-release").is_dir():
            folder = folder / "hpatches-sequences-release"
        self.root = folder
        self.split = split
        self.color = bool(color)
        self.exclude_oversize = exclude_oversize
        self.sequences: list[tuple[str, Path, int]] = []
        candidates = sorted(p for p in folder.iterdir() if p.is_dir() and _NAME.match(p.name))
        for path in candidates:
            prefix = path.name.split("_", 1)[0]
            if split != "all" and prefix != split:
                continue
            if exclude_oversize and path.name in OVERSIZE_SEQUENCES:
                continue
            problem, count = _sequence_problem(path)
            if problem is not None:
                warnings.warn(f"skipping HPatches sequence {path}: {problem}", stacklevel=2)
                continue
            self.sequences.append((path.name, path, count))
        if not self.sequences:
            raise DatasetNotFoundError(f"no valid HPatches sequence of split {split!r} in {folder} ({_LAYOUT})")

    @property
    def names(self) -> list[str]:
        """Sequence names, in index order."""
        return [name for name, _, _ in self.sequences]

    def __len__(self) -> int:
        return len(self.sequences)

    def __getitem__(self, index: int) -> dict[str, Any]:
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
            raise DTypeError(f"index must be an int, got {type(index).__name__}")
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} sequences")
        name, path, count = self.sequences[index]
        paths = [path / f"{n}.ppm" for n in range(1, count + 1)]
        images = [as_image(read_image(p, self.color), "image")[0] for p in paths]
        homographies = np.stack([read_homography(path / f"H_1_{n}") for n in range(2, count + 1)])
        return {
            "name": name,
            "split": name.split("_", 1)[0],
            "images": images,
            "homographies": torch.from_numpy(homographies),
            "paths": [str(p) for p in paths],
        }
