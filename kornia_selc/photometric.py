"""A final photometric step: Gauss-Newton on normalised intensities around a descriptor match.

The descriptor finds the right place robustly (blur, noise, lighting), to a few tenths of a pixel; a few
Lucas-Kanade iterations on a small window around it then reach Lucas-Kanade's precision, a few hundredths of
a pixel on clean frames. Both windows are normalised (zero mean, unit variance) at every iteration, so a
gain and offset change between the images does not bias the step (a zero-mean normalised cross-correlation
form of Lucas-Kanade). The refined position is kept only where the step is trustworthy: the iterations stay
within ``max_shift`` pixels of the start, the window has texture in both directions, and the final
normalised cross-correlation reaches ``min_ncc``; elsewhere the descriptor's position stays.

Example:
    >>> import numpy as np, skimage.data
    >>> image = torch.from_numpy(skimage.data.camera()).float()[None, None] / 255
    >>> moved = torch.roll(image, shifts=(1, 2), dims=(2, 3))
    >>> points0 = torch.tensor([[[300.0, 200.0], [100.0, 400.0]]])
    >>> template = sample_windows(image, points0, 13)
    >>> out = photometric_refine(moved, points0 + torch.tensor([2.3, 0.8]), template)
    >>> (out["points"] - points0 - torch.tensor([2.0, 1.0])).abs().max() < 0.05, bool(out["accepted"].all())
    (tensor(True), True)
"""

from __future__ import annotations

import torch

from ._checks import check_image, check_keypoints, check_odd_positive, check_positive, check_same_device
from ._graph import backend_call
from .errors import ShapeError
from .frames import to_channels
from .patches import _gather_patches

__all__ = ["photometric_refine", "run_photometric", "sample_windows"]


#: Bound of a window's whole-pixel corner (2**24, exact in float32): far beyond any image's edge.
_FAR = float(2**24)


def sample_windows(image: torch.Tensor, points: torch.Tensor, size: int) -> torch.Tensor:
    """Bilinear ``size x size`` windows of a 1-channel ``image (B,1,H,W)`` centred at ``points (B,N,2)``.

    Pixels outside the image repeat the border. Returns :math:`(B,N,S,S)`. An odd window is the patch of
    :func:`~kornia_selc.extract_patches` (its bilinear sampling, without the input checks); an even one is
    centred between pixels, so it is that patch half a pixel further on.

    A window's pixels lie whole pixels apart, so they share one sub-pixel fraction: each window is read as the
    ``(S+1) x (S+1)`` block of whole pixels under it (border indices repeated) blended with the four weights
    of that fraction, the values of bilinear sampling at a fraction of ``grid_sample``'s cost per pixel.
    Differentiable in the image and the points.

    Example:
        >>> sample_windows(torch.rand(1, 1, 20, 20), torch.tensor([[[5.0, 6.0]]]), 3).shape
        torch.Size([1, 1, 3, 3])
    """
    size = int(size)
    dtype = torch.promote_types(image.dtype, torch.float32)
    first = points.to(dtype) + (0.0 if size % 2 else 0.5) - float(size // 2)  # each window's first pixel
    corner = torch.floor(first)
    frac = first - corner  # (B,N,2), the same for every pixel of a window
    # the whole-pixel corner, finite and bounded so that the integer indices cannot overflow (a NaN point
    # gives a NaN window through its fraction)
    corner = torch.nan_to_num(corner, nan=0.0).clamp(-_FAR, _FAR).long()
    side = size + 1  # the block under the window, border pixels repeated: a patch at whole pixels
    block = _gather_patches(image.to(dtype), corner + side // 2, side, "border")[:, :, 0]  # (B,N,S+1,S+1)
    fx, fy = frac[..., 0, None, None], frac[..., 1, None, None]
    top = block[..., :-1, :-1] * (1.0 - fx) + block[..., :-1, 1:] * fx
    bottom = block[..., 1:, :-1] * (1.0 - fx) + block[..., 1:, 1:] * fx
    return (top * (1.0 - fy) + bottom * fy).to(image.dtype)


def _normalise(window: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    mean = window.mean(dim=(-2, -1), keepdim=True)
    centred = window - mean
    std = centred.square().mean(dim=(-2, -1), keepdim=True).sqrt()
    return centred / std.clamp_min(1e-6), std


def photometric_refine(
    image: torch.Tensor,
    points: torch.Tensor,
    template: torch.Tensor,
    iterations: int = 5,
    min_ncc: float = 0.8,
    max_shift: float = 1.0,
) -> dict[str, torch.Tensor]:
    """Refine ``points`` of ``image`` photometrically towards their source windows ``template``.

    Args:
        image: target images :math:`(B,C,H,W)` in [0, 1] (RGB is turned to gray).
        points: starting positions in ``image`` :math:`(B,N,2)` (e.g. descriptor matches).
        template: the source windows :math:`(B,N,S,S)`, ``S`` odd: :func:`sample_windows` of the source
            image at the source points, or a track's windows from the frame it was detected in.
        iterations: Gauss-Newton iterations.
        min_ncc: smallest final normalised cross-correlation of a kept refinement.
        max_shift: largest distance in pixels a kept refinement moves from ``points``.

    Returns:
        dict with ``points (B,N,2)`` (refined where accepted, else as given), ``ncc (B,N)`` (of the refined
        windows) and ``accepted (B,N)`` bool.
    """
    image = check_image(image, "image")
    points = check_keypoints(points, "points", batch=image.shape[0])
    check_same_device(("image", image), ("points", points))
    check_positive(iterations, "iterations", integer=True)
    check_positive(max_shift, "max_shift")
    b, n = points.shape[:2]
    if template.dim() != 4 or template.shape[:2] != (b, n) or template.shape[-1] != template.shape[-2]:
        raise ShapeError(f"template must have shape ({b},{n},S,S), got {tuple(template.shape)}")
    check_odd_positive(int(template.shape[-1]), "template side")
    if n == 0:
        return {"points": points, "ncc": points.new_zeros((b, 0)), "accepted": torch.zeros((b, 0), dtype=torch.bool)}
    window = int(template.shape[-1])
    dtype = torch.promote_types(image.dtype, torch.float32)
    start = points.to(dtype)
    gray = to_channels(image, 1, "image").to(dtype)
    t_hat, t_std = _normalise(template.to(dtype))
    p = start.clone()
    for _ in range(int(iterations)):
        big = sample_windows(gray, p, window + 2)  # one pixel more on each side for the gradients
        inner = big[..., 1:-1, 1:-1]
        gx = 0.5 * (big[..., 1:-1, 2:] - big[..., 1:-1, :-2])
        gy = 0.5 * (big[..., 2:, 1:-1] - big[..., :-2, 1:-1])
        i_hat, i_std = _normalise(inner)
        scale = 1.0 / i_std.clamp_min(1e-6)
        jx, jy, r = gx * scale, gy * scale, i_hat - t_hat
        a, c, d = (jx * jx).sum((-2, -1)), (jx * jy).sum((-2, -1)), (jy * jy).sum((-2, -1))
        ex, ey = (jx * r).sum((-2, -1)), (jy * r).sum((-2, -1))
        det = a * d - c * c
        safe = det > 1e-9 * (a + d).clamp_min(1e-12) ** 2
        det = torch.where(safe, det, torch.ones_like(det))
        step = -torch.stack([(d * ex - c * ey) / det, (a * ey - c * ex) / det], dim=-1)
        step = torch.where(safe[..., None], step, torch.zeros_like(step))
        p = p + step.clamp(-0.5, 0.5)
    i_hat, i_std = _normalise(sample_windows(gray, p, window))
    ncc = (i_hat * t_hat).mean(dim=(-2, -1))
    textured = (t_std[..., 0, 0] > 1e-3) & (i_std[..., 0, 0] > 1e-3)
    accepted = textured & (ncc >= min_ncc) & ((p - start).norm(dim=-1) <= max_shift) & torch.isfinite(p).all(-1)
    refined = torch.where(accepted[..., None], p, start).to(points.dtype)
    return {"points": refined, "ncc": ncc.to(points.dtype), "accepted": accepted}


def run_photometric(
    backend: object,
    image: torch.Tensor,
    points: torch.Tensor,
    template: torch.Tensor,
    iterations: int = 5,
    min_ncc: float = 0.8,
    max_shift: float = 1.0,
) -> dict[str, torch.Tensor]:
    """:func:`photometric_refine` in ``backend`` where that runs it itself (a descriptor backend with
    ``backend="onnxruntime"``: the iterations in one call, one graph for every image size), else in torch
    (``backend=None``: in torch). The same results, to ONNX Runtime's rounding.

    Example:
        >>> image = torch.rand(1, 1, 40, 40)
        >>> points = torch.tensor([[[20.0, 18.0]]])
        >>> out = run_photometric(None, image, points, sample_windows(image, points, 9))
        >>> out["points"].shape, bool(out["accepted"][0, 0])
        (torch.Size([1, 1, 2]), True)
    """
    out = backend_call(backend, "refine_photometric", image, points, template, iterations, min_ncc, max_shift)
    return out if out is not None else photometric_refine(image, points, template, iterations, min_ncc, max_shift)
