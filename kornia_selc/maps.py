"""Descriptor maps of a stack of patches, and the two operations matching needs from them.

Matching a keypoint needs two things from the dense descriptor maps of ``M`` patches: the descriptor at a
sub-pixel position (:meth:`DescriptorMaps.sample`) and the similarity of a descriptor with every pixel
(:meth:`DescriptorMaps.similarity`, Eq. 1). Two representations provide them:

- :class:`DenseMaps`: a plain ``(M,D,P,P)`` tensor, what any dense descriptor module returns; the
  operations are :func:`~kornia_selc.sample_descriptors` and :func:`~kornia_selc.similarity_map`.
- :class:`MultiScaleMaps`: the maps of :class:`~kornia_selc.SELCDescriptor` as it computes them, one map per
  scale at that scale's own resolution (``(M,D_s,P/2^s,P/2^s)``). The dense map is their concatenation
  after bilinear upsampling to ``P x P``; because upsampling is linear, the similarity of a descriptor with
  the dense map is the sum over scales of each scale's 1-channel similarity, upsampled. So the
  full-resolution ``D``-channel map is never built: the similarity costs ``D_s`` multiply-adds per pixel of
  each scale instead of ``D`` per full-resolution pixel, and only 1-channel maps are upsampled; the
  per-pixel L2 normalisation of the dense map comes from a 1-channel norm map computed once. Both
  operations give the values of the materialised map to rounding (:meth:`MultiScaleMaps.dense`).

Both support row selection, concatenation and assignment, so the tracker keeps them per track.
"""

from __future__ import annotations

import abc
from typing import Optional, Sequence, TypeVar, Union

import torch
import torch.nn.functional as F

from ._checks import check_descriptor_maps, check_tensor, checks_enabled
from ._graph import eager_cache
from .errors import DTypeError, ShapeError
from .patches import _pixel_to_grid

__all__ = ["DenseMaps", "DescriptorMaps", "MultiScaleMaps", "as_maps", "sample_descriptors", "similarity_map"]

Rows = Union[torch.Tensor, slice]


def _row_index(rows: Rows, num: int) -> Rows:
    """``rows`` (indices, a boolean mask of the ``num`` rows or a slice) as indices or a slice: a mask becomes its
    indices, once for all the tensors :func:`_take` reads with them (a mask of another length stays, for
    indexing to refuse)."""
    if isinstance(rows, torch.Tensor) and rows.dtype == torch.bool and tuple(rows.shape) == (num,):
        return rows.nonzero().squeeze(1)
    return rows


def _take(tensor: torch.Tensor, rows: Rows) -> torch.Tensor:
    """``tensor[rows]`` for :func:`_row_index`'s ``rows``: ``index_select`` for indices, which copies whole rows
    (several times faster than advanced indexing for maps of 32x32 pixels), a view for a slice."""
    if isinstance(rows, torch.Tensor) and rows.dim() == 1 and rows.dtype in (torch.int64, torch.int32):
        try:
            return tensor.index_select(0, rows)
        except IndexError:  # negative indices count from the end, as in indexing (out of range raises there)
            pass
    return tensor[rows]


def sample_descriptors(dense: torch.Tensor, points: torch.Tensor, normalize: bool = True) -> torch.Tensor:
    """Bilinearly sample one descriptor per map at a sub-pixel position (differentiable in both inputs).

    Positions outside the map read the border (as the patches do).

    Args:
        dense: descriptor maps :math:`(M,D,H,W)`.
        points: one (x, y) position per map, in map pixels, :math:`(M,2)`.
        normalize: L2-normalise the sampled descriptors.

    Returns:
        descriptors :math:`(M,D)`.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.rand(3, 8, 16, 16), dim=1)
        >>> sample_descriptors(dense, torch.full((3, 2), 7.5)).shape
        torch.Size([3, 8])
    """
    dense = check_descriptor_maps(dense)
    points = check_tensor(points, "points")
    if points.shape != (dense.shape[0], 2):
        raise ShapeError(f"points must have shape ({dense.shape[0]},2), got {tuple(points.shape)}")
    m, d, h, w = dense.shape
    if m == 0:
        return dense.new_zeros((0, d))
    grid = _pixel_to_grid(points.to(dense.dtype).view(m, 1, 1, 2), h, w)
    desc = F.grid_sample(dense, grid, mode="bilinear", padding_mode="border", align_corners=False).view(m, d)
    return F.normalize(desc, dim=1, eps=1e-8) if normalize else desc


def similarity_map(dense: torch.Tensor, descriptors: torch.Tensor) -> torch.Tensor:
    r"""Similarity of a keypoint descriptor with every pixel of a dense map, :math:`C = D\,d` (Eq. 1).

    Args:
        dense: descriptor maps :math:`(M,D,H,W)`.
        descriptors: one descriptor per map :math:`(M,D)`.

    Returns:
        similarity maps :math:`(M,H,W)`; cosine similarities when both inputs are L2-normalised.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.rand(2, 4, 5, 5), dim=1)
        >>> sim = similarity_map(dense, dense[:, :, 2, 3])
        >>> bool((sim[:, 2, 3] - 1.0).abs().max() < 1e-6)
        True
    """
    dense = check_descriptor_maps(dense)
    descriptors = check_tensor(descriptors, "descriptors")
    if descriptors.shape != dense.shape[:2]:
        raise ShapeError(
            f"descriptors must have shape {tuple(dense.shape[:2])} to match dense, got {tuple(descriptors.shape)}"
        )
    return _correlate(dense, descriptors)


def _correlate(dense: torch.Tensor, descriptors: torch.Tensor) -> torch.Tensor:
    """:math:`(M,D,H,W)` maps times one :math:`(M,D)` descriptor each -> :math:`(M,H,W)`, with no input check.

    One batched row-times-matrix product on the maps' own layout (an ``einsum`` would move the channels
    last first, about three times slower on CPU).

    Example:
        >>> _correlate(torch.ones(2, 3, 4, 5), torch.ones(2, 3)).shape
        torch.Size([2, 4, 5])
    """
    m, d, h, w = dense.shape
    return torch.bmm(descriptors.to(dense.dtype)[:, None, :], dense.reshape(m, d, h * w)).view(m, h, w)


class DescriptorMaps(abc.ABC):
    """Dense descriptor maps of ``M`` patches, each ``P x P`` pixels with ``D`` channels (see the module)."""

    @property
    @abc.abstractmethod
    def num(self) -> int:
        """Number of maps ``M``."""

    @property
    @abc.abstractmethod
    def size(self) -> tuple[int, int]:
        """``(H, W)`` of the full-resolution map."""

    @property
    @abc.abstractmethod
    def dim(self) -> int:
        """Descriptor dimension ``D``."""

    @property
    @abc.abstractmethod
    def dtype(self) -> torch.dtype:
        """Floating dtype of the maps."""

    @property
    @abc.abstractmethod
    def device(self) -> torch.device:
        """Device of the maps."""

    @abc.abstractmethod
    def sample(self, points: torch.Tensor) -> torch.Tensor:
        """L2-normalised descriptors :math:`(M,D)` at one sub-pixel (x, y) position per map :math:`(M,2)`."""

    @abc.abstractmethod
    def similarity(self, descriptors: torch.Tensor) -> torch.Tensor:
        """Similarity maps :math:`(M,H,W)` of one descriptor per map :math:`(M,D)` (Eq. 1)."""

    @abc.abstractmethod
    def dense(self) -> torch.Tensor:
        """The full-resolution maps :math:`(M,D,H,W)`."""

    @abc.abstractmethod
    def select(self, rows: Rows) -> DescriptorMaps:
        """The maps of ``rows`` (indices, a boolean mask or a slice)."""

    @abc.abstractmethod
    def assign(self, rows: torch.Tensor, other: DescriptorMaps) -> None:
        """Overwrite the maps of ``rows`` with ``other`` (same representation, ``len(rows)`` maps), in place."""

    @classmethod
    @abc.abstractmethod
    def cat(cls, maps: Sequence[DescriptorMaps]) -> DescriptorMaps:
        """Concatenate maps of one representation along ``M``."""

    @abc.abstractmethod
    def empty_like(self, num: int) -> DescriptorMaps:
        """Zero maps of the same kind, size, dtype and device, ``num`` of them."""

    @abc.abstractmethod
    def tensors(self) -> list[torch.Tensor]:
        """The tensors that hold the maps (what they occupy in memory)."""

    def __len__(self) -> int:
        return self.num

    def _check_rows_of(self, tensor: torch.Tensor, name: str, trailing: tuple[int, ...]) -> torch.Tensor:
        if not checks_enabled():
            return tensor.to(self.dtype)
        tensor = check_tensor(tensor, name)
        if tensor.shape != (self.num, *trailing):
            shape = ",".join(str(s) for s in (self.num, *trailing))
            raise ShapeError(f"{name} must have shape ({shape}), got {tuple(tensor.shape)}")
        return tensor.to(self.dtype)


class DenseMaps(DescriptorMaps):
    """Maps held as one ``(M,D,H,W)`` tensor (the output of any dense descriptor module).

    Example:
        >>> maps = DenseMaps(torch.nn.functional.normalize(torch.rand(2, 8, 16, 16), dim=1))
        >>> maps.similarity(maps.sample(torch.full((2, 2), 5.0))).shape
        torch.Size([2, 16, 16])
    """

    def __init__(self, tensor: torch.Tensor) -> None:
        self.tensor = check_descriptor_maps(tensor, "dense maps")

    @property
    def num(self) -> int:
        return self.tensor.shape[0]  # no int(): a traced graph keeps the number of maps symbolic

    @property
    def size(self) -> tuple[int, int]:
        return int(self.tensor.shape[-2]), int(self.tensor.shape[-1])

    @property
    def dim(self) -> int:
        return int(self.tensor.shape[1])

    @property
    def dtype(self) -> torch.dtype:
        return self.tensor.dtype

    @property
    def device(self) -> torch.device:
        return self.tensor.device

    def sample(self, points: torch.Tensor) -> torch.Tensor:
        return sample_descriptors(self.tensor, self._check_rows_of(points, "points", (2,)))

    def similarity(self, descriptors: torch.Tensor) -> torch.Tensor:
        return similarity_map(self.tensor, self._check_rows_of(descriptors, "descriptors", (self.dim,)))

    def dense(self) -> torch.Tensor:
        return self.tensor

    def tensors(self) -> list[torch.Tensor]:
        return [self.tensor]

    def select(self, rows: Rows) -> DenseMaps:
        return DenseMaps(_take(self.tensor, _row_index(rows, self.num)))

    def assign(self, rows: torch.Tensor, other: DescriptorMaps) -> None:
        self.tensor[rows] = _same_kind(self, other).tensor

    @classmethod
    def cat(cls, maps: Sequence[DescriptorMaps]) -> DenseMaps:
        return DenseMaps(torch.cat([_of_kind(cls, m).tensor for m in maps]))

    def empty_like(self, num: int) -> DenseMaps:
        return DenseMaps(self.tensor.new_zeros((num, *self.tensor.shape[1:])))


def _resize_index(
    out_size: int, in_size: int, device: torch.device, dtype: torch.dtype
) -> tuple[torch.Tensor, torch.Tensor]:
    """First source index and weight of the second one, per output pixel, of a bilinear resize.

    The rule of :func:`torch.nn.functional.interpolate` with ``align_corners=False``: output pixel ``i``
    reads source position ``max(0, (i + 0.5) * in / out - 0.5)`` between ``floor`` and ``floor + 1`` (the
    latter clamped to the last pixel, which a 1-pixel replicate pad stands for).
    """
    src = ((torch.arange(out_size, device=device, dtype=dtype) + 0.5) * (in_size / out_size) - 0.5).clamp(min=0)
    first = src.floor()
    return first.long().clamp(max=in_size - 1), src - first


@eager_cache(maxsize=64)
def _resize_matrix(out_size: int, in_size: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """The ``(out_size, in_size)`` matrix of a 1-D bilinear resize with ``align_corners=False``.

    ``U @ x`` resizes ``x`` along its first dimension exactly as :func:`torch.nn.functional.interpolate`
    does; as matrix products a resize of a few channels is about ten times faster on CPU.

    Example:
        >>> _resize_matrix(4, 2, torch.device("cpu"), torch.float32)
        tensor([[1.0000, 0.0000],
                [0.7500, 0.2500],
                [0.2500, 0.7500],
                [0.0000, 1.0000]])
    """
    with torch.inference_mode(False):  # cached: usable under autograd even when first made in inference mode
        first, frac = _resize_index(out_size, in_size, device, dtype)
        rows = torch.arange(out_size, device=device)
        matrix = torch.zeros(out_size, in_size, device=device, dtype=dtype)
        matrix.index_put_((rows, first), 1 - frac, accumulate=True)
        matrix.index_put_((rows, (first + 1).clamp(max=in_size - 1)), frac, accumulate=True)
    return matrix


@eager_cache(maxsize=64)
def _stacked_resize(out_size: int, in_sizes: tuple[int, ...], device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """The resize matrices of :func:`_resize_matrix` from each of ``in_sizes`` side by side, ``(out, sum(in))``.

    One product with it resizes and sums maps of several resolutions stacked along their first dimension.

    Example:
        >>> _stacked_resize(4, (4, 2), torch.device("cpu"), torch.float32).shape
        torch.Size([4, 6])
    """
    with torch.inference_mode(False):  # cached: usable under autograd even when first made in inference mode
        return torch.cat([_resize_matrix(out_size, n, device, dtype) for n in in_sizes], dim=1)


@eager_cache(maxsize=64)
def _norm_weights(
    out_size: int, in_size: int, device: torch.device, dtype: torch.dtype
) -> tuple[torch.Tensor, torch.Tensor]:
    """The two 1-D weight matrices of the squared norm of a bilinear resize (:meth:`MultiScaleMaps.squared_norm`).

    A resized pixel mixes its two source pixels with weights ``1 - a`` and ``a``; its squared norm weighs
    their own products by ``(1 - a)^2`` and ``a^2`` (``self``, ``(out, in + 1)`` on the replicate-padded
    source) and their cross product by ``2 a (1 - a)`` (``cross``, ``(out, in)``).
    """
    with torch.inference_mode(False):  # cached: usable under autograd even when first made in inference mode
        first, a = _resize_index(out_size, in_size, device, dtype)
        rows = torch.arange(out_size, device=device)
        own = torch.zeros(out_size, in_size + 1, device=device, dtype=dtype)
        own.index_put_((rows, first), (1 - a) ** 2, accumulate=True)
        own.index_put_((rows, first + 1), a * a, accumulate=True)
        cross = torch.zeros(out_size, in_size, device=device, dtype=dtype)
        cross.index_put_((rows, first), 2 * (1 - a) * a, accumulate=True)
    return own, cross


class MultiScaleMaps(DescriptorMaps):
    r"""Maps held per scale, at each scale's resolution; the dense map is their upsampled concatenation.

    Scale ``s`` holds :math:`L_s` of shape :math:`(M,D_s,h_s,w_s)`. The full-resolution map is the
    concatenation :math:`u(x) = [\operatorname{up}(L_0)(x); \dots]` with ``up`` bilinear resizing to ``size``
    (``align_corners=False``), L2-normalised per pixel: :math:`u(x) / \lVert u(x) \rVert`. :meth:`similarity`
    and :meth:`sample` give what they would give on that map without building it: the similarity of a
    descriptor is the sum of the scales' 1-channel similarities, upsampled, divided by the norm map; the norm
    map :math:`\lVert u(x) \rVert` comes from the inner products of neighbouring pixels of each scale
    (bilinear interpolation mixes four of them), computed once per set of maps.

    Args:
        levels: the per-scale maps, finest first; the first defines ``size``.
        inverse_norm: the norm map's inverse when it is already known (e.g. rows of other maps).
        squared_norms: per level, the squared L2 norm that every pixel of it has (a per-pixel normalised
            level, as :class:`~kornia_selc.SELCDescriptor`'s), or ``None`` where unknown; a known norm saves
            its products (the full-resolution level then needs none).

    Example:
        >>> levels = [torch.randn(3, 8, 16, 16), torch.randn(3, 8, 8, 8), torch.randn(3, 8, 4, 4)]
        >>> maps = MultiScaleMaps(levels)
        >>> maps.dim, maps.size, maps.dense().shape
        (24, (16, 16), torch.Size([3, 24, 16, 16]))
        >>> q = torch.nn.functional.normalize(torch.randn(3, 24), dim=1)
        >>> torch.allclose(maps.similarity(q), similarity_map(maps.dense(), q), atol=1e-5)
        True
    """

    def __init__(
        self,
        levels: Sequence[torch.Tensor],
        inverse_norm: Optional[torch.Tensor] = None,
        squared_norms: Optional[Sequence[Union[float, torch.Tensor, None]]] = None,
    ) -> None:
        if not isinstance(levels, (tuple, list)):
            raise DTypeError(f"levels must be a sequence of (M,D,H,W) tensors, got {type(levels).__name__}")
        if len(levels) == 0:
            raise ShapeError("levels must hold at least one map")
        self.levels = tuple(check_descriptor_maps(t, f"levels[{i}]") for i, t in enumerate(levels))
        m = self.levels[0].shape[0]
        for i, t in enumerate(self.levels):
            if t.shape[0] != m:
                raise ShapeError(f"levels[{i}] has {t.shape[0]} maps but levels[0] has {m}")
        self.dims = tuple(int(t.shape[1]) for t in self.levels)
        if squared_norms is not None and len(squared_norms) != len(self.levels):
            raise ShapeError(
                f"squared_norms must hold one value per level ({len(self.levels)}), got {len(squared_norms)}"
            )
        self._known = tuple(squared_norms) if squared_norms is not None else (None,) * len(self.levels)
        self._inv_norm: Optional[torch.Tensor] = None
        if inverse_norm is not None:
            self._inv_norm = inverse_norm

    @classmethod
    def _of(
        cls,
        levels: Sequence[torch.Tensor],
        inverse_norm: Optional[torch.Tensor],
        known: tuple[Union[float, torch.Tensor, None], ...],
    ) -> MultiScaleMaps:
        """Maps built from parts of maps already checked (rows, concatenations): no check again."""
        maps = cls.__new__(cls)
        maps.levels = tuple(levels)
        maps.dims = tuple(int(t.shape[1]) for t in maps.levels)
        maps._known = known
        maps._inv_norm = inverse_norm
        return maps

    @property
    def num(self) -> int:
        return self.levels[0].shape[0]  # no int(): a traced graph keeps the number of maps symbolic

    @property
    def size(self) -> tuple[int, int]:
        return int(self.levels[0].shape[-2]), int(self.levels[0].shape[-1])

    @property
    def dim(self) -> int:
        return sum(self.dims)

    @property
    def dtype(self) -> torch.dtype:
        return self.levels[0].dtype

    @property
    def device(self) -> torch.device:
        return self.levels[0].device

    def _up(self, x: torch.Tensor) -> torch.Tensor:
        """Bilinear resize of ``(...,h,w)`` maps to :attr:`size` (``align_corners=False``), as matrix products."""
        h, w = self.size
        lh, lw = x.shape[-2:]
        if (lh, lw) == (h, w):
            return x
        rows = _resize_matrix(h, int(lh), x.device, x.dtype)
        cols = _resize_matrix(w, int(lw), x.device, x.dtype)
        return torch.matmul(torch.matmul(rows, x), cols.T)

    def squared_norm(self, level: torch.Tensor, known: Union[float, torch.Tensor, None] = None) -> torch.Tensor:
        r""":math:`\lVert \operatorname{up}(L)(x) \rVert^2` of one level at full resolution :math:`(M,1,H,W)`, exactly.

        A bilinear resize mixes the four pixels around each source position, so the squared norm of the mix
        is a weighted sum of the inner products of those pixels with themselves and with their right, lower
        and diagonal neighbours: five 1-channel product maps at the level's resolution, resized separably
        (columns, then rows) with the weights of :func:`_norm_weights`, instead of the ``D``-channel
        upsampled map. ``known``: the squared norm of every pixel of ``level``, when known.
        """
        h, w = self.size
        lh, lw = int(level.shape[-2]), int(level.shape[-1])
        if (lh, lw) == (h, w):
            if known is not None:
                return _constant(known, level, (level.shape[0], 1, h, w))
            return (level * level).sum(dim=1, keepdim=True)
        pad = F.pad(level, (0, 1, 0, 1), mode="replicate")  # the clamped neighbours of the resize

        def dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
            return (a * b).sum(dim=1)

        right = dot(pad[..., :, :-1], pad[..., :, 1:])
        down = dot(pad[..., :-1, :], pad[..., 1:, :])
        diagonals = dot(pad[..., :-1, :-1], pad[..., 1:, 1:]) + dot(pad[..., :-1, 1:], pad[..., 1:, :-1])
        col_own, col_cross = _norm_weights(w, lw, level.device, level.dtype)
        row_own, row_cross = _norm_weights(h, lh, level.device, level.dtype)
        same_rows = right @ col_cross.T  # (M,lh+1,W): pairs within one source row, and each pixel with itself:
        if known is not None:  # the same known product everywhere, resized: the column sums of the weights
            same_rows = same_rows + _constant(known, pad, ()) * col_own.sum(dim=1)
        else:
            same_rows = same_rows + dot(pad, pad) @ col_own.T
        two_rows = down @ col_own.T + diagonals @ (0.5 * col_cross).T  # (M,lh,W): pairs across two rows
        return (row_own @ same_rows + row_cross @ two_rows)[:, None]

    @property
    def inverse_norm(self) -> torch.Tensor:
        r""":math:`1 / \lVert u(x) \rVert` of the concatenated, upsampled map :math:`(M,1,H,W)` (computed once)."""
        if self._inv_norm is None:
            parts = [self.squared_norm(level, known) for level, known in zip(self.levels, self._known)]
            squared = torch.stack(parts).sum(dim=0)
            self._inv_norm = torch.rsqrt(squared.clamp_min(1e-16))
        return self._inv_norm

    def dense(self) -> torch.Tensor:
        return torch.cat([self._up(level) for level in self.levels], dim=1) * self.inverse_norm

    def tensors(self) -> list[torch.Tensor]:
        return list(self.levels) + ([] if self._inv_norm is None else [self._inv_norm])

    def similarity(self, descriptors: torch.Tensor) -> torch.Tensor:
        descriptors = self._check_rows_of(descriptors, "descriptors", (self.dim,))
        h, w = self.size
        dev, dt = self.device, self.dtype
        total: Optional[torch.Tensor] = None
        columns, heights = [], []
        for level, query in zip(self.levels, descriptors.split(self.dims, dim=1)):
            sim = _correlate(level, query)
            lh, lw = int(sim.shape[-2]), int(sim.shape[-1])
            if (lh, lw) == (h, w):
                total = sim if total is None else total.add_(sim)
            else:  # the columns of each coarser level resized first, (M,h_s,W) ...
                columns.append(torch.matmul(sim, _resize_matrix(w, lw, dev, dt).T))
                heights.append(lh)
        if columns:  # ... then the rows of all of them, and their sum, in one product
            up = torch.matmul(_stacked_resize(h, tuple(heights), dev, dt), torch.cat(columns, dim=1))
            total = up if total is None else total.add_(up)
        return total * self.inverse_norm[:, 0]  # type: ignore[operator]

    def sample(self, points: torch.Tensor) -> torch.Tensor:
        points = self._check_rows_of(points, "points", (2,))
        m = self.num
        if m == 0:
            return points.new_zeros((0, self.dim))
        # a NaN point gives a NaN descriptor and reads no index (an infinite one is clamped, as any outside)
        lost = torch.isnan(points).any(dim=1, keepdim=True)
        points = points.masked_fill(lost, 0.0)
        h, w = self.size
        # bilinear sampling of the full-resolution map with border padding: its four integer neighbours ...
        last = points.new_tensor([w - 1, h - 1])
        xy = torch.minimum(points.clamp(min=0), last)
        low = xy.floor()
        frac = (xy - low)[:, None]  # (M,1,2)
        step = _CORNERS.to(points.device, points.dtype)  # (4,2): (x0,y0), (x1,y0), (x0,y1), (x1,y1)
        corner = torch.minimum(low[:, None] + step, last).long()  # (M,4,2)
        nx, ny = corner[..., 0], corner[..., 1]
        factors = torch.where(step > 0, frac, 1 - frac)  # (M,4,2): (1 - fx or fx, 1 - fy or fy)
        weights = factors[..., 0] * factors[..., 1]
        flat = ny * w + nx  # (M,4)
        weights = weights * self.inverse_norm.flatten(1).gather(1, flat)  # each divided by the norm there
        # ... whose upsampled value, on a coarser level, is row ``ny`` of the level's row resize times the level
        # times column ``nx`` of its column resize (:func:`_resize_matrix`, the rule of torch's upsampling): one
        # kernel (M, sum h_s, sum w_s) holds the weighted outer products of those rows and columns of all of them
        coarse = [level for level in self.levels if tuple(level.shape[-2:]) != (h, w)]
        kernel = None
        if coarse:
            heights = tuple(int(level.shape[-2]) for level in coarse)
            widths = tuple(int(level.shape[-1]) for level in coarse)
            rows = _stacked_resize(h, heights, self.device, self.dtype)[ny]  # (M,4,sum h_s)
            cols = _stacked_resize(w, widths, self.device, self.dtype)[nx]  # (M,4,sum w_s)
            kernel = torch.bmm((rows * weights[..., None]).transpose(1, 2), cols)
        parts = []
        top = left = 0
        for level in self.levels:
            lh, lw = int(level.shape[-2]), int(level.shape[-1])
            if kernel is None or (lh, lw) == (h, w):  # a full-resolution level: the four neighbours themselves
                values = level.flatten(2).gather(2, flat[:, None].expand(-1, level.shape[1], -1))  # (M,D_s,4)
                parts.append((values * weights[:, None]).sum(dim=-1))
            else:
                block = kernel[:, None, top : top + lh, left : left + lw]  # the level's own block
                parts.append((level * block).sum(dim=(-2, -1)))
                top, left = top + lh, left + lw
        return F.normalize(torch.cat(parts, dim=1), dim=1, eps=1e-8).masked_fill(lost, float("nan"))

    def select(self, rows: Rows) -> MultiScaleMaps:
        index = _row_index(rows, self.num)
        levels = [_take(level, index) for level in self.levels]
        return MultiScaleMaps._of(levels, _take(self.inverse_norm, index), self._known)

    def assign(self, rows: torch.Tensor, other: DescriptorMaps) -> None:
        other = _same_kind(self, other)
        for level, new in zip(self.levels, other.levels):
            level[rows] = new
        self.inverse_norm[rows] = other.inverse_norm

    @classmethod
    def cat(cls, maps: Sequence[DescriptorMaps]) -> MultiScaleMaps:
        kinds = [_of_kind(cls, m) for m in maps]
        levels = [torch.cat(scale) for scale in zip(*(m.levels for m in kinds))]
        known = [k if all(m._known[i] is k for m in kinds) else None for i, k in enumerate(kinds[0]._known)]
        return MultiScaleMaps._of(levels, torch.cat([m.inverse_norm for m in kinds]), tuple(known))

    def empty_like(self, num: int) -> MultiScaleMaps:
        levels = [level.new_zeros((num, *level.shape[1:])) for level in self.levels]
        inverse = self.inverse_norm.new_zeros((num, *self.inverse_norm.shape[1:]))
        return MultiScaleMaps._of(levels, inverse, self._known)


_Maps = TypeVar("_Maps", bound=DescriptorMaps)

#: The steps from a position's lower integer neighbour to its four bilinear neighbours, (x, y).
_CORNERS = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])


def _constant(value: Union[float, torch.Tensor], like: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """``value`` (a number or a 0-dim tensor, whose gradient is kept) broadcast to ``shape``."""
    return torch.as_tensor(value, dtype=like.dtype, device=like.device).expand(shape)


def _of_kind(kind: type[_Maps], other: DescriptorMaps) -> _Maps:
    if not isinstance(other, kind):
        raise ShapeError(f"cannot combine {kind.__name__} with {type(other).__name__}")
    return other


def _same_kind(reference: _Maps, other: DescriptorMaps) -> _Maps:
    return _of_kind(type(reference), other)


def as_maps(output: Union[torch.Tensor, DescriptorMaps]) -> DescriptorMaps:
    """Wrap a descriptor's output: a ``(M,D,P,P)`` tensor becomes :class:`DenseMaps`, maps stay as they are.

    Example:
        >>> type(as_maps(torch.rand(2, 8, 16, 16))).__name__
        'DenseMaps'
    """
    if isinstance(output, DescriptorMaps):
        return output
    return DenseMaps(output)
