"""Random degradations: the effects with parameter ranges, composed into steps and the presets of the pairs.

The random steps (:class:`RandomStep`, :class:`Compose`, :class:`OneOf`) sample parameters from ranges and
compose into presets (:func:`degradation_preset`): ``"none"``, ``"mild"``, ``"illumination"`` and
``"low_quality"``, the ones the synthetic splits use.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np

from ..._checks import check_bool, check_range
from ...errors import DTypeError, ValueRangeError
from . import _ops as effects
from ._ops import check_float_image

# ----------------------------------------------------------------------------------------------- random steps

_NEEDS_RNG = {effects.uneven_shading, effects.low_light, effects.gaussian_noise, effects.poisson_noise}


class Degradation:
    """A random image degradation: ``degradation(image, rng) -> image`` (numpy float in [0, 1])."""

    def __call__(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError


class RandomStep(Degradation):
    """Apply ``op`` with probability ``p``, its parameters drawn from ranges at each call.

    Args:
        op: one of this module's functions (or any ``op(image, **params)``; if it takes an ``rng`` argument
            list it in ``needs_rng``).
        p: probability of applying the step.
        log: names of the parameters drawn log-uniformly (gains, gammas, photon counts).
        needs_rng: whether ``op`` takes ``rng``; guessed for this module's functions when ``None``.
        **ranges: each parameter as ``(low, high)`` (drawn uniformly) or a fixed number.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import RandomStep, adjust_gamma
        >>> step = RandomStep(adjust_gamma, gamma=(0.5, 2.0), log=("gamma",))
        >>> out = step(np.full((2, 2), 0.5), np.random.default_rng(0))
        >>> out.shape, out.dtype
        ((2, 2), dtype('float32'))
    """

    def __init__(
        self,
        op: Callable[..., np.ndarray],
        p: float = 1.0,
        log: Sequence[str] = (),
        needs_rng: Optional[bool] = None,
        **ranges: Union[float, tuple[float, float]],
    ) -> None:
        if not callable(op):
            raise DTypeError(f"op must be a callable op(image, **params), got {type(op).__name__}")
        check_range(p, "p", 0.0, 1.0)
        if isinstance(log, str):
            log = (log,)
        if not isinstance(log, (tuple, list, set, frozenset)) or not all(isinstance(k, str) for k in log):
            raise DTypeError(f"log must be a sequence of parameter names, got {log!r}")
        if needs_rng is not None:
            check_bool(needs_rng, "needs_rng")
        for key, value in ranges.items():
            if isinstance(value, tuple) and (
                len(value) == 2 and not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in value)
            ):
                raise DTypeError(f"range {key} must be (low, high) as two numbers, got {value!r}")
            if isinstance(value, tuple) and (len(value) != 2 or value[0] > value[1]):
                raise ValueRangeError(f"range {key} must be (low, high) with low <= high, got {value}")
            if key in log and min(value if isinstance(value, tuple) else (value,)) <= 0:
                raise ValueRangeError(f"range {key} is log-uniform, so it must be > 0, got {value}")
        self.op = op
        self.p = float(p)
        self.log = tuple(log)
        self.needs_rng = op in _NEEDS_RNG if needs_rng is None else needs_rng
        self.ranges: dict[str, Union[float, tuple[float, float]]] = dict(ranges)

    def sample(self, rng: np.random.Generator) -> dict[str, float]:
        """Draw one set of parameters."""
        params: dict[str, Any] = {}
        for key, value in self.ranges.items():
            if not isinstance(value, tuple):
                params[key] = value
            elif key in self.log:
                params[key] = float(math.exp(rng.uniform(math.log(value[0]), math.log(value[1]))))
            else:
                params[key] = float(rng.uniform(value[0], value[1]))
        return params

    def __call__(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        image = check_float_image(image)
        if self.p < 1.0 and rng.random() >= self.p:
            return image
        params = self.sample(rng)
        if self.needs_rng:
            return self.op(image, rng=rng, **params)
        return self.op(image, **params)

    def __repr__(self) -> str:
        return f"RandomStep({getattr(self.op, '__name__', self.op)}, p={self.p}, {self.ranges})"


def _check_steps(steps: object) -> tuple[Any, ...]:
    """The degradation steps as a tuple; anything but a sequence of callables is refused."""
    if not isinstance(steps, (list, tuple)) or not all(callable(step) for step in steps):
        raise DTypeError(f"steps must be a list of degradations (callables), got {steps!r}")
    return tuple(steps)


class Compose(Degradation):
    """Apply degradations one after the other, each with its own probability.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import Compose, RandomStep, adjust_gamma, gaussian_noise
        >>> chain = Compose([RandomStep(adjust_gamma, gamma=2.0), RandomStep(gaussian_noise, sigma=0.0)])
        >>> chain(np.full((1, 1), 0.5), np.random.default_rng(0))
        array([[0.25]], dtype=float32)
    """

    def __init__(self, steps: Sequence[Degradation]) -> None:
        self.steps = _check_steps(steps)

    def __call__(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        image = check_float_image(image)
        for step in self.steps:
            image = step(image, rng)
        return image

    def __repr__(self) -> str:
        return "Compose([" + ", ".join(repr(s) for s in self.steps) + "])"


class OneOf(Degradation):
    """Apply one degradation chosen at random (with ``weights``), or none with probability ``1 - p``.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import OneOf, RandomStep, defocus_blur, motion_blur
        >>> blur = OneOf([RandomStep(motion_blur, length=(2, 6), angle=(0, 180)),
        ...               RandomStep(defocus_blur, radius=(1, 2))])
        >>> blur(np.zeros((8, 8), np.float32), np.random.default_rng(0)).shape
        (8, 8)
    """

    def __init__(self, steps: Sequence[Degradation], weights: Optional[Sequence[float]] = None, p: float = 1.0):
        if not _check_steps(steps):
            raise ValueRangeError("steps must hold at least one degradation")
        check_range(p, "p", 0.0, 1.0)
        try:
            w = np.ones(len(steps)) if weights is None else np.asarray(weights, np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueRangeError(f"weights must be {len(steps)} non-negative numbers, got {weights!r}") from exc
        if w.shape != (len(steps),) or (w < 0).any() or w.sum() <= 0:
            raise ValueRangeError(f"weights must be {len(steps)} non-negative numbers, got {weights}")
        self.steps = tuple(steps)
        self.weights = w / w.sum()
        self.p = float(p)

    def __call__(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        image = check_float_image(image)
        if self.p < 1.0 and rng.random() >= self.p:
            return image
        return self.steps[int(rng.choice(len(self.steps), p=self.weights))](image, rng)

    def __repr__(self) -> str:
        return "OneOf([" + ", ".join(repr(s) for s in self.steps) + f"], p={self.p})"


def _low_light_step(
    brightness: tuple[float, float], read_noise: tuple[float, float], restore: tuple[float, float]
) -> RandomStep:
    """:func:`low_light`, 300 to 3000 photons for white, brightness and photons log-uniform."""
    return RandomStep(
        effects.low_light,
        brightness=brightness,
        photons=(300, 3000),
        read_noise=read_noise,
        restore=restore,
        log=("brightness", "photons"),
    )


def _preset_none() -> Degradation:
    return Compose([])


def _preset_mild() -> Degradation:
    return Compose(
        [
            RandomStep(effects.adjust_brightness, gain=(0.85, 1.15), offset=(-0.03, 0.03), log=("gain",)),
            RandomStep(effects.adjust_gamma, p=0.5, gamma=(0.85, 1.2), log=("gamma",)),
            RandomStep(effects.gaussian_noise, p=0.5, sigma=(0.0, 0.01)),
        ]
    )


def _preset_illumination() -> Degradation:
    return Compose(
        [
            RandomStep(effects.uneven_shading, p=0.7, strength=(0.3, 1.5), cells=3),
            RandomStep(effects.vignetting, p=0.4, strength=(0.2, 0.6)),
            RandomStep(effects.color_cast, p=0.5, red=(0.75, 1.3), blue=(0.75, 1.3), log=("red", "blue")),
            RandomStep(effects.adjust_brightness, gain=(0.3, 2.0), offset=(-0.08, 0.08), log=("gain",)),
            RandomStep(effects.adjust_gamma, p=0.8, gamma=(0.4, 2.5), log=("gamma",)),
            OneOf(
                [
                    _low_light_step(brightness=(0.05, 0.3), read_noise=(1, 4), restore=(0.5, 1.0)),
                    RandomStep(effects.gaussian_noise, sigma=(0.003, 0.015)),
                ],
                weights=(1, 2),
                p=0.5,
            ),
        ]
    )


def _preset_low_quality() -> Degradation:
    return Compose(
        [
            OneOf(
                [
                    RandomStep(effects.uneven_shading, strength=(0.2, 0.8)),
                    RandomStep(effects.vignetting, strength=(0.2, 0.5)),
                ],
                p=0.4,
            ),
            OneOf(
                [
                    RandomStep(effects.motion_blur, length=(2.0, 9.0), angle=(0.0, 180.0)),
                    RandomStep(effects.defocus_blur, radius=(1.0, 3.0)),
                ],
                weights=(3, 2),
                p=0.85,
            ),
            OneOf(
                [
                    _low_light_step(brightness=(0.03, 0.25), read_noise=(1, 5), restore=(0.6, 1.0)),
                    RandomStep(effects.gaussian_noise, sigma=(0.01, 0.04)),
                    RandomStep(effects.poisson_noise, photons=(30, 300), log=("photons",)),
                ],
                weights=(2, 2, 1),
                p=0.9,
            ),
            RandomStep(effects.adjust_gamma, p=0.4, gamma=(0.6, 1.6), log=("gamma",)),
            RandomStep(effects.jpeg_compress, p=0.6, quality=(10.0, 50.0)),
        ]
    )


_PRESETS: dict[str, Callable[[], Degradation]] = {
    "none": _preset_none,
    "mild": _preset_mild,
    "illumination": _preset_illumination,
    "low_quality": _preset_low_quality,
}

#: Names accepted by :func:`degradation_preset`.
DEGRADATION_PRESETS: tuple[str, ...] = tuple(_PRESETS)


def degradation_preset(name: str) -> Degradation:
    """A ready-made random degradation.

    - ``"none"``: identity.
    - ``"mild"``: small gain / gamma changes and faint noise (the light of an ordinary second shot).
    - ``"illumination"``: strong light changes: uneven shading, vignetting, colour cast, gain from 0.3 to 2,
      gamma from 0.4 to 2.5, sometimes low light with shot and read noise.
    - ``"low_quality"``: a poor camera: motion blur (2-9 px) or defocus (radius 1-3 px), then low light,
      Gaussian or Poisson noise, a tone change and JPEG at quality 10-50.

    Args:
        name: one of :data:`DEGRADATION_PRESETS`.

    Returns:
        A new :class:`Degradation` (callable ``(image, rng) -> image``); change it freely.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data import load_photo
        >>> from kornia_selc.data.effects import degradation_preset
        >>> photo = load_photo("camera")[:120, :160]
        >>> out = degradation_preset("low_quality")(photo, np.random.default_rng(1))
        >>> out.shape, out.dtype, bool(0.0 <= out.min() and out.max() <= 1.0)
        ((120, 160), dtype('float32'), True)
    """
    if not isinstance(name, str) or name not in _PRESETS:
        raise ValueRangeError(f"name must be one of {DEGRADATION_PRESETS}, got {name!r}")
    return _PRESETS[name]()
