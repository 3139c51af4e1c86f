"""SELCMatcher: SELC behind kornia's LoFTR interface, so it drops into kornia matching pipelines.

:class:`kornia.feature.LoFTR` takes ``{"image0": (B,1,H,W), "image1": (B,1,H,W)}`` and returns only the
valid matches, flattened over the batch: ``keypoints0 (M,2)``, ``keypoints1 (M,2)``, ``confidence (M,)`` and
``batch_indexes (M,)``. :class:`SELCMatcher` returns the same keys and shapes, plus ``lafs0`` / ``lafs1``
``(1,M,2,3)`` as :class:`kornia.feature.LocalFeatureMatcher` does, built with
:func:`kornia.feature.laf_from_center_scale_ori`. So its output goes straight into
:class:`kornia.geometry.ransac.RANSAC`, into LAF-based matchers, or into code written for LoFTR.

SELC is a local matcher: it finds each keypoint of ``image0`` within a window around the same position in
``image1`` (``window_size``, about 1/8 of the image's short side by default). It suits pairs with moderate
motion (consecutive video frames, small baselines), not wide-baseline pairs.
"""

from __future__ import annotations

from typing import Any, Optional, cast

import torch
from kornia.feature import laf_from_center_scale_ori
from torch import nn

from ._checks import check_image, check_keypoints, check_positive, check_same_device
from .errors import ShapeError, ValueRangeError
from .matching import local_match
from .tracker import default_min_distance, default_window_size

__all__ = ["SELCMatcher"]


class SELCMatcher(nn.Module):
    r"""LoFTR-style matcher: FAST keypoints in ``image0`` (or given ones) found in ``image1`` by SELC.

    For each image pair of the batch, FAST corners (OpenCV, NMS, strongest first, at least ``min_distance``
    apart: :func:`kornia_selc.supervision.detect_fast`) are detected in ``image0`` unless
    ``data["keypoints0"]`` is given; each is matched into ``image1`` with
    :func:`~kornia_selc.local_match` (coarse-to-fine, mutual check); the matches that pass every check are
    returned, flattened over the batch.

    Args:
        descriptor: dense patch descriptor (default: :meth:`SELCDescriptor.from_pretrained()
            <kornia_selc.SELCDescriptor.from_pretrained>`, or random weights with ``pretrained=False``).
        max_keypoints: FAST corners per image (ignored when ``keypoints0`` is given).
        patch_size: patch side ``P``.
        window_size: coarse search window in pixels; ``None``:
            :func:`~kornia_selc.tracker.default_window_size` of ``image1``'s size; ``0``: fine level only.
        min_distance: smallest distance between FAST corners; ``None``:
            :func:`~kornia_selc.tracker.default_min_distance`.
        fast_threshold: FAST threshold on the 0..255 scale.
        min_confidence: smallest peak similarity of a returned match.
        mutual_threshold: largest back-match error in pixels.
        subpixel: ``"soft"`` or ``"quadratic"`` peak refinement.
        laf_scale: scale of the returned LAFs in pixels (default ``patch_size / 2``, the region the
            descriptor sees around the point).
        pretrained: load the shipped weights when ``descriptor`` is not given.

    Shape:
        - ``data["image0"]``, ``data["image1"]``: :math:`(B,C,H,W)` float in [0, 1], C = 1 or 3 (the two may
          differ in size).
        - ``data["keypoints0"]`` (optional): :math:`(B,N,2)` (x, y) pixels of ``image0``.
        - output: ``keypoints0 (M,2)``, ``keypoints1 (M,2)``, ``confidence (M,)``, ``batch_indexes (M,)``
          int64, ``lafs0 (1,M,2,3)``, ``lafs1 (1,M,2,3)``.

    Example:
        >>> import skimage.data
        >>> img = torch.from_numpy(skimage.data.camera()[:240, :320]).float()[None, None] / 255
        >>> matcher = SELCMatcher(SELCDescriptor(), max_keypoints=50)
        >>> out = matcher({"image0": img, "image1": torch.roll(img, 2, dims=-1)})
        >>> sorted(out)
        ['batch_indexes', 'confidence', 'keypoints0', 'keypoints1', 'lafs0', 'lafs1']
        >>> out["lafs0"].shape[-2:], out["batch_indexes"].dtype
        (torch.Size([2, 3]), torch.int64)
    """

    def __init__(
        self,
        descriptor: Optional[nn.Module] = None,
        max_keypoints: int = 500,
        patch_size: int = 32,
        window_size: Optional[int] = None,
        min_distance: Optional[float] = None,
        fast_threshold: int = 20,
        min_confidence: float = 0.8,
        mutual_threshold: float = 1.0,
        subpixel: str = "soft",
        laf_scale: Optional[float] = None,
        pretrained: bool = True,
    ) -> None:
        super().__init__()
        check_positive(max_keypoints, "max_keypoints", integer=True)
        check_positive(patch_size, "patch_size", integer=True)
        if window_size is not None:
            check_positive(window_size, "window_size", integer=True, allow_zero=True)
        if min_distance is not None:
            check_positive(min_distance, "min_distance", allow_zero=True)
        check_positive(fast_threshold, "fast_threshold", integer=True)
        check_positive(mutual_threshold, "mutual_threshold")
        if subpixel not in ("soft", "quadratic"):
            raise ValueRangeError(f"subpixel must be 'soft' or 'quadratic', got {subpixel!r}")
        if laf_scale is not None:
            check_positive(laf_scale, "laf_scale")
        if descriptor is None:
            from .descriptor import SELCDescriptor

            descriptor = SELCDescriptor.from_pretrained() if pretrained else SELCDescriptor()
        self.descriptor = descriptor
        self.max_keypoints = int(max_keypoints)
        self.patch_size = int(patch_size)
        self.window_size = window_size
        self.min_distance = min_distance
        self.fast_threshold = int(fast_threshold)
        self.min_confidence = float(min_confidence)
        self.mutual_threshold = float(mutual_threshold)
        self.subpixel = subpixel
        self.laf_scale = float(laf_scale) if laf_scale is not None else self.patch_size / 2.0

    def _keypoints(self, image0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """FAST corners of each image ``(B,N,2)`` and the mask of the real (not padding) rows ``(B,N)``."""
        from .supervision import detect_fast

        h, w = int(image0.shape[-2]), int(image0.shape[-1])
        min_distance = self.min_distance if self.min_distance is not None else default_min_distance(h, w)
        kps, resp = detect_fast(
            image0.detach(), self.max_keypoints, min_distance, self.fast_threshold, nms=True
        )
        return kps.to(image0.dtype), resp > 0

    def forward(self, data: dict[str, Any]) -> dict[str, torch.Tensor]:
        """Match ``data["image0"]`` to ``data["image1"]`` (see the class docstring for the keys)."""
        if not isinstance(data, dict) or "image0" not in data or "image1" not in data:
            raise ShapeError("data must be a dict with 'image0' and 'image1' tensors (B,C,H,W)")
        image0 = check_image(data["image0"], "image0", channels=(1, 3))
        image1 = check_image(data["image1"], "image1", channels=(1, 3))
        if image0.shape[:2] != image1.shape[:2]:
            raise ShapeError(
                f"image0 {tuple(image0.shape)} and image1 {tuple(image1.shape)} must agree in B and C"
            )
        check_same_device(("image0", image0), ("image1", image1))
        b = int(image0.shape[0])
        if data.get("keypoints0") is not None:
            kps = data["keypoints0"]
            if isinstance(kps, torch.Tensor) and kps.dim() == 2 and b == 1:
                kps = kps[None]
            kps = check_keypoints(kps, "keypoints0", batch=b).to(image0.dtype)
            check_same_device(("image0", image0), ("keypoints0", kps))
            real = torch.ones(kps.shape[:2], dtype=torch.bool, device=kps.device)
        else:
            kps, real = self._keypoints(image0)
        h1, w1 = int(image1.shape[-2]), int(image1.shape[-1])
        size = self.window_size
        if size is None:
            size = default_window_size(h1, w1, self.patch_size)
        window = size if size > self.patch_size else None
        out = local_match(
            image0,
            image1,
            kps,
            cast(nn.Module, self.descriptor),
            None,
            self.patch_size,
            window,
            mutual_check=True,
            mutual_threshold=self.mutual_threshold,
            min_confidence=self.min_confidence,
            subpixel=self.subpixel,
        )
        valid = out["valid"] & real
        batch_idx, point_idx = valid.nonzero(as_tuple=True)
        keypoints0 = kps[batch_idx, point_idx]
        keypoints1 = out["keypoints1"][batch_idx, point_idx]
        scale = keypoints0.new_full((1, int(keypoints0.shape[0]), 1, 1), self.laf_scale)
        return {
            "keypoints0": keypoints0,
            "keypoints1": keypoints1,
            "confidence": out["confidence"][batch_idx, point_idx],
            "batch_indexes": batch_idx.long(),
            "lafs0": laf_from_center_scale_ori(keypoints0[None], scale),
            "lafs1": laf_from_center_scale_ori(keypoints1[None], scale),
        }

    def extra_repr(self) -> str:
        return (
            f"max_keypoints={self.max_keypoints}, patch_size={self.patch_size}, "
            f"window_size={self.window_size}, "
            f"min_confidence={self.min_confidence}, mutual_threshold={self.mutual_threshold}"
        )
