"""Where training clips come from: synthetic sequences over training photos, or the user's own videos."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional, Protocol, Sequence

import cv2
import numpy as np
import torch

from ..errors import ValueRangeError
from .config import TrainConfig

__all__ = ["ClipSource", "DatasetClips", "SyntheticClips", "build_source"]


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


def build_source(config: TrainConfig) -> ClipSource:
    """The clip source named by ``config.data``.

    ``"synthetic"``; a folder of frames; a video file; ``"euroc:ROOT"`` (ASL layout); ``"kitti:ROOT[:SEQ]"``
    (odometry layout, sequence ``00`` by default). Real frames are resized to the configured training size.
    """
    spec = config.data
    color = config.in_channels == 3
    size = (config.image_height, config.image_width)
    if spec == "synthetic":
        return SyntheticClips(config)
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
            f"training data {spec!r} not found: give 'synthetic', a folder of frames, a video file, "
            "'euroc:ROOT' or 'kitti:ROOT[:SEQ]'"
        )
    return DatasetClips(dataset, config.clip_length, size)
