"""Photometric changes and low-quality camera effects on numpy float images.

Every function takes an ``(H,W)`` or ``(H,W,C)`` float image in [0, 1] (float32 or float64) and returns a new
float32 image in [0, 1]; the random ones take a :class:`numpy.random.Generator`, so a result is fixed by the
generator's seed. Blur kernels are centred (symmetric about the pixel), so a blurred image keeps the ground
truth geometry of the sharp one. The random steps of :mod:`kornia_selc.data.effects` compose them with
parameter ranges into presets.
"""

from __future__ import annotations

import math
from typing import Optional

import cv2
import numpy as np

from ..._checks import check_count, check_number, check_positive, check_range
from ...errors import DTypeError, ShapeError
from ..common import SmoothCurve, check_rng


def check_float_image(image: object, name: str = "image") -> np.ndarray:
    """Check a non-empty ``(H,W)`` / ``(H,W,C)`` float32 / float64 numpy image; returns it as float32."""
    if not isinstance(image, np.ndarray):
        raise DTypeError(f"{name} must be a numpy array, got {type(image).__name__}")
    if image.dtype not in (np.float32, np.float64):
        raise DTypeError(f"{name} must be float32 or float64 in [0, 1], got dtype {image.dtype}")
    if image.ndim not in (2, 3) or image.size == 0:
        raise ShapeError(f"{name} must have shape (H,W) or (H,W,C) and be non-empty, got {image.shape}")
    return image.astype(np.float32, copy=False)


def _finish(image: np.ndarray) -> np.ndarray:
    """Clip a freshly computed array to [0, 1] in place, as float32."""
    image = image.astype(np.float32, copy=False)
    return np.clip(image, 0.0, 1.0, out=image)


def _shot_noise(expected: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Poisson counts of mean ``expected``: exact below 30, the normal approximation above (much faster)."""
    lam = expected.astype(np.float32, copy=False)
    counts = lam + np.sqrt(lam) * rng.standard_normal(size=lam.shape, dtype=np.float32)
    small = lam < 30.0
    if small.any():
        counts[small] = rng.poisson(lam[small].astype(np.float64))
    return counts


# ----------------------------------------------------------------------------------------------- photometric


def adjust_gamma(image: np.ndarray, gamma: float) -> np.ndarray:
    """Tone curve ``image ** gamma``: ``gamma > 1`` darkens the mid-tones, ``gamma < 1`` brightens them.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import adjust_gamma
        >>> adjust_gamma(np.full((1, 1), 0.25), 0.5)
        array([[0.5]], dtype=float32)
    """
    image = check_float_image(image)
    check_positive(gamma, "gamma")
    return _finish(np.power(np.clip(image, 0.0, 1.0), gamma))


def adjust_brightness(image: np.ndarray, gain: float = 1.0, offset: float = 0.0) -> np.ndarray:
    """Affine intensity change ``gain * image + offset``, clipped to [0, 1] (bright parts saturate).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import adjust_brightness
        >>> adjust_brightness(np.array([[0.25, 0.75]]), gain=2.0, offset=-0.25)
        array([[0.25, 1.  ]], dtype=float32)
    """
    image = check_float_image(image)
    check_positive(gain, "gain", allow_zero=True)
    check_range(offset, "offset", -1.0, 1.0)
    return _finish(image * np.float32(gain) + np.float32(offset))


def color_cast(image: np.ndarray, red: float = 1.0, blue: float = 1.0) -> np.ndarray:
    """White-balance shift of an RGB image: the red and blue channels scaled; grayscale passes unchanged.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import color_cast
        >>> color_cast(np.full((1, 1, 3), 0.5), red=1.2, blue=0.8)[0, 0]
        array([0.6, 0.5, 0.4], dtype=float32)
    """
    image = check_float_image(image)
    check_positive(red, "red", allow_zero=True)
    check_positive(blue, "blue", allow_zero=True)
    if image.ndim == 2 or image.shape[2] < 3:
        return _finish(image.copy())
    gains = np.ones(image.shape[2], np.float32)
    gains[0], gains[2] = red, blue
    return _finish(image * gains)


def vignetting(image: np.ndarray, strength: float, center: Optional[tuple[float, float]] = None) -> np.ndarray:
    """Radial light fall-off of a lens (the cos^4 law): the farthest corner keeps ``1 - strength``.

    Args:
        image: ``(H,W)`` or ``(H,W,C)`` float image in [0, 1].
        strength: fall-off at the farthest corner, in [0, 1).
        center: optical centre ``(x, y)`` in pixels; the image centre by default.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import vignetting
        >>> out = vignetting(np.ones((5, 5)), 0.5)
        >>> round(float(out[2, 2]), 3), round(float(out[0, 0]), 3)
        (1.0, 0.5)
    """
    image = check_float_image(image)
    check_range(strength, "strength", 0.0, 0.999)
    h, w = image.shape[:2]
    cx, cy = ((w - 1) / 2.0, (h - 1) / 2.0) if center is None else (float(center[0]), float(center[1]))
    ys, xs = np.ogrid[0:h, 0:w]
    r2 = (xs.astype(np.float32) - np.float32(cx)) ** 2 + (ys.astype(np.float32) - np.float32(cy)) ** 2
    corners = [(0.0, 0.0), (w - 1.0, 0.0), (0.0, h - 1.0), (w - 1.0, h - 1.0)]
    rc2 = max((x - cx) ** 2 + (y - cy) ** 2 for x, y in corners) or 1.0
    k = (1.0 - strength) ** -0.5 - 1.0
    gain = (1.0 + np.float32(k / rc2) * r2) ** -2
    return _finish(image * (gain if image.ndim == 2 else gain[..., None]))


def shading_field(rng: np.random.Generator, image_size: tuple[int, int], cells: int = 3) -> np.ndarray:
    """A smooth random illumination surface in [-1, 1] (the shape of :func:`uneven_shading`'s light).

    A random gradient (light from one side) plus a ``cells x cells`` grid of random values interpolated
    bicubically (soft shadows and highlights), scaled so that its largest magnitude is 1. Multiplying an
    image by ``2 ** (stops * field)`` lights it unevenly by up to ``stops`` stops.

    Args:
        rng: random generator.
        image_size: ``(H, W)``.
        cells: grid cells per side (more: finer shadows).

    Returns:
        ``(H,W)`` float32 in [-1, 1].

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import shading_field
        >>> field = shading_field(np.random.default_rng(0), (20, 30))
        >>> field.shape, float(np.abs(field).max())
        ((20, 30), 1.0)
    """
    rng = check_rng(rng)
    check_count(cells, "cells")
    h, w = int(image_size[0]), int(image_size[1])
    grid = rng.uniform(-1.0, 1.0, size=(cells + 1, cells + 1)).astype(np.float32)
    field = cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
    angle = rng.uniform(0.0, 2.0 * math.pi)
    ys, xs = np.ogrid[0:h, 0:w]
    ramp_x = (xs.astype(np.float32) / max(w - 1, 1) - 0.5) * np.float32(2.0 * math.cos(angle))
    ramp_y = (ys.astype(np.float32) / max(h - 1, 1) - 0.5) * np.float32(2.0 * math.sin(angle))
    field = field + (ramp_x + ramp_y)
    field /= max(float(np.abs(field).max()), 1e-6)
    return field


def uneven_shading(image: np.ndarray, rng: np.random.Generator, strength: float = 1.0, cells: int = 3) -> np.ndarray:
    """Multiply by a smooth random illumination field: light from one side, soft shadows and highlights.

    The field is ``2 ** (strength * f)`` with ``f`` in [-1, 1] a smooth random surface
    (:func:`shading_field`: a random gradient plus a ``cells x cells`` grid of random values interpolated
    bicubically), so ``strength`` is in stops.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import uneven_shading
        >>> out = uneven_shading(np.full((20, 30), 0.4), np.random.default_rng(0), strength=1.0)
        >>> bool(out.min() >= 0.2 - 1e-6 and out.max() <= 0.8 + 1e-6 and out.std() > 0.01)
        True
    """
    image = check_float_image(image)
    rng = check_rng(rng)
    check_range(strength, "strength", 0.0, 8.0)
    field = shading_field(rng, image.shape[:2], cells)
    gain = np.exp2(np.float32(strength) * field)
    return _finish(image * (gain if image.ndim == 2 else gain[..., None]))


def low_light(
    image: np.ndarray,
    rng: np.random.Generator,
    brightness: float = 0.1,
    photons: float = 1000.0,
    read_noise: float = 3.0,
    restore: float = 1.0,
) -> np.ndarray:
    """A dim scene seen by a real sensor: fewer photons (shot noise), read noise, then the camera's gain.

    The expected count of a pixel is ``image * brightness * photons`` electrons (``photons`` is the count of a
    white pixel in good light); the count is Poisson (the normal approximation above 30), read noise is
    Gaussian with ``read_noise`` electrons.
    The camera then amplifies by ``brightness ** -restore``: ``restore=1`` brings the mean level back (a
    noisy image), ``restore=0`` leaves it dark.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import low_light
        >>> out = low_light(np.full((64, 64), 0.5), np.random.default_rng(0), brightness=0.1)
        >>> round(float(out.mean()), 1), bool(out.std() > 0.05)
        (0.5, True)
    """
    image = check_float_image(image)
    rng = check_rng(rng)
    check_range(brightness, "brightness", 1e-4, 1.0)
    check_positive(photons, "photons")
    check_positive(read_noise, "read_noise", allow_zero=True)
    check_range(restore, "restore", 0.0, 1.0)
    expected = np.clip(image, 0.0, 1.0) * np.float32(brightness * photons)
    electrons = _shot_noise(expected, rng)
    electrons += np.float32(read_noise) * rng.standard_normal(size=image.shape, dtype=np.float32)
    return _finish(electrons * np.float32(brightness**-restore / photons))


def exposure_drift(
    rng: np.random.Generator, num_frames: int, stops: float = 0.5, period: tuple[float, float] = (20.0, 120.0)
) -> np.ndarray:
    """Per-frame exposure gains of a camera whose auto-exposure drifts: smooth, within ``+-stops``.

    Args:
        rng: random generator.
        num_frames: ``T``.
        stops: largest change from frame 0's exposure, in stops (a gain of ``2 ** stops``).
        period: range of the drift's periods, in frames.

    Returns:
        ``(T,)`` float64 gains, the first exactly 1 (multiply frame ``t`` by ``gains[t]``).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import exposure_drift
        >>> gains = exposure_drift(np.random.default_rng(0), 100, stops=0.5)
        >>> float(gains[0]), bool(gains.max() <= 2 ** 0.5 + 1e-9), bool(np.abs(np.diff(gains)).max() < 0.2)
        (1.0, True, True)
    """
    rng = check_rng(rng)
    check_count(num_frames, "num_frames")
    check_range(stops, "stops", 0.0, 8.0)
    curve = SmoothCurve(rng, 1, period)(np.arange(num_frames))[:, 0]
    curve = 0.5 * (curve - curve[0])  # in [-1, 1] and 0 at frame 0
    return np.exp2(stops * curve)


# ----------------------------------------------------------------------------------------------- blur


#: Longest blur (pixels) a kernel is built for: longer ones would cover any frame several times over.
_MAX_KERNEL = 1000.0


def motion_blur_kernel(length: float, angle: float) -> np.ndarray:
    """A centred linear motion-blur kernel: a segment of ``length`` pixels along ``angle`` degrees.

    The angle is the motion direction in image axes (0: along +x, 90: along +y). The segment is sampled
    densely and splatted bilinearly, so sub-pixel lengths and any angle give a smooth, normalised kernel.

    Example:
        >>> from kornia_selc.data.effects import motion_blur_kernel
        >>> k = motion_blur_kernel(4.0, 0.0)
        >>> k.shape, round(float(k.sum()), 6), bool(k[k.shape[0] // 2].sum() > 0.99)
        ((7, 7), 1.0, True)
    """
    check_range(length, "length", 0.0, _MAX_KERNEL)
    check_number(angle, "angle")
    half = length / 2.0
    size = 2 * int(math.ceil(half + 1.0)) + 1
    c = size // 2
    n = max(2, int(math.ceil(4 * length)) + 1)
    t = np.linspace(-half, half, n)
    xs = c + t * math.cos(math.radians(angle))
    ys = c + t * math.sin(math.radians(angle))
    kernel = np.zeros((size, size), np.float64)
    x0, y0 = np.floor(xs).astype(int), np.floor(ys).astype(int)
    fx, fy = xs - x0, ys - y0
    for dx, dy, wgt in (
        (0, 0, (1 - fx) * (1 - fy)),
        (1, 0, fx * (1 - fy)),
        (0, 1, (1 - fx) * fy),
        (1, 1, fx * fy),
    ):
        np.add.at(kernel, (y0 + dy, x0 + dx), wgt)
    return (kernel / kernel.sum()).astype(np.float32)


def motion_blur(image: np.ndarray, length: float, angle: float) -> np.ndarray:
    """Blur by a camera or object moving ``length`` pixels along ``angle`` degrees while the shutter is open.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import motion_blur
        >>> image = np.zeros((9, 9), np.float32); image[4, 4] = 1.0
        >>> out = motion_blur(image, 4.0, 90.0)  # vertical motion spreads the dot along a column
        >>> bool(out[:, 4].sum() > 0.99), round(float(out.sum()), 4)
        (True, 1.0)
    """
    image = check_float_image(image)
    kernel = motion_blur_kernel(length, angle)
    return _finish(cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REFLECT_101))


def defocus_kernel(radius: float) -> np.ndarray:
    """A centred, anti-aliased disk kernel (the blur of an out-of-focus lens), normalised to sum 1.

    Example:
        >>> from kornia_selc.data.effects import defocus_kernel
        >>> k = defocus_kernel(2.0)
        >>> k.shape, round(float(k.sum()), 6), bool(k[2, 2] > k[0, 0])
        ((5, 5), 1.0, True)
    """
    check_range(radius, "radius", 0.0, _MAX_KERNEL)
    r = int(math.ceil(radius - 0.5)) if radius > 0.5 else 0
    size = 2 * r + 1
    sub = 8
    offsets = (np.arange(sub) + 0.5) / sub - 0.5
    grid = np.arange(size) - r
    xs = (grid[:, None] + offsets[None, :]).reshape(-1)
    inside = (xs[None, :] ** 2 + xs[:, None] ** 2) <= max(radius, 0.5) ** 2
    kernel = inside.reshape(size, sub, size, sub).mean(axis=(1, 3))
    return (kernel / kernel.sum()).astype(np.float32)


def defocus_blur(image: np.ndarray, radius: float) -> np.ndarray:
    """Out-of-focus blur: convolution with a disk of ``radius`` pixels (``radius <= 0.5``: no blur).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import defocus_blur
        >>> image = np.zeros((9, 9), np.float32); image[4, 4] = 1.0
        >>> out = defocus_blur(image, 2.0)
        >>> round(float(out.sum()), 4), bool(out[4, 4] < 0.2)
        (1.0, True)
    """
    image = check_float_image(image)
    kernel = defocus_kernel(radius)
    return _finish(cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REFLECT_101))


# ----------------------------------------------------------------------------------------------- sensor


def gaussian_noise(image: np.ndarray, rng: np.random.Generator, sigma: float) -> np.ndarray:
    """Additive white Gaussian noise of standard deviation ``sigma`` (in [0, 1] units).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import gaussian_noise
        >>> out = gaussian_noise(np.full((100, 100), 0.5), np.random.default_rng(0), 0.05)
        >>> round(float(out.std()), 2)
        0.05
    """
    image = check_float_image(image)
    rng = check_rng(rng)
    check_positive(sigma, "sigma", allow_zero=True)
    noise = rng.standard_normal(size=image.shape, dtype=np.float32)
    return _finish(image + np.float32(sigma) * noise)


def poisson_noise(image: np.ndarray, rng: np.random.Generator, photons: float) -> np.ndarray:
    """Photon shot noise: a white pixel collects ``photons`` photons on average; fewer means noisier.

    Counts are Poisson (exact below 30 expected photons, the normal approximation above).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import poisson_noise
        >>> out = poisson_noise(np.full((100, 100), 0.5), np.random.default_rng(0), photons=100.0)
        >>> round(float(out.std()), 2)  # sqrt(0.5 * 100) / 100
        0.07
    """
    image = check_float_image(image)
    rng = check_rng(rng)
    check_positive(photons, "photons")
    counts = _shot_noise(np.clip(image, 0.0, 1.0) * np.float32(photons), rng)
    return _finish(counts * np.float32(1.0 / photons))


def sensor_noise(
    image: np.ndarray, rng: np.random.Generator, photons: Optional[float] = None, sigma: float = 0.0
) -> np.ndarray:
    """Shot noise (``photons`` for a white pixel, ``None`` for none) plus Gaussian read noise ``sigma``.

    One pass, statistically the same as :func:`poisson_noise` followed by :func:`gaussian_noise` (exact
    Poisson below 30 expected photons, the normal approximation above).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.effects import sensor_noise
        >>> out = sensor_noise(np.full((200, 200), 0.5), np.random.default_rng(0), photons=200.0, sigma=0.03)
        >>> round(float(out.std()), 2)  # sqrt(0.5 / 200 + 0.03 ** 2)
        0.06
    """
    image = check_float_image(image)
    rng = check_rng(rng)
    check_positive(sigma, "sigma", allow_zero=True)
    if photons is None:
        return gaussian_noise(image, rng, sigma)
    check_positive(photons, "photons")
    lam = np.clip(image, 0.0, 1.0) * np.float32(photons)
    var = lam + np.float32((sigma * photons) ** 2)
    counts = lam + np.sqrt(var) * rng.standard_normal(size=lam.shape, dtype=np.float32)
    small = lam < 30.0
    if small.any():
        read = np.float32(sigma * photons) * rng.standard_normal(size=int(small.sum()), dtype=np.float32)
        counts[small] = rng.poisson(lam[small].astype(np.float64)) + read
    return _finish(counts * np.float32(1.0 / photons))


def jpeg_compress(image: np.ndarray, quality: float) -> np.ndarray:
    """JPEG round trip with OpenCV at ``quality`` in [1, 100] (8-bit quantisation included).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data import load_photo
        >>> from kornia_selc.data.effects import jpeg_compress
        >>> photo = load_photo("camera")[:64, :64]
        >>> err10 = np.abs(jpeg_compress(photo, 10) - photo).mean()
        >>> err90 = np.abs(jpeg_compress(photo, 90) - photo).mean()
        >>> bool(err10 > err90)
        True
    """
    image = check_float_image(image)
    check_range(quality, "quality", 1.0, 100.0)
    channels = 1 if image.ndim == 2 else image.shape[2]
    if channels not in (1, 3):
        raise ShapeError(f"image must have 1 or 3 channels for JPEG, got shape {image.shape}")
    data = np.round(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)
    if channels == 3:
        data = cv2.cvtColor(data, cv2.COLOR_RGB2BGR)
    ok, buffer = cv2.imencode(".jpg", data, [cv2.IMWRITE_JPEG_QUALITY, int(round(quality))])
    if not ok:  # pragma: no cover - OpenCV always ships a JPEG encoder
        raise RuntimeError("OpenCV could not encode JPEG")
    flag = cv2.IMREAD_COLOR if channels == 3 else cv2.IMREAD_GRAYSCALE
    decoded = cv2.imdecode(buffer, flag)
    if decoded is None:  # pragma: no cover - a buffer OpenCV just encoded always decodes
        raise RuntimeError("OpenCV could not decode its own JPEG")
    if channels == 3:
        decoded = cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB)
    out = decoded.astype(np.float32) / 255.0
    return out.reshape(image.shape)
