"""Search levels: the one description of the coarse-to-fine search that every matcher and the tracker use.

A :class:`SearchLevel` is one level of the search: patches of ``patch_size`` pixels that each cover
``patch_size * scale`` image pixels (anti-aliased when ``scale >= 2``), cut by
:func:`~kornia_selc.extract_patches`. A peak closer than ``margin`` patch pixels to the patch border is not
trusted (the true peak may lie outside), so a level *reaches* ``(patch_size // 2 - margin) * scale`` image
pixels from its centre. A :class:`SearchPyramid` is the list of levels, coarsest first, finest (``scale
1``) last; :func:`build_pyramid` makes it from a :class:`PyramidConfig`, which every entry point shares:

- ``patch_size``: the fine level's patch side, or ``(fine, coarse)``: e.g. ``(16, 32)`` for a 16 px fine
  level under 32 px coarse levels.
- ``levels``: number of levels; ``1`` is the single (fine) level, everywhere.
- ``window_size``: side in image pixels of the coarsest level's window; ``None`` (everywhere) chooses it
  from the image size (:func:`auto_window_size`). Intermediate levels are spaced geometrically.

Example:
    >>> pyramid = build_pyramid((480, 640), PyramidConfig(patch_size=(16, 32), window_size=96))
    >>> [(lv.patch_size, lv.scale) for lv in pyramid.levels]
    [(32, 3.0), (16, 1.0)]
    >>> pyramid.reach
    36.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional, Union

import torch

from ._checks import check_choice, check_positive
from .errors import DTypeError, ShapeError, ValueRangeError
from .patches import (
    PADDING_MODES,
    _box_factor,
    _box_mean,
    _image_to_patch,
    _patch_to_image,
    antialias_downsample,
    extract_patches,
    level_coordinates,
)

__all__ = [
    "PyramidConfig",
    "SearchLevel",
    "SearchPyramid",
    "auto_window_size",
    "build_pyramid",
]

PatchSize = Union[int, tuple[int, int]]

#: Smallest patch side the descriptor takes.
MIN_PATCH_SIZE = 8


def _split_patch_size(patch_size: Any) -> tuple[int, int]:
    if isinstance(patch_size, (tuple, list)):
        if len(patch_size) != 2:
            raise ValueRangeError(f"patch_size must be an int or (fine, coarse), got {patch_size!r}")
        fine, coarse = patch_size
    else:
        fine = coarse = patch_size
    for name, value in (("patch_size (fine)", fine), ("patch_size (coarse)", coarse)):
        check_positive(value, name, integer=True)
        if int(value) < MIN_PATCH_SIZE:
            raise ValueRangeError(f"{name} must be >= {MIN_PATCH_SIZE}, got {value}")
    return int(fine), int(coarse)


@dataclass(frozen=True)
class SearchLevel:
    """One level of the search (see the module docstring).

    Args:
        patch_size: patch side ``P`` in patch pixels.
        scale: image pixels per patch pixel (1 at full resolution).
        margin: border of the patch, in patch pixels, where a peak is not trusted.
        antialias: box-filter the image by ``floor(scale)`` before resampling.
        padding_mode: how pixels outside the image read (``"border"`` or ``"zeros"``).

    Example:
        >>> level = SearchLevel(patch_size=32, scale=4.0)
        >>> level.window_size, level.reach, level.centre
        (128.0, 48.0, 16.0)
    """

    patch_size: int = 32
    scale: float = 1.0
    margin: int = 4
    antialias: bool = True
    padding_mode: str = "border"

    def __post_init__(self) -> None:
        check_positive(self.patch_size, "patch_size", integer=True)
        if self.patch_size < MIN_PATCH_SIZE:
            raise ValueRangeError(f"patch_size must be >= {MIN_PATCH_SIZE}, got {self.patch_size}")
        check_positive(self.scale, "scale")
        check_positive(self.margin, "margin", integer=True, allow_zero=True)
        if self.margin >= self.patch_size // 2:
            raise ValueRangeError(f"margin must be < patch_size // 2 ({self.patch_size // 2}), got {self.margin}")
        check_choice(self.padding_mode, "padding_mode", PADDING_MODES)

    @property
    def window_size(self) -> float:
        """Side of the image window a patch covers, in image pixels."""
        return self.patch_size * self.scale

    @property
    def centre(self) -> float:
        """Patch pixel of the patch centre (``patch_size // 2``)."""
        return float(self.patch_size // 2)

    @property
    def reach(self) -> float:
        """How far from the patch centre (image pixels, per axis) a trusted peak can lie."""
        return (self.patch_size // 2 - self.margin) * self.scale

    def to_image(self, points: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
        """Patch pixels -> image pixels for patches centred at ``centres``."""
        return _patch_to_image(points, centres, self.patch_size, self.scale)

    def to_patch(self, points: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
        """Image pixels -> patch pixels for patches centred at ``centres``."""
        return _image_to_patch(points, centres, self.patch_size, self.scale)

    def peak_offset(self, points: torch.Tensor) -> torch.Tensor:
        """Chebyshev distance (patch pixels) of patch positions ``(...,2)`` from the patch centre."""
        return (points - self.centre).abs().amax(dim=-1)

    def trusted(self, points: torch.Tensor) -> torch.Tensor:
        """Which patch positions ``(...,2)`` lie at least ``margin`` pixels inside the patch."""
        return self.peak_offset(points) <= self.patch_size // 2 - self.margin

    @property
    def _box(self) -> int:
        """The box-filter factor of the level's image (1: sampled unfiltered)."""
        return _box_factor(self.scale) if self.antialias and self.scale >= 2.0 else 1

    def _filtered(self, image: torch.Tensor, cache: Optional[dict]) -> tuple[torch.Tensor, int]:
        k = self._box
        if k == 1:
            return image, 1
        key = ("box", k)
        if cache is not None and key in cache:
            return cache[key]
        filtered = antialias_downsample(image, self.scale)
        if cache is not None:
            cache[key] = filtered
        return filtered

    def _extract_cropped(self, image: torch.Tensor, centres: torch.Tensor, k: int) -> Optional[torch.Tensor]:
        """:meth:`extract` of a few patches of a large image from crops box-filtered on their own, or ``None``
        when the crops would cover more than a quarter of the image (then filtering it whole is cheaper).

        Each crop is a square of whole filter cells around its patch (the patch's samples and one cell more),
        moved inside the image where it would cross its edge: its cells are those of the whole filtered image,
        and a sample beyond the image's edge meets the crop's edge there, as it would meet the image's.
        """
        b, n = int(centres.shape[0]), int(centres.shape[1])
        hf, wf = int(image.shape[-2]) // k, int(image.shape[-1]) // k
        step = self.scale / k
        half = int(math.ceil((self.patch_size // 2) * step)) + 2
        side = 2 * half + 1
        if n == 0 or side > hf or side > wf or 4 * b * n * (side * k) ** 2 > int(image.shape[-2] * image.shape[-1]):
            return None
        level = level_coordinates(centres.to(torch.promote_types(image.dtype, torch.float32)), k)  # (B,N,2)
        corner = level.detach().floor().long() - half
        ox = corner[..., 0].clamp(0, wf - side)
        oy = corner[..., 1].clamp(0, hf - side)
        size = side * k  # full-resolution pixels of a crop's side
        crops = torch.stack(
            [
                image[i, :, y * k : y * k + size, x * k : x * k + size]
                for i, (xs, ys) in enumerate(zip(ox.tolist(), oy.tolist()))
                for x, y in zip(xs, ys)
            ]
        )  # (B*N,C,L,L): few crops, so slices of the image, one copy
        filtered = _box_mean(crops, k)  # the cells of the whole filtered image
        local = level - torch.stack([ox, oy], dim=-1).to(level.dtype)
        patches = extract_patches(
            filtered,
            local.reshape(b * n, 1, 2),
            self.patch_size,
            scale=step,
            antialias=False,
            padding_mode=self.padding_mode,
        )
        return patches.reshape(b, n, *patches.shape[2:])

    def extract(self, image: torch.Tensor, centres: torch.Tensor, cache: Optional[dict] = None) -> torch.Tensor:
        """Patches ``(B,N,C,P,P)`` of ``image (B,C,H,W)`` centred at ``centres (B,N,2)``.

        Args:
            image: the images.
            centres: patch centres in image pixels.
            cache: a per-image dict (e.g. :attr:`kornia_selc.frames.Frame.cache`) that keeps the
                box-filtered image for the other levels and later calls on the same image.
        """
        k = self._box
        if k > 1 and (cache is None or ("box", k) not in cache):
            cropped = self._extract_cropped(image, centres, k)
            if cropped is not None:
                return cropped
        filtered, k = self._filtered(image, cache)
        if k == 1:
            return extract_patches(
                image, centres, self.patch_size, scale=self.scale, antialias=False, padding_mode=self.padding_mode
            )
        return extract_patches(
            filtered,
            level_coordinates(centres, k),
            self.patch_size,
            scale=self.scale / k,
            antialias=False,
            padding_mode=self.padding_mode,
        )


@dataclass(frozen=True)
class SearchPyramid:
    """Search levels, coarsest first; the last one is the fine level (``scale == 1``)."""

    levels: tuple[SearchLevel, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.levels, tuple) or not all(isinstance(lv, SearchLevel) for lv in self.levels):
            raise DTypeError(f"levels must be a tuple of SearchLevel, got {type(self.levels).__name__}")
        if not self.levels:
            raise ValueRangeError("a search pyramid needs at least one level")

    @property
    def fine(self) -> SearchLevel:
        """The full-resolution level."""
        return self.levels[-1]

    @property
    def coarse(self) -> tuple[SearchLevel, ...]:
        """The levels above the fine one, coarsest first (empty for a single level)."""
        return self.levels[:-1]

    @property
    def reach(self) -> float:
        """How far (image pixels, per axis) from the search centre a match can be found."""
        return max(level.reach for level in self.levels)

    def __len__(self) -> int:
        return len(self.levels)


def auto_window_size(height: int, width: int, patch_size: int = 32) -> int:
    """Coarsest window for an image size: about 1/8 of the short side, a multiple of ``patch_size``.

    At least twice the patch size, so that a coarse level always widens the search. For 32 px patches:
    64 at 480p, 96 at 720p, 128 at 1080p, 192 at 2560x1440, 256 at 4K.

    Example:
        >>> auto_window_size(1080, 1920)
        128
    """
    check_positive(height, "height", integer=True)
    check_positive(width, "width", integer=True)
    check_positive(patch_size, "patch_size", integer=True)
    factor = max(2, int(round(min(height, width) / (8.0 * patch_size))))
    return factor * patch_size


@dataclass(frozen=True)
class PyramidConfig:
    """How the search levels are built (see the module docstring); shared by every entry point.

    Args:
        patch_size: fine patch side, or ``(fine, coarse)``.
        levels: number of levels (1: the fine level only).
        window_size: coarsest window in image pixels; ``None`` chooses it from the image size.
        margin: patch border (patch pixels) where a peak is not trusted (at most ``patch_size // 2 - 1``).
        antialias: box-filter the image for coarse levels.
        padding_mode: ``"border"`` or ``"zeros"``.
    """

    patch_size: PatchSize = 32
    levels: int = 2
    window_size: Optional[int] = None
    margin: int = 4
    antialias: bool = True
    padding_mode: str = "border"
    _sizes: tuple[int, int] = field(init=False, repr=False, compare=False, default=(0, 0))

    def __post_init__(self) -> None:
        object.__setattr__(self, "_sizes", _split_patch_size(self.patch_size))
        check_positive(self.levels, "levels", integer=True)
        if self.window_size is not None:
            check_positive(self.window_size, "window_size", integer=True)
        check_positive(self.margin, "margin", integer=True, allow_zero=True)
        check_choice(self.padding_mode, "padding_mode", PADDING_MODES)
        if self.levels > 1 and self.window_size is not None and self.window_size < self._sizes[1]:
            raise ValueRangeError(
                f"window_size must be >= the coarse patch size ({self._sizes[1]}), got {self.window_size}"
            )

    @property
    def fine_patch_size(self) -> int:
        return self._sizes[0]

    @property
    def coarse_patch_size(self) -> int:
        return self._sizes[1]

    def margin_for(self, patch_size: int) -> int:
        """The untrusted border of a level with ``patch_size`` patches: ``margin``, less for small patches so
        that they keep a trusted centre."""
        return min(self.margin, patch_size // 2 - 1)


def build_pyramid(image_size: tuple[int, int], config: PyramidConfig) -> SearchPyramid:
    """The search levels of ``config`` for images of ``image_size`` ``(height, width)``.

    The coarsest level covers ``window_size`` pixels (or :func:`auto_window_size`); with more than two
    levels the scales between it and 1 are spaced geometrically. When the window is not larger than the
    coarse patch, only the fine level is built.

    Example:
        >>> [lv.scale for lv in build_pyramid((1080, 1920), PyramidConfig(levels=3, window_size=256)).levels]
        [8.0, 2.8284271247461903, 1.0]
    """
    if not isinstance(config, PyramidConfig):
        raise DTypeError(f"config must be a PyramidConfig (or MatchConfig), got {type(config).__name__}")
    if not isinstance(image_size, (tuple, list)) or len(image_size) != 2:
        raise ShapeError(f"image_size must be (height, width), got {image_size!r}")
    for name, side in zip(("image_size height", "image_size width"), image_size):
        check_positive(side, name, integer=True)
    fine_p, coarse_p = config.fine_patch_size, config.coarse_patch_size

    def level(patch_size: int, scale: float) -> SearchLevel:
        return SearchLevel(patch_size, scale, config.margin_for(patch_size), config.antialias, config.padding_mode)

    fine = level(fine_p, 1.0)
    if config.levels == 1:
        return SearchPyramid((fine,))
    h, w = image_size
    window = config.window_size if config.window_size is not None else auto_window_size(h, w, coarse_p)
    top = window / coarse_p
    if top <= 1.0:
        return SearchPyramid((fine,))
    n = config.levels - 1
    scales = [top ** ((n - i) / n) for i in range(n)]  # coarsest first, all > 1
    coarse = tuple(level(coarse_p, float(s)) for s in scales)
    return SearchPyramid(coarse + (fine,))
