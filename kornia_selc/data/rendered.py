"""The base of the synthetic videos and of their datasets: one camera, one set of checks, one clip layout.

:class:`RenderedSequence` is what :class:`~kornia_selc.data.SyntheticSequence` and
:class:`~kornia_selc.data.RealisticSequence` share: the checked arguments (photo, ``num_frames``,
``image_size``, ``color``, ``seed``, ``degrade``, ``margin``, ``name``), the photo's base, the
:class:`~kornia_selc.data.camera.SequenceCamera` drawn from ``degrade``, and frames rendered on demand.
:class:`RenderedSequences` is what their datasets (:class:`~kornia_selc.data.SyntheticSequences`,
:class:`~kornia_selc.data.RealisticSequences`) share: sequences cut into clips, one photo per sequence, one
seed per sequence.
"""

from __future__ import annotations

from typing import Any, ClassVar, Optional, Union

import numpy as np
import torch
from torch.utils.data import Dataset

from .._checks import check_bool, check_count, check_floating, check_range, check_tensor
from ..errors import DTypeError, ShapeError, ValueRangeError
from ..frames import as_image
from .camera import SEQUENCE_DEGRADATIONS, SequenceCamera, SequenceDegradation, resolve_sequence_degradation
from .common import MAX_SEQUENCE_FRAMES, ClipLayout, check_index, check_size, item_rngs, sequence_seed
from .photos import PhotoSource, photo_refs
from .views import PhotoBank, Photos, make_base

__all__ = ["Degrade", "RenderedSequence", "RenderedSequences"]

#: The ``degrade`` argument of the synthetic videos: ``True`` (the ``"low_quality"`` preset), ``False``
#: (``"none"``: clean renders), a preset name, or a :class:`~kornia_selc.data.SequenceDegradation`.
Degrade = Union[bool, str, SequenceDegradation]

Size = tuple[int, int]


class RenderedSequence:
    """Base of the synthetic videos: a photo, a camera drawn from ``degrade``, frames rendered on demand.

    A subclass draws its geometry from the first of :meth:`generators` and implements
    ``render_numpy(t, clean=False, visit=0)``; frames depend only on ``(seed, t, visit)``, so :meth:`render`
    of a clip gives the same frames as :attr:`frames`.

    Args:
        photo: a photo name (:data:`~kornia_selc.data.PHOTO_NAMES`), an image file path, or a numpy image.
        num_frames: ``T``.
        image_size: ``(H, W)``.
        color: RGB frames instead of grayscale.
        seed: any non-negative int.
        degrade: ``True`` (the ``"low_quality"`` preset), ``False`` (clean renders), a preset name of the
            subclass's presets, or a :class:`~kornia_selc.data.SequenceDegradation`.
        margin: spare photo around the view (see :func:`~kornia_selc.data.views.make_base`).
        name: the sequence's name; the photo's by default.

    Attributes:
        degradation: the :class:`~kornia_selc.data.SequenceDegradation` that ``degrade`` names.
        camera: the :class:`~kornia_selc.data.camera.SequenceCamera` drawn from it (shutter, gains, noise, JPEG).
    """

    #: Kind of sequence: with the seed, it fixes the generators (``(seed, kind)``) and the noise
    #: (``(seed, kind, 2, t)``), so two kinds with one seed draw independent scenes.
    kind: ClassVar[int]
    #: The preset names ``degrade`` accepts.
    presets: ClassVar[dict[str, SequenceDegradation]] = SEQUENCE_DEGRADATIONS

    def __init__(
        self,
        photo: PhotoSource,
        num_frames: int,
        image_size: Size,
        color: bool,
        seed: int,
        degrade: Degrade,
        margin: float,
        name: Optional[str],
    ) -> None:
        self.num_frames = check_count(num_frames, "num_frames")
        if self.num_frames > MAX_SEQUENCE_FRAMES:
            raise ValueRangeError(f"num_frames must be at most {MAX_SEQUENCE_FRAMES}, got {num_frames}")
        self.image_size = check_size(image_size)
        self.color = check_bool(color, "color")
        self.seed = check_count(seed, "seed", minimum=0)
        margin = check_range(margin, "margin", 0.0, 4.0)
        if name is not None and not isinstance(name, str):
            raise DTypeError(f"name must be None or a str, got {type(name).__name__}")
        self.degradation = resolve_sequence_degradation(degrade, self.presets)
        ref = photo_refs([photo])[0]
        self.name = ref.name if name is None else name
        self._base = make_base(ref.load(self.color), self.image_size, margin)
        _, rng_photo = self.generators()
        noise_key = (self.seed, self.kind, 2)
        self.camera = SequenceCamera(self.degradation, rng_photo, self.num_frames, self.image_size, noise_key)
        self._frames: Optional[torch.Tensor] = None

    def generators(self) -> tuple[np.random.Generator, np.random.Generator]:
        """New geometry and photometry generators of the sequence (fixed by its seed and :attr:`kind`)."""
        return item_rngs(self.seed, self.kind)

    def render_numpy(self, t: int, clean: bool = False, visit: int = 0) -> np.ndarray:
        """Frame ``t`` as a numpy ``(H,W)`` / ``(H,W,3)`` float32 image (the subclass renders it)."""
        raise NotImplementedError

    def __len__(self) -> int:
        return self.num_frames

    def frame(self, t: int, visit: int = 0) -> torch.Tensor:
        """Frame ``t`` as a ``(C,H,W)`` float32 tensor (``visit``: see :meth:`render_numpy`)."""
        if self._frames is not None and visit == 0:
            return self._frames[check_index(t, self.num_frames, "frames")]
        return as_image(self.render_numpy(t, visit=visit))[0]

    def render(self, start: int = 0, stop: Optional[int] = None) -> torch.Tensor:
        """Frames ``start .. stop - 1`` as a ``(T,C,H,W)`` tensor (not cached)."""
        stop = self.num_frames if stop is None else stop
        if not 0 <= start < stop <= self.num_frames:
            raise ValueRangeError(f"need 0 <= start < stop <= {self.num_frames}, got start={start}, stop={stop}")
        return torch.cat([as_image(self.render_numpy(t)) for t in range(start, stop)])

    @property
    def frames(self) -> torch.Tensor:
        """All frames, ``(T,C,H,W)`` float32 in [0, 1] (rendered on first access, then cached)."""
        if self._frames is None:
            self._frames = self.render()
        return self._frames

    @staticmethod
    def check_points(points: object, name: str) -> torch.Tensor:
        """Check ``(N,2)`` floating point (x, y) points of a frame (N may be 0)."""
        points = check_tensor(points, name)
        check_floating(points, name)
        if points.dim() != 2 or points.shape[-1] != 2:
            raise ShapeError(f"{name} must have shape (N,2) (x, y), got {tuple(points.shape)}")
        return points


class RenderedSequences(Dataset):
    """Base of the datasets of synthetic videos: ``num_sequences`` sequences, whole or cut into clips.

    Sequence ``k`` uses photo ``k % len(photos)`` and its own seed (fixed by ``(seed, k)``). With
    ``clip_length``, item ``i`` is clip ``i % clips_per_sequence`` of sequence ``i // clips_per_sequence``;
    only that clip's frames are rendered. Items are dicts with ``frames`` ``(T,C,H,W)`` float32, ``name``
    (``"<photo>_<sequence>"``), ``sequence`` and ``start`` (index of the first frame in the sequence), and
    what the subclass adds (:meth:`clip_truth`).

    Args:
        num_sequences: how many sequences.
        num_frames: frames per sequence.
        clip_length: ``None`` for whole sequences, else frames per clip (``<= num_frames``).
        clip_stride: first-frame step between clips (``clip_length`` by default: disjoint clips).
        photos: a photo specification (see :func:`~kornia_selc.data.photos.photo_refs`).
        image_size: ``(H, W)``.
        color: RGB frames instead of grayscale.
        seed: any non-negative int.
        degrade: as for :class:`RenderedSequence`, with the presets of :attr:`sequence_type`.
        margin: spare photo around the view.

    Attributes:
        degradation: the :class:`~kornia_selc.data.SequenceDegradation` that ``degrade`` names.
    """

    #: The kind of sequence the dataset holds (its presets are the names ``degrade`` accepts).
    sequence_type: ClassVar[type[RenderedSequence]]

    def __init__(
        self,
        num_sequences: int,
        num_frames: int,
        clip_length: Optional[int],
        clip_stride: Optional[int],
        photos: Photos,
        image_size: Size,
        color: bool,
        seed: int,
        degrade: Degrade,
        margin: float,
    ) -> None:
        self.layout = ClipLayout.checked(num_sequences, num_frames, clip_length, clip_stride)
        self.num_sequences, self.num_frames = self.layout.num_sequences, self.layout.num_frames
        self.clip_length, self.clip_stride = self.layout.clip_length, self.layout.clip_stride
        self.image_size = check_size(image_size)
        self.color = check_bool(color, "color")
        self.seed = check_count(seed, "seed", minimum=0)
        self.degradation = resolve_sequence_degradation(degrade, self.sequence_type.presets)
        self.margin = check_range(margin, "margin", 0.0, 4.0)
        self._photos = PhotoBank(photos, self.color, self.image_size, self.margin)

    @property
    def clips_per_sequence(self) -> int:
        """Clips per sequence (1 without ``clip_length``)."""
        return self.layout.clips_per_sequence

    def __len__(self) -> int:
        return len(self.layout)

    def _source(self, index: int) -> tuple[int, str, int]:
        """Sequence ``index``'s photo (its position in the photo set), name and seed."""
        k = check_index(index, self.num_sequences)
        p = k % len(self._photos)
        return p, f"{self._photos.name(p)}_{k:05d}", sequence_seed(self.seed, k)

    def sequence(self, index: int) -> RenderedSequence:
        """Sequence ``index`` (``0 <= index < num_sequences``); the subclass builds it."""
        raise NotImplementedError

    def clip_truth(self, seq: Any, start: int, stop: int) -> dict[str, torch.Tensor]:
        """Truth the items carry besides the frames (none here; the subclass adds its own)."""
        return {}

    def __getitem__(self, index: int) -> dict[str, Any]:
        k, start, stop = self.layout.locate(index)
        seq = self.sequence(k)
        return {
            "frames": seq.render(start, stop),
            **self.clip_truth(seq, start, stop),
            "name": seq.name,
            "sequence": k,
            "start": start,
        }
