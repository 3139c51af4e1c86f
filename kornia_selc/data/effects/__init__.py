"""Camera effects on numpy float images, and the random steps that compose them.

Every effect takes an ``(H,W)`` or ``(H,W,C)`` float image in [0, 1] (float32 or float64) and returns a new
float32 image in [0, 1]; the random ones take a :class:`numpy.random.Generator`, so a result is fixed by the
generator's seed. Blur kernels are centred, so a blurred image keeps the ground-truth geometry of the sharp
one.

- Light: :func:`adjust_brightness`, :func:`adjust_gamma`, :func:`color_cast`, :func:`vignetting`,
  :func:`shading_field` / :func:`uneven_shading`, :func:`low_light`, :func:`exposure_drift`.
- Blur: :func:`motion_blur` / :func:`motion_blur_kernel`, :func:`defocus_blur` / :func:`defocus_kernel`.
- Noise: :func:`gaussian_noise`, :func:`poisson_noise`, :func:`sensor_noise` (shot and read noise).
- Compression: :func:`jpeg_compress`.
- Random steps: :class:`Degradation` (``degradation(image, rng) -> image``), :class:`RandomStep` (one effect,
  its parameters drawn from ranges), :class:`Compose`, :class:`OneOf`, and the presets of the synthetic pairs
  (:func:`degradation_preset`, :data:`DEGRADATION_PRESETS`).

Example:
    >>> import numpy as np
    >>> from kornia_selc.data import effects
    >>> camera = effects.Compose([effects.RandomStep(effects.motion_blur, length=(3, 9), angle=(0, 180)),
    ...                           effects.RandomStep(effects.jpeg_compress, quality=(10, 40))])
    >>> camera(np.full((32, 48), 0.5, np.float32), np.random.default_rng(0)).shape
    (32, 48)
"""

from __future__ import annotations

from ._ops import (
    adjust_brightness,
    adjust_gamma,
    color_cast,
    defocus_blur,
    defocus_kernel,
    exposure_drift,
    gaussian_noise,
    jpeg_compress,
    low_light,
    motion_blur,
    motion_blur_kernel,
    poisson_noise,
    sensor_noise,
    shading_field,
    uneven_shading,
    vignetting,
)
from ._steps import DEGRADATION_PRESETS, Compose, Degradation, OneOf, RandomStep, degradation_preset

__all__ = [
    "DEGRADATION_PRESETS",
    "Compose",
    "Degradation",
    "OneOf",
    "RandomStep",
    "adjust_brightness",
    "adjust_gamma",
    "color_cast",
    "defocus_blur",
    "defocus_kernel",
    "degradation_preset",
    "exposure_drift",
    "gaussian_noise",
    "jpeg_compress",
    "low_light",
    "motion_blur",
    "motion_blur_kernel",
    "poisson_noise",
    "sensor_noise",
    "shading_field",
    "uneven_shading",
    "vignetting",
]
