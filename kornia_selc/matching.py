"""LocalMatcher: find each keypoint of image 0 inside a patch of image 1 (paper Sec. III-C, Eq. 1).

The building blocks are public and shared with the losses and the tracker:
:func:`sample_descriptors` (bilinear keypoint descriptor from a dense map), :func:`similarity_map` (Eq. 1),
:func:`find_peaks` (arg-max, NMS and the second peak) and :func:`match_dense` (the whole step on dense maps).
"""

from __future__ import annotations

from typing import Callable, Optional, cast

import kornia.color
import torch
import torch.nn.functional as F
from torch import nn

from ._checks import (
    check_descriptor_maps,
    check_image,
    check_keypoints,
    check_odd_positive,
    check_positive,
    check_same_device,
    check_tensor,
)
from .errors import ShapeError, ValueRangeError
from .patches import extract_patches, image_to_patch, patch_to_image
from .refine import quadratic_refine, soft_argmax_refine

__all__ = [
    "LocalMatcher",
    "find_peaks",
    "local_match",
    "match_dense",
    "sample_descriptors",
    "similarity_map",
]

Descriptor = Callable[[torch.Tensor], torch.Tensor]


def sample_descriptors(dense: torch.Tensor, points: torch.Tensor, normalize: bool = True) -> torch.Tensor:
    """Bilinearly sample one descriptor per map at a sub-pixel position (differentiable in both inputs).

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
    gx = (2.0 * points[:, 0] + 1.0) / w - 1.0
    gy = (2.0 * points[:, 1] + 1.0) / h - 1.0
    grid = torch.stack([gx, gy], dim=-1).to(dense.dtype).view(m, 1, 1, 2)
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
    return torch.einsum("mdhw,md->mhw", dense, descriptors)


def find_peaks(
    similarity: torch.Tensor, nms_radius: int = 2
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Highest peak of each map and the highest value outside its NMS neighbourhood.

    Args:
        similarity: maps :math:`(M,H,W)`.
        nms_radius: Chebyshev radius (pixels) suppressed around the first peak before the second is taken.

    Returns:
        ``(peak_xy (M,2) long, peak (M,), second (M,))``; ``second`` is ``-inf`` where nothing is left.

    Example:
        >>> sim = torch.zeros(1, 7, 7)
        >>> sim[0, 1, 2], sim[0, 5, 5] = 1.0, 0.5
        >>> find_peaks(sim, nms_radius=1)
        (tensor([[2, 1]]), tensor([1.]), tensor([0.5000]))
    """
    similarity = check_tensor(similarity, "similarity")
    if similarity.dim() != 3:
        raise ShapeError(f"similarity must have shape (M,H,W), got {tuple(similarity.shape)}")
    check_positive(nms_radius, "nms_radius", integer=True, allow_zero=True)
    m, h, w = similarity.shape
    flat = similarity.reshape(m, h * w)
    if m == 0:
        empty = similarity.new_zeros((0,))
        return torch.zeros((0, 2), dtype=torch.long, device=similarity.device), empty, empty
    peak, idx = flat.max(dim=1)
    py, px = idx // w, idx % w
    ys = torch.arange(h, device=similarity.device).view(1, h, 1)
    xs = torch.arange(w, device=similarity.device).view(1, 1, w)
    near = ((ys - py.view(m, 1, 1)).abs() <= nms_radius) & ((xs - px.view(m, 1, 1)).abs() <= nms_radius)
    second = similarity.masked_fill(near, float("-inf")).reshape(m, h * w).amax(dim=1)
    return torch.stack([px, py], dim=-1), peak, second


SUBPIXEL_MODES = ("soft", "quadratic")


def _check_subpixel(subpixel: str) -> None:
    if subpixel not in SUBPIXEL_MODES:
        raise ValueRangeError(f"subpixel must be one of {SUBPIXEL_MODES}, got {subpixel!r}")


def _refine(sim: torch.Tensor, subpixel: str, window: Optional[int], temperature: float) -> torch.Tensor:
    if subpixel == "quadratic":
        return quadratic_refine(sim)
    return cast(torch.Tensor, soft_argmax_refine(sim, window, temperature))


def match_dense(
    dense0: torch.Tensor,
    dense1: torch.Tensor,
    points0: torch.Tensor,
    temperature: float = 0.02,
    refine_window: Optional[int] = 5,
    nms_radius: int = 2,
    mutual: bool = True,
    subpixel: str = "soft",
) -> dict[str, torch.Tensor]:
    """Match one point per dense map pair: sample, correlate (Eq. 1), peak, refine, and check back.

    Args:
        dense0: maps of the source patches :math:`(M,D,H,W)`.
        dense1: maps of the target patches :math:`(M,D,H,W)`.
        points0: source positions in ``dense0`` pixels :math:`(M,2)`.
        temperature: soft-argmax temperature.
        refine_window: soft-argmax window (odd) or ``None`` for the whole map.
        nms_radius: radius suppressed before taking the second peak.
        mutual: also match back from ``dense1`` to ``dense0``.
        subpixel: ``"soft"`` (:func:`~kornia_selc.soft_argmax_refine`, what training uses) or ``"quadratic"``
            (:func:`~kornia_selc.quadratic_refine`, a parabola through the peak).

    Returns:
        dict with ``points1 (M,2)`` (``dense1`` pixels), ``similarity (M,H,W)``, ``confidence (M,)`` (peak
        similarity), ``margin (M,)`` (peak minus the second peak) and, with ``mutual``, ``points0_back (M,2)``
        (``dense0`` pixels).

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 16, 12, 12), dim=1)
        >>> out = match_dense(dense, dense, torch.tensor([[3.0, 4.0], [7.0, 8.0]]), temperature=0.001)
        >>> torch.allclose(out["points1"], torch.tensor([[3.0, 4.0], [7.0, 8.0]]), atol=1e-3)
        True
    """
    dense0 = check_descriptor_maps(dense0, "dense0")
    dense1 = check_descriptor_maps(dense1, "dense1")
    _check_subpixel(subpixel)
    if dense0.shape[:2] != dense1.shape[:2]:
        raise ShapeError(
            f"dense0 {tuple(dense0.shape)} and dense1 {tuple(dense1.shape)} must agree in M and D"
        )
    desc0 = sample_descriptors(dense0, points0)
    sim = similarity_map(dense1, desc0)
    _, peak, second = find_peaks(sim.detach(), nms_radius)
    points1 = _refine(sim, subpixel, refine_window, temperature)
    margin = torch.where(torch.isfinite(second), peak - second, peak - peak.new_tensor(-1.0))
    out = {"points1": points1, "similarity": sim, "confidence": peak, "margin": margin}
    if mutual:
        desc1 = sample_descriptors(dense1, points1)
        out["points0_back"] = _refine(similarity_map(dense0, desc1), subpixel, refine_window, temperature)
    return out


def _inside(points: torch.Tensor, height: int, width: int) -> torch.Tensor:
    x, y = points[..., 0], points[..., 1]
    return (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1) & torch.isfinite(points).all(dim=-1)


def _descriptor_channels(descriptor: Descriptor) -> Optional[int]:
    return getattr(descriptor, "in_channels", None)


def _to_channels(image: torch.Tensor, channels: Optional[int], name: str) -> torch.Tensor:
    if channels is None or image.shape[1] == channels:
        return image
    if channels == 1 and image.shape[1] == 3:
        return kornia.color.rgb_to_grayscale(image)
    if channels == 3 and image.shape[1] == 1:
        return image.expand(-1, 3, -1, -1)
    raise ShapeError(f"{name} has {image.shape[1]} channels but the descriptor takes {channels}")


def _match_level(
    image0: torch.Tensor,
    image1: torch.Tensor,
    keypoints0: torch.Tensor,
    centers1: torch.Tensor,
    descriptor: Descriptor,
    patch_size: int,
    scale: float,
    temperature: float,
    refine_window: Optional[int],
    nms_radius: int,
    subpixel: str,
    mutual: bool,
) -> dict[str, torch.Tensor]:
    b, n = keypoints0.shape[:2]
    patches0 = extract_patches(image0, keypoints0, patch_size, scale=scale)
    patches1 = extract_patches(image1, centers1, patch_size, scale=scale)
    dense0 = descriptor(patches0.flatten(0, 1))
    dense1 = descriptor(patches1.flatten(0, 1))
    points0 = image_to_patch(keypoints0, keypoints0, patch_size, scale).reshape(b * n, 2)
    res = match_dense(dense0, dense1, points0, temperature, refine_window, nms_radius, mutual, subpixel)
    out = {
        "keypoints1": patch_to_image(res["points1"].view(b, n, 2), centers1, patch_size, scale),
        "confidence": res["confidence"].view(b, n),
        "margin": res["margin"].view(b, n),
    }
    if mutual:
        out["keypoints0_back"] = patch_to_image(
            res["points0_back"].view(b, n, 2), keypoints0, patch_size, scale
        )
    return out


def local_match(
    image0: torch.Tensor,
    image1: torch.Tensor,
    keypoints0: torch.Tensor,
    descriptor: Descriptor,
    keypoints1_init: Optional[torch.Tensor] = None,
    patch_size: int = 32,
    window_size: Optional[int] = None,
    temperature: float = 0.02,
    refine_window: Optional[int] = 5,
    nms_radius: int = 2,
    mutual_check: bool = True,
    mutual_threshold: float = 1.0,
    min_confidence: float = 0.0,
    subpixel: str = "soft",
    iterations: int = 1,
) -> dict[str, torch.Tensor]:
    r"""Find each keypoint of ``image0`` in ``image1`` by matching patches (paper Sec. III, Eq. 1).

    For each keypoint a patch is cut around it in ``image0`` and around its initial guess (default: the same
    position) in ``image1``; both go through ``descriptor``; the keypoint's descriptor is sampled from the
    first map at its sub-pixel position and correlated with the second map; the peak is refined to
    sub-pixel precision by :func:`~kornia_selc.soft_argmax_refine`. With ``window_size`` a coarse level
    covering ``window_size`` pixels (anti-aliased, resampled to ``patch_size``) runs first and the fine level
    at full resolution is centred on its estimate. The mutual check matches the found point back into the
    source patch and requires it to land within ``mutual_threshold`` image pixels of the keypoint.

    Args:
        image0: source images :math:`(B,C,H,W)` in [0, 1].
        image1: target images :math:`(B,C,H',W')` in [0, 1].
        keypoints0: keypoints in ``image0`` :math:`(B,N,2)`, (x, y) pixels.
        descriptor: a module mapping patches :math:`(M,C,P,P)` to dense maps :math:`(M,D,P,P)`, such as
            :class:`~kornia_selc.SELCDescriptor`. RGB images are converted to gray for a 1-channel one.
        keypoints1_init: initial guesses in ``image1`` :math:`(B,N,2)` (e.g. a motion prior).
        patch_size: side ``P`` of the patches.
        window_size: side of the coarse search window in pixels (``None``: single level).
        temperature: soft-argmax temperature.
        refine_window: soft-argmax window.
        nms_radius: neighbourhood excluded when taking the second peak.
        mutual_check: run the back-match check.
        mutual_threshold: maximum back-match error in pixels.
        min_confidence: a valid match needs a peak similarity above this (a flat patch has none).
        subpixel: ``"soft"`` (soft-argmax, default) or ``"quadratic"`` (parabola fit) peak refinement.
        iterations: fine-level passes; each later pass re-centres the target patch on the previous estimate
            (like Lucas-Kanade iterations), which removes most of the sub-pixel bias of the peak estimate.

    Returns:
        dict with ``keypoints1 (B,N,2)``, ``confidence (B,N)`` (peak similarity), ``margin (B,N)`` (peak minus
        second peak), ``valid (B,N)`` bool and, with ``mutual_check``, ``mutual_error (B,N)`` in pixels.
        Keypoints outside ``image0``, or matched outside ``image1``, are marked invalid.

    Example:
        >>> img = torch.rand(1, 1, 64, 64)
        >>> net = SELCDescriptor().eval()
        >>> out = local_match(img, img, torch.tensor([[[20.0, 30.0]]]), net)
        >>> sorted(out)
        ['confidence', 'keypoints1', 'margin', 'mutual_error', 'valid']
    """
    image0 = check_image(image0, "image0")
    image1 = check_image(image1, "image1")
    if image0.shape[:2] != image1.shape[:2]:
        raise ShapeError(
            f"image0 {tuple(image0.shape)} and image1 {tuple(image1.shape)} must agree in B and C"
        )
    keypoints0 = check_keypoints(keypoints0, "keypoints0", batch=image0.shape[0])
    check_same_device(("image0", image0), ("image1", image1), ("keypoints0", keypoints0))
    check_positive(patch_size, "patch_size", integer=True)
    if patch_size < 8:
        raise ValueRangeError(f"patch_size must be >= 8, got {patch_size}")
    if window_size is not None:
        check_positive(window_size, "window_size", integer=True)
        if window_size < patch_size:
            raise ValueRangeError(f"window_size must be >= patch_size ({patch_size}), got {window_size}")
    if refine_window is not None:
        check_odd_positive(refine_window, "refine_window")
    check_positive(mutual_threshold, "mutual_threshold")
    _check_subpixel(subpixel)
    check_positive(iterations, "iterations", integer=True)
    channels = _descriptor_channels(descriptor)
    image0 = _to_channels(image0, channels, "image0")
    image1 = _to_channels(image1, channels, "image1")
    keypoints0 = keypoints0.to(image0.dtype)
    if keypoints1_init is None:
        centers = keypoints0.detach()
    else:
        centers = check_keypoints(
            keypoints1_init, "keypoints1_init", batch=keypoints0.shape[0], num=keypoints0.shape[1]
        ).to(image0.dtype)
        check_same_device(("keypoints0", keypoints0), ("keypoints1_init", centers))
    b, n = keypoints0.shape[:2]
    if n == 0:
        empty = image0.new_zeros((b, 0))
        out = {
            "keypoints1": image0.new_zeros((b, 0, 2)),
            "confidence": empty,
            "margin": empty.clone(),
            "valid": torch.zeros((b, 0), dtype=torch.bool, device=image0.device),
        }
        if mutual_check:
            out["mutual_error"] = empty.clone()
        return out
    args = (temperature, refine_window, nms_radius, subpixel)
    if window_size is not None and window_size > patch_size:
        coarse = _match_level(
            image0,
            image1,
            keypoints0,
            centers,
            descriptor,
            patch_size,
            window_size / patch_size,
            *args,
            False,
        )
        centers = coarse["keypoints1"].detach()
    for it in range(iterations):
        last = it == iterations - 1
        res = _match_level(
            image0, image1, keypoints0, centers, descriptor, patch_size, 1.0, *args, mutual_check and last
        )
        centers = res["keypoints1"].detach()
    h0, w0 = image0.shape[-2:]
    h1, w1 = image1.shape[-2:]
    valid = _inside(keypoints0, h0, w0) & _inside(res["keypoints1"], h1, w1)
    valid = valid & (res["confidence"] > min_confidence)
    out = {"keypoints1": res["keypoints1"], "confidence": res["confidence"], "margin": res["margin"]}
    if mutual_check:
        err = (res.pop("keypoints0_back") - keypoints0).norm(dim=-1)
        valid = valid & (err <= mutual_threshold)
        out["mutual_error"] = err
    out["valid"] = valid
    return out


class LocalMatcher(nn.Module):
    r"""Patch-based keypoint matcher; module form of :func:`local_match`.

    Args:
        descriptor: dense descriptor module (default: :class:`~kornia_selc.SELCDescriptor` with its shipped
            weights via ``from_pretrained()``, or random weights with ``pretrained=False``).
        patch_size: patch side ``P`` (default 32).
        window_size: coarse search window for the 2-level pyramid (``None``: single level).
        temperature: soft-argmax temperature.
        refine_window: soft-argmax window.
        nms_radius: neighbourhood excluded when taking the second peak.
        mutual_check: run the back-match check.
        mutual_threshold: maximum back-match error in pixels.
        min_confidence: minimum peak similarity.
        subpixel: ``"soft"`` or ``"quadratic"`` peak refinement.
        iterations: fine-level passes (re-centred on the previous estimate).
        pretrained: load the shipped weights when ``descriptor`` is not given.

    Shape:
        - image0, image1: :math:`(B,C,H,W)`
        - keypoints0, keypoints1_init: :math:`(B,N,2)`
        - output: dict with ``keypoints1 (B,N,2)``, ``confidence (B,N)``, ``margin (B,N)``, ``valid (B,N)``,
          ``mutual_error (B,N)``

    Example:
        >>> matcher = LocalMatcher(SELCDescriptor(), patch_size=16, window_size=48).eval()
        >>> out = matcher(torch.rand(1, 1, 64, 64), torch.rand(1, 1, 64, 64), torch.rand(1, 7, 2) * 63)
        >>> out["keypoints1"].shape, out["valid"].dtype
        (torch.Size([1, 7, 2]), torch.bool)
    """

    def __init__(
        self,
        descriptor: Optional[nn.Module] = None,
        patch_size: int = 32,
        window_size: Optional[int] = None,
        temperature: float = 0.02,
        refine_window: Optional[int] = 5,
        nms_radius: int = 2,
        mutual_check: bool = True,
        mutual_threshold: float = 1.0,
        min_confidence: float = 0.0,
        subpixel: str = "soft",
        iterations: int = 1,
        pretrained: bool = True,
    ) -> None:
        super().__init__()
        if descriptor is None:
            from .descriptor import SELCDescriptor

            descriptor = SELCDescriptor.from_pretrained() if pretrained else SELCDescriptor()
        self.descriptor = descriptor
        self.patch_size = patch_size
        self.window_size = window_size
        self.temperature = temperature
        self.refine_window = refine_window
        self.nms_radius = nms_radius
        self.mutual_check = mutual_check
        self.mutual_threshold = mutual_threshold
        self.min_confidence = min_confidence
        _check_subpixel(subpixel)
        self.subpixel = subpixel
        check_positive(iterations, "iterations", integer=True)
        self.iterations = iterations

    def forward(
        self,
        image0: torch.Tensor,
        image1: torch.Tensor,
        keypoints0: torch.Tensor,
        keypoints1_init: Optional[torch.Tensor] = None,
    ) -> dict[str, torch.Tensor]:
        return local_match(
            image0,
            image1,
            keypoints0,
            self.descriptor,
            keypoints1_init,
            self.patch_size,
            self.window_size,
            self.temperature,
            self.refine_window,
            self.nms_radius,
            self.mutual_check,
            self.mutual_threshold,
            self.min_confidence,
            self.subpixel,
            self.iterations,
        )
