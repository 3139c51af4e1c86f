"""Small pieces shared by the modules of :mod:`kornia_selc.data`: data-specific checks, seeded generators, curves.

- :func:`check_size`, :func:`check_index`, :func:`check_rng`: the checks of an image size, a dataset index and a
  numpy generator (typed errors naming the argument); every other check comes from
  :mod:`kornia_selc._checks`, as everywhere in the package.
- :func:`item_rngs`: the two independent generators (geometry, photometry) of one synthetic item, fixed by a
  key, so that every item is a pure function of its key in every process.
- :func:`draw_uniform`: one value drawn from a ``(low, high)`` range (or ``None`` for an effect that is off).
- :class:`SmoothCurve`: bounded, infinitely differentiable random curves (camera trajectories, exposure and
  light changes, object paths).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

from .._checks import check_count
from ..errors import DTypeError, ValueRangeError

__all__ = [
    "ClipLayout",
    "SmoothCurve",
    "check_index",
    "check_rng",
    "check_size",
    "draw_uniform",
    "item_rngs",
    "sequence_seed",
]

Size = tuple[int, int]

#: Most frames a rendered sequence may have (its per-frame truth is computed when it is built).
MAX_SEQUENCE_FRAMES = 100_000


def check_size(image_size: object, name: str = "image_size") -> Size:
    """Check an image size ``(height, width)`` of two ints, each at least 2; returns it as a tuple.

    Example:
        >>> from kornia_selc.data.common import check_size
        >>> check_size([240, 320])
        (240, 320)
    """
    if (
        not isinstance(image_size, (tuple, list))
        or len(image_size) != 2
        or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in image_size)
    ):
        raise DTypeError(f"{name} must be (height, width) as two ints, got {image_size!r}")
    h, w = int(image_size[0]), int(image_size[1])
    if h < 2 or w < 2:
        raise ValueRangeError(f"{name} must be at least (2, 2), got {image_size!r}")
    return h, w


def check_index(index: object, length: int, what: str = "items") -> int:
    """Check a dataset index (negative counts from the end); returns it in ``0 .. length - 1``.

    Raises:
        DTypeError: ``index`` is not an int.
        IndexError: it is out of range (as Python sequences do).

    Example:
        >>> from kornia_selc.data.common import check_index
        >>> check_index(-1, 10)
        9
    """
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise DTypeError(f"index must be an int, got {type(index).__name__}")
    i = int(index) + (length if int(index) < 0 else 0)
    if not 0 <= i < length:
        raise IndexError(f"index {index} out of range for a dataset of {length} {what}")
    return i


def check_rng(rng: object) -> np.random.Generator:
    """Check a :class:`numpy.random.Generator`."""
    if not isinstance(rng, np.random.Generator):
        raise DTypeError(f"rng must be a numpy.random.Generator (numpy.random.default_rng(seed)), got {type(rng)}")
    return rng


def item_rngs(*key: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent geometry and photometry generators for one item, fixed by ``key``.

    Example:
        >>> from kornia_selc.data.common import item_rngs
        >>> a, _ = item_rngs(0, 1)
        >>> b, _ = item_rngs(0, 1)
        >>> bool(a.random() == b.random())
        True
    """
    return np.random.default_rng([*key, 0]), np.random.default_rng([*key, 1])


def sequence_seed(seed: int, index: int) -> int:
    """The seed of sequence ``index`` of a dataset seeded with ``seed`` (independent streams per sequence).

    Example:
        >>> from kornia_selc.data.common import sequence_seed
        >>> sequence_seed(0, 1) == sequence_seed(0, 1) != sequence_seed(0, 2)
        True
    """
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


@dataclass(frozen=True)
class ClipLayout:
    """How a dataset of sequences is cut into items: whole sequences, or clips of consecutive frames.

    With ``clip_length``, item ``i`` is clip ``i % clips_per_sequence`` of sequence
    ``i // clips_per_sequence``, clips starting every ``clip_stride`` frames (``clip_length`` by default:
    disjoint clips).

    Example:
        >>> from kornia_selc.data.common import ClipLayout
        >>> layout = ClipLayout.checked(num_sequences=2, num_frames=30, clip_length=5)
        >>> len(layout), layout.locate(8)  # sequence 1, frames 10 .. 14
        (12, (1, 10, 15))
    """

    num_sequences: int
    num_frames: int
    clip_length: Optional[int] = None
    clip_stride: Optional[int] = None

    @classmethod
    def checked(
        cls, num_sequences: int, num_frames: int, clip_length: Optional[int] = None, clip_stride: Optional[int] = None
    ) -> ClipLayout:
        """A layout with every argument checked (``clip_length <= num_frames``)."""
        sequences = check_count(num_sequences, "num_sequences")
        frames = check_count(num_frames, "num_frames")
        length = None if clip_length is None else check_count(clip_length, "clip_length")
        if length is not None and length > frames:
            raise ValueRangeError(f"clip_length must be <= num_frames={num_frames}, got {clip_length}")
        stride = length if clip_stride is None else check_count(clip_stride, "clip_stride")
        return cls(sequences, frames, length, stride)

    @property
    def clips_per_sequence(self) -> int:
        """Clips per sequence (1 without ``clip_length``)."""
        if self.clip_length is None or self.clip_stride is None:
            return 1
        return (self.num_frames - self.clip_length) // self.clip_stride + 1

    def __len__(self) -> int:
        return self.num_sequences * self.clips_per_sequence

    def locate(self, index: int) -> tuple[int, int, int]:
        """Item ``index`` as ``(sequence, start, stop)``: frames ``start .. stop - 1`` of that sequence."""
        k, c = divmod(check_index(index, len(self)), self.clips_per_sequence)
        if self.clip_length is None:
            return k, 0, self.num_frames
        start = c * (self.clip_stride or self.clip_length)
        return k, start, start + self.clip_length


def draw_uniform(rng: np.random.Generator, bounds: Optional[tuple[float, float]], log: bool = False) -> Optional[float]:
    """One value from ``bounds = (low, high)``, uniformly (log-uniformly with ``log`` and ``low > 0``).

    ``None`` bounds (an effect that is off) give ``None`` and consume nothing from ``rng``.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.common import draw_uniform
        >>> draw_uniform(np.random.default_rng(0), (2.0, 2.0)), draw_uniform(np.random.default_rng(0), None)
        (2.0, None)
    """
    if bounds is None:
        return None
    lo, hi = float(bounds[0]), float(bounds[1])
    if log and lo > 0:
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return float(rng.uniform(lo, hi))


class SmoothCurve:
    """Smooth random curves bounded by 1: a random mix of sinusoids with random periods and phases.

    ``curve(times)`` returns ``(len(times), dims)`` values in [-1, 1]; the curve is infinitely
    differentiable, so its value and its velocity are continuous, and it can be evaluated at any real time.
    Each sinusoid turns around every half period, so over a few periods the motion it drives reverses.

    Args:
        rng: random generator (the curve is fixed by it).
        dims: number of independent curves.
        period: ``(low, high)`` range of the periods, drawn log-uniformly.
        components: sinusoids per curve (their weights sum to 1).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.common import SmoothCurve
        >>> curve = SmoothCurve(np.random.default_rng(0), dims=2, period=(10.0, 40.0))
        >>> values = curve(np.arange(100))
        >>> values.shape, bool(np.abs(values).max() <= 1.0)
        ((100, 2), True)
    """

    def __init__(self, rng: np.random.Generator, dims: int, period: tuple[float, float], components: int = 3):
        lo, hi = float(period[0]), float(period[1])
        if not 0 < lo <= hi:
            raise ValueRangeError(f"period must be (low, high) with 0 < low <= high, got {period}")
        self.periods = np.exp(rng.uniform(math.log(lo), math.log(hi), size=(components, dims)))
        self.phases = rng.uniform(0.0, 2.0 * math.pi, size=(components, dims))
        self.weights = rng.dirichlet(np.ones(components), size=dims).T  # (components, dims), columns sum to 1

    def __call__(self, times: Union[float, np.ndarray]) -> np.ndarray:
        t = np.atleast_1d(np.asarray(times, dtype=np.float64))[:, None, None]
        return np.sum(self.weights * np.sin(2.0 * math.pi * t / self.periods + self.phases), axis=1)
