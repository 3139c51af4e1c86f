"""The match, the peak search and the norm map of per-scale maps as compiled loops (numba).

The ONNX Runtime backend runs :func:`~kornia_selc.matching.match_maps` (with or without the mutual back-match),
:func:`~kornia_selc.matching.match_descriptors` and :attr:`MultiScaleMaps.inverse_norm
<kornia_selc.maps.MultiScaleMaps.inverse_norm>` of :class:`~kornia_selc.maps.MultiScaleMaps` here where numba
is installed (the ``onnx`` extra). Their exported graphs are a few hundred small nodes, each with a fixed cost
(0.2 to 0.8 ms a call for a few tracks, whatever their number), where these loops read each map once. Per row
they compute what the torch functions compute:

- the source descriptor: the bilinear sample of the upsampled, normalised maps (:meth:`MultiScaleMaps.sample
  <kornia_selc.maps.MultiScaleMaps.sample>`), L2-normalised;
- the similarity map (Eq. 1, :meth:`MultiScaleMaps.similarity <kornia_selc.maps.MultiScaleMaps.similarity>`):
  each level correlated at its own resolution, resized by the two taps per output pixel of the same bilinear
  matrices (:func:`~kornia_selc.maps._resize_matrix`) and summed, times the norm map;
- its peak, the highest value outside the NMS radius (:func:`~kornia_selc.matching.find_peaks`) and the
  sub-pixel position (:func:`~kornia_selc.refine.refine_peaks`: windowed or whole-map soft-argmax, or the
  quadratic fit);
- with the mutual check, the same back from the target maps into the source maps;
- the norm map of a batch: the exact norm of the upsampled, concatenated map, from each coarse level's products
  of neighbouring pixels (:meth:`MultiScaleMaps.squared_norm <kornia_selc.maps.MultiScaleMaps.squared_norm>`).

The arithmetic is float64 (the torch functions' float32 results agree to about 1e-4 pixels where a map's two
best cells are not tied); a row whose similarity map is not finite gives NaN. The torch functions stay the
definition, and the tests hold the two together. The loops are compiled at their first call and cached on disk
by numba (:class:`~kornia_selc._compiled.FirstCall`). Importing this module imports numba.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Optional

import numba
import numpy as np
import torch

from ._compiled import FirstCall, host_array

__all__ = ["inverse_norm", "locate_maps", "match_maps"]


# fastmath stays off: a map that is not finite keeps IEEE semantics
@numba.njit(cache=True, nogil=True)
def _sample(levels: Any, rows: Any, cols: Any, inverse: Any, m: int, x: float, y: float, out: Any) -> None:
    """``out (D,)``: the descriptor of map ``m`` at ``(x, y)``, bilinear with border padding on the upsampled,
    normalised maps, L2-normalised (:meth:`MultiScaleMaps.sample`). ``rows[s]`` / ``cols[s]``: the taps of level
    ``s``'s resize (:func:`_taps`)."""
    h, w = inverse.shape[2], inverse.shape[3]
    x = min(max(x, 0.0), w - 1.0)  # NaN stays NaN: a NaN descriptor
    y = min(max(y, 0.0), h - 1.0)
    if not (math.isfinite(x) and math.isfinite(y)):
        out[:] = np.nan
        return
    x0, y0 = math.floor(x), math.floor(y)
    fx, fy = x - x0, y - y0
    xs = (int(x0), min(int(x0) + 1, w - 1))
    ys = (int(y0), min(int(y0) + 1, h - 1))
    wx = (1.0 - fx, fx)
    wy = (1.0 - fy, fy)
    out[:] = 0.0
    for a in range(2):
        for b in range(2):
            cy, cx = ys[a], xs[b]
            weight = wy[a] * wx[b] * inverse[m, 0, cy, cx]
            offset = 0
            for s in range(len(levels)):
                level, r, c = levels[s], rows[s], cols[s]
                depth, lh, lw = level.shape[1], level.shape[2], level.shape[3]
                if lh == h and lw == w:
                    for d in range(depth):
                        out[offset + d] += weight * level[m, d, cy, cx]
                else:  # the upsampled value at (cy, cx): its two source rows and two source columns
                    i0, i1, a0, a1 = int(r[cy, 0]), int(r[cy, 1]), r[cy, 2], r[cy, 3]
                    j0, j1, b0, b1 = int(c[cx, 0]), int(c[cx, 1]), c[cx, 2], c[cx, 3]
                    for d in range(depth):
                        top = level[m, d, i0, j0] * b0 + level[m, d, i0, j1] * b1
                        bottom = level[m, d, i1, j0] * b0 + level[m, d, i1, j1] * b1
                        out[offset + d] += weight * (a0 * top + a1 * bottom)
                offset += depth
    norm = math.sqrt(np.sum(out * out))
    out /= max(norm, 1e-8)


@numba.njit(cache=True, nogil=True)
def _similarity(
    levels: Any, rows: Any, cols: Any, inverse: Any, m: int, query: Any, out: Any, corr: Any, tmp: Any
) -> None:
    """``out (H,W)``: the similarity of ``query (D,)`` with map ``m`` (:meth:`MultiScaleMaps.similarity`): each
    coarse level correlated at its resolution (``corr``), its columns resized (``tmp``), then its rows."""
    h, w = out.shape
    out[:, :] = 0.0
    offset = 0
    for s in range(len(levels)):
        level, r, c = levels[s], rows[s], cols[s]
        depth, lh, lw = level.shape[1], level.shape[2], level.shape[3]
        if lh == h and lw == w:
            for d in range(depth):
                q = query[offset + d]
                for i in range(h):
                    for j in range(w):
                        out[i, j] += q * level[m, d, i, j]
        else:
            corr[:lh, :lw] = 0.0
            for d in range(depth):
                q = query[offset + d]
                for i in range(lh):
                    for j in range(lw):
                        corr[i, j] += q * level[m, d, i, j]
            for i in range(lh):  # the columns resized, (lh, W) ...
                for x in range(w):
                    tmp[i, x] = corr[i, int(c[x, 0])] * c[x, 2] + corr[i, int(c[x, 1])] * c[x, 3]
            for y in range(h):  # ... then the rows
                i0, i1, a0, a1 = int(r[y, 0]), int(r[y, 1]), r[y, 2], r[y, 3]
                for x in range(w):
                    out[y, x] += a0 * tmp[i0, x] + a1 * tmp[i1, x]
        offset += depth
    for i in range(h):
        for j in range(w):
            out[i, j] *= inverse[m, 0, i, j]


@numba.njit(cache=True, nogil=True)
def _peak(sim: Any, nms_radius: int, method: int, window: int, temperature: float) -> tuple[float, float, float, float]:
    """``(x, y, peak, margin)`` of one similarity map: the sub-pixel peak (``method`` 0: soft-argmax in a
    ``window`` (0: the whole map) at ``temperature``; 1: quadratic), the peak and the margin to the highest
    value outside the NMS radius (``peak + 1`` where nothing is left) (:func:`~kornia_selc.matching.find_peaks`,
    :func:`~kornia_selc.refine.refine_peaks`). NaN where the map is not finite."""
    h, w = sim.shape
    best, by, bx = -np.inf, 0, 0
    for i in range(h):
        for j in range(w):
            v = sim[i, j]
            if not math.isfinite(v):
                return np.nan, np.nan, np.nan, np.nan
            if v > best:  # the first of equal cells, as the arg-max
                best, by, bx = v, i, j
    second = -np.inf
    for i in range(h):
        for j in range(w):
            if max(abs(i - by), abs(j - bx)) > nms_radius and sim[i, j] > second:
                second = sim[i, j]
    margin = best - second if math.isfinite(second) else best + 1.0
    if method == 1:  # a parabola through the peak and its 4-neighbours, per axis, within half a pixel
        dx = dy = 0.0
        if 0 < bx < w - 1:
            lo, hi = sim[by, bx - 1], sim[by, bx + 1]
            den = lo - 2.0 * best + hi
            if den < -1e-12:
                dx = min(max((lo - hi) / (2.0 * den), -0.5), 0.5)
        if 0 < by < h - 1:
            lo, hi = sim[by - 1, bx], sim[by + 1, bx]
            den = lo - 2.0 * best + hi
            if den < -1e-12:
                dy = min(max((lo - hi) / (2.0 * den), -0.5), 0.5)
        return bx + dx, by + dy, best, margin
    if window > 0:
        half = window // 2
        y0, y1, x0, x1 = max(by - half, 0), min(by + half + 1, h), max(bx - half, 0), min(bx + half + 1, w)
    else:
        y0, y1, x0, x1 = 0, h, 0, w
    total = sx = sy = 0.0
    for i in range(y0, y1):  # the peak is the window's highest cell: softmax of (s - peak) / t
        for j in range(x0, x1):
            e = math.exp((sim[i, j] - best) / temperature)
            total += e
            sx += e * j
            sy += e * i
    return sx / total, sy / total, best, margin


@numba.njit(cache=True, nogil=True)
def _match(
    levels0: Any,
    inverse0: Any,
    levels1: Any,
    inverse1: Any,
    rows: Any,
    cols: Any,
    points0: Any,
    mutual: bool,
    nms_radius: int,
    method: int,
    window: int,
    temperature: float,
) -> tuple[Any, Any, Any, Any]:
    m = points0.shape[0]
    h, w = inverse0.shape[2], inverse0.shape[3]
    depth = 0
    for level in levels0:
        depth += level.shape[1]
    points1 = np.empty((m, 2), np.float32)
    confidence = np.empty(m, np.float32)
    margin = np.empty(m, np.float32)
    back = np.full((m, 2), np.nan, np.float32)
    descriptor = np.empty(depth)
    sim = np.empty((h, w))
    corr = np.empty((h, w))
    tmp = np.empty((h, w))
    for k in range(m):
        _sample(levels0, rows, cols, inverse0, k, float(points0[k, 0]), float(points0[k, 1]), descriptor)
        _similarity(levels1, rows, cols, inverse1, k, descriptor, sim, corr, tmp)
        x, y, peak, gap = _peak(sim, nms_radius, method, window, temperature)
        points1[k, 0], points1[k, 1], confidence[k], margin[k] = x, y, peak, gap
        if mutual:  # from the float32 match, as the torch function samples it
            _sample(levels1, rows, cols, inverse1, k, float(points1[k, 0]), float(points1[k, 1]), descriptor)
            _similarity(levels0, rows, cols, inverse0, k, descriptor, sim, corr, tmp)
            x, y, _, _ = _peak(sim, nms_radius, method, window, temperature)
            back[k, 0], back[k, 1] = x, y
    return points1, confidence, margin, back


@numba.njit(cache=True, nogil=True)
def _locate(
    descriptors: Any,
    levels: Any,
    inverse: Any,
    rows: Any,
    cols: Any,
    nms_radius: int,
    method: int,
    window: int,
    temperature: float,
) -> tuple[Any, Any, Any]:
    m = descriptors.shape[0]
    h, w = inverse.shape[2], inverse.shape[3]
    points1 = np.empty((m, 2), np.float32)
    confidence = np.empty(m, np.float32)
    margin = np.empty(m, np.float32)
    descriptor = np.empty(descriptors.shape[1])
    sim = np.empty((h, w))
    corr = np.empty((h, w))
    tmp = np.empty((h, w))
    for k in range(m):
        for d in range(descriptors.shape[1]):
            descriptor[d] = descriptors[k, d]
        _similarity(levels, rows, cols, inverse, k, descriptor, sim, corr, tmp)
        x, y, peak, gap = _peak(sim, nms_radius, method, window, temperature)
        points1[k, 0], points1[k, 1], confidence[k], margin[k] = x, y, peak, gap
    return points1, confidence, margin


@numba.njit(cache=True, nogil=True)
def _inverse_norm(levels: Any, known: Any, rows: Any, cols: Any, out: Any) -> None:
    """``out (M,1,H,W)``: :math:`1 / \\lVert u(x) \\rVert` of the upsampled, concatenated levels, whose pixels
    have the squared norms ``known`` (:attr:`MultiScaleMaps.inverse_norm`). Per coarse level, the products of
    each pixel with its right, lower and two diagonal neighbours at the level's resolution, weighed at each
    output pixel by the resize's bilinear weights: the columns' weights first, on the level's rows, then the
    rows' weights, a whole output row at a time. The levels' own norms give the same map for every patch,
    computed once."""
    m, h, w = out.shape[0], out.shape[2], out.shape[3]
    base = np.zeros((h, w))  # the levels' own squared norms, the same for every map
    for s in range(len(levels)):
        lh, lw, own = levels[s].shape[2], levels[s].shape[3], known[s]
        r, c = rows[s], cols[s]
        for y in range(h):
            for x in range(w):
                if lh == h and lw == w:
                    base[y, x] += own
                else:
                    base[y, x] += own * (r[y, 2] ** 2 + r[y, 3] ** 2) * (c[x, 2] ** 2 + c[x, 3] ** 2)
    acc = np.empty((h, w))
    for k in range(m):
        acc[:, :] = base
        for s in range(len(levels)):
            level = levels[s]
            depth, lh, lw = level.shape[1], level.shape[2], level.shape[3]
            if lh == h and lw == w:
                continue
            r, c = rows[s], cols[s]
            right = np.zeros((lh, lw))  # (i, j) with (i, j+1)
            down = np.zeros((lh, lw))  # (i, j) with (i+1, j)
            diag = np.zeros((lh, lw))  # (i, j) with (i+1, j+1), and (i, j+1) with (i+1, j)
            for d in range(depth):
                plane = level[k, d]
                for i in range(lh):
                    for j in range(lw - 1):
                        right[i, j] += plane[i, j] * plane[i, j + 1]
                for i in range(lh - 1):
                    for j in range(lw):
                        down[i, j] += plane[i, j] * plane[i + 1, j]
                    for j in range(lw - 1):
                        diag[i, j] += plane[i, j] * plane[i + 1, j + 1] + plane[i, j + 1] * plane[i + 1, j]
            along = np.empty((lh, w))  # the pairs within a row, the columns' weights applied
            across = np.empty((lh, w))  # the pairs across two rows, likewise
            for i in range(lh):
                for x in range(w):
                    c0, c1, u, v = int(c[x, 0]), int(c[x, 1]), c[x, 2], c[x, 3]
                    along[i, x] = 2.0 * u * v * right[i, c0]
                    across[i, x] = u * u * down[i, c0] + v * v * down[i, c1] + u * v * diag[i, c0]
            for y in range(h):
                r0, r1, p, q = int(r[y, 0]), int(r[y, 1]), r[y, 2], r[y, 3]
                pp, qq, pq2 = p * p, q * q, 2.0 * p * q
                for x in range(w):
                    acc[y, x] += pp * along[r0, x] + qq * along[r1, x] + pq2 * across[r0, x]
        for y in range(h):
            for x in range(w):
                out[k, 0, y, x] = 1.0 / math.sqrt(max(acc[y, x], 1e-16))


_match_loop = FirstCall(_match, "the match")
_locate_loop = FirstCall(_locate, "the peak search")
_norm_loop = FirstCall(_inverse_norm, "the norm map")


@functools.lru_cache(maxsize=32)
def _taps(out_size: int, in_size: int) -> np.ndarray:
    """The taps of :func:`~kornia_selc.maps._resize_matrix` (a 1-D bilinear resize, ``align_corners=False``):
    per output index ``(first, second, w_first, w_second)`` ``(out_size, 4)`` float64, its two source indices
    (``second = first + 1``, clamped) and their weights, the matrix's own values (``w_second = 0`` where one
    source index is all)."""
    from .maps import _resize_matrix

    matrix = _resize_matrix(out_size, in_size, torch.device("cpu"), torch.float32).double().numpy()
    first = np.argmax(matrix != 0.0, axis=1)
    second = np.minimum(first + 1, in_size - 1)
    rows = np.arange(out_size)
    w_second = np.where(second != first, matrix[rows, second], 0.0)
    taps = np.stack([first, second, matrix[rows, first], w_second], axis=1).astype(np.float64)
    nonzero = (matrix != 0.0).sum(axis=1)
    if bool((nonzero > 2).any()) or not np.allclose(matrix[rows, first] + w_second, 1.0):
        raise AssertionError("a bilinear resize has at most two taps per output index")  # pragma: no cover
    return taps


def _resizes(levels: tuple[np.ndarray, ...], height: int, width: int) -> tuple[tuple[np.ndarray, ...], ...]:
    """The row and column taps of each level's resize (``(H, 4)`` and ``(W, 4)``; :func:`_taps`)."""
    rows = tuple(_taps(height, int(level.shape[2])) for level in levels)
    cols = tuple(_taps(width, int(level.shape[3])) for level in levels)
    return rows, cols


def _settings(config: Any) -> tuple[int, int, int, float]:
    """``nms_radius``, the sub-pixel method's code, the window (0: the whole map) and the temperature."""
    window: Optional[int] = config.refine_window
    method = {"soft": 0, "quadratic": 1}[config.subpixel]
    return int(config.nms_radius), method, 0 if window is None else int(window), float(config.temperature)


def _arrays(tensors: Any) -> tuple[np.ndarray, ...]:
    return tuple(np.ascontiguousarray(host_array(t), np.float32) for t in tensors)  # views where they can be


def match_maps(
    levels0: Any,
    inverse0: torch.Tensor,
    levels1: Any,
    inverse1: torch.Tensor,
    points0: torch.Tensor,
    config: Any,
    mutual: bool = True,
) -> tuple[torch.Tensor, ...]:
    """:func:`~kornia_selc.matching.match_maps` of per-scale maps (float32 tensors on the CPU: each map's levels
    ``(M,D_s,h_s,w_s)`` and norm map ``(M,1,H,W)``) from ``points0 (M,2)``: ``points1``, ``confidence``,
    ``margin`` and, with ``mutual``, ``points0_back`` (left empty without: NaN).

    Example:
        >>> from kornia_selc import MultiScaleMaps
        >>> from kornia_selc.config import MatchConfig
        >>> levels = [torch.nn.functional.normalize(torch.randn(2, 8, s, s), dim=1) for s in (16, 8)]
        >>> maps = MultiScaleMaps(levels)
        >>> at = torch.tensor([[5.0, 7.0], [10.0, 3.0]])
        >>> points1, confidence, margin, back = match_maps(maps.levels, maps.inverse_norm, maps.levels,
        ...                                                maps.inverse_norm, at, MatchConfig())
        >>> bool((points1 - at).abs().max() < 0.5), bool((confidence > 0.99).all())
        (True, True)
    """
    first, second = _arrays(levels0), _arrays(levels1)
    inv0, inv1, start = _arrays((inverse0, inverse1, points0))
    rows, cols = _resizes(first, int(inv0.shape[2]), int(inv0.shape[3]))
    out = _match_loop(first, inv0, second, inv1, rows, cols, start, bool(mutual), *_settings(config))
    return tuple(torch.from_numpy(a) for a in out)


def locate_maps(descriptors: torch.Tensor, levels: Any, inverse: torch.Tensor, config: Any) -> tuple[torch.Tensor, ...]:
    """:func:`~kornia_selc.matching.match_descriptors` of one descriptor per map ``(M,D)`` in per-scale maps
    (see :func:`match_maps`): ``points1``, ``confidence`` and ``margin``.

    Example:
        >>> from kornia_selc import MultiScaleMaps
        >>> from kornia_selc.config import MatchConfig
        >>> levels = [torch.nn.functional.normalize(torch.randn(1, 8, s, s), dim=1) for s in (16, 8)]
        >>> maps = MultiScaleMaps(levels)
        >>> points1, confidence, margin = locate_maps(maps.sample(torch.tensor([[4.0, 9.0]])), maps.levels,
        ...                                           maps.inverse_norm, MatchConfig())
        >>> points1.round().tolist()
        [[4.0, 9.0]]
    """
    found = _arrays(levels)
    query, inv = _arrays((descriptors, inverse))
    rows, cols = _resizes(found, int(inv.shape[2]), int(inv.shape[3]))
    out = _locate_loop(query, found, inv, rows, cols, *_settings(config))
    return tuple(torch.from_numpy(a) for a in out)


def inverse_norm(levels: Any, known: tuple[float, ...]) -> torch.Tensor:
    """:attr:`MultiScaleMaps.inverse_norm <kornia_selc.maps.MultiScaleMaps.inverse_norm>` :math:`(M,1,H,W)` of
    per-scale maps whose pixels have the squared norms ``known`` (one number per level; float32 tensors on the
    CPU, ``(M,D_s,h_s,w_s)`` each, the first at full resolution ``(H, W)``).

    Example:
        >>> from kornia_selc import MultiScaleMaps
        >>> levels = [torch.nn.functional.normalize(torch.randn(2, 8, s, s), dim=1) for s in (16, 8)]
        >>> maps = MultiScaleMaps(levels, squared_norms=(1.0, 1.0))
        >>> torch.allclose(inverse_norm(maps.levels, (1.0, 1.0)), maps.inverse_norm, atol=1e-5)
        True
    """
    found = _arrays(levels)
    height, width = int(found[0].shape[2]), int(found[0].shape[3])
    rows, cols = _resizes(found, height, width)
    out = np.empty((int(found[0].shape[0]), 1, height, width), np.float32)
    _norm_loop(found, tuple(float(k) for k in known), rows, cols, out)
    return torch.from_numpy(out)
