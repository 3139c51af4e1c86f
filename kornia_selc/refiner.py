r"""Refine the matches of any kornia matcher to sub-pixel accuracy by local SELC matching.

kornia's matchers (:class:`kornia.feature.LoFTR`, :class:`kornia.feature.LocalFeatureMatcher` with SIFT,
DISK or a LightGlue matcher, ...) return a LoFTR-style dict of ``M`` matches flattened over the batch:
``keypoints0 (M,2)``, ``keypoints1 (M,2)``, ``batch_indexes (M,)``, often ``confidence (M,)`` and, from
``LocalFeatureMatcher``, the local affine frames ``lafs0`` / ``lafs1`` ``(1,M,2,3)``. :func:`refine_matches`
takes such a dict and the two images and re-locates each ``keypoints1`` by SELC's local matching step
(:func:`~kornia_selc.matching.match_maps`, Eq. 1): a patch centred on ``keypoints0`` in ``image0`` is
correlated with a patch centred on ``keypoints1`` in ``image1`` and the sub-pixel peak is the refined match.

**Frames.** Without LAFs both patches are axis-aligned at full resolution (the search levels of
:mod:`kornia_selc.pyramid`). With LAFs the source patch stays axis-aligned and the target patch is cut in
the frame :math:`T = A_1 A_0^{-1}` of the two LAFs' shapes :math:`A_0, A_1`, the local affine map from
``image0`` to ``image1`` that the matcher estimated: patch pixel :math:`u` of the target reads
:math:`k_1 + s\,T (u - P/2)` (``s`` the level's scale), sampled by
:func:`kornia.feature.extract_patches_from_pyramid` from the pyramid level that suits its scale. So a
rotation or a zoom between the images is undone before the patch network sees the patches, and the peak maps
back to ``image1`` through the same frame.

**Acceptance.** A refined position replaces ``keypoints1`` only where it is trusted: peak similarity at least
``min_confidence``, the back-match into the source patch within ``mutual_threshold`` pixels (with
``mutual_check``), the peak at least ``margin`` pixels inside its patch (so the search reached it) and the
result inside ``image1``; elsewhere ``keypoints1`` is returned unchanged. The refinement search reaches
``(P/2 - margin) * scale`` pixels of the target patch around ``keypoints1`` (12 px for the default 32 px
patches at one level), enough for the errors of a global matcher's matches; ``levels=2`` adds a coarse
level for coarser ones (e.g. LoFTR's coarse matches).

Differentiable (no ``inference_mode``) when the descriptor module runs itself (``backend=None``): gradients
reach the descriptor's parameters, the images and the keypoints, so the refiner can sit in a training loop
(e.g. with :func:`~kornia_selc.losses.match_reprojection_loss`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Optional, Union

import torch
from kornia.feature import extract_patches_from_pyramid
from torch import nn

from ._checks import check_image, check_same_device, check_tensor
from .backends import DenseDescriptor, _resolve_descriptor, as_descriptor
from .config import MatchConfig, merge_config
from .errors import DeviceError, DTypeError, ShapeError, ValueRangeError
from .frames import check_unit_range, to_channels
from .matching import inside_image, run_match
from .pyramid import SearchLevel, build_pyramid

__all__ = ["MATCH_KEYS", "SELCRefiner", "affine_patches", "laf_frames", "refine_matches"]

#: Keys every match dict must hold.
MATCH_KEYS = ("keypoints0", "keypoints1", "batch_indexes")

#: Config preset of the refiner when none is given: the fine level only (matches are within a few pixels).
DEFAULT_PRESET = "single"


def affine_patches(image: torch.Tensor, centres: torch.Tensor, frames: torch.Tensor, patch_size: int) -> torch.Tensor:
    r"""Square patches cut in local affine frames, anti-aliased by kornia's pyramid sampler.

    Patch pixel :math:`u` (``(x, y)``, ``0 .. P-1``) of patch ``n`` reads image pixel
    :math:`c_n + F_n (u - \lfloor P/2 \rfloor)`, the convention of :func:`~kornia_selc.extract_patches`
    (which is the case :math:`F = s I`). The patches come from
    :func:`kornia.feature.extract_patches_from_pyramid`, which samples each from the Gaussian pyramid level that
    matches the frame's scale; pixels outside the image read the border. Differentiable in the image, the
    centres and the frames.

    Args:
        image: one image :math:`(1,C,H,W)`.
        centres: patch centres :math:`(N,2)`, (x, y) image pixels.
        frames: image pixels per patch pixel :math:`(N,2,2)` (columns: the patch's x and y axes).
        patch_size: side ``P``.

    Returns:
        patches :math:`(N,C,P,P)`.

    Example:
        >>> img = torch.rand(1, 1, 40, 40)
        >>> eye = torch.eye(2)[None]
        >>> patch = affine_patches(img, torch.tensor([[20.0, 15.0]]), eye, 8)
        >>> torch.allclose(patch[0, 0], img[0, 0, 11:19, 16:24], atol=1e-5)
        True
    """
    p = int(patch_size)
    shift = (p - 1) / 2.0 - (p // 2)  # kornia's patch centre, in patch pixels from ours
    offset = frames @ centres.new_full((2, 1), shift)
    laf = torch.cat([frames * (p / 2.0), centres[..., None] + offset], dim=-1)
    return extract_patches_from_pyramid(image, laf[None], PS=p)[0]


def laf_frames(lafs0: torch.Tensor, lafs1: torch.Tensor) -> torch.Tensor:
    r"""The local affine map :math:`T = A_1 A_0^{-1}` from ``image0`` to ``image1`` of each pair of LAFs.

    Args:
        lafs0: LAFs of the matches in ``image0`` :math:`(1,M,2,3)`.
        lafs1: LAFs of the matches in ``image1`` :math:`(1,M,2,3)`.

    Returns:
        :math:`(M,2,2)`.

    Raises:
        ValueRangeError: a LAF is not finite or its shape is singular.

    Example:
        >>> from kornia.feature import laf_from_center_scale_ori
        >>> xy = torch.zeros(1, 1, 2)
        >>> lafs0 = laf_from_center_scale_ori(xy, torch.full((1, 1, 1, 1), 4.0), torch.zeros(1, 1, 1))
        >>> lafs1 = laf_from_center_scale_ori(xy, torch.full((1, 1, 1, 1), 8.0), torch.zeros(1, 1, 1))
        >>> laf_frames(lafs0, lafs1)  # image1 is image0 magnified twice around the match
        tensor([[[2., 0.],
                 [0., 2.]]])
    """
    compute = torch.promote_types(lafs0.dtype, torch.float32)  # no half-precision determinant / inverse
    a0, a1 = lafs0[0, :, :, :2].to(compute), lafs1[0, :, :, :2].to(compute)
    for name, lafs in (("lafs0", lafs0), ("lafs1", lafs1)):
        if not bool(torch.isfinite(lafs).all()):
            raise ValueRangeError(f"{name} must be finite")
    det = torch.linalg.det(a0)
    scale = a0.detach().abs().flatten(1).amax(dim=1).clamp_min(1e-12)
    singular = det.detach().abs() <= 1e-6 * scale * scale
    if bool(singular.any()):
        index = int(singular.nonzero()[0, 0])
        raise ValueRangeError(f"lafs0 must have invertible shapes; the one of match {index} is singular")
    return (a1 @ torch.linalg.inv(a0)).to(lafs0.dtype)


def _check_matches(matches: object, batch: int, device: torch.device) -> dict[str, torch.Tensor]:
    """The checked tensors of a LoFTR-style dict (keypoints as floats, batch indexes as int64)."""
    if not isinstance(matches, Mapping):
        raise DTypeError(f"matches must be a dict of tensors (LoFTR style), got {type(matches).__name__}")
    missing = [k for k in MATCH_KEYS if k not in matches]
    if missing:
        raise ShapeError(f"matches must hold {', '.join(MATCH_KEYS)}; missing {', '.join(missing)}")
    kp0 = check_tensor(matches["keypoints0"], "matches['keypoints0']")
    if kp0.dim() != 2 or kp0.shape[-1] != 2:
        raise ShapeError(f"matches['keypoints0'] must have shape (M,2), got {tuple(kp0.shape)}")
    m = int(kp0.shape[0])
    out = {"keypoints0": kp0}
    shapes = {
        "keypoints1": (m, 2),
        "batch_indexes": (m,),
        "confidence": (m,),
        "lafs0": (1, m, 2, 3),
        "lafs1": (1, m, 2, 3),
    }
    for key, shape in shapes.items():
        if key in ("confidence", "lafs0", "lafs1") and matches.get(key) is None:
            continue
        value = check_tensor(matches[key], f"matches[{key!r}]")
        if tuple(value.shape) != shape:
            want = "(" + ",".join(str(s) for s in shape) + ")"
            raise ShapeError(f"matches[{key!r}] must have shape {want} for M={m} matches, got {tuple(value.shape)}")
        out[key] = value
    if ("lafs0" in out) != ("lafs1" in out):
        given, absent = ("lafs0", "lafs1") if "lafs0" in out else ("lafs1", "lafs0")
        raise ShapeError(f"matches holds {given!r} but not {absent!r}; LAFs are used in pairs")
    for key, value in out.items():
        if key == "batch_indexes":
            if value.dtype.is_floating_point or value.dtype.is_complex or value.dtype == torch.bool:
                raise DTypeError(f"matches['batch_indexes'] must be an integer tensor, got dtype {value.dtype}")
        elif not value.is_floating_point():
            raise DTypeError(f"matches[{key!r}] must be a floating point tensor, got dtype {value.dtype}")
        if value.device != device:
            raise DeviceError(f"matches[{key!r}] is on {value.device} but the images are on {device}")
    for key in ("keypoints0", "keypoints1"):
        if not bool(torch.isfinite(out[key]).all()):
            raise ValueRangeError(f"matches[{key!r}] must be finite")
    bidx = out["batch_indexes"].long()
    if m and (int(bidx.min()) < 0 or int(bidx.max()) >= batch):
        raise ValueRangeError(
            f"matches['batch_indexes'] must lie in [0, {batch - 1}] for images of batch size {batch}, "
            f"got values in [{int(bidx.min())}, {int(bidx.max())}]"
        )
    out["batch_indexes"] = bidx
    return out


def _cut(
    level: SearchLevel,
    image: torch.Tensor,
    centres: torch.Tensor,
    counts: list[int],
    frames: Optional[torch.Tensor],
    caches: list[dict],
) -> torch.Tensor:
    """Patches ``(M,C,P,P)`` of matches sorted by batch index (``counts[b]`` of image ``b``)."""
    parts = []
    start = 0
    for b, n in enumerate(counts):
        if n == 0:
            continue
        rows = slice(start, start + n)
        start += n
        one = image[b : b + 1]
        if frames is None:
            parts.append(level.extract(one, centres[None, rows], caches[b])[0])
        else:
            parts.append(affine_patches(one, centres[rows], frames[rows] * level.scale, level.patch_size))
    return torch.cat(parts)


def _apply(frames: Optional[torch.Tensor], offsets: torch.Tensor) -> torch.Tensor:
    return offsets if frames is None else (frames @ offsets[..., None])[..., 0]


def refine_matches(
    matches: Mapping[str, torch.Tensor],
    image0: torch.Tensor,
    image1: torch.Tensor,
    descriptor: object = None,
    config: Union[MatchConfig, str, None] = None,
    use_lafs: bool = True,
    **overrides: Any,
) -> dict[str, torch.Tensor]:
    r"""Refine ``keypoints1`` of a LoFTR-style match dict by local SELC matching (see the module docstring).

    Args:
        matches: ``keypoints0 (M,2)``, ``keypoints1 (M,2)``, ``batch_indexes (M,)`` and optionally
            ``confidence (M,)``, ``lafs0`` / ``lafs1 (1,M,2,3)``, e.g. the output of
            :class:`kornia.feature.LoFTR` or :class:`kornia.feature.LocalFeatureMatcher`.
        image0: the images the ``keypoints0`` come from :math:`(B,C,H,W)` in [0, 1].
        image1: the images of ``keypoints1`` :math:`(B,C,H',W')` in [0, 1].
        descriptor: dense descriptor (a module mapping ``(M,C,P,P)`` patches to ``(M,D,P,P)`` maps such as
            :class:`~kornia_selc.SELCDescriptor`, or a :class:`~kornia_selc.backends.DenseDescriptor`); ``None``
            loads the shipped weights (:meth:`~kornia_selc.SELCDescriptor.from_pretrained`) on each call, so
            prefer :class:`SELCRefiner` in a loop.
        config: a :class:`~kornia_selc.config.MatchConfig`, a preset name or ``None`` (the ``"single"`` preset:
            the fine level only).
        use_lafs: cut the target patches in the frames of ``lafs0`` / ``lafs1`` when the dict has them.
        overrides: config fields, e.g. ``patch_size=16``, ``levels=2``, ``min_confidence=0.7``.

    Returns:
        a new dict with every key of ``matches``; ``keypoints1`` refined where ``refined`` (else unchanged),
        ``lafs1`` (when given) centred on the refined ``keypoints1``, ``refinement_confidence (M,)`` (peak
        similarity of the last level) and ``refined (M,)`` bool.

    Raises:
        ShapeError: a key is missing or a tensor has the wrong shape (the message names the key).
        DTypeError: a value is not a tensor or has the wrong dtype.
        DeviceError: tensors on different devices.
        ValueRangeError: non-finite keypoints or LAFs, batch indexes outside the batch, images outside [0, 1].

    Example:
        >>> img = torch.rand(1, 1, 64, 64)
        >>> kps = torch.tensor([[20.0, 30.0], [40.0, 25.0]])
        >>> matches = {"keypoints0": kps, "keypoints1": kps + 0.5, "batch_indexes": torch.zeros(2, dtype=torch.long)}
        >>> out = refine_matches(matches, img, img, SELCDescriptor(), patch_size=16)
        >>> sorted(out)
        ['batch_indexes', 'keypoints0', 'keypoints1', 'refined', 'refinement_confidence']
    """
    image0 = check_image(image0, "image0", channels=(1, 3))
    image1 = check_image(image1, "image1", channels=(1, 3))
    if image0.shape[0] != image1.shape[0]:
        raise ShapeError(f"image0 {tuple(image0.shape)} and image1 {tuple(image1.shape)} must agree in B")
    check_same_device(("image0", image0), ("image1", image1))
    checked = _check_matches(matches, int(image0.shape[0]), image0.device)
    if not isinstance(use_lafs, bool):
        raise DTypeError(f"use_lafs must be True or False, got {use_lafs!r}")
    check_unit_range(image0, "image0")
    check_unit_range(image1, "image1")
    cfg = merge_config(MatchConfig, DEFAULT_PRESET if config is None else config, **overrides)
    if descriptor is None:
        from .descriptor import SELCDescriptor

        descriptor = SELCDescriptor.from_pretrained().to(image0.device)
    desc = as_descriptor(descriptor)
    out: dict[str, torch.Tensor] = dict(matches)
    kp1_in = checked["keypoints1"]
    m = int(kp1_in.shape[0])
    if m == 0:
        out["refinement_confidence"] = kp1_in.new_zeros((0,))
        out["refined"] = torch.zeros((0,), dtype=torch.bool, device=kp1_in.device)
        return out
    gray0 = to_channels(image0, desc.in_channels, "image0")
    gray1 = to_channels(image1, desc.in_channels, "image1")
    dtype = gray0.dtype
    frames = None
    if use_lafs and "lafs0" in checked:
        frames = laf_frames(checked["lafs0"].to(dtype), checked["lafs1"].to(dtype))
    refined, confidence, ok = _refine(
        desc, cfg, gray0, gray1, checked["keypoints0"].to(dtype), kp1_in.to(dtype), checked["batch_indexes"], frames
    )
    keypoints1 = torch.where(ok[:, None], refined.to(kp1_in.dtype), kp1_in)
    out["keypoints1"] = keypoints1
    if "lafs1" in checked:
        lafs1 = checked["lafs1"]
        out["lafs1"] = torch.cat([lafs1[..., :2], keypoints1.to(lafs1.dtype)[None, :, :, None]], dim=-1)
    out["refinement_confidence"] = confidence.to(kp1_in.dtype)
    out["refined"] = ok
    return out


def _refine(
    desc: DenseDescriptor,
    cfg: MatchConfig,
    image0: torch.Tensor,
    image1: torch.Tensor,
    kp0: torch.Tensor,
    kp1: torch.Tensor,
    bidx: torch.Tensor,
    frames: Optional[torch.Tensor],
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Refined positions, last-level confidence and acceptance of checked matches (any batch order)."""
    b = int(image0.shape[0])
    order = torch.argsort(bidx, stable=True)
    counts = torch.bincount(bidx, minlength=b).tolist()
    kp0, kp1 = kp0[order], kp1[order]
    frames = frames[order] if frames is not None else None
    pyramid = build_pyramid((int(image1.shape[-2]), int(image1.shape[-1])), cfg)
    steps = list(pyramid.coarse) + [pyramid.fine] * cfg.iterations
    caches0: list[dict] = [{} for _ in range(b)]
    caches1: list[dict] = [{} for _ in range(b)]
    m = int(kp0.shape[0])
    centres = kp1
    # with frames, the source patches come from the same (Gaussian pyramid) sampler, in the identity frame
    unit = None if frames is None else torch.eye(2, dtype=kp0.dtype, device=kp0.device).expand(m, 2, 2)
    fine_maps0 = None
    for i, level in enumerate(steps):
        mutual = cfg.mutual_check and i == len(steps) - 1
        patches1 = _cut(level, image1, centres, counts, frames, caches1)
        if level is pyramid.fine and fine_maps0 is not None:
            maps0, maps1 = fine_maps0, desc.describe(patches1)
        else:
            patches0 = _cut(level, image0, kp0, counts, unit, caches0)
            both = desc.describe(torch.cat([patches0, patches1]))
            maps0, maps1 = both.select(slice(0, m)), both.select(slice(m, 2 * m))
            if level is pyramid.fine:
                fine_maps0 = maps0
        points0 = kp0.new_full((m, 2), level.centre)
        res = run_match(desc, maps0, points0, maps1, cfg, mutual)
        points1 = res["points1"].to(kp0.dtype)
        estimate = centres + level.scale * _apply(frames, points1 - level.centre)
        if i < len(steps) - 1:
            centres = estimate
    h0, w0 = image0.shape[-2:]
    h1, w1 = image1.shape[-2:]
    confidence = res["confidence"].to(kp0.dtype)
    ok = level.trusted(points1) & (confidence >= cfg.min_confidence)
    ok = ok & inside_image(kp0, h0, w0) & inside_image(estimate, h1, w1)
    if mutual:
        back = kp0 + level.scale * (res["points0_back"].to(kp0.dtype) - level.centre)
        ok = ok & ((back - kp0).norm(dim=-1) <= cfg.mutual_threshold)
    inverse = torch.empty_like(order)
    inverse[order] = torch.arange(m, device=order.device)
    return estimate[inverse], confidence[inverse], ok[inverse]


class SELCRefiner(nn.Module):
    r"""Sub-pixel refinement of any kornia matcher's matches; module form of :func:`refine_matches`.

    Args:
        descriptor: dense descriptor (default :meth:`~kornia_selc.SELCDescriptor.from_pretrained`, or random
            weights with ``pretrained=False``).
        config: a :class:`~kornia_selc.config.MatchConfig` or preset name (default ``"single"``: the fine
            level only).
        pretrained: load the shipped weights when ``descriptor`` is not given.
        backend: ``None`` (default) runs the descriptor module itself, differentiably; an inference backend
            name (``"auto"``, ``"eager"``, ``"compile"``, ``"onnxruntime"``, :mod:`kornia_selc.backends`) runs a
            snapshot of it under :func:`torch.inference_mode`.
        use_lafs: cut the target patches in the matches' local affine frames when the dict has LAFs.
        overrides: config fields, e.g. ``patch_size=16``, ``levels=2``, ``min_confidence=0.7``.

    Shape:
        - matches: ``keypoints0 (M,2)``, ``keypoints1 (M,2)``, ``batch_indexes (M,)``, optional
          ``confidence (M,)``, ``lafs0`` / ``lafs1 (1,M,2,3)``
        - image0, image1: :math:`(B,C,H,W)` in [0, 1]
        - output: the input keys, plus ``refinement_confidence (M,)`` and ``refined (M,)`` bool

    Example:
        >>> import kornia.feature as KF, skimage.data
        >>> img = torch.from_numpy(skimage.data.camera()[:120, :160]).float()[None, None] / 255
        >>> img1 = torch.roll(img, 2, dims=-1)
        >>> matcher = KF.LocalFeatureMatcher(KF.SIFTFeature(50), KF.DescriptorMatcher("snn", 0.9))
        >>> matches = matcher({"image0": img, "image1": img1})
        >>> out = SELCRefiner(SELCDescriptor(), backend="eager")(matches, img, img1)
        >>> out["keypoints1"].shape == matches["keypoints1"].shape, out["refined"].dtype
        (True, torch.bool)
    """

    def __init__(
        self,
        descriptor: Optional[nn.Module] = None,
        config: Union[MatchConfig, str, None] = None,
        pretrained: bool = True,
        backend: Optional[str] = None,
        use_lafs: bool = True,
        **overrides: Any,
    ) -> None:
        super().__init__()
        self.config = merge_config(MatchConfig, DEFAULT_PRESET if config is None else config, **overrides)
        if not isinstance(use_lafs, bool):
            raise DTypeError(f"use_lafs must be True or False, got {use_lafs!r}")
        self.descriptor, self._run = _resolve_descriptor(descriptor, pretrained, backend)
        self.backend = backend
        self.use_lafs = use_lafs

    def forward(
        self, matches: Mapping[str, torch.Tensor], image0: torch.Tensor, image1: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Refine ``matches`` between ``image0`` and ``image1`` (see :func:`refine_matches`)."""
        if self.backend is None:
            return refine_matches(matches, image0, image1, self._run, self.config, self.use_lafs)
        with torch.inference_mode():
            return refine_matches(matches, image0, image1, self._run, self.config, self.use_lafs)

    def extra_repr(self) -> str:
        return f"config={self.config}, backend={self.backend!r}, use_lafs={self.use_lafs}"
