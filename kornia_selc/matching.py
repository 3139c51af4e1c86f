"""LocalMatcher: find each keypoint of image 0 inside a patch of image 1 (paper Sec. III-C, Eq. 1).

The building blocks are public and shared with the losses and the tracker: :func:`sample_descriptors` and
:func:`similarity_map` (Eq. 1, in :mod:`kornia_selc.maps`), :func:`find_peaks` (arg-max, NMS and the second
peak), :func:`match_maps` (the whole step on :class:`~kornia_selc.maps.DescriptorMaps`; :func:`match_dense` on
tensors) and :func:`match_level` (one search level of :mod:`kornia_selc.pyramid` between two images).
:func:`local_match` runs the levels coarse to fine; :class:`LocalMatcher` is its module.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Optional, Union

import torch
from torch import nn

from ._checks import (
    check_finite,
    check_image,
    check_keypoints,
    check_positive,
    check_same_device,
    check_similarity_maps,
    checks_enabled,
)
from ._graph import backend_call, eager_cache
from .backends import DenseDescriptor, _resolve_descriptor, as_descriptor
from .config import MatchConfig, merge_config
from .errors import ShapeError
from .frames import check_unit_range, to_channels
from .maps import DenseMaps, DescriptorMaps, sample_descriptors, similarity_map
from .patches import patch_texture
from .photometric import run_photometric, sample_windows
from .pyramid import SearchLevel, SearchPyramid, build_pyramid
from .refine import refine_peaks
from .verdict import match_verdict

__all__ = [
    "LevelMatch",
    "LocalMatcher",
    "find_peaks",
    "inside_image",
    "local_match",
    "match_dense",
    "match_descriptors",
    "match_level",
    "match_maps",
    "match_pyramid",
    "run_locate",
    "run_match",
    "sample_descriptors",
    "similarity_map",
]


def find_peaks(similarity: torch.Tensor, nms_radius: int = 2) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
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
    similarity = check_similarity_maps(similarity)
    check_positive(nms_radius, "nms_radius", integer=True, allow_zero=True)
    m, h, w = similarity.shape
    if h == 0 or w == 0:
        raise ShapeError(f"similarity must have non-empty maps (H, W >= 1), got shape {tuple(similarity.shape)}")
    flat = similarity.reshape(m, h * w)
    if m == 0:
        empty = similarity.new_zeros((0,))
        return torch.zeros((0, 2), dtype=torch.long, device=similarity.device), empty, empty
    peak, idx = flat.max(dim=1)
    py, px = idx // w, idx % w
    if h * w <= _NEAR_TABLE_CELLS:  # patch-sized maps: the neighbourhood of every cell, tabulated once
        near = _within_radius(h, w, int(nms_radius), similarity.device)[idx]
    else:
        near = _near_cells(idx, h, w, int(nms_radius))
    second = flat.masked_fill(near, float("-inf")).amax(dim=1)
    return torch.stack([px, py], dim=-1), peak, second


#: Largest map (cells) whose neighbourhoods :func:`find_peaks` tabulates (48 x 48: a 5 MB table).
_NEAR_TABLE_CELLS = 48 * 48


def _near_cells(idx: torch.Tensor, height: int, width: int, radius: int) -> torch.Tensor:
    """``(K, H*W)`` bool: the cells of an ``H x W`` map within Chebyshev ``radius`` of each flat index ``idx (K,)``."""
    cells = torch.arange(height * width, device=idx.device)
    rows, cols = idx[:, None] // width, idx[:, None] % width
    return ((cells // width - rows).abs() <= radius) & ((cells % width - cols).abs() <= radius)


@eager_cache(maxsize=8)
def _within_radius(height: int, width: int, radius: int, device: torch.device) -> torch.Tensor:
    """:func:`_near_cells` of every cell, ``(H*W, H*W)`` (cached per map size and radius).

    Example:
        >>> _within_radius(2, 3, 1, torch.device("cpu"))[0].view(2, 3)
        tensor([[ True,  True, False],
                [ True,  True, False]])
    """
    with torch.inference_mode(False):  # cached: usable outside inference mode when first made inside it
        return _near_cells(torch.arange(height * width, device=device), height, width, radius)


def match_maps(
    maps0: DescriptorMaps,
    points0: torch.Tensor,
    maps1: DescriptorMaps,
    config: Optional[MatchConfig] = None,
    mutual: Optional[bool] = None,
) -> dict[str, torch.Tensor]:
    """Match one point per map pair: sample, correlate (Eq. 1), peak, refine, and check back.

    Args:
        maps0: maps of the source patches (``M`` of them).
        points0: source positions in ``maps0`` pixels :math:`(M,2)`.
        maps1: maps of the target patches.
        config: peak and refinement settings (``subpixel``, ``temperature``, ``refine_window``,
            ``nms_radius``); default :class:`~kornia_selc.config.MatchConfig`.
        mutual: also match back from ``maps1`` into ``maps0`` (default ``config.mutual_check``).

    Returns:
        dict with ``points1 (M,2)`` (``maps1`` pixels), ``similarity (M,H,W)``, ``confidence (M,)`` (peak
        similarity), ``margin (M,)`` (peak minus the second peak outside the NMS radius) and, with ``mutual``,
        ``points0_back (M,2)`` (``maps0`` pixels).
    """
    cfg = config if config is not None else MatchConfig()
    if maps0.num != maps1.num or maps0.dim != maps1.dim:
        raise ShapeError(
            f"maps0 ({len(maps0)} maps, D={maps0.dim}) and maps1 ({len(maps1)} maps, D={maps1.dim}) must agree"
        )
    out = match_descriptors(maps0.sample(points0), maps1, cfg)
    if cfg.mutual_check if mutual is None else mutual:
        back = _at_least_float32(maps0.similarity(maps1.sample(out["points1"].to(points0.dtype))))
        out["points0_back"] = refine_peaks(back, cfg.subpixel, cfg.refine_window, cfg.temperature)
    return out


def run_match(
    descriptor: object,
    maps0: DescriptorMaps,
    points0: torch.Tensor,
    maps1: DescriptorMaps,
    config: MatchConfig,
    mutual: bool,
) -> dict[str, torch.Tensor]:
    """:func:`match_maps` of maps that ``descriptor`` made, in its backend where that runs the match itself
    (``backend="onnxruntime"``: the whole match in one call, instead of a few hundred small torch operations),
    else in torch.

    Returns:
        dict with ``points1``, ``confidence``, ``margin`` and, with ``mutual``, ``points0_back``, as
        :func:`match_maps`; its ``similarity`` maps only from torch.

    Example:
        >>> desc = make_backend(SELCDescriptor(), "eager")
        >>> maps = desc.describe(torch.rand(2, 1, 16, 16))
        >>> out = run_match(desc, maps, torch.full((2, 2), 8.0), maps, MatchConfig(), mutual=True)
        >>> out["points1"].shape, out["points0_back"].shape
        (torch.Size([2, 2]), torch.Size([2, 2]))
    """
    out = backend_call(descriptor, "match", maps0, points0, maps1, config, mutual)
    return out if out is not None else match_maps(maps0, points0, maps1, config, mutual)


def run_locate(
    descriptor: object, descriptors: torch.Tensor, maps: DescriptorMaps, config: MatchConfig
) -> dict[str, torch.Tensor]:
    """:func:`match_descriptors` of maps that ``descriptor`` made, in its backend where that finds the peaks
    itself (``backend="onnxruntime"``, one call), else in torch (``descriptor=None``: in torch).

    Returns:
        dict with ``points1``, ``confidence`` and ``margin``, as :func:`match_descriptors`; its ``similarity``
        maps only from torch.

    Example:
        >>> desc = make_backend(SELCDescriptor(), "eager")
        >>> maps = desc.describe(torch.rand(2, 1, 16, 16))
        >>> run_locate(desc, maps.sample(torch.full((2, 2), 8.0)), maps, MatchConfig())["points1"].shape
        torch.Size([2, 2])
    """
    out = backend_call(descriptor, "locate", descriptors, maps, config)
    return out if out is not None else match_descriptors(descriptors, maps, config)


def match_descriptors(
    descriptors: torch.Tensor, maps: DescriptorMaps, config: Optional[MatchConfig] = None
) -> dict[str, torch.Tensor]:
    """Find one descriptor per map: the similarity map (Eq. 1), its peak, second peak and sub-pixel position.

    The peak locator of every search: :func:`match_maps` (a source point's descriptor in its target map) and
    the tracker's anchor (a track's first descriptor in this frame's map) use it.

    Args:
        descriptors: one L2-normalised descriptor per map :math:`(M,D)`.
        maps: the target maps (``M`` of them).
        config: ``subpixel``, ``temperature``, ``refine_window`` and ``nms_radius``; default
            :class:`~kornia_selc.config.MatchConfig`.

    Returns:
        dict with ``points1 (M,2)`` (``maps`` pixels), ``similarity (M,H,W)`` (float32 at least),
        ``confidence (M,)`` (peak similarity) and ``margin (M,)`` (peak minus the highest value outside the
        NMS radius; ``peak + 1`` where nothing is left).

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(1, 8, 9, 9), dim=1)
        >>> out = match_descriptors(dense[:, :, 4, 6], DenseMaps(dense), MatchConfig(temperature=0.001))
        >>> out["points1"].round().tolist(), round(float(out["confidence"]), 4)
        ([[6.0, 4.0]], 1.0)
    """
    cfg = config if config is not None else MatchConfig()
    sim = _at_least_float32(maps.similarity(descriptors))
    _, peak, second = find_peaks(sim.detach(), cfg.nms_radius)
    points1 = refine_peaks(sim, cfg.subpixel, cfg.refine_window, cfg.temperature)
    margin = torch.where(torch.isfinite(second), peak - second, peak + 1.0)
    return {"points1": points1, "similarity": sim, "confidence": peak, "margin": margin}


def _at_least_float32(similarity: torch.Tensor) -> torch.Tensor:
    """Half-precision similarity maps in float32: their peak, sub-pixel offsets and margins need the bits (a
    bfloat16 similarity has steps of 0.008 near 1, against a soft-argmax temperature of 0.02)."""
    return similarity.float() if similarity.dtype in (torch.float16, torch.bfloat16) else similarity


def match_dense(
    dense0: torch.Tensor,
    dense1: torch.Tensor,
    points0: torch.Tensor,
    config: Union[MatchConfig, str, None] = None,
    **overrides: Any,
) -> dict[str, torch.Tensor]:
    """:func:`match_maps` on ``(M,D,H,W)`` tensors (any dense descriptor's output).

    Args:
        dense0: maps of the source patches :math:`(M,D,H,W)`.
        dense1: maps of the target patches :math:`(M,D,H,W)`.
        points0: source positions in ``dense0`` pixels :math:`(M,2)`.
        config: a :class:`~kornia_selc.config.MatchConfig`, a preset name or ``None``.
        overrides: config fields, e.g. ``temperature=0.01``, ``mutual_check=False``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 16, 12, 12), dim=1)
        >>> out = match_dense(dense, dense, torch.tensor([[3.0, 4.0], [7.0, 8.0]]), temperature=0.001)
        >>> torch.allclose(out["points1"], torch.tensor([[3.0, 4.0], [7.0, 8.0]]), atol=1e-3)
        True
    """
    cfg = merge_config(MatchConfig, config, **overrides)
    return match_maps(DenseMaps(dense0), points0, DenseMaps(dense1), cfg)


def inside_image(points: torch.Tensor, height: int, width: int, border: float = 0.0) -> torch.Tensor:
    """Which points ``(...,2)`` are finite and at least ``border`` pixels inside a ``height x width`` image.

    Example:
        >>> inside_image(torch.tensor([[0.0, 0.0], [9.5, 2.0], [float("nan"), 1.0]]), 10, 10)
        tensor([ True, False, False])
    """
    dtype = points.dtype if points.is_floating_point() else torch.float64
    high = torch.tensor([width - 1 - border, height - 1 - border], dtype=dtype, device=points.device)
    return ((points >= border) & (points <= high)).all(dim=-1)  # NaN compares false, so it is outside


@dataclass
class LevelMatch:
    """What :func:`match_level` finds on one search level.

    Attributes:
        keypoints1: matches in image pixels :math:`(B,N,2)`.
        confidence: peak similarity :math:`(B,N)`.
        margin: peak minus the second peak outside the NMS radius :math:`(B,N)`.
        trusted: the peak lies at least ``level.margin`` pixels inside its patch :math:`(B,N)`.
        keypoints0_back: the back-match in ``image0`` pixels :math:`(B,N,2)`, with the mutual check.
        maps0: the source maps (reusable by a later call on the same level and keypoints).
        maps1: the target maps.
        texture: standard deviation of each target patch's intensities :math:`(B,N)` (:func:`patch_texture`).
        consistent: every coarser level's back-match landed near the keypoint :math:`(B,N)`
            (:func:`mutual_tolerance`); ``None`` before any coarse level ran.
        patches0: the source patches :math:`(BN,C,P,P)` this level cut (``None`` where it was given their maps
            or patches); :func:`match_pyramid` reads their texture from the fine level's.
    """

    keypoints1: torch.Tensor
    confidence: torch.Tensor
    margin: torch.Tensor
    trusted: torch.Tensor
    keypoints0_back: Optional[torch.Tensor]
    maps0: DescriptorMaps
    maps1: DescriptorMaps
    texture: Optional[torch.Tensor] = None
    consistent: Optional[torch.Tensor] = None
    patches0: Optional[torch.Tensor] = None

    def replace(self, **changes: Any) -> LevelMatch:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def mutual_tolerance(level: SearchLevel, config: MatchConfig) -> float:
    """Largest back-match error (image pixels) of a match on ``level``: ``mutual_threshold``, or half a patch
    pixel on a coarse level whose pixels are larger (a back-match there cannot be more precise)."""
    return max(float(config.mutual_threshold), 1.0 * level.scale)


def match_level(
    level: SearchLevel,
    descriptor: DenseDescriptor,
    image0: torch.Tensor,
    image1: torch.Tensor,
    keypoints0: torch.Tensor,
    centres1: torch.Tensor,
    config: MatchConfig,
    mutual: bool,
    caches: tuple[Optional[dict], Optional[dict]] = (None, None),
    maps0: Optional[DescriptorMaps] = None,
    patches0: Optional[torch.Tensor] = None,
) -> LevelMatch:
    """Match ``keypoints0 (B,N,2)`` of ``image0`` into patches of ``image1`` centred at ``centres1`` on one level.

    The source patches are centred on the keypoints, so each keypoint sits at the patch centre; ``maps0``
    (from an earlier call on this level with the same keypoints) skips describing them again, and
    ``patches0`` :math:`(BN,C,P,P)` are source patches the caller cut (e.g. from several frames; ``image0``
    is then not read). ``caches`` keep each image's box-filtered copies between levels
    (:meth:`~kornia_selc.pyramid.SearchLevel.extract`).
    """
    b, n = keypoints0.shape[:2]
    patches1 = level.extract(image1, centres1, caches[1]).flatten(0, 1)
    cut = None
    if maps0 is None:
        if patches0 is None:
            patches0 = cut = level.extract(image0, keypoints0, caches[0]).flatten(0, 1)
        both = descriptor.describe(torch.cat([patches0, patches1]))
        maps0, maps1 = both.select(slice(0, b * n)), both.select(slice(b * n, 2 * b * n))
    else:
        maps1 = descriptor.describe(patches1)
    points0 = keypoints0.new_full((b * n, 2), level.centre)
    res = run_match(descriptor, maps0, points0, maps1, config, mutual)
    points1 = res["points1"].view(b, n, 2)
    back = None
    if mutual:
        back = level.to_image(res["points0_back"].view(b, n, 2), keypoints0)
    return LevelMatch(
        keypoints1=level.to_image(points1, centres1),
        confidence=res["confidence"].view(b, n),
        margin=res["margin"].view(b, n),
        trusted=level.trusted(points1),
        keypoints0_back=back,
        maps0=maps0,
        maps1=maps1,
        texture=patch_texture(patches1).view(b, n),
        patches0=cut,
    )


def _check_pair(
    image0: object, image1: object, keypoints0: object, keypoints1_init: object
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, Optional[torch.Tensor]]:
    if not checks_enabled():
        return image0, image1, keypoints0, keypoints1_init  # type: ignore[return-value]
    image0 = check_image(image0, "image0")
    image1 = check_image(image1, "image1")
    if image0.shape[:2] != image1.shape[:2]:
        raise ShapeError(f"image0 {tuple(image0.shape)} and image1 {tuple(image1.shape)} must agree in B and C")
    keypoints0 = check_keypoints(keypoints0, "keypoints0", batch=image0.shape[0])
    check_same_device(("image0", image0), ("image1", image1), ("keypoints0", keypoints0))
    check_finite(image0, "image0")
    check_finite(image1, "image1")
    check_unit_range(image0, "image0")  # a 0..255 float image, as SELCMatcher and the tracker refuse it
    check_unit_range(image1, "image1")
    init = None
    if keypoints1_init is not None:
        init = check_keypoints(keypoints1_init, "keypoints1_init", batch=keypoints0.shape[0], num=keypoints0.shape[1])
        check_same_device(("keypoints0", keypoints0), ("keypoints1_init", init))
    return image0, image1, keypoints0, init


def local_match(
    image0: torch.Tensor,
    image1: torch.Tensor,
    keypoints0: torch.Tensor,
    descriptor: object,
    keypoints1_init: Optional[torch.Tensor] = None,
    config: Union[MatchConfig, str, None] = None,
    **overrides: Any,
) -> dict[str, torch.Tensor]:
    r"""Find each keypoint of ``image0`` in ``image1`` by matching patches (paper Sec. III, Eq. 1).

    For each keypoint a patch is cut around it in ``image0`` and around its initial guess (default: the same
    position) in ``image1``; both go through ``descriptor``; the keypoint's descriptor is sampled from the
    first map and correlated with the second map; the peak is refined to sub-pixel precision
    (:func:`~kornia_selc.refine_peaks`). The search levels of the config (:mod:`kornia_selc.pyramid`) run
    coarse to fine, each centred on the previous level's estimate; ``iterations > 1`` repeats the fine level
    re-centred on its own estimate. A final photometric step (``photometric.window``,
    :func:`~kornia_selc.photometric.photometric_refine`) refines the match on the image intensities where it
    is trustworthy. The mutual check matches the found point back into the source patch and
    requires it to land within ``mutual_threshold`` image pixels of the keypoint. Differentiable in the images,
    the keypoints and the descriptor's parameters.

    Args:
        image0: source images :math:`(B,C,H,W)` in [0, 1].
        image1: target images :math:`(B,C,H',W')` in [0, 1].
        keypoints0: keypoints in ``image0`` :math:`(B,N,2)`, (x, y) pixels.
        descriptor: a dense descriptor: a module mapping patches :math:`(M,C,P,P)` to dense maps
            :math:`(M,D,P,P)` such as :class:`~kornia_selc.SELCDescriptor`, or an object with the
            :class:`~kornia_selc.backends.DenseDescriptor` protocol. RGB images are converted to gray for a
            1-channel one.
        keypoints1_init: initial guesses in ``image1`` :math:`(B,N,2)` (e.g. a motion prior).
        config: a :class:`~kornia_selc.config.MatchConfig`, a preset name (``"default"``, ``"fast"``,
            ``"wide"``, ``"single"``) or ``None`` for the defaults.
        overrides: config fields, e.g. ``patch_size=(16, 32)``, ``window_size=128``, ``levels=1``.

    Returns:
        dict with ``keypoints1 (B,N,2)``, ``confidence (B,N)`` (fine-level peak similarity), ``margin (B,N)``
        (peak minus second peak), ``reason (B,N)`` uint8 (:func:`~kornia_selc.verdict.match_verdict`: the
        :class:`~kornia_selc.LossReason` of the first check a match fails, ``NONE`` = 0 where it passes),
        ``valid (B,N)`` bool (``reason == 0``) and, with the mutual check, ``mutual_error (B,N)`` in pixels. A
        match is valid when the keypoint lies inside ``image0``, the match inside ``image1``, both patches have
        texture (``min_texture``), the confidence is at least ``min_confidence``, the mutual error at most
        ``mutual_threshold`` (on every search level) and the fine peak at least ``margin`` pixels inside its
        patch.

    Example:
        >>> img = torch.rand(1, 1, 64, 64)
        >>> out = local_match(img, img, torch.tensor([[[20.0, 30.0]]]), SELCDescriptor())
        >>> sorted(out)
        ['confidence', 'keypoints1', 'margin', 'mutual_error', 'reason', 'valid']
    """
    image0, image1, keypoints0, init = _check_pair(image0, image1, keypoints0, keypoints1_init)
    cfg = merge_config(MatchConfig, config, **overrides)
    desc = as_descriptor(descriptor)
    image0 = to_channels(image0, desc.in_channels, "image0")
    image1 = to_channels(image1, desc.in_channels, "image1")
    pyramid = build_pyramid((int(image1.shape[-2]), int(image1.shape[-1])), cfg)
    # positions in at least float32 whatever the images' precision: a half-precision pixel position is off by up
    # to a quarter pixel at x = 600 (float16) or two pixels (bfloat16); the outputs return to the inputs' dtypes
    compute = torch.promote_types(keypoints0.dtype, torch.float32)
    out = match_pyramid(pyramid, desc, image0, image1, keypoints0.to(compute), init, cfg)
    out["keypoints1"] = out["keypoints1"].to(keypoints0.dtype)
    return out


def match_pyramid(
    pyramid: SearchPyramid,
    descriptor: DenseDescriptor,
    image0: torch.Tensor,
    image1: torch.Tensor,
    keypoints0: torch.Tensor,
    init: Optional[torch.Tensor],
    cfg: MatchConfig,
) -> dict[str, torch.Tensor]:
    """:func:`local_match` on checked inputs: the levels of ``pyramid`` coarse to fine, then acceptance.

    ``image0`` / ``image1`` are already in the descriptor's channels; ``init`` are the initial guesses (or
    ``None``). Returns the dict :func:`local_match` documents.
    """
    b, n = keypoints0.shape[:2]
    if n == 0:
        empty = image0.new_zeros((b, 0))
        out = {"keypoints1": image0.new_zeros((b, 0, 2)), "confidence": empty, "margin": empty.clone()}
        if cfg.mutual_check:
            out["mutual_error"] = empty.clone()
        out["reason"] = torch.zeros((b, 0), dtype=torch.uint8, device=image0.device)
        out["valid"] = torch.zeros((b, 0), dtype=torch.bool, device=image0.device)
        return out
    centres = keypoints0.detach() if init is None else init.to(keypoints0.dtype)
    fine_steps = [pyramid.fine] * cfg.iterations
    if cfg.coarse == "auto" and pyramid.coarse:
        # the fine level around the initial guesses first; the coarse levels only where it fails
        res = _run_levels(pyramid, fine_steps, descriptor, image0, image1, keypoints0, centres, cfg)
        texture0 = _source_texture(res, keypoints0)
        failed = _verdict(res, keypoints0, texture0, image0, image1, cfg) != 0
        for i in range(b):
            idx = failed[i].nonzero().squeeze(1)
            if idx.numel() == 0:
                continue
            sub = _run_levels(
                pyramid,
                list(pyramid.coarse) + fine_steps,
                descriptor,
                image0[i : i + 1],
                image1[i : i + 1],
                keypoints0[i : i + 1, idx],
                centres[i : i + 1, idx],
                cfg,
                res.maps0.select(i * n + idx),  # their fine source patches, described by the first pass
            )
            res = _merge(res, sub, i, idx)
    else:
        steps = list(pyramid.coarse) + fine_steps
        res = _run_levels(pyramid, steps, descriptor, image0, image1, keypoints0, centres, cfg)
        texture0 = _source_texture(res, keypoints0)
    keypoints1 = res.keypoints1
    if cfg.photometric.window is not None:
        gray0 = to_channels(image0, 1, "image0")
        template = sample_windows(gray0.to(keypoints0.dtype), keypoints0, cfg.photometric.window)
        refined = run_photometric(
            descriptor,
            image1,
            keypoints1,
            template,
            cfg.photometric.iterations,
            cfg.photometric.min_ncc,
            cfg.photometric.max_shift,
        )
        keypoints1 = refined["points"]
        res = res.replace(keypoints1=keypoints1)
    out = {
        "keypoints1": keypoints1.to(keypoints0.dtype),
        "confidence": res.confidence.to(image0.dtype),
        "margin": res.margin.to(image0.dtype),
    }
    if res.keypoints0_back is not None:
        out["mutual_error"] = _mutual_error(res, keypoints0).to(image0.dtype)
    out["reason"] = _verdict(res, keypoints0, texture0, image0, image1, cfg)
    out["valid"] = out["reason"] == 0
    return out


def _run_levels(
    pyramid: SearchPyramid,
    steps: list[SearchLevel],
    descriptor: DenseDescriptor,
    image0: torch.Tensor,
    image1: torch.Tensor,
    keypoints0: torch.Tensor,
    centres: torch.Tensor,
    cfg: MatchConfig,
    fine_maps0: Optional[DescriptorMaps] = None,
) -> LevelMatch:
    """Run ``steps`` (levels of ``pyramid``) in order, each centred on the previous one's estimate.
    ``fine_maps0``: the maps of the keypoints' fine source patches, when an earlier run described them."""
    caches: tuple[dict, dict] = ({}, {})
    consistent: Optional[torch.Tensor] = None
    first_fine = True
    fine_patches0: Optional[torch.Tensor] = None  # the fine source patches, where this run cut them
    for i, level in enumerate(steps):
        last = i == len(steps) - 1
        # the mutual check runs on every coarse level too: its back-match searches as far as the level reaches,
        # so a match into an unrelated frame (a scene cut) fails there even when the fine back-match agrees
        mutual = cfg.mutual_check and (last or level is not pyramid.fine)
        if level is pyramid.fine and first_fine and i > 0:
            centres = centres.round()  # the first fine pass after a coarse level reads whole pixels
        reuse = fine_maps0 if level is pyramid.fine else None
        res = match_level(level, descriptor, image0, image1, keypoints0, centres, cfg, mutual, caches, reuse)
        if level is pyramid.fine:
            if first_fine:
                fine_patches0 = res.patches0
            fine_maps0, first_fine = res.maps0, False
        elif res.keypoints0_back is not None:
            near = _mutual_error(res, keypoints0).detach() <= mutual_tolerance(level, cfg)
            consistent = near if consistent is None else consistent & near
            res = res.replace(keypoints0_back=None)
        centres = res.keypoints1.detach()
    return res.replace(consistent=consistent, patches0=fine_patches0)


def _source_texture(res: LevelMatch, keypoints0: torch.Tensor) -> torch.Tensor:
    """:func:`patch_texture` :math:`(B,N)` of the keypoints' fine source patches, which the first fine pass of
    :func:`_run_levels` cut (``res.patches0``; every run from the keypoints themselves has one)."""
    if res.patches0 is None:  # pragma: no cover
        raise AssertionError("the run cut no fine source patches")
    b, n = keypoints0.shape[:2]
    return patch_texture(res.patches0.detach()).view(b, n)


def _mutual_error(res: LevelMatch, keypoints0: torch.Tensor) -> torch.Tensor:
    return (res.keypoints0_back - keypoints0).norm(dim=-1)  # type: ignore[operator]


def _verdict(
    res: LevelMatch,
    keypoints0: torch.Tensor,
    texture0: torch.Tensor,
    image0: torch.Tensor,
    image1: torch.Tensor,
    cfg: MatchConfig,
) -> torch.Tensor:
    """The reason codes of :func:`local_match` (:func:`~kornia_selc.verdict.match_verdict`): both points inside
    their images, texture in both patches, confidence, the mutual check on every level, a trusted peak."""
    h0, w0 = image0.shape[-2:]
    h1, w1 = image1.shape[-2:]
    texture = texture0 if res.texture is None else torch.minimum(texture0, res.texture)
    return match_verdict(
        cfg,
        confidence=res.confidence,
        trusted=res.trusted,
        inside=inside_image(keypoints0, h0, w0) & inside_image(res.keypoints1, h1, w1),
        texture=texture,
        mutual_error=None if res.keypoints0_back is None else _mutual_error(res, keypoints0),
        consistent=res.consistent,
    )


def _merge(res: LevelMatch, sub: LevelMatch, row: int, idx: torch.Tensor) -> LevelMatch:
    """``res`` with the matches of batch row ``row`` at ``idx`` replaced by ``sub``'s (out of place)."""
    rows = torch.full_like(idx, row)

    def put(full: torch.Tensor, part: torch.Tensor) -> torch.Tensor:
        return full.index_put((rows, idx), part[0])

    def put_optional(full: Optional[torch.Tensor], part: Optional[torch.Tensor], fill: Any) -> Optional[torch.Tensor]:
        if part is None:
            return full
        if full is None:
            full = torch.full(res.confidence.shape, fill, dtype=part.dtype, device=part.device)
        return put(full, part)

    back = None
    if res.keypoints0_back is not None and sub.keypoints0_back is not None:
        back = put(res.keypoints0_back, sub.keypoints0_back)
    return LevelMatch(
        keypoints1=put(res.keypoints1, sub.keypoints1),
        confidence=put(res.confidence, sub.confidence),
        margin=put(res.margin, sub.margin),
        trusted=put(res.trusted, sub.trusted),
        keypoints0_back=back,
        maps0=res.maps0,
        maps1=res.maps1,
        texture=put_optional(res.texture, sub.texture, 0.0),
        consistent=put_optional(res.consistent, sub.consistent, True),
    )


class LocalMatcher(nn.Module):
    r"""Patch-based keypoint matcher; module form of :func:`local_match`.

    Args:
        descriptor: dense descriptor (default: :class:`~kornia_selc.SELCDescriptor` with its shipped weights
            via ``from_pretrained()``, or random weights with ``pretrained=False``).
        config: a :class:`~kornia_selc.config.MatchConfig` or a preset name (default ``"default"``).
        pretrained: load the shipped weights when ``descriptor`` is not given.
        backend: ``None`` (default) runs the descriptor module itself, differentiably; an inference backend
            name (``"auto"``, ``"eager"``, ``"compile"``, ``"onnxruntime"``, :mod:`kornia_selc.backends`) runs
            a snapshot of it for inference only (no gradients).
        overrides: config fields, e.g. ``window_size=128`` or ``patch_size=(16, 32)``.

    Shape:
        - image0, image1: :math:`(B,C,H,W)`
        - keypoints0, keypoints1_init: :math:`(B,N,2)`
        - output: dict with ``keypoints1 (B,N,2)``, ``confidence (B,N)``, ``margin (B,N)``, ``reason (B,N)``,
          ``valid (B,N)``, ``mutual_error (B,N)``

    Example:
        >>> matcher = LocalMatcher(SELCDescriptor(), patch_size=16, window_size=48).eval()
        >>> out = matcher(torch.rand(1, 1, 64, 64), torch.rand(1, 1, 64, 64), torch.rand(1, 7, 2) * 63)
        >>> out["keypoints1"].shape, out["valid"].dtype
        (torch.Size([1, 7, 2]), torch.bool)
    """

    def __init__(
        self,
        descriptor: Optional[nn.Module] = None,
        config: Union[MatchConfig, str, None] = None,
        pretrained: bool = True,
        backend: Optional[str] = None,
        **overrides: Any,
    ) -> None:
        super().__init__()
        self.config = merge_config(MatchConfig, config, **overrides)
        self.descriptor, self._run = _resolve_descriptor(descriptor, pretrained, backend)
        self.backend = backend

    def forward(
        self,
        image0: torch.Tensor,
        image1: torch.Tensor,
        keypoints0: torch.Tensor,
        keypoints1_init: Optional[torch.Tensor] = None,
    ) -> dict[str, torch.Tensor]:
        """Match ``keypoints0`` of ``image0`` into ``image1`` (see :func:`local_match`)."""
        if self.backend is None:
            return local_match(image0, image1, keypoints0, self._run, keypoints1_init, self.config)
        with torch.inference_mode():
            return local_match(image0, image1, keypoints0, self._run, keypoints1_init, self.config)

    def extra_repr(self) -> str:
        return f"config={self.config}, backend={self.backend!r}"
