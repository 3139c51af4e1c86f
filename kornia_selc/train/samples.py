"""Training samples: clips of frames -> LK pseudo ground truth -> augmented patch samples for the losses.

The supervision never uses synthetic ground truth. For every clip:

1. FAST corners and bidirectional LK (:mod:`kornia_selc.supervision`) run on the frames as given (for the
   synthetic source: the clean renders of a camera moving over a training photo);
2. with ``photometric_augment`` every frame is then re-degraded independently (light changes, blur, noise,
   JPEG from :mod:`kornia_selc.data.effects`); geometry is untouched, so the LK tracks stay valid; a
   share ``codec_augment`` of the samples then passes through a real video codec
   (:func:`~kornia_selc.data.reencode_video`, encoded at :data:`CODEC_SCALES` of the frame size, as a
   low-bitrate stream);
3. patches around the tracked points are cut from the augmented frames with random offsets
   (:func:`~kornia_selc.supervision.make_pair_samples`, :func:`~kornia_selc.supervision.make_sequence_samples`).

Each item's randomness depends only on ``(seed, stage, index, epoch)``, so a resumed run sees the same data.
"""

from __future__ import annotations

import warnings
from typing import Any, Optional, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from ..data.effects import degradation_preset
from ..data.footage import reencode_video
from ..supervision import (
    bidirectional_lk,
    concat_samples,
    detect_fast,
    make_pair_samples,
    make_sequence_samples,
    track_sequence,
)
from .config import TrainConfig
from .sources import ClipSource, build_source

__all__ = ["TrainingSamples", "collate_samples"]

#: Augmentation families drawn per frame, with their weights.
AUGMENTATIONS: tuple[tuple[str, float], ...] = (
    ("none", 0.15),
    ("mild", 0.15),
    ("illumination", 0.35),
    ("low_quality", 0.35),
)

#: Range of the encoding size (relative to the frame) of the codec augmentation: 1 is a good stream, 0.35
#: about as degraded as a heavily compressed clip (``carphone_distorted`` of :data:`~kornia_selc.data.FOOTAGE`).
CODEC_SCALES: tuple[float, float] = (0.35, 1.0)


class TrainingSamples(Dataset):
    """Samples of one training stage; item ``i`` is built from clip ``i`` of the configured source.

    Args:
        config: the training configuration.
        stage: 1 (pairs for Eq. 14) or 2 (pairs plus clips for Eq. 14 + 18).
        source: the clips; built from ``config.data`` by default.
    """

    def __init__(self, config: TrainConfig, stage: int, source: Optional[ClipSource] = None) -> None:
        self.config = config
        self.stage = stage
        self.source = source if source is not None else build_source(config)
        self._augs = [degradation_preset(name) for name, _ in AUGMENTATIONS]
        w = np.array([p for _, p in AUGMENTATIONS], dtype=np.float64)
        self._aug_p = w / w.sum()

    def __len__(self) -> int:
        return len(self.source)

    def _augment(self, frame: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if not self.config.photometric_augment:
            return frame
        aug = self._augs[int(rng.choice(len(self._augs), p=self._aug_p))]
        return np.clip(aug(frame, rng), 0.0, 1.0).astype(np.float32)

    def _to_tensor(self, frames: Sequence[np.ndarray]) -> torch.Tensor:
        arr = np.stack([f if f.ndim == 3 else f[..., None] for f in frames])  # (T,H,W,C)
        return torch.from_numpy(np.ascontiguousarray(arr.transpose(0, 3, 1, 2))).float()

    def get(self, index: int, epoch: int = 0) -> dict[str, Any]:
        """Sample ``index`` as drawn in ``epoch`` (empty samples have ``N = 0``)."""
        cfg = self.config
        key = [cfg.seed, self.stage, index, epoch]
        rng = np.random.default_rng(key)
        gen = torch.Generator().manual_seed(int(np.random.SeedSequence(key).generate_state(1)[0]))
        t = self.source.clip_length
        gap = int(rng.integers(1, min(cfg.pair_gap_max, t - 1) + 1))
        a = int(rng.integers(0, t - gap))
        b = a + gap
        if self.stage == 1:
            clean = dict(zip((a, b), self.source.clip(index, [a, b])))
        else:
            clean = dict(enumerate(self.source.clip(index)))
        pts, _ = detect_fast(
            clean[a], max_points=cfg.max_points, min_distance=cfg.min_distance, threshold=cfg.fast_threshold
        )
        pts_b, ok, _ = bidirectional_lk(clean[a], clean[b], pts, fb_threshold=cfg.fb_threshold)
        degraded = {i: self._augment(f, rng) for i, f in clean.items()}
        if cfg.codec_augment > 0 and rng.random() < cfg.codec_augment:
            order = sorted(degraded)
            scale = float(rng.uniform(*CODEC_SCALES))
            degraded = dict(zip(order, reencode_video([degraded[i] for i in order], scale=scale)))
        frames = {i: self._to_tensor([f])[0] for i, f in degraded.items()}
        pairs = make_pair_samples(
            frames[a],
            frames[b],
            pts[ok],
            pts_b[ok],
            patch_size=cfg.patch_size,
            num_offsets=cfg.num_offsets,
            max_offset=cfg.max_offset,
            generator=gen,
        )
        out: dict[str, Any] = {"pairs": pairs}
        if self.stage == 2:
            ordered = [clean[i] for i in range(t)]
            tracks = track_sequence(
                ordered,
                max_points=cfg.max_points,
                min_distance=cfg.min_distance,
                threshold=cfg.fast_threshold,
                fb_threshold=cfg.fb_threshold,
                min_length=cfg.min_track_length,
            )
            out["sequences"] = make_sequence_samples(
                torch.stack([frames[i] for i in range(t)]),
                tracks["positions"],
                tracks["valid"],
                num_frames=min(cfg.num_frames, t),
                patch_size=cfg.patch_size,
                max_offset=cfg.max_offset,
                generator=gen,
            )
        return out

    def __getitem__(self, index: int) -> dict[str, Any]:
        return self.get(index, 0)


def collate_samples(items: list[dict[str, Any]]) -> dict[str, Any]:
    """Concatenate the pair (and clip) samples of a batch along their first dimension."""
    out: dict[str, Any] = {"pairs": concat_samples([it["pairs"] for it in items])}
    if all("sequences" in it for it in items):
        out["sequences"] = concat_samples([it["sequences"] for it in items])
    if out["pairs"]["points_a"].shape[0] == 0:
        warnings.warn(
            "a training batch has no LK-tracked points; check the data or lower fast_threshold",
            RuntimeWarning,
            stacklevel=2,
        )
    return out
