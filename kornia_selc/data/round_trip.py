"""Round trips: a clip played forward and back, ``0 .. K .. 0``, each visit of a frame with its own noise.

Footage without truth (a folder of frames, a video) can still be scored: a track that survives the round trip
must come back where it started. The way back must not replay the same pictures, or a tracker could pass by
remembering them; :func:`round_trip_clip` puts a camera on top of the footage whose noise is drawn afresh
for every visit (``"clean"``: faint noise only; ``"low_quality"``: darkened, defocused, noisy, JPEG), and
:meth:`RealisticSequence.round_trip <kornia_selc.data.RealisticSequence.round_trip>` renders each visit of
its own frames with the sequence's camera.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Optional, Sequence, Union

import numpy as np
import torch

from .._checks import check_count, check_range
from ..errors import DTypeError, ShapeError, ValueRangeError
from ..frames import as_image
from .camera import SequenceCamera, SequenceDegradation, resolve_sequence_degradation
from .common import item_rngs
from .photos import convert_image

__all__ = ["ROUND_TRIP_CAMERAS", "RoundTrip", "round_trip_clip", "round_trip_order"]

# fmt: off
#: Cameras :func:`round_trip_clip` applies to real frames (no motion blur: the footage has its own).
#: ``"clean"``: faint fresh noise only; ``"low_quality"``: darkened, defocused, noisy, JPEG 40.
ROUND_TRIP_CAMERAS: dict[str, SequenceDegradation] = {
    "clean": SequenceDegradation(noise_sigma=(0.004, 0.004)),
    "low_quality": SequenceDegradation(defocus=(1.2, 1.2), noise_sigma=(0.012, 0.012), photons=(600.0, 600.0),
                                       jpeg_quality=(40.0, 40.0), low_light=(0.15, 0.15), restore=(0.5, 0.5)),
}
# fmt: on


@dataclass
class RoundTrip:
    """A clip played forward and back: clip frame ``i`` shows source frame ``times[i]``.

    Attributes:
        frames: ``(2K+1,C,H,W)`` float32 in [0, 1]; frames ``0 .. K`` then ``K-1 .. 0`` of the source, each
            visit with its own noise (``frames[-1]`` shows the same moment as ``frames[0]`` but is not a copy).
        times: ``(2K+1,)`` int64 source frame of each clip frame.
        visits: ``(2K+1,)`` int64: 0 on the way out, 1 on the way back.
        name: the source's name.
    """

    frames: torch.Tensor
    times: torch.Tensor
    visits: torch.Tensor
    name: str = ""

    @property
    def length(self) -> int:
        """``K``: frames of the way out after the first."""
        return (int(self.times.numel()) - 1) // 2


def round_trip_order(length: int) -> tuple[np.ndarray, np.ndarray]:
    """Source frame and visit of each frame of a round trip ``0 .. K .. 0`` (``K = length``).

    Example:
        >>> from kornia_selc.data.round_trip import round_trip_order
        >>> [a.tolist() for a in round_trip_order(2)]
        [[0, 1, 2, 1, 0], [0, 0, 0, 1, 1]]
    """
    check_range(length, "length", 0, 10**6, integer=True)
    times = np.concatenate([np.arange(length + 1), np.arange(length - 1, -1, -1)])
    visits = np.concatenate([np.zeros(length + 1, np.int64), np.ones(length, np.int64)])
    return times, visits


def round_trip_clip(
    frames: Union[torch.Tensor, Sequence[Any]],
    length: Optional[int] = None,
    camera: Union[str, SequenceDegradation] = "clean",
    seed: int = 0,
    name: str = "",
) -> RoundTrip:
    """Play any frames forward and back (``0 .. K .. 0``), giving each visit of a frame its own fresh noise.

    For footage without truth (a folder of frames, a video): a track that survives must come back where it
    started. ``camera`` adds a camera on top of the footage, the same on both visits except for the noise:
    ``"clean"`` only faint noise (so the last frame is never a copy of the first), ``"low_quality"``
    darkened, defocused, noisy and JPEG-compressed (:data:`ROUND_TRIP_CAMERAS`), or any
    :class:`~kornia_selc.data.SequenceDegradation` (its ``shutter`` is ignored).

    Args:
        frames: ``(T,C,H,W)`` float tensor in [0, 1], or a sequence of frames (``(C,H,W)`` tensors, numpy
            images, or dicts with ``"image"`` as the loaders of :mod:`kornia_selc.data` yield).
        length: ``K`` (``T - 1`` by default, at most that).
        camera: see above.
        seed: fixes the camera and its noise.
        name: the clip's name.

    Example:
        >>> import torch
        >>> from kornia_selc.data import round_trip_clip
        >>> clip = round_trip_clip(torch.full((4, 1, 8, 8), 0.5), length=3)
        >>> clip.times.tolist(), bool((clip.frames[0] != clip.frames[-1]).any())
        ([0, 1, 2, 3, 2, 1, 0], True)
    """
    if isinstance(frames, torch.Tensor):
        if frames.dim() != 4:
            raise ShapeError(f"frames must be a (T,C,H,W) tensor or a sequence of frames, got {tuple(frames.shape)}")
        items = list(frames.unbind(0))
    elif isinstance(frames, Iterable) and not isinstance(frames, (str, bytes, dict)):
        items = list(frames)
    else:
        raise DTypeError(f"frames must be a (T,C,H,W) tensor or a sequence of frames, got {type(frames).__name__}")
    if not isinstance(name, str):
        raise DTypeError(f"name must be a str, got {type(name).__name__}")
    if not items:
        raise ValueRangeError("frames must hold at least one frame")
    images = [_as_numpy_frame(item, k) for k, item in enumerate(items)]
    k = len(images) - 1 if length is None else check_count(length, "length")
    if k > len(images) - 1 or k < 1:
        raise ValueRangeError(f"length must be in [1, {len(images) - 1}] for {len(images)} frames, got {length}")
    size = images[0].shape[:2]
    if any(image.shape != images[0].shape for image in images[: k + 1]):
        raise ShapeError("frames of a round trip must share one size and channel count")
    degradation = resolve_sequence_degradation(camera, ROUND_TRIP_CAMERAS)
    rng_photo = item_rngs(check_count(seed, "seed", minimum=0), 13)[1]
    sensor = SequenceCamera(degradation, rng_photo, k + 1, (int(size[0]), int(size[1])), (int(seed), 13, 2))
    times, visits = round_trip_order(k)
    out = [as_image(sensor.apply(images[t], int(t), int(v))) for t, v in zip(times, visits)]
    return RoundTrip(torch.cat(out), torch.from_numpy(times), torch.from_numpy(visits), name)


def _as_numpy_frame(item: Any, k: int) -> np.ndarray:
    if isinstance(item, dict):
        if "image" not in item:
            raise ShapeError(f"frames[{k}] is a dict without 'image'")
        item = item["image"]
    if isinstance(item, torch.Tensor):
        array = as_image(item.detach(), f"frames[{k}]", device=torch.device("cpu"))[0].numpy()
        return np.ascontiguousarray(array[0] if array.shape[0] == 1 else np.moveaxis(array, 0, -1))
    if isinstance(item, np.ndarray):
        return convert_image(item, color=item.ndim == 3 and item.shape[2] >= 3)
    raise DTypeError(f"frames[{k}] must be a tensor, a numpy image or a dict with 'image', got {type(item).__name__}")
