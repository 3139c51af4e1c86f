"""Square patches around keypoints (:func:`~kornia_selc.patches.extract_patches`) as compiled loops (numba).

In inference (:func:`torch.inference_mode`: the tracker, :func:`~kornia_selc.calc_optical_flow`), patches of a
float32 CPU image are cut here where numba is installed and ``$KORNIA_SELC_NUMBA`` is not ``0``
(:func:`~kornia_selc.backends.use_numba`). Cutting a few dozen patches with tensor operations is some twenty
small operations (index or sampling grids, gathers, permutes), each with a fixed cost, where these loops read
each patch's pixels once:

- :func:`gather_patches`: patches at whole-pixel centres, the pixels themselves (what
  :func:`~kornia_selc.patches.extract_patches` reads there by indexing): the same values, to the bit;
- :func:`resample_patches`: bilinear patches ``step`` level pixels apart (the coarse levels, sub-pixel
  centres), as :func:`torch.nn.functional.grid_sample` reads them (``align_corners=False``, border or zero
  padding), in float64 arithmetic from the pixel positions themselves: within about 1e-4 of the sampling in
  float32 through the normalised grid, which loses that much in its round trip.

The tensor code stays the definition (and computes every patch that takes a gradient), and the tests hold the
two together. The loops are compiled at their first call and cached on disk by numba
(:class:`~kornia_selc._compiled.FirstCall`). Importing this module imports numba.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import torch

from ._compiled import FirstCall, host_array

__all__ = ["gather_patches", "resample_patches"]


@numba.njit(cache=True, nogil=True)
def _gather(image: Any, centres: Any, p: int, zeros: bool, out: Any) -> None:
    """``out (B,N,C,P,P)``: the ``P x P`` pixels of ``image (B,C,H,W)`` around whole-pixel ``centres (B,N,2)``
    (centre on patch pixel ``P // 2``); a pixel outside reads the nearest edge pixel, times 0 with ``zeros``
    (as the tensor code's mask does, so a NaN stays NaN)."""
    b, c, h, w = image.shape
    n = centres.shape[1]
    half = p // 2
    for i in range(b):
        for k in range(n):
            x0 = centres[i, k, 0] - half
            y0 = centres[i, k, 1] - half
            for ch in range(c):
                plane = image[i, ch]
                patch = out[i, k, ch]
                for r in range(p):
                    y = y0 + r
                    yy = min(max(y, 0), h - 1)
                    row_in = 0 <= y < h
                    for s in range(p):
                        x = x0 + s
                        value = plane[yy, min(max(x, 0), w - 1)]
                        if zeros and not (row_in and 0 <= x < w):
                            value = value * 0.0
                        patch[r, s] = value


@numba.njit(cache=True, nogil=True)
def _tap(plane: Any, y: int, x: int, h: int, w: int) -> float:
    """The pixel ``(y, x)`` of ``plane``, 0 outside it (a tap of the bilinear sample)."""
    if 0 <= y < h and 0 <= x < w:
        return float(plane[y, x])
    return 0.0


@numba.njit(cache=True, nogil=True)
def _resample(level: Any, centres: Any, p: int, step: float, zeros: bool, out: Any) -> None:
    """``out (B,N,C,P,P)``: bilinear samples of ``level (B,C,h,w)`` at ``centres (B,N,2) + (u - P // 2) * step``
    (level pixels; pixel ``i``'s centre at ``i``), as ``grid_sample`` reads them: with border padding the
    position is first clamped into ``[0, size - 1]`` (so its taps lie inside: the second one, where the first
    is the last pixel, has weight 0 and reads the last pixel again), with zero padding a tap outside reads 0."""
    b, c, h, w = level.shape
    n = centres.shape[1]
    half = p // 2
    x0 = np.empty(p, np.int64)
    y0 = np.empty(p, np.int64)
    fx = np.empty(p)
    fy = np.empty(p)
    for i in range(b):
        for k in range(n):
            for u in range(p):
                x = centres[i, k, 0] + (u - half) * step
                y = centres[i, k, 1] + (u - half) * step
                if not zeros:
                    x = min(max(x, 0.0), w - 1.0)
                    y = min(max(y, 0.0), h - 1.0)
                fx0 = math.floor(x)
                fy0 = math.floor(y)
                x0[u], fx[u] = int(fx0), x - fx0
                y0[u], fy[u] = int(fy0), y - fy0
            for ch in range(c):
                plane = level[i, ch]
                patch = out[i, k, ch]
                for r in range(p):
                    ya, wy = y0[r], fy[r]
                    if zeros:
                        for s in range(p):
                            xa, wx = x0[s], fx[s]
                            top = _tap(plane, ya, xa, h, w) * (1.0 - wx) + _tap(plane, ya, xa + 1, h, w) * wx
                            bottom = _tap(plane, ya + 1, xa, h, w) * (1.0 - wx) + _tap(plane, ya + 1, xa + 1, h, w) * wx
                            patch[r, s] = top * (1.0 - wy) + bottom * wy
                        continue
                    yb = min(ya + 1, h - 1)
                    for s in range(p):
                        xa, wx = x0[s], fx[s]
                        xb = min(xa + 1, w - 1)
                        top = plane[ya, xa] * (1.0 - wx) + plane[ya, xb] * wx
                        bottom = plane[yb, xa] * (1.0 - wx) + plane[yb, xb] * wx
                        patch[r, s] = top * (1.0 - wy) + bottom * wy


_gather_loop = FirstCall(_gather, "the patch gather")
_resample_loop = FirstCall(_resample, "the patch sampling")


def gather_patches(image: torch.Tensor, centres: torch.Tensor, p: int, zeros: bool) -> torch.Tensor:
    """Patches :math:`(B,N,C,P,P)` of a float32 CPU ``image (B,C,H,W)`` at whole-pixel ``centres (B,N,2)``
    (integer tensor): ``extract_patches``' values there, to the bit.

    Example:
        >>> image = torch.arange(16.0).reshape(1, 1, 4, 4)
        >>> gather_patches(image, torch.tensor([[[0, 0]]]), 2, zeros=False)[0, 0, 0]
        tensor([[0., 0.],
                [0., 0.]])
    """
    b, n = int(centres.shape[0]), int(centres.shape[1])
    out = np.empty((b, n, int(image.shape[1]), p, p), np.float32)
    _gather_loop(host_array(image), host_array(centres).astype(np.int64, copy=False), p, zeros, out)
    return torch.from_numpy(out)


def resample_patches(level: torch.Tensor, centres: torch.Tensor, p: int, step: float, zeros: bool) -> torch.Tensor:
    """Bilinear patches :math:`(B,N,C,P,P)` of a float32 CPU ``level (B,C,h,w)`` around finite ``centres
    (B,N,2)`` (level pixels), ``step`` apart, as ``grid_sample`` reads them (within about 1e-4).

    Example:
        >>> level = torch.arange(16.0).reshape(1, 1, 4, 4)
        >>> resample_patches(level, torch.tensor([[[1.5, 1.5]]]), 2, 1.0, zeros=False)[0, 0, 0]
        tensor([[2.5000, 3.5000],
                [6.5000, 7.5000]])
    """
    b, n = int(centres.shape[0]), int(centres.shape[1])
    out = np.empty((b, n, int(level.shape[1]), p, p), np.float32)
    _resample_loop(host_array(level), host_array(centres).astype(np.float64, copy=False), p, float(step), zeros, out)
    return torch.from_numpy(out)
