"""The methods compared by the evaluation: each places the FAST keypoints of one image in another.

Every method is an :class:`torch.nn.Module` with the same call, so the benchmarks treat them alike::

    out = method(image0, image1, keypoints0)   # images (B,C,H,W) in [0, 1], keypoints0 (B,N,2)
    out["keypoints1"]                          # (B,N,2) positions in image1 (NaN where not returned)
    out["valid"]                               # (B,N) bool, the points the method returns

- :class:`SELCMethod`: :func:`~kornia_selc.local_match` with a SELC descriptor, single level or pyramid.
- :class:`LKMethod`: OpenCV pyramidal Lucas-Kanade, forward-backward checked
  (:func:`~kornia_selc.supervision.bidirectional_lk`).
- :class:`OpenCVDescriptorMethod`: ORB or SIFT descriptors at FAST points of both images, matched by mutual
  nearest neighbour (``cv2.BFMatcher(crossCheck=True)``).
- :class:`KorniaDescriptorMethod`: a kornia learned descriptor (XFeat, HardNet, SOSNet) at FAST points of both
  images, mutual nearest neighbour (:func:`kornia.feature.match_mnn`). Its weights must already be on disk
  (:func:`find_kornia_weights`); nothing is ever downloaded.

The descriptor methods detect FAST in ``image1`` with the same settings (:class:`FastConfig`) as the protocol
uses for ``image0`` ("FAST + X", paper Sec. VI-C).

Matchers that detect their own keypoints (kornia's :class:`~kornia.feature.LoFTR` and
:class:`~kornia.feature.LocalFeatureMatcher`, a LightGlue pipeline, OpenCV's ORB / SIFT) cannot place the
protocol's FAST points; :class:`MatcherMethod` runs any of them (a module returning a LoFTR-style dict) and
returns *its own* matches, ``keypoints0`` included, so that the evaluation scores all of them (MMA over all its
matches; recall over its own matches whose truth lies in the image), optionally after
:class:`~kornia_selc.SELCRefiner` (the ``+selc`` names).
"""

from __future__ import annotations

import abc
import os
from dataclasses import dataclass
from typing import Callable, Optional, Sequence, Union

import cv2
import kornia.feature
import numpy as np
import torch
from torch import nn

from .._checks import check_image, check_keypoints, check_names, check_positive, check_same_device
from ..backends import make_backend
from ..config import MatchConfig, merge_config
from ..detection import detect_fast
from ..errors import ShapeError, ValueRangeError, WeightsError
from ..frames import gray_u8, to_channels
from ..matching import local_match
from ..refiner import SELCRefiner
from ..supervision import bidirectional_lk
from .matchers import (
    KORNIA_FEATURES,
    MATCHER_NAMES,
    REFINED_SUFFIX,
    MatcherMethod,
    OpenCVMatcher,
    build_matcher,
    find_kornia_weights,
    load_kornia_feature,
    load_loftr,
)

__all__ = [
    "KORNIA_FEATURES",
    "MATCHER_NAMES",
    "METHOD_NAMES",
    "REFINED_SUFFIX",
    "FastConfig",
    "KorniaDescriptorMethod",
    "LKMethod",
    "MatcherMethod",
    "OpenCVDescriptorMethod",
    "OpenCVMatcher",
    "SELCMethod",
    "build_matcher",
    "build_methods",
    "find_kornia_weights",
    "load_kornia_feature",
    "load_loftr",
]

_KORNIA_LABELS = {"xfeat": "XFeat", "hardnet": "HardNet", "sosnet": "SOSNet"}


#: Every method name :func:`build_methods` knows.
METHOD_NAMES: tuple[str, ...] = (
    "selc",
    "selc-pyramid",
    "lk",
    "orb",
    "sift",
    *KORNIA_FEATURES,
    *(name + suffix for name in MATCHER_NAMES for suffix in ("", REFINED_SUFFIX)),
)

PathLike = Union[str, "os.PathLike[str]"]


@dataclass(frozen=True)
class FastConfig:
    """FAST settings of the protocol (:func:`~kornia_selc.supervision.detect_fast`): top ``max_points`` by
    response after NMS, at least ``min_distance`` pixels apart, FAST ``threshold`` on the 0..255 scale."""

    max_points: int = 500
    min_distance: float = 10.0
    threshold: int = 20

    def __post_init__(self) -> None:
        check_positive(self.max_points, "max_points", integer=True)
        check_positive(self.min_distance, "min_distance", allow_zero=True)
        check_positive(self.threshold, "threshold", integer=True)

    def detect(self, image: torch.Tensor) -> torch.Tensor:
        """FAST keypoints ``(N,2)`` of one ``(C,H,W)`` image, strongest first."""
        keypoints, _ = detect_fast(image, self.max_points, self.min_distance, self.threshold, nms=True)
        return keypoints


def _check_pair(image0: object, image1: object, keypoints0: object) -> tuple[torch.Tensor, ...]:
    image0 = check_image(image0, "image0", channels=(1, 3))
    image1 = check_image(image1, "image1", channels=(1, 3))
    if image0.shape[0] != image1.shape[0]:
        raise ShapeError(f"image0 {tuple(image0.shape)} and image1 {tuple(image1.shape)} must agree in B")
    keypoints0 = check_keypoints(keypoints0, "keypoints0", batch=image0.shape[0])
    check_same_device(("image0", image0), ("image1", image1), ("keypoints0", keypoints0))
    return image0, image1, keypoints0


def _output(keypoints1: torch.Tensor, valid: torch.Tensor) -> dict[str, torch.Tensor]:
    nan = torch.full_like(keypoints1, float("nan"))
    return {"keypoints1": torch.where(valid[..., None], keypoints1, nan), "valid": valid}


# ------------------------------------------------------------------------------------------------- SELC
class SELCMethod(nn.Module):
    r"""FAST + SELC: each keypoint is searched in patches of ``image1`` around the same position.

    Runs :func:`~kornia_selc.local_match` in :func:`torch.inference_mode` on an inference backend
    (:mod:`kornia_selc.backends`); a point is returned when it passes every check of the matcher
    (confidence, mutual check, peak inside its patch) and lands inside ``image1``. Keypoints are processed
    ``chunk_size`` at a time so that large patches fit in memory.

    Args:
        descriptor: dense descriptor, e.g. :class:`~kornia_selc.SELCDescriptor` (or any
            :class:`~kornia_selc.backends.DenseDescriptor`).
        config: a :class:`~kornia_selc.config.MatchConfig` or preset name.
        chunk_size: keypoints per descriptor call (``None``: about :math:`2^{21}` patch pixels per call).
        label: name shown in tables (default built from the settings; it names the descriptor's class when
            that is not :class:`~kornia_selc.SELCDescriptor`).
        backend: inference backend.
        overrides: config fields (``patch_size``, ``levels``, ``window_size``, ``min_confidence``, ...).

    Example:
        >>> method = SELCMethod(SELCDescriptor().eval(), patch_size=16, levels=1)
        >>> image = torch.rand(1, 1, 48, 48)
        >>> out = method(image, image, torch.tensor([[[20.0, 24.0], [30.0, 10.0]]]))
        >>> out["keypoints1"].shape, out["valid"].shape
        (torch.Size([1, 2, 2]), torch.Size([1, 2]))
    """

    def __init__(
        self,
        descriptor: object,
        config: Union[MatchConfig, str, None] = None,
        chunk_size: Optional[int] = None,
        label: Optional[str] = None,
        backend: str = "auto",
        **overrides: object,
    ) -> None:
        super().__init__()
        if chunk_size is not None:
            check_positive(chunk_size, "chunk_size", integer=True)
        self.config = merge_config(MatchConfig, config, **overrides)
        self.descriptor = descriptor
        self._run = make_backend(descriptor, backend)
        self.chunk_size = chunk_size
        if label is None:
            kind = type(descriptor).__name__
            name = "SELC" if kind == "SELCDescriptor" else f"SELC matcher + {kind}"
            patch = self.config.patch_size
            if self.config.levels == 1:
                label = f"FAST + {name} (single, P={patch})"
            else:
                window = "auto" if self.config.window_size is None else self.config.window_size
                label = f"FAST + {name} (pyramid, P={patch}, W={window})"
        self.label = label

    def _chunk(self) -> int:
        if self.chunk_size is not None:
            return self.chunk_size
        side = self.config.coarse_patch_size
        return max(1, (1 << 21) // (side * side))

    def forward(self, image0: torch.Tensor, image1: torch.Tensor, keypoints0: torch.Tensor) -> dict[str, torch.Tensor]:
        """Place ``keypoints0`` :math:`(B,N,2)` of ``image0`` in ``image1`` (both :math:`(B,C,H,W)`).

        Returns:
            dict with ``keypoints1 (B,N,2)`` (NaN where not returned) and ``valid (B,N)`` bool.
        """
        image0, image1, keypoints0 = _check_pair(image0, image1, keypoints0)
        keypoints0 = keypoints0.to(image0.dtype)
        chunk = self._chunk()
        points, valids = [], []
        with torch.inference_mode():
            for start in range(0, max(keypoints0.shape[1], 1), chunk):
                res = local_match(image0, image1, keypoints0[:, start : start + chunk], self._run, config=self.config)
                points.append(res["keypoints1"])
                valids.append(res["valid"])
        return _output(torch.cat(points, dim=1), torch.cat(valids, dim=1))


# --------------------------------------------------------------------------------------------------- LK
class LKMethod(nn.Module):
    r"""FAST + OpenCV LK: pyramidal Lucas-Kanade forward, then backward.

    Runs :func:`~kornia_selc.supervision.bidirectional_lk`.

    A point is returned when both runs succeed, the backward run lands within ``fb_threshold`` pixels of the
    start and the forward result is inside ``image1``.

    Args:
        win_size: LK window side (21, as OpenCV front ends use).
        levels: pyramid levels including full resolution (3: OpenCV ``maxLevel=2``).
        fb_threshold: largest forward-backward error in pixels (1.0, like SELC's mutual check).

    Example:
        >>> import numpy as np, skimage.data
        >>> image = torch.from_numpy(skimage.data.camera()).float()[None, None] / 255
        >>> out = LKMethod()(image, image, torch.tensor([[[200.0, 63.0]]]))
        >>> out["valid"]
        tensor([[True]])
    """

    def __init__(self, win_size: int = 21, levels: int = 3, fb_threshold: float = 1.0) -> None:
        super().__init__()
        self.win_size = win_size
        self.levels = levels
        self.fb_threshold = fb_threshold
        self.label = f"FAST + LK (bidirectional, {win_size}x{win_size}, {levels} levels)"

    def forward(self, image0: torch.Tensor, image1: torch.Tensor, keypoints0: torch.Tensor) -> dict[str, torch.Tensor]:
        """Place ``keypoints0`` :math:`(B,N,2)` of ``image0`` in ``image1`` (both :math:`(B,C,H,W)`).

        Returns:
            dict with ``keypoints1 (B,N,2)`` (NaN where not returned) and ``valid (B,N)`` bool.
        """
        image0, image1, keypoints0 = _check_pair(image0, image1, keypoints0)
        points1, valid, _ = bidirectional_lk(
            image0,
            image1,
            keypoints0,
            win_size=self.win_size,
            levels=self.levels,
            fb_threshold=self.fb_threshold,
        )
        return _output(points1.to(keypoints0.dtype), valid)


# ------------------------------------------------------------------------------------- descriptors + MNN
class _DescriptorMatchingMethod(nn.Module, abc.ABC):
    """FAST in ``image1``, descriptors at both point sets, mutual nearest neighbour."""

    def __init__(self, fast: Optional[FastConfig]) -> None:
        super().__init__()
        self.fast = FastConfig() if fast is None else fast

    @abc.abstractmethod
    def _match_one(
        self, image0: torch.Tensor, image1: torch.Tensor, kp0: torch.Tensor, kp1: torch.Tensor
    ) -> tuple[np.ndarray, np.ndarray]:
        """Indices ``(i0, i1)`` of the mutual nearest neighbours between ``kp0`` and ``kp1``."""

    def forward(self, image0: torch.Tensor, image1: torch.Tensor, keypoints0: torch.Tensor) -> dict[str, torch.Tensor]:
        """Place ``keypoints0`` :math:`(B,N,2)` of ``image0`` in ``image1`` (both :math:`(B,C,H,W)`).

        Returns:
            dict with ``keypoints1 (B,N,2)`` (NaN where not returned) and ``valid (B,N)`` bool.
        """
        image0, image1, keypoints0 = _check_pair(image0, image1, keypoints0)
        b, n = keypoints0.shape[:2]
        points1 = torch.full((b, n, 2), float("nan"), dtype=keypoints0.dtype, device=keypoints0.device)
        valid = torch.zeros((b, n), dtype=torch.bool, device=keypoints0.device)
        with torch.inference_mode():
            for i in range(b):
                kp1 = self.fast.detect(image1[i]).to(keypoints0.dtype)
                if n == 0 or kp1.shape[0] == 0:
                    continue
                i0, i1 = self._match_one(image0[i], image1[i], keypoints0[i], kp1)
                if i0.size:
                    idx0 = torch.from_numpy(i0).to(keypoints0.device)
                    points1[i, idx0] = kp1[torch.from_numpy(i1).to(keypoints0.device)]
                    valid[i, idx0] = True
        return {"keypoints1": points1, "valid": valid}


class OpenCVDescriptorMethod(_DescriptorMatchingMethod):
    r"""FAST + ORB / SIFT: OpenCV descriptors computed at the FAST points, mutual nearest neighbour matching.

    Descriptors are computed upright (keypoint angle 0) at a fixed keypoint size, like the other methods,
    which do not estimate orientation or scale either. OpenCV drops keypoints too close to the border for its
    descriptor (ORB: 31 pixels); those are not returned.

    Args:
        kind: ``"orb"`` (Hamming distance) or ``"sift"`` (L2 distance).
        fast: FAST settings for the keypoints of ``image1``.
        keypoint_size: diameter of the described region in pixels (default: 31 for ORB, 12 for SIFT).

    Example:
        >>> import skimage.data
        >>> image = torch.from_numpy(skimage.data.camera()).float()[None, None] / 255
        >>> method = OpenCVDescriptorMethod("orb", FastConfig(max_points=50))
        >>> kp0 = FastConfig(max_points=50).detect(image[0])[None]
        >>> out = method(image, image, kp0)
        >>> bool((out["keypoints1"][out["valid"]] == kp0[out["valid"]]).all()), int(out["valid"].sum()) > 25
        (True, True)
    """

    def __init__(self, kind: str = "orb", fast: Optional[FastConfig] = None, keypoint_size: Optional[float] = None):
        if not isinstance(kind, str) or kind not in ("orb", "sift"):
            raise ValueRangeError(f"kind must be 'orb' or 'sift', got {kind!r}")
        if keypoint_size is not None:
            check_positive(keypoint_size, "keypoint_size")
        super().__init__(fast)
        self.kind = kind
        self.keypoint_size = float(keypoint_size if keypoint_size is not None else (31.0 if kind == "orb" else 12.0))
        self.label = f"FAST + {kind.upper()} (MNN)"

    def _extractor(self) -> cv2.Feature2D:
        return cv2.ORB.create() if self.kind == "orb" else cv2.SIFT.create()

    def _describe(self, gray: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, Optional[np.ndarray]]:
        kps = [cv2.KeyPoint(float(x), float(y), self.keypoint_size, 0.0, 0.0, 0, i) for i, (x, y) in enumerate(points)]
        kept, desc = self._extractor().compute(gray, kps)
        return np.array([k.class_id for k in kept], dtype=np.int64), desc

    def _match_one(
        self, image0: torch.Tensor, image1: torch.Tensor, kp0: torch.Tensor, kp1: torch.Tensor
    ) -> tuple[np.ndarray, np.ndarray]:
        ids0, d0 = self._describe(gray_u8(image0)[0], kp0.detach().cpu().numpy())
        ids1, d1 = self._describe(gray_u8(image1)[0], kp1.detach().cpu().numpy())
        empty = np.zeros((0,), np.int64)
        if d0 is None or d1 is None or len(ids0) == 0 or len(ids1) == 0:
            return empty, empty
        norm = cv2.NORM_HAMMING if self.kind == "orb" else cv2.NORM_L2
        matches = cv2.BFMatcher(norm, crossCheck=True).match(d0, d1)
        if not matches:
            return empty, empty
        q = np.array([m.queryIdx for m in matches], dtype=np.int64)
        t = np.array([m.trainIdx for m in matches], dtype=np.int64)
        return ids0[q], ids1[t]


class KorniaDescriptorMethod(_DescriptorMatchingMethod):
    r"""FAST + a kornia learned descriptor, mutual nearest neighbour (:func:`kornia.feature.match_mnn`).

    ``"xfeat"``: XFeat's dense descriptor map of the whole image (resized to a multiple of 32, as XFeat does)
    sampled bicubically at the FAST points. ``"hardnet"`` / ``"sosnet"``: a 32x32 patch of ``patch_support``
    pixels around each FAST point (upright, :func:`kornia.feature.extract_patches_from_pyramid`).

    Args:
        name: ``"xfeat"``, ``"hardnet"`` or ``"sosnet"``.
        model: the kornia module (see :func:`load_kornia_feature`).
        fast: FAST settings for the keypoints of ``image1``.
        patch_support: side in pixels of the region a patch descriptor sees.
    """

    def __init__(self, name: str, model: nn.Module, fast: Optional[FastConfig] = None, patch_support: float = 32.0):
        super().__init__(fast)
        if name not in KORNIA_FEATURES:
            raise ValueRangeError(f"name must be one of {tuple(KORNIA_FEATURES)}, got {name!r}")
        check_positive(patch_support, "patch_support")
        self.name = name
        self.model = model
        self.patch_support = float(patch_support)
        self.label = f"FAST + {_KORNIA_LABELS[name]} (MNN)"

    def _describe(self, image: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        gray = to_channels(image[None], 1).float()
        pts = points[None].float()
        if self.name == "xfeat":
            model = self.model
            x, rh, rw = model._preprocess_tensor(gray)  # type: ignore[operator]
            feats, _, _ = model.net(x)  # type: ignore[operator]
            feats = torch.nn.functional.normalize(feats, dim=1)
            scale = pts.new_tensor([rw, rh])
            pos = (pts + 0.5) / scale - 0.5  # input pixels -> resized-image pixels
            desc = model.interpolator(feats, pos, H=x.shape[-2], W=x.shape[-1])  # type: ignore[operator]
            return torch.nn.functional.normalize(desc[0], dim=-1)
        n = pts.shape[1]
        laf = kornia.feature.laf_from_center_scale_ori(
            pts, pts.new_full((1, n, 1, 1), self.patch_support / 2.0), pts.new_zeros((1, n, 1))
        )
        patches = kornia.feature.extract_patches_from_pyramid(gray, laf, PS=32)[0]
        return self.model(patches)

    def _match_one(
        self, image0: torch.Tensor, image1: torch.Tensor, kp0: torch.Tensor, kp1: torch.Tensor
    ) -> tuple[np.ndarray, np.ndarray]:
        d0 = self._describe(image0, kp0)
        d1 = self._describe(image1, kp1)
        _, idx = kornia.feature.match_mnn(d0, d1)
        pairs = idx.cpu().numpy().astype(np.int64)
        return pairs[:, 0], pairs[:, 1]


# ---------------------------------------------------------------------------------------------- factory
def build_methods(
    names: Sequence[str],
    descriptor: Optional[nn.Module] = None,
    fast: Optional[FastConfig] = None,
    config: Union[MatchConfig, str, None] = None,
    lk_fb_threshold: float = 1.0,
    kornia_weights: Optional[PathLike] = None,
    descriptor_factory: Optional[Callable[[], nn.Module]] = None,
    max_features: int = 1000,
    refiner_config: Union[MatchConfig, str, None] = None,
) -> tuple[dict[str, nn.Module], dict[str, str]]:
    """The methods named in ``names`` (see :data:`METHOD_NAMES`), and why any of them was skipped.

    Args:
        names: method names, in the order of the tables.
        descriptor: descriptor of the SELC methods; when ``None`` it comes from ``descriptor_factory``
            (default :meth:`~kornia_selc.SELCDescriptor.from_pretrained`, which raises a
            :class:`~kornia_selc.WeightsError` naming the missing file).
        fast: FAST settings of the descriptor methods.
        config: settings of the SELC methods (a :class:`~kornia_selc.config.MatchConfig` or preset name);
            default ``"wide"`` (a 256 px coarse window covers the motion of HPatches-style pairs at 480x640).
            ``"selc"`` runs its fine level only (``levels=1``), ``"selc-pyramid"`` all its levels.
        lk_fb_threshold: forward-backward threshold of ``"lk"``.
        kornia_weights: extra folder to look for kornia weights in (see :func:`find_kornia_weights`).
        descriptor_factory: how to make the descriptor when ``descriptor`` is ``None``.
        max_features: keypoints per image of the matchers of :data:`MATCHER_NAMES`.
        refiner_config: config of the ``+selc`` refiner (:class:`~kornia_selc.SELCRefiner`; default its own).

    Returns:
        ``(methods, skipped)``: name -> module, and name -> reason for the kornia models whose weights are
        not on disk.

    Example:
        >>> methods, skipped = build_methods(["selc", "lk", "orb", "kornia-sift+selc"], descriptor=SELCDescriptor())
        >>> list(methods)
        ['selc', 'lk', 'orb', 'kornia-sift+selc']
    """
    names = check_names(names, "names")
    unknown = [n for n in names if n not in METHOD_NAMES]
    if unknown:
        raise ValueRangeError(f"unknown method(s) {unknown}; choose from {METHOD_NAMES}")
    if not names:
        raise ValueRangeError("names must hold at least one method")
    fast = FastConfig() if fast is None else fast
    if descriptor is None and any(n.startswith("selc") or n.endswith(REFINED_SUFFIX) for n in names):
        if descriptor_factory is None:
            from ..descriptor import SELCDescriptor

            descriptor = SELCDescriptor.from_pretrained()
        else:
            descriptor = descriptor_factory()
    settings = merge_config(MatchConfig, "wide" if config is None else config)
    methods: dict[str, nn.Module] = {}
    skipped: dict[str, str] = {}
    for name in names:
        if name == "selc":
            methods[name] = SELCMethod(descriptor, settings.replace(levels=1))
        elif name == "selc-pyramid":
            methods[name] = SELCMethod(descriptor, settings)
        elif name == "lk":
            methods[name] = LKMethod(fb_threshold=lk_fb_threshold)
        elif name in ("orb", "sift"):
            methods[name] = OpenCVDescriptorMethod(name, fast)
        elif name.removesuffix(REFINED_SUFFIX) in MATCHER_NAMES:
            refiner = None
            if name.endswith(REFINED_SUFFIX):
                refiner = SELCRefiner(descriptor, refiner_config, backend="auto")
            try:
                methods[name] = build_matcher(name.removesuffix(REFINED_SUFFIX), refiner, max_features, kornia_weights)
            except WeightsError as exc:
                skipped[name] = str(exc)
        else:
            try:
                model = load_kornia_feature(name, kornia_weights)
            except WeightsError as exc:
                skipped[name] = str(exc)
                continue
            methods[name] = KorniaDescriptorMethod(name, model, fast)
    return methods, skipped
