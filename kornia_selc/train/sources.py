"""Where training clips come from: synthetic sequences over training photos, or the user's own videos."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any, Optional, Protocol, Sequence

import cv2
import numpy as np
import torch

from ..errors import ValueRangeError
from .config import TrainConfig

__all__ = ["ClipSource", "DatasetClips", "FootageClips", "SyntheticClips", "build_source"]


class ClipSource(Protocol):
    """``len(source)`` clips of ``clip_length`` frames.

    ``source.clip(i)`` is the list of the clip's ``HxW`` (or ``HxWx3``) float32 frames in [0, 1];
    ``source.clip(i, [0, 2])`` only those frames of it (stage 1 needs two, so only two are read).
    """

    clip_length: int

    def __len__(self) -> int: ...

    def clip(self, index: int, which: Optional[Sequence[int]] = None) -> list[np.ndarray]: ...


def _to_numpy(frame: torch.Tensor) -> np.ndarray:
    arr = frame.detach().cpu().float().numpy()
    return np.ascontiguousarray(arr[0] if arr.shape[0] == 1 else arr.transpose(1, 2, 0))


class SyntheticClips:
    """Clean renders of :class:`~kornia_selc.data.SyntheticSequences` over the training photos."""

    def __init__(self, config: TrainConfig) -> None:
        from ..data import SyntheticSequences

        self.sequences = SyntheticSequences(
            num_sequences=config.num_sequences,
            num_frames=config.sequence_length,
            clip_length=config.clip_length,
            photos="train",
            image_size=(config.image_height, config.image_width),
            color=config.in_channels == 3,
            seed=config.seed,
            motion="mixed",
            degrade=False,
        )

        self.clip_length = config.clip_length

    def __len__(self) -> int:
        return len(self.sequences)

    def clip(self, index: int, which: Optional[Sequence[int]] = None) -> list[np.ndarray]:
        k, c = divmod(index, self.sequences.clips_per_sequence)
        seq = self.sequences.sequence(k)
        start = c * (self.sequences.clip_stride or self.clip_length)
        which = range(self.clip_length) if which is None else which
        return [np.asarray(seq.render_numpy(start + int(t), clean=True), dtype=np.float32) for t in which]


class DatasetClips:
    """Disjoint clips of ``clip_length`` consecutive frames of a frame dataset, resized to the training size.

    Args:
        dataset: any dataset whose items are dicts with an ``image`` ``(C,H,W)`` tensor (the loaders of
            :mod:`kornia_selc.data`).
        clip_length: frames per clip.
        size: ``(H, W)`` the frames are resized to (area interpolation), or ``None`` to keep them.
    """

    def __init__(self, dataset: Any, clip_length: int, size: Any = None) -> None:
        self.dataset = dataset
        self.clip_length = clip_length
        self.size = size
        if len(dataset) < clip_length:
            raise ValueRangeError(f"the data holds {len(dataset)} frames, fewer than clip_length={clip_length}")

    def __len__(self) -> int:
        return len(self.dataset) // self.clip_length

    def clip(self, index: int, which: Optional[Sequence[int]] = None) -> list[np.ndarray]:
        start = index * self.clip_length
        which = range(self.clip_length) if which is None else which
        frames = []
        for i in (start + int(t) for t in which):
            frame = _to_numpy(self.dataset[i]["image"])
            if self.size is not None and frame.shape[:2] != tuple(self.size):
                frame = cv2.resize(frame, (self.size[1], self.size[0]), interpolation=cv2.INTER_AREA)
            frames.append(frame.astype(np.float32))
        return frames


class FootageClips:
    """Clips of the real footage of :data:`~kornia_selc.data.FOOTAGE` (the training split by default).

    Each source clip is kept at its native resolution, halved while it is more than twice the training size
    (so the motion per frame stays what a camera of about that size sees), and cut into windows of
    ``clip_length`` consecutive frames (a new window every ``clip_length // 2`` frames) and into crops of the
    training size laid on a grid over the frame. A clip whose files are not on the machine is skipped with a
    warning that names it and says how to get it.

    Args:
        config: the training configuration (``image_height``, ``image_width``, ``clip_length``, ``in_channels``).
        names: clips of :data:`~kornia_selc.data.FOOTAGE`; ``None``: every clip of the ``"train"`` split.

    Raises:
        DatasetNotFoundError: none of the clips is on this machine.
        ValueRangeError: a named clip is not a training clip (held-out footage never trains).
    """

    def __init__(self, config: TrainConfig, names: Optional[Sequence[str]] = None) -> None:
        from ..data import FOOTAGE, DatasetNotFoundError, footage_path, read_footage

        self.clip_length = config.clip_length
        size = (config.image_height, config.image_width)
        chosen = [n for n, c in FOOTAGE.items() if c.split == "train"] if names is None else list(names)
        self.frames: list[torch.Tensor] = []
        self.windows: list[tuple[int, int, int, int]] = []  # (source, start, y, x)
        self.names: list[str] = []
        for name in chosen:
            if name not in FOOTAGE:
                raise ValueRangeError(f"footage {name!r} is not in FOOTAGE ({sorted(FOOTAGE)})")
            if FOOTAGE[name].split != "train":
                raise ValueRangeError(f"footage {name!r} is {FOOTAGE[name].split!r} footage and never trains")
            try:
                footage_path(name)
            except DatasetNotFoundError as exc:
                warnings.warn(f"training footage skipped: {exc}", RuntimeWarning, stacklevel=2)
                continue
            clip = FOOTAGE[name]
            h, w = clip.size
            while h >= 2 * size[0] and w >= 2 * size[1]:
                h, w = h // 2, w // 2
            h, w = max(h, size[0]), max(w, size[1])
            frames = read_footage(name, color=config.in_channels == 3, size=(h, w))
            if frames.shape[0] < self.clip_length:
                continue
            k = len(self.frames)
            self.frames.append(frames)
            self.names.append(name)
            step = max(1, self.clip_length // 2)
            ys = _grid_starts(h, size[0])
            xs = _grid_starts(w, size[1])
            for start in range(0, frames.shape[0] - self.clip_length + 1, step):
                self.windows += [(k, start, y, x) for y in ys for x in xs]
        if not self.windows:
            raise DatasetNotFoundError(
                f"no training footage on this machine (looked for {chosen}); see kornia_selc.data.FOOTAGE"
            )
        self.size = size

    def __len__(self) -> int:
        return len(self.windows)

    def clip(self, index: int, which: Optional[Sequence[int]] = None) -> list[np.ndarray]:
        k, start, y, x = self.windows[index]
        which = range(self.clip_length) if which is None else which
        h, w = self.size
        return [_to_numpy(self.frames[k][start + int(t), :, y : y + h, x : x + w]) for t in which]


def _grid_starts(length: int, crop: int) -> list[int]:
    """Starts of crops of ``crop`` pixels over ``length``: as many as fit side by side, spread evenly."""
    count = max(1, round(length / crop))
    if count == 1:
        return [(length - crop) // 2]
    return [round(i * (length - crop) / (count - 1)) for i in range(count)]


def build_source(config: TrainConfig) -> ClipSource:
    """The clip source named by ``config.data``.

    ``"synthetic"``; ``"footage"`` (the real training clips of :data:`~kornia_selc.data.FOOTAGE`) or
    ``"footage:NAME,NAME"``; a folder of frames; a video file; ``"euroc:ROOT"`` (ASL layout);
    ``"kitti:ROOT[:SEQ]"`` (odometry layout, sequence ``00`` by default). Frames of folders, videos and datasets
    are resized to the configured training size.
    """
    spec = config.data
    color = config.in_channels == 3
    size = (config.image_height, config.image_width)
    if spec == "synthetic":
        return SyntheticClips(config)
    if spec == "footage" or spec.startswith("footage:"):
        names = [n for n in spec[len("footage:") :].split(",") if n] if ":" in spec else None
        return FootageClips(config, names)
    from .. import data

    if spec.startswith("euroc:"):
        dataset: Any = data.EuRoCDataset(spec[len("euroc:") :], color=color)
    elif spec.startswith("kitti:"):
        parts = spec[len("kitti:") :].split(":")
        dataset = data.KITTIOdometryDataset(parts[0], sequence=parts[1] if len(parts) > 1 else "00", color=color)
    elif Path(spec).is_dir():
        dataset = data.ImageFolderDataset(spec, color=color)
    elif Path(spec).is_file():
        dataset = data.VideoDataset(spec, color=color)
    else:
        raise FileNotFoundError(
            f"training data {spec!r} not found: give 'synthetic', 'footage', a folder of frames, a video file, "
            "'euroc:ROOT' or 'kitti:ROOT[:SEQ]'"
        )
    return DatasetClips(dataset, config.clip_length, size)
