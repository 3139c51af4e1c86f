"""The camera of a synthetic video: shutter, exposure, light, lens, sensor noise and compression over time.

:class:`SequenceDegradation` holds the ranges of a camera's effects; :class:`SequenceCamera` draws one camera
from them (once per sequence) and applies it to the clean render of frame ``t``. Every frame gets noise drawn
afresh, from a generator fixed by ``(key, t, visit)``: a second visit of the same frame (a clip played
forward and back) gets new noise, so it is never a copy of the first.

The steps, in order: defocus (fixed), vignetting (fixed to the lens), uneven light that changes over time,
auto-exposure drift (a gain per frame, bright parts saturate), low light (less light reaches the sensor),
shot and read noise, the camera's gain back up after low light, JPEG. Motion blur is not a step here: the
renderers average several views over the open ``shutter`` (:func:`exposure_times`), so the blur follows the
actual motion of each part of the picture.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Sequence, Union

import numpy as np

from .._checks import check_count, check_number, check_positive
from ..errors import DTypeError, ValueRangeError
from .common import SmoothCurve, check_size, draw_uniform
from .effects import (
    adjust_brightness,
    defocus_blur,
    exposure_drift,
    jpeg_compress,
    sensor_noise,
    shading_field,
    vignetting,
)

__all__ = [
    "SEQUENCE_DEGRADATIONS",
    "SequenceCamera",
    "SequenceDegradation",
    "exposure_times",
    "resolve_sequence_degradation",
]

Size = tuple[int, int]


@dataclass(frozen=True)
class SequenceDegradation:
    """Ranges of the time-varying degradations of a synthetic video (drawn once per sequence).

    Attributes:
        shutter: fraction of the frame interval the shutter stays open; each frame averages views along the
            motion over that interval, so motion blur follows the actual (spatially varying) motion.
        exposure_stops: amplitude of the auto-exposure drift, stops (see :func:`exposure_drift`).
        exposure_period: periods of that drift, frames.
        vignetting: lens fall-off at the corners (fixed to the camera, so it does not move with the scene).
        defocus: radius of a constant defocus blur, pixels.
        noise_sigma: Gaussian read noise, drawn afresh in every frame.
        photons: photons of a white pixel (shot noise); ``None`` for none.
        jpeg_quality: JPEG quality of every frame; ``None`` for no compression.
        light_change: strength in stops of an uneven light (:func:`shading_field`) that moves slowly from one
            random field to another over time; ``None`` for none.
        light_period: periods of that change, frames.
        low_light: share of the light that reaches the sensor (drawn log-uniformly): fewer photons, so more
            shot noise relative to the signal; ``None`` for good light.
        restore: how much of the low-light darkening the camera's gain undoes (1: the mean level comes back,
            a noisy picture; 0: the picture stays dark).
    """

    shutter: tuple[float, float] = (0.0, 0.0)
    exposure_stops: tuple[float, float] = (0.0, 0.0)
    exposure_period: tuple[float, float] = (30.0, 120.0)
    vignetting: tuple[float, float] = (0.0, 0.0)
    defocus: tuple[float, float] = (0.0, 0.0)
    noise_sigma: tuple[float, float] = (0.0, 0.0)
    photons: Optional[tuple[float, float]] = None
    jpeg_quality: Optional[tuple[float, float]] = None
    light_change: Optional[tuple[float, float]] = None
    light_period: tuple[float, float] = (20.0, 80.0)
    low_light: Optional[tuple[float, float]] = None
    restore: tuple[float, float] = (1.0, 1.0)


# One preset per line group: the ranges of each effect, side by side.
# fmt: off
#: Ready-made sequence degradations: ``"none"`` (clean renders), ``"mild"``, ``"low_quality"``.
SEQUENCE_DEGRADATIONS: dict[str, SequenceDegradation] = {
    "none": SequenceDegradation(),
    "mild": SequenceDegradation(shutter=(0.1, 0.4), exposure_stops=(0.1, 0.3), vignetting=(0.0, 0.2),
                                noise_sigma=(0.002, 0.008), jpeg_quality=(70.0, 95.0)),
    "low_quality": SequenceDegradation(shutter=(0.5, 1.0), exposure_stops=(0.3, 1.0), vignetting=(0.1, 0.5),
                                       defocus=(0.0, 1.5), noise_sigma=(0.01, 0.03), photons=(100.0, 1000.0),
                                       jpeg_quality=(25.0, 70.0)),
}
# fmt: on


def resolve_sequence_degradation(
    degrade: Union[bool, str, SequenceDegradation],
    presets: Optional[dict[str, SequenceDegradation]] = None,
) -> SequenceDegradation:
    """``True`` (``"low_quality"``), ``False`` (``"none"``), a preset name or a :class:`SequenceDegradation`.

    Args:
        degrade: what to resolve.
        presets: the names accepted (:data:`SEQUENCE_DEGRADATIONS` by default).

    Example:
        >>> from kornia_selc.data.camera import resolve_sequence_degradation
        >>> resolve_sequence_degradation(False).noise_sigma
        (0.0, 0.0)
    """
    table = SEQUENCE_DEGRADATIONS if presets is None else presets
    if degrade is True:
        return table["low_quality"]
    if degrade is False:
        return SEQUENCE_DEGRADATIONS["none"]
    if isinstance(degrade, str):
        if degrade not in table:
            raise ValueRangeError(f"degrade must be one of {tuple(table)}, got {degrade!r}")
        return table[degrade]
    if isinstance(degrade, SequenceDegradation):
        return degrade
    raise DTypeError(f"degrade must be a bool, a preset name or a SequenceDegradation, got {degrade!r}")


def exposure_times(
    t: float, shutter: float, travel: Callable[[float, float], float], step: float = 0.75, most: int = 16
) -> np.ndarray:
    """Times at which a renderer samples the scene while the shutter of frame ``t`` is open.

    The shutter is open from ``t - shutter / 2`` to ``t + shutter / 2``; views are taken at evenly spaced
    times, enough that nothing in the picture moves more than ``step`` pixels between two of them (up to
    ``most``). Averaging those views is the motion blur.

    Args:
        t: the frame's (mid-exposure) time.
        shutter: open fraction of the frame interval (0: one sharp view).
        travel: ``travel(t0, t1)``: the largest distance in pixels any visible point moves from ``t0`` to
            ``t1``.
        step: largest motion between two samples, pixels.
        most: largest number of samples.

    Returns:
        ``(S,)`` float64 times (``[t]`` for a sharp frame).

    Example:
        >>> from kornia_selc.data.camera import exposure_times
        >>> exposure_times(5.0, 0.5, lambda t0, t1: 3.0 * (t1 - t0)).tolist()  # 1.5 px of motion
        [4.75, 5.0, 5.25]
    """
    t = check_number(t, "t")
    shutter = check_number(shutter, "shutter")
    if shutter < 0.0:
        raise ValueRangeError(f"shutter must be >= 0, got {shutter}")
    if not callable(travel):
        raise DTypeError(f"travel must be a callable travel(t0, t1) -> pixels, got {type(travel).__name__}")
    check_positive(step, "step")
    most = check_count(most, "most")
    if shutter == 0.0:
        return np.array([float(t)])
    half = 0.5 * shutter
    moved = travel(t - half, t + half)
    if isinstance(moved, np.ndarray) and moved.size == 1:
        moved = float(moved.reshape(()))
    distance = check_number(moved, "travel(t0, t1)")
    count = int(min(most, max(1, np.ceil(max(distance, 0.0) / float(step)) + 1)))
    return t + np.linspace(-half, half, count) if count > 1 else np.array([float(t)])


class SequenceCamera:
    """One camera drawn from a :class:`SequenceDegradation`: what happens to the clean render of frame ``t``.

    Args:
        degradation: the ranges to draw from.
        rng: the sequence's photometry generator (every value is drawn from it, in a fixed order).
        num_frames: ``T`` (the exposure drift and the light change are drawn for frames ``0 .. T - 1``).
        image_size: ``(H, W)`` of the frames.
        noise_key: ints that, with ``(t, visit)``, fix the noise generator of each frame.

    Attributes:
        shutter, vignetting, defocus, noise_sigma: the drawn values (0 when off).
        photons, jpeg_quality, brightness, restore, light_stops: the drawn values (``None`` when off).
        gains: ``(T,)`` exposure gain of each frame (the first is 1).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data import SequenceDegradation
        >>> from kornia_selc.data.camera import SequenceCamera
        >>> camera = SequenceCamera(SequenceDegradation(noise_sigma=(0.02, 0.02)), np.random.default_rng(0),
        ...                         num_frames=3, image_size=(64, 64), noise_key=(0,))
        >>> clean = np.full((64, 64), 0.5, np.float32)
        >>> first, again = camera.apply(clean, 1), camera.apply(clean, 1, visit=1)
        >>> round(float((first - clean).std()), 2), bool((first != again).any())
        (0.02, True)
    """

    def __init__(
        self,
        degradation: SequenceDegradation,
        rng: np.random.Generator,
        num_frames: int,
        image_size: Size,
        noise_key: Sequence[int],
    ) -> None:
        if not isinstance(degradation, SequenceDegradation):
            raise DTypeError(f"degradation must be a SequenceDegradation, got {type(degradation).__name__}")
        d = degradation
        self.num_frames = check_count(num_frames, "num_frames")
        self.image_size = check_size(image_size)
        self.noise_key = tuple(int(k) for k in noise_key)
        self.shutter = draw_uniform(rng, d.shutter) or 0.0
        stops = draw_uniform(rng, d.exposure_stops) or 0.0
        self.gains = exposure_drift(rng, self.num_frames, stops, d.exposure_period)
        self.vignetting = draw_uniform(rng, d.vignetting) or 0.0
        self.defocus = draw_uniform(rng, d.defocus) or 0.0
        self.noise_sigma = draw_uniform(rng, d.noise_sigma) or 0.0
        self.photons = draw_uniform(rng, d.photons, log=True)
        self.jpeg_quality = draw_uniform(rng, d.jpeg_quality)
        # effects added later are drawn last, so that the older presets draw the same values as before
        self.brightness = draw_uniform(rng, d.low_light, log=True)
        self.restore = draw_uniform(rng, d.restore) if self.brightness is not None else None
        self.light_stops = draw_uniform(rng, d.light_change)
        self._light: Optional[np.ndarray] = None
        if self.light_stops is not None and self.light_stops > 0.0:
            fields = np.stack([shading_field(rng, self.image_size) for _ in range(2)])
            mix = 0.5 + 0.5 * SmoothCurve(rng, 1, d.light_period)(np.arange(self.num_frames))[:, 0]
            self._light = fields.astype(np.float32)
            self._mix = mix.astype(np.float32)

    def light(self, t: int) -> Optional[np.ndarray]:
        """The light of frame ``t`` as a ``(H,W)`` gain (``None`` when the light is even)."""
        if self._light is None or self.light_stops is None:
            return None
        w = self._mix[t]
        field = (1.0 - w) * self._light[0] + w * self._light[1]
        return np.exp2(np.float32(self.light_stops) * field)

    def noise_rng(self, t: int, visit: int = 0) -> np.random.Generator:
        """The generator of the noise of visit ``visit`` of frame ``t``."""
        key = [*self.noise_key, int(t)] + ([int(visit)] if visit else [])
        return np.random.default_rng(key)

    def apply(self, frame: np.ndarray, t: int, visit: int = 0) -> np.ndarray:
        """The camera's picture of frame ``t`` from its clean render ``frame`` (``(H,W)`` or ``(H,W,3)``).

        Args:
            frame: the clean render, float32 in [0, 1].
            t: the frame index (``0 .. T - 1``): its exposure gain and light.
            visit: which visit of the frame (0 the first); each visit draws its own noise.
        """
        if not 0 <= int(t) < self.num_frames:
            raise ValueRangeError(f"t must be in [0, {self.num_frames - 1}], got {t}")
        rng = self.noise_rng(t, visit)
        if self.defocus > 0.5:
            frame = defocus_blur(frame, self.defocus)
        if self.vignetting > 0.0:
            frame = vignetting(frame, self.vignetting)
        light = self.light(t)
        if light is not None:
            frame = np.clip(frame * (light if frame.ndim == 2 else light[..., None]), 0.0, 1.0)
        if self.gains[t] != 1.0:
            frame = adjust_brightness(frame, gain=float(self.gains[t]))
        if self.brightness is not None:
            frame = frame * np.float32(self.brightness)
        if self.photons is not None or self.noise_sigma > 0.0:
            frame = sensor_noise(frame, rng, self.photons, self.noise_sigma)
        if self.brightness is not None and self.restore:
            frame = adjust_brightness(frame, gain=float(self.brightness ** -float(self.restore)))
        if self.jpeg_quality is not None:
            frame = jpeg_compress(frame, self.jpeg_quality)
        return frame.astype(np.float32, copy=False)
