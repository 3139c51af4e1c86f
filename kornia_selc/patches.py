"""Differentiable square crops around keypoints, and the maps between patch and image pixels.

A patch of size ``P`` extracted at ``center`` with ``scale`` ``s`` covers image pixels
``center + (u - P // 2) * s`` for patch pixels ``u = 0 .. P-1`` (x and y alike): the centre falls on patch
pixel ``P // 2`` (16 for ``P = 32``), so a patch around an integer keypoint reads image pixels exactly.
Pixel centres sit at integer coordinates, as everywhere in kornia. With ``scale > 1`` (the coarse level of
the pyramid) the image is first box-filtered by ``floor(scale)`` so the resampled patch is anti-aliased.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ._checks import (
    check_bool,
    check_choice,
    check_floating,
    check_image,
    check_keypoints,
    check_positive,
    check_range,
    check_same_device,
    check_tensor,
    checks_enabled,
)
from ._compiled import inference_loops
from ._graph import eager_cache, in_graph
from .errors import ShapeError, ValueRangeError

__all__ = [
    "PADDING_MODES",
    "PatchExtractor",
    "antialias_downsample",
    "extract_patches",
    "image_to_patch",
    "level_coordinates",
    "patch_texture",
    "patch_to_image",
]

#: How pixels outside the image read: the nearest border pixel, or zero.
PADDING_MODES = ("border", "zeros")

#: Largest patch side :func:`extract_patches` cuts.
MAX_PATCH_SIZE = 4096


def patch_to_image(points: torch.Tensor, centers: torch.Tensor, patch_size: int, scale: float = 1.0) -> torch.Tensor:
    """Map patch pixel coordinates to image pixel coordinates.

    Args:
        points: positions inside the patches, ``(..., 2)`` as (x, y) patch pixels.
        centers: image positions of the patch centres, broadcastable to ``points``.
        patch_size: side ``P`` of the patches.
        scale: image pixels per patch pixel.

    Returns:
        image pixel coordinates, same shape as ``points``.

    Raises:
        ValueRangeError: ``patch_size`` or ``scale`` is not a finite positive number.

    Example:
        >>> patch_to_image(torch.tensor([[16.0, 16.0]]), torch.tensor([[100.0, 50.0]]), 32)
        tensor([[100.,  50.]])
    """
    _check_mapping(points, centers, patch_size, scale)
    return _patch_to_image(points, centers, patch_size, scale)


def _check_mapping(points: object, centers: object, patch_size: object, scale: object) -> None:
    if not checks_enabled():
        return
    shapes = []
    for name, value in (("points", points), ("centers", centers)):
        tensor = check_tensor(value, name)
        check_floating(tensor, name)
        if tensor.shape[-1:] != (2,):
            raise ShapeError(f"{name} must have shape (..., 2) (x, y), got {tuple(tensor.shape)}")
        shapes.append(tensor.shape)
    try:
        torch.broadcast_shapes(*shapes)
    except RuntimeError as exc:
        raise ShapeError(f"centers {tuple(shapes[1])} must broadcast to points {tuple(shapes[0])}") from exc
    check_positive(patch_size, "patch_size", integer=True)
    check_positive(scale, "scale")


def _patch_to_image(points: torch.Tensor, centers: torch.Tensor, patch_size: int, scale: float) -> torch.Tensor:
    """:func:`patch_to_image` on checked arguments (the search levels check theirs once, when made)."""
    return centers + (points - float(patch_size // 2)) * scale


def _image_to_patch(points: torch.Tensor, centers: torch.Tensor, patch_size: int, scale: float) -> torch.Tensor:
    """:func:`image_to_patch` on checked arguments."""
    return (points - centers) / scale + float(patch_size // 2)


def image_to_patch(points: torch.Tensor, centers: torch.Tensor, patch_size: int, scale: float = 1.0) -> torch.Tensor:
    """Map image pixel coordinates to patch pixel coordinates (inverse of :func:`patch_to_image`).

    Example:
        >>> image_to_patch(torch.tensor([[101.0, 50.5]]), torch.tensor([[100.0, 50.0]]), 32)
        tensor([[17.0000, 16.5000]])
    """
    _check_mapping(points, centers, patch_size, scale)
    return _image_to_patch(points, centers, patch_size, scale)


def patch_texture(patches: torch.Tensor) -> torch.Tensor:
    """How much texture each patch has: the standard deviation of its values, ``(..., C, P, P)`` -> ``(...)``.

    A flat patch (sky, a wall, a black or saturated frame) has none, and any match of it is a guess.

    Example:
        >>> patch_texture(torch.stack([torch.zeros(1, 8, 8), torch.eye(8)[None]])).round(decimals=3)
        tensor([0.0000, 0.3330])
    """
    values = patches.flatten(-3).to(torch.promote_types(patches.dtype, torch.float32))
    # two passes in plain reductions: several times faster on the CPU than ``Tensor.std`` for a few hundred
    # patches (80 against 750 us for 125 of 32x32 pixels), the same value to float32 rounding
    centred = values - values.mean(dim=-1, keepdim=True)
    return (centred * centred).sum(dim=-1).div(values.shape[-1] - 1).sqrt().to(patches.dtype)


def _box_factor(scale: float) -> int:
    """Box-filter factor ``k = floor(scale)`` (at least 1) that anti-aliases sampling at ``scale`` image pixels
    per patch pixel; a scale a rounding error short of an integer counts as that integer.

    Example:
        >>> _box_factor(1.5), _box_factor(2.0), _box_factor(2.9999999), _box_factor(4.0)
        (1, 2, 3, 4)
    """
    return max(1, int(math.floor(scale + 1e-6)))


def antialias_downsample(image: torch.Tensor, scale: float) -> tuple[torch.Tensor, int]:
    """Box-filter and subsample ``image`` by ``k = floor(scale)`` so that sampling at ``scale`` does not alias.

    Level pixel ``i`` averages image pixels ``k*i .. k*i + k - 1``; address it with
    ``x_level = (x - (k - 1) / 2) / k``.

    Returns:
        the filtered image ``(B,C,H//k,W//k)`` and ``k`` (``1`` returns the image itself).
    """
    image = check_image(image)
    check_positive(scale, "scale")
    k = _box_factor(scale)
    if k == 1 or image.shape[-1] < k or image.shape[-2] < k:
        return image, 1
    return _box_mean(image, k), k


#: Smallest image (pixels per plane) whose block means :func:`_box_mean` takes from OpenCV's area resize.
_AREA_RESIZE_PIXELS = 1 << 16


def _box_mean(image: torch.Tensor, k: int) -> torch.Tensor:
    """The means of the ``k x k`` blocks of ``image (B,C,H,W)`` -> ``(B,C,H//k,W//k)``
    (``F.avg_pool2d(image, k, k)``: the last ``H % k`` rows and ``W % k`` columns are left out).

    For a whole frame (a float32 CPU image of at least 65,536 pixels that takes no gradient), OpenCV's area
    resize computes it, which reads the image once: several times faster than ``F.avg_pool2d`` on one thread
    (0.16 against 2.9 ms for a 1280x720 image and ``k = 2``, 0.46 against 1.1 ms for ``k = 4``); the two agree
    to float32 rounding (under 1e-6 for values in [0, 1]). Elsewhere (a batch of small crops, where
    ``F.avg_pool2d`` is as fast or faster; a gradient, another device or dtype, a graph being compiled) it is
    ``F.avg_pool2d``.

    Example:
        >>> _box_mean(torch.arange(16.0).reshape(1, 1, 4, 4), 2)
        tensor([[[[ 2.5000,  4.5000],
                  [10.5000, 12.5000]]]])
    """
    b, c, h, w = image.shape
    hk, wk = h // k, w // k
    if (
        image.device.type != "cpu"
        or image.dtype != torch.float32
        or (image.requires_grad and torch.is_grad_enabled())
        or in_graph()
        or h * w < _AREA_RESIZE_PIXELS
        or hk == 0
        or wk == 0
    ):
        return F.avg_pool2d(image, kernel_size=k, stride=k)
    out = image.new_empty((b, c, hk, wk))
    for i in range(b):
        for j in range(c):
            plane = image[i, j, : hk * k, : wk * k].detach()
            if plane.stride(-1) != 1:
                plane = plane.contiguous()
            target = out[i, j].numpy()
            means = cv2.resize(plane.numpy(), (wk, hk), dst=target, interpolation=cv2.INTER_AREA)
            if means is not target:  # OpenCV wrote a new array instead of the one it was given
                target[...] = means
    return out


def level_coordinates(points: torch.Tensor, k: int) -> torch.Tensor:
    """Image pixels -> pixels of the image box-filtered by ``k`` (:func:`antialias_downsample`).

    Example:
        >>> level_coordinates(torch.tensor([[1.5, 3.5]]), 2)
        tensor([[0.5000, 1.5000]])
    """
    return (points - (k - 1) / 2.0) / k


def _pixel_to_grid(xy: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Pixel positions ``(..., 2)`` (x, y) -> the normalised grid of :func:`torch.nn.functional.grid_sample`.

    The ``align_corners=False`` convention: the centre of pixel ``i`` of an axis of ``size`` pixels sits at
    ``(2i + 1) / size - 1``, so pixel centre 0 maps to ``1 / size - 1`` and the image edges (``-0.5`` and
    ``size - 0.5``) to -1 and 1; valid for ``size`` 1 too.

    Example:
        >>> _pixel_to_grid(torch.tensor([[0.0, 0.0], [3.0, 1.5], [-0.5, 3.5]]), height=4, width=4)
        tensor([[-0.7500, -0.7500],
                [ 0.7500,  0.0000],
                [-1.0000,  1.0000]])
    """
    gx = (2.0 * xy[..., 0] + 1.0) / width - 1.0
    gy = (2.0 * xy[..., 1] + 1.0) / height - 1.0
    return torch.stack([gx, gy], dim=-1)


def _sample(image: torch.Tensor, xy: torch.Tensor, padding_mode: str) -> torch.Tensor:
    """Bilinearly sample ``image (B,C,H,W)`` at pixel positions ``xy (B,R,S,2)`` -> ``(B,C,R,S)``.

    Half-precision images are sampled in float32: the normalised grid of a wide image loses whole pixels in
    float16 (its spacing is 2 / width).
    """
    h, w = image.shape[-2:]
    compute = torch.float32 if image.dtype in (torch.float16, torch.bfloat16) else image.dtype
    grid = _pixel_to_grid(xy.to(compute), h, w)
    out = F.grid_sample(image.to(compute), grid, mode="bilinear", padding_mode=padding_mode, align_corners=False)
    return out.to(image.dtype)


def _gather_patches(image: torch.Tensor, centers: torch.Tensor, p: int, padding_mode: str) -> torch.Tensor:
    """Patches at integer centres by indexing: exactly what bilinear sampling reads there, several times faster
    (in inference, numba's loop: the same values, several times faster again for a few dozen patches)."""
    if inference_loops(image, others=(centers,)):  # numba's loop (kornia_selc._patches_kernel)
        from ._patches_kernel import gather_patches

        return gather_patches(image, centers, p, padding_mode == "zeros")
    b, n = centers.shape[:2]
    c, h, w = image.shape[1:]
    ramp = torch.arange(p, device=image.device) - p // 2
    xs = centers[..., 0, None] + ramp  # (B,N,P)
    ys = centers[..., 1, None] + ramp
    index = ys.clamp(0, h - 1)[..., :, None] * w + xs.clamp(0, w - 1)[..., None, :]
    flat = image.flatten(2).gather(2, index.reshape(b, 1, n * p * p).expand(b, c, -1))
    patches = flat.reshape(b, c, n, p, p).permute(0, 2, 1, 3, 4)
    if padding_mode == "zeros":
        inside = ((xs >= 0) & (xs < w))[..., None, :] & ((ys >= 0) & (ys < h))[..., :, None]  # (B,N,P,P)
        patches = patches * inside[:, :, None].to(patches.dtype)
    return patches


def extract_patches(
    image: torch.Tensor,
    keypoints: torch.Tensor,
    patch_size: int = 32,
    offsets: Optional[torch.Tensor] = None,
    scale: float = 1.0,
    antialias: bool = True,
    padding_mode: str = "border",
) -> torch.Tensor:
    r"""Crop a square patch around each keypoint, differentiably (bilinear sampling).

    The patch of keypoint ``n`` is centred at ``keypoints[:, n] + offsets[:, n]``, so with an offset the
    keypoint is not at the patch centre; :func:`image_to_patch` gives its position inside the patch. Pixels
    outside the image read as the nearest border pixel (``padding_mode="border"``, the default: a zero
    frame would add a strong static edge that pins matches near the border) or as zeros (``"zeros"``).
    Gradients flow to the image and to the keypoints.

    Args:
        image: images :math:`(B,C,H,W)`, float in [0, 1].
        keypoints: keypoints :math:`(B,N,2)`, (x, y) in pixels.
        patch_size: side ``P`` of the output patches.
        offsets: optional shifts of the patch centres :math:`(B,N,2)` in image pixels.
        scale: image pixels per patch pixel; ``> 1`` crops a larger window (the coarse pyramid level).
        antialias: box-filter the image by ``floor(scale)`` before resampling when ``scale >= 2``.
        padding_mode: ``"border"`` (default) or ``"zeros"``.

    Returns:
        patches :math:`(B,N,C,P,P)`.

    Example:
        >>> img = torch.rand(1, 1, 64, 64)
        >>> kps = torch.tensor([[[10.0, 20.0], [32.5, 40.25]]])
        >>> extract_patches(img, kps, patch_size=16).shape
        torch.Size([1, 2, 1, 16, 16])
    """
    image = check_image(image)
    keypoints = check_keypoints(keypoints, batch=image.shape[0])
    check_range(patch_size, "patch_size", 1, MAX_PATCH_SIZE, integer=True)
    check_positive(scale, "scale")
    check_bool(antialias, "antialias")
    check_choice(padding_mode, "padding_mode", PADDING_MODES)
    check_same_device(("image", image), ("keypoints", keypoints))
    centers = keypoints.to(torch.promote_types(image.dtype, torch.float32))
    if offsets is not None:
        offsets = check_keypoints(offsets, "offsets", batch=keypoints.shape[0], num=keypoints.shape[1])
        centers = centers + offsets.to(centers.dtype)
    b, n = centers.shape[:2]
    c = image.shape[1]
    p = int(patch_size)
    if b * n * c * p * p > _MAX_OUTPUT:
        raise ValueRangeError(
            f"{b}x{n} patches of {c}x{patch_size}x{patch_size} pixels would hold more than {_MAX_OUTPUT:.1e} "
            "values; use a smaller patch_size or fewer keypoints per call"
        )
    if n == 0:
        return image.new_zeros((b, 0, c, p, p))
    if scale == 1.0 and not centers.requires_grad and bool((centers == centers.round()).all()):
        return _chunked(lambda part: _gather_patches(image, part.long(), p, padding_mode), centers, p)
    level, k = antialias_downsample(image, scale) if antialias else (image, 1)
    return _chunked(lambda part: _resample(level, level_coordinates(part, k), p, scale / k, padding_mode), centers, p)


#: Most values one :func:`extract_patches` call returns (2**31: 8 GiB of float32).
_MAX_OUTPUT = 2**31

#: Patch pixels sampled at once: larger requests are cut into groups of keypoints of this size, so that the
#: sampling grids and indices stay small next to the patches themselves.
_CHUNK_PIXELS = 2**22


def _chunked(extract: Callable[[torch.Tensor], torch.Tensor], centers: torch.Tensor, p: int) -> torch.Tensor:
    """``extract(centers)`` on groups of keypoints of at most :data:`_CHUNK_PIXELS` pixels, concatenated."""
    per_chunk = max(1, _CHUNK_PIXELS // (p * p))
    if centers.shape[1] <= per_chunk:
        return extract(centers)
    return torch.cat([extract(part) for part in centers.split(per_chunk, dim=1)], dim=1)


def _resample(level: torch.Tensor, centers: torch.Tensor, p: int, step: float, padding_mode: str) -> torch.Tensor:
    """Bilinear patches ``(B,N,C,P,P)`` of ``level`` around ``centers`` (level pixels), ``step`` apart (in
    inference, for finite centres, numba's loop: the same samples within about 1e-4)."""
    if inference_loops(level, others=(centers,)) and bool(np.isfinite(centers.numpy()).all()):
        from ._patches_kernel import resample_patches

        return resample_patches(level, centers, p, step, padding_mode == "zeros")
    b, n = centers.shape[:2]
    c = level.shape[1]
    ramp = _offsets(p, level.device, centers.dtype) * step
    xs = centers[..., 0, None, None] + ramp.view(1, 1, 1, p)  # (B,N,1,P)
    ys = centers[..., 1, None, None] + ramp.view(1, 1, p, 1)  # (B,N,P,1)
    xy = torch.stack(torch.broadcast_tensors(xs, ys), dim=-1)  # (B,N,P,P,2)
    sampled = _sample(level, xy.reshape(b, n * p, p, 2), padding_mode)  # (B,C,N*P,P)
    return sampled.reshape(b, c, n, p, p).permute(0, 2, 1, 3, 4)


@eager_cache(maxsize=16)
def _offsets(p: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """Offsets ``(P,)`` of a patch's pixels from its centre pixel ``P // 2``: ``-(P // 2) .. P - 1 - P // 2``."""
    with torch.inference_mode(False):  # cached: usable outside inference mode when first made inside it
        return torch.arange(p, device=device, dtype=dtype) - float(p // 2)


class PatchExtractor(nn.Module):
    r"""Module form of :func:`extract_patches`; one level of the patch pyramid.

    Args:
        patch_size: side ``P`` of the output patches (default 32).
        window_size: side ``S`` of the image window the patch covers. ``None`` (default) means ``S = P``
            (full resolution). ``S > P`` gives the anti-aliased coarse level of the 2-level pyramid, e.g.
            ``S = 128`` for 1080p frames.
        padding_mode: ``"border"`` (default) or ``"zeros"``.

    Shape:
        - image: :math:`(B,C,H,W)`
        - keypoints: :math:`(B,N,2)`
        - offsets: :math:`(B,N,2)` (optional)
        - output: :math:`(B,N,C,P,P)`

    Example:
        >>> coarse = PatchExtractor(patch_size=32, window_size=128)
        >>> coarse(torch.rand(2, 1, 240, 320), torch.rand(2, 5, 2) * 200).shape
        torch.Size([2, 5, 1, 32, 32])
        >>> coarse.scale
        4.0
    """

    def __init__(self, patch_size: int = 32, window_size: Optional[int] = None, padding_mode: str = "border") -> None:
        super().__init__()
        check_positive(patch_size, "patch_size", integer=True)
        if window_size is not None:
            check_positive(window_size, "window_size", integer=True)
            if window_size < patch_size:
                raise ShapeError(f"window_size must be >= patch_size ({patch_size}), got {window_size}")
        check_choice(padding_mode, "padding_mode", PADDING_MODES)
        self.patch_size = int(patch_size)
        self.window_size = int(window_size) if window_size is not None else int(patch_size)
        self.padding_mode = padding_mode

    @property
    def scale(self) -> float:
        """Image pixels per patch pixel (``window_size / patch_size``)."""
        return self.window_size / self.patch_size

    def patch_to_image(self, points: torch.Tensor, centers: torch.Tensor) -> torch.Tensor:
        """Patch pixel -> image pixel, for patches of this extractor centred at ``centers``."""
        return _patch_to_image(points, centers, self.patch_size, self.scale)

    def image_to_patch(self, points: torch.Tensor, centers: torch.Tensor) -> torch.Tensor:
        """Image pixel -> patch pixel, for patches of this extractor centred at ``centers``."""
        return _image_to_patch(points, centers, self.patch_size, self.scale)

    def forward(
        self, image: torch.Tensor, keypoints: torch.Tensor, offsets: Optional[torch.Tensor] = None
    ) -> torch.Tensor:
        return extract_patches(image, keypoints, self.patch_size, offsets, self.scale, padding_mode=self.padding_mode)

    def extra_repr(self) -> str:
        return f"patch_size={self.patch_size}, window_size={self.window_size}, padding_mode={self.padding_mode!r}"
