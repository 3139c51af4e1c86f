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

from typing import Any, Optional, Union

import torch
from kornia.feature import laf_from_center_scale_ori
from torch import nn

from ._checks import check_image, check_keypoints, check_positive, check_same_device
from .backends import _resolve_descriptor
from .config import MatchConfig, merge_config
from .detection import detect_fast
from .errors import ShapeError
from .frames import check_unit_range, to_channels
from .matching import match_pyramid
from .pyramid import build_pyramid
from .tracker.redetect import default_min_distance

__all__ = ["SELCMatcher"]


class SELCMatcher(nn.Module):
    r"""LoFTR-style matcher: FAST keypoints in ``image0`` (or given ones) found in ``image1`` by SELC.

    For each image pair of the batch, FAST corners (OpenCV, NMS, strongest first, at least ``min_distance``
    apart: :func:`kornia_selc.detection.detect_fast`) are detected in ``image0`` unless
    ``data["keypoints0"]`` is given; each is matched into ``image1`` with the search levels of the config
    (:func:`~kornia_selc.local_match`: coarse to fine, mutual check); the matches that pass every check are
    returned, flattened over the batch.

    Args:
        descriptor: dense patch descriptor (default: :meth:`SELCDescriptor.from_pretrained()
            <kornia_selc.SELCDescriptor.from_pretrained>`, or random weights with ``pretrained=False``).
        config: a :class:`~kornia_selc.config.MatchConfig` or a preset name (default ``"default"``: the
            coarse window from ``image1``'s size; ``levels=1`` for the fine level only).
        max_keypoints: FAST corners per image (ignored when ``keypoints0`` is given).
        min_distance: smallest distance between FAST corners; ``None``:
            :func:`~kornia_selc.tracker.default_min_distance`.
        fast_threshold: FAST threshold on the 0..255 scale.
        laf_scale: scale of the returned LAFs in pixels (default half the fine patch side, the region the
            descriptor sees around the point).
        pretrained: load the shipped weights when ``descriptor`` is not given.
        backend: ``None`` runs the descriptor module itself (differentiable); a backend name of
            :mod:`kornia_selc.backends` runs it for inference only.
        overrides: config fields, e.g. ``window_size=128``, ``min_confidence=0.6``.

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
        config: Union[MatchConfig, str, None] = None,
        max_keypoints: int = 500,
        min_distance: Optional[float] = None,
        fast_threshold: int = 20,
        laf_scale: Optional[float] = None,
        pretrained: bool = True,
        backend: Optional[str] = None,
        **overrides: Any,
    ) -> None:
        super().__init__()
        self.config = merge_config(MatchConfig, config, **overrides)
        check_positive(max_keypoints, "max_keypoints", integer=True)
        if min_distance is not None:
            check_positive(min_distance, "min_distance", allow_zero=True)
        check_positive(fast_threshold, "fast_threshold", integer=True)
        if laf_scale is not None:
            check_positive(laf_scale, "laf_scale")
        self.descriptor, self._run = _resolve_descriptor(descriptor, pretrained, backend)
        self.backend = backend
        self.max_keypoints = int(max_keypoints)
        self.min_distance = min_distance
        self.fast_threshold = int(fast_threshold)
        fine = self.config.fine_patch_size
        self.laf_scale = float(laf_scale) if laf_scale is not None else fine / 2.0

    def _keypoints(self, image0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """FAST corners of each image ``(B,N,2)`` and the mask of the real (not padding) rows ``(B,N)``."""
        h, w = int(image0.shape[-2]), int(image0.shape[-1])
        min_distance = self.min_distance if self.min_distance is not None else default_min_distance(h, w)
        kps, resp = detect_fast(image0.detach(), self.max_keypoints, min_distance, self.fast_threshold, nms=True)
        return kps.to(image0.dtype), resp > 0

    def forward(self, data: dict[str, Any]) -> dict[str, torch.Tensor]:
        """Match ``data["image0"]`` to ``data["image1"]`` (see the class docstring for the keys)."""
        if not isinstance(data, dict) or "image0" not in data or "image1" not in data:
            raise ShapeError("data must be a dict with 'image0' and 'image1' tensors (B,C,H,W)")
        image0 = check_image(data["image0"], "image0", channels=(1, 3))
        image1 = check_image(data["image1"], "image1", channels=(1, 3))
        if image0.shape[:2] != image1.shape[:2]:
            raise ShapeError(f"image0 {tuple(image0.shape)} and image1 {tuple(image1.shape)} must agree in B and C")
        check_same_device(("image0", image0), ("image1", image1))
        b = int(image0.shape[0])
        if data.get("keypoints0") is not None:
            kps = data["keypoints0"]
            if isinstance(kps, torch.Tensor) and kps.dim() == 2 and b == 1:
                kps = kps[None]
            kps = check_keypoints(kps, "keypoints0", batch=b).to(torch.promote_types(image0.dtype, torch.float32))
            check_same_device(("image0", image0), ("keypoints0", kps))
            real = torch.ones(kps.shape[:2], dtype=torch.bool, device=kps.device)
        else:
            kps, real = self._keypoints(image0)
        check_unit_range(image0, "image0")
        check_unit_range(image1, "image1")
        channels = self._run.in_channels
        gray0, gray1 = to_channels(image0, channels, "image0"), to_channels(image1, channels, "image1")
        pyramid = build_pyramid((int(image1.shape[-2]), int(image1.shape[-1])), self.config)
        if self.backend is None:
            out = match_pyramid(pyramid, self._run, gray0, gray1, kps, None, self.config)
        else:
            with torch.inference_mode():
                out = match_pyramid(pyramid, self._run, gray0, gray1, kps, None, self.config)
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
        return f"max_keypoints={self.max_keypoints}, config={self.config}, backend={self.backend!r}"
