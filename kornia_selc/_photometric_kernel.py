"""The photometric step (:func:`~kornia_selc.photometric.photometric_refine`) as one compiled loop (numba).

The ONNX Runtime backend runs the step here where numba is installed (the ``onnx`` extra): the exported graph
of the step is some 700 small nodes (five iterations of window sampling, gradients and normalisation), each
with a fixed cost, where this loop reads each window's pixels once per iteration. It computes what
:func:`~kornia_selc.photometric.photometric_refine` computes, for one gray image, in float64 arithmetic
(the torch step's float32 results agree to about 1e-4 pixels, as those of its exported graph do); the torch
function stays the definition, and the tests hold the two together.

The loop is compiled at its first call (a few seconds) and cached on disk by numba, so a later process loads
it; either is logged (:class:`~kornia_selc._compiled.FirstCall`). Importing this module imports numba.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from ._compiled import FirstCall
from .photometric import _FAR  # the bound of a window's whole-pixel corner

__all__ = ["refine_photometric"]


# fastmath stays off: the loop keeps IEEE semantics for the NaN of a point that is not finite
@numba.njit(cache=True, nogil=True)
def _sample(gray: Any, px: float, py: float, side: int, out: Any) -> None:
    """``out[:side, :side]``: the bilinear ``side x side`` window (``side`` odd) of ``gray`` centred at
    ``(px, py)``, border pixels repeated (:func:`~kornia_selc.photometric.sample_windows`)."""
    h, w = gray.shape
    fx0 = px - side // 2
    fy0 = py - side // 2
    cx: float = math.floor(fx0)
    cy: float = math.floor(fy0)
    fx = fx0 - cx  # NaN for a point that is not finite: the window is NaN, as the torch step's
    fy = fy0 - cy
    if not math.isfinite(cx):
        cx = 0.0
    if not math.isfinite(cy):
        cy = 0.0
    ix = int(min(max(cx, -_FAR), _FAR))
    iy = int(min(max(cy, -_FAR), _FAR))
    for i in range(side):
        ya = min(max(iy + i, 0), h - 1)
        yb = min(max(iy + i + 1, 0), h - 1)
        for j in range(side):
            xa = min(max(ix + j, 0), w - 1)
            xb = min(max(ix + j + 1, 0), w - 1)
            top = gray[ya, xa] * (1.0 - fx) + gray[ya, xb] * fx
            bottom = gray[yb, xa] * (1.0 - fx) + gray[yb, xb] * fx
            out[i, j] = top * (1.0 - fy) + bottom * fy


@numba.njit(cache=True, nogil=True)
def _mean_std(window: Any, o: int, s: int) -> tuple[float, float]:
    """Mean and standard deviation of the ``s x s`` block of ``window`` from ``(o, o)`` (the normalisation of
    :func:`~kornia_selc.photometric.photometric_refine`)."""
    area = float(s * s)
    mean = 0.0
    for i in range(o, o + s):
        for j in range(o, o + s):
            mean += window[i, j]
    mean /= area
    var = 0.0
    for i in range(o, o + s):
        for j in range(o, o + s):
            c = window[i, j] - mean
            var += c * c
    return mean, math.sqrt(var / area)


@numba.njit(cache=True, nogil=True)
def _refine(
    gray: Any, points: Any, template: Any, iterations: int, min_ncc: float, max_shift: float
) -> tuple[Any, Any, Any]:
    """The step of ``points (N,2)`` of ``gray (H,W)`` towards ``template (N,S,S)``: refined points (the given
    ones where refused), the final NCC and where the step was kept."""
    n, s = template.shape[0], template.shape[1]
    area = float(s * s)
    refined = points.copy()
    ncc_out = np.empty(n, np.float32)
    accepted = np.zeros(n, np.bool_)
    big = np.empty((s + 2, s + 2), np.float64)
    t_hat = np.empty((s, s), np.float64)
    for k in range(n):
        mean, t_std = _mean_std(template[k], 0, s)
        inv = 1.0 / max(t_std, 1e-6)
        for i in range(s):
            for j in range(s):
                t_hat[i, j] = (template[k, i, j] - mean) * inv
        x0, y0 = float(points[k, 0]), float(points[k, 1])
        px, py = x0, y0
        for _ in range(iterations):
            _sample(gray, px, py, s + 2, big)  # one pixel more on each side for the gradients
            mean, std = _mean_std(big, 1, s)
            inv = 1.0 / max(std, 1e-6)
            a = b = d = ex = ey = 0.0
            for i in range(1, s + 1):
                for j in range(1, s + 1):
                    jx = 0.5 * (big[i, j + 1] - big[i, j - 1]) * inv
                    jy = 0.5 * (big[i + 1, j] - big[i - 1, j]) * inv
                    r = (big[i, j] - mean) * inv - t_hat[i - 1, j - 1]
                    a += jx * jx
                    b += jx * jy
                    d += jy * jy
                    ex += jx * r
                    ey += jy * r
            det = a * d - b * b
            if det > 1e-9 * max(a + d, 1e-12) ** 2:  # else no step (a window without texture in both directions)
                px += min(max(-(d * ex - b * ey) / det, -0.5), 0.5)
                py += min(max(-(a * ey - b * ex) / det, -0.5), 0.5)
        _sample(gray, px, py, s, big)
        mean, std = _mean_std(big, 0, s)
        inv = 1.0 / max(std, 1e-6)
        corr = 0.0
        for i in range(s):
            for j in range(s):
                corr += (big[i, j] - mean) * inv * t_hat[i, j]
        ncc = corr / area
        ncc_out[k] = ncc
        shift = math.sqrt((px - x0) ** 2 + (py - y0) ** 2)
        finite = math.isfinite(px) and math.isfinite(py)
        if t_std > 1e-3 and std > 1e-3 and ncc >= min_ncc and shift <= max_shift and finite:
            accepted[k] = True
            refined[k, 0] = px
            refined[k, 1] = py
    return refined, ncc_out, accepted


_loop = FirstCall(_refine, "the photometric step")


def refine_photometric(
    gray: np.ndarray, points: np.ndarray, template: np.ndarray, iterations: int, min_ncc: float, max_shift: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`~kornia_selc.photometric.photometric_refine` of ``points (N,2)`` of one gray image ``gray (H,W)``
    towards ``template (N,S,S)`` (float32 arrays, ``S`` odd): refined points ``(N,2)``, NCC ``(N,)`` and the
    accepted mask ``(N,)``.

    Example:
        >>> import skimage.data
        >>> image = skimage.data.camera().astype(np.float32) / 255
        >>> points = np.array([[300.0, 200.0]], np.float32)
        >>> template = np.stack([image[194:207, 294:307]])
        >>> refined, ncc, accepted = refine_photometric(image, points + 0.6, template, 5, 0.8, 1.0)
        >>> bool(np.abs(refined - points).max() < 0.05), bool(accepted[0])
        (True, True)
    """
    return _loop(  # type: ignore[no-any-return]
        np.ascontiguousarray(gray, np.float32),
        np.ascontiguousarray(points, np.float32),
        np.ascontiguousarray(template, np.float32),
        int(iterations),
        float(min_ncc),
        float(max_shift),
    )
