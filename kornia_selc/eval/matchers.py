"""Matchers the evaluation runs that are not SELC: weights found on disk (never downloaded), and matchers with
their own keypoints (kornia's LoFTR / LocalFeatureMatcher / LightGlue pipelines, OpenCV ORB / SIFT), optionally
refined by :class:`~kornia_selc.SELCRefiner`. :mod:`kornia_selc.eval.methods` builds methods from them."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional, Union

import cv2
import kornia.feature
import numpy as np
import torch
from torch import nn

from .._checks import check_choice, check_image, check_path, check_positive, check_same_device, check_single_pair
from ..errors import ShapeError, ValueRangeError, WeightsError
from ..frames import gray_u8, to_channels

__all__ = [
    "KORNIA_FEATURES",
    "KORNIA_WEIGHT_FILES",
    "MATCHER_NAMES",
    "REFINED_SUFFIX",
    "MatcherMethod",
    "OpenCVMatcher",
    "build_matcher",
    "find_kornia_weights",
    "load_kornia_feature",
    "load_loftr",
]

PathLike = Union[str, "os.PathLike[str]"]

#: kornia learned features usable as "FAST + X" and the file name their weights have in torch's hub cache.
KORNIA_FEATURES: dict[str, str] = {
    "xfeat": "xfeat.pt",
    "hardnet": "checkpoint_liberty_with_aug.pth",
    "sosnet": "sosnet_32x32_liberty.pth",
}

#: Weight files looked for on disk (never downloaded): the kornia features and LoFTR's outdoor model.
KORNIA_WEIGHT_FILES: dict[str, str] = {**KORNIA_FEATURES, "loftr": "loftr_outdoor.ckpt"}

#: Matchers with their own keypoints (:class:`MatcherMethod`), each also with ``+selc`` (refined); the last
#: three are the pretrained peers of :mod:`kornia_selc.peers` (weights from installed wheels).
MATCHER_NAMES: tuple[str, ...] = (
    "kornia-sift",
    "loftr",
    "opencv-orb",
    "opencv-sift",
    "disk-lightglue",
    "xfeat-mnn",
    "xfeat-lighterglue",
)

#: Labels of the pretrained peers in tables.
_PEER_LABELS = {
    "disk-lightglue": "DISK + LightGlue",
    "xfeat-mnn": "XFeat + MNN",
    "xfeat-lighterglue": "XFeat + LighterGlue",
}

#: Suffix of a matcher name whose matches :class:`~kornia_selc.SELCRefiner` refines.
REFINED_SUFFIX = "+selc"


def find_kornia_weights(name: str, directory: Optional[PathLike] = None) -> Optional[Path]:
    """Where the weights of a kornia model already are on disk, or ``None``; never downloads.

    Looks for ``KORNIA_WEIGHT_FILES[name]`` (a learned feature of :data:`KORNIA_FEATURES`, or ``"loftr"``:
    ``loftr_outdoor.ckpt``) in ``directory`` (and its ``checkpoints/`` folder) when given, then in torch's
    hub cache (``torch.hub.get_dir()/checkpoints``), where kornia stores the files it downloads.

    Example:
        >>> import pathlib, tempfile
        >>> folder = pathlib.Path(tempfile.mkdtemp())
        >>> _ = (folder / "xfeat.pt").write_bytes(b"")
        >>> find_kornia_weights("xfeat", folder) == folder / "xfeat.pt"
        True
    """
    check_choice(name, "name", tuple(KORNIA_WEIGHT_FILES))
    file = KORNIA_WEIGHT_FILES[name]
    folders: list[Path] = []
    if directory is not None:
        directory = check_path(directory, "directory")
        folders += [directory, directory / "checkpoints"]
    folders.append(Path(torch.hub.get_dir()) / "checkpoints")
    for folder in folders:
        if (folder / file).is_file():
            return folder / file
    return None


def load_kornia_feature(name: str, directory: Optional[PathLike] = None) -> nn.Module:
    """A kornia learned feature (``"xfeat"``, ``"hardnet"``, ``"sosnet"``) with weights read from disk.

    The model is built with random weights (no download), then its state dict is loaded with
    ``torch.load(..., weights_only=True)`` from the file :func:`find_kornia_weights` finds.

    Raises:
        WeightsError: no weights file is on disk, or it does not fit the model.
    """
    check_choice(name, "name", tuple(KORNIA_FEATURES))
    model: nn.Module
    target: nn.Module
    if name == "xfeat":
        model = kornia.feature.XFeat()
        target = model.net
    elif name == "hardnet":
        model = target = kornia.feature.HardNet(pretrained=False)
    else:
        model = target = kornia.feature.SOSNet(pretrained=False)
    _load_local_weights(name, target, directory)
    return model.eval()


def _load_local_weights(name: str, target: nn.Module, directory: Optional[PathLike]) -> None:
    """Load the file :func:`find_kornia_weights` finds for ``name`` into ``target`` (a WeightsError if none)."""
    path = find_kornia_weights(name, directory)
    if path is None:
        where = f"{directory} or " if directory is not None else ""
        raise WeightsError(
            f"no local weights for kornia {name}: {KORNIA_WEIGHT_FILES[name]} is not in {where}"
            f"{Path(torch.hub.get_dir()) / 'checkpoints'} (it is never downloaded here)"
        )
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
        if isinstance(state, dict) and isinstance(state.get("state_dict"), dict):
            state = state["state_dict"]
        target.load_state_dict(state)
    except Exception as exc:  # torch raises several types for truncated or foreign files
        raise WeightsError(f"weights file {path} does not fit kornia {name}: {exc}") from exc


def load_loftr(directory: Optional[PathLike] = None) -> nn.Module:
    """kornia's :class:`~kornia.feature.LoFTR` (outdoor) with weights read from disk (never downloaded).

    Raises:
        WeightsError: ``loftr_outdoor.ckpt`` is not on disk (see :func:`find_kornia_weights`) or does not fit.
    """
    model = kornia.feature.LoFTR(pretrained=None)
    _load_local_weights("loftr", model, directory)
    return model.eval()


# ------------------------------------------------------------------------------- own-keypoint matchers
class OpenCVMatcher(nn.Module):
    r"""OpenCV's ORB or SIFT, detected and matched, behind the LoFTR-style dict of kornia's matchers.

    ORB descriptors are matched by mutual nearest neighbour (Hamming, ``cv2.BFMatcher(crossCheck=True)``),
    SIFT descriptors by nearest neighbour with Lowe's ratio test. Each keypoint's size and angle become its
    LAF (:func:`kornia.feature.laf_from_center_scale_ori`: scale half the size; OpenCV's angle turns
    clockwise as displayed, kornia's counter-clockwise).

    Args:
        kind: ``"orb"`` or ``"sift"``.
        max_features: keypoints detected per image.
        ratio: Lowe's ratio of SIFT matching (ignored for ORB).

    Shape:
        - data: ``{"image0": (1,C,H,W), "image1": (1,C,H,W)}`` float in [0, 1]
        - output: ``keypoints0 (M,2)``, ``keypoints1 (M,2)``, ``confidence (M,)`` (1 for ORB, one minus the
          ratio for SIFT), ``batch_indexes (M,)``, ``lafs0`` / ``lafs1 (1,M,2,3)``

    Example:
        >>> import skimage.data
        >>> image = torch.from_numpy(skimage.data.camera()[:200, :200]).float()[None, None] / 255
        >>> out = OpenCVMatcher("orb", 200)({"image0": image, "image1": image})
        >>> bool(torch.equal(out["keypoints0"], out["keypoints1"])), out["lafs1"].shape[-2:]
        (True, torch.Size([2, 3]))
    """

    def __init__(self, kind: str = "sift", max_features: int = 1000, ratio: float = 0.8) -> None:
        super().__init__()
        if kind not in ("orb", "sift"):
            raise ValueRangeError(f"kind must be 'orb' or 'sift', got {kind!r}")
        check_positive(max_features, "max_features", integer=True)
        check_positive(ratio, "ratio")
        self.kind = kind
        self.max_features = int(max_features)
        self.ratio = float(ratio)

    def _detect(self, image: torch.Tensor) -> tuple[list, Optional[np.ndarray]]:
        gray = gray_u8(image)[0]
        if self.kind == "orb":
            extractor: cv2.Feature2D = cv2.ORB.create(nfeatures=self.max_features)
        else:
            extractor = cv2.SIFT.create(nfeatures=self.max_features)
        keypoints, descriptors = extractor.detectAndCompute(gray, None)
        return list(keypoints), descriptors

    def _pairs(self, d0: np.ndarray, d1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.kind == "orb":
            found = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(d0, d1)
            rows = [(m.queryIdx, m.trainIdx, 1.0) for m in found]
        else:
            rows = []
            for pair in cv2.BFMatcher(cv2.NORM_L2).knnMatch(d0, d1, k=2):
                if len(pair) == 2 and pair[0].distance < self.ratio * pair[1].distance:
                    ratio = pair[0].distance / max(pair[1].distance, 1e-12)
                    rows.append((pair[0].queryIdx, pair[0].trainIdx, 1.0 - ratio))
        table = np.array(rows, dtype=np.float64).reshape(-1, 3)
        return table[:, 0].astype(np.int64), table[:, 1].astype(np.int64), table[:, 2]

    def forward(self, data: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Detect, describe and match ``data["image0"]`` and ``data["image1"]`` (one pair)."""
        image0, image1 = check_single_pair(data, "OpenCVMatcher")
        kps0, d0 = self._detect(image0[0])
        kps1, d1 = self._detect(image1[0])
        i0 = i1 = np.zeros((0,), np.int64)
        conf = np.zeros((0,), np.float64)
        if d0 is not None and d1 is not None and len(kps0) and len(kps1):
            i0, i1, conf = self._pairs(d0, d1)
        dtype, device = image0.dtype, image0.device

        def lafs(keypoints: list, index: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
            table = np.array([(*keypoints[i].pt, keypoints[i].size, keypoints[i].angle) for i in index], np.float64)
            rows = torch.from_numpy(table.reshape(-1, 4)).to(device, dtype)[None]
            xy = rows[..., :2]
            laf = kornia.feature.laf_from_center_scale_ori(xy, rows[..., 2, None, None] / 2.0, -rows[..., 3, None])
            return xy[0], laf

        xy0, lafs0 = lafs(kps0, i0)
        xy1, lafs1 = lafs(kps1, i1)
        return {
            "keypoints0": xy0,
            "keypoints1": xy1,
            "confidence": torch.from_numpy(conf).to(device, dtype),
            "batch_indexes": torch.zeros(len(i0), dtype=torch.long, device=device),
            "lafs0": lafs0,
            "lafs1": lafs1,
        }


class MatcherMethod(nn.Module):
    r"""Any matcher with its own keypoints as an evaluation method, optionally refined by SELC.

    ``matcher`` is a module called as ``matcher({"image0": ..., "image1": ...})`` that returns a LoFTR-style
    dict (``keypoints0``, ``keypoints1``, ``batch_indexes`` and optionally ``lafs0`` / ``lafs1``):
    :class:`kornia.feature.LoFTR`, :class:`kornia.feature.LocalFeatureMatcher` (with a
    :class:`~kornia.feature.DescriptorMatcher` or a :class:`~kornia.feature.LightGlueMatcher`),
    :class:`OpenCVMatcher`. Each image pair runs on its own under :func:`torch.inference_mode`; with a
    ``refiner`` (:class:`~kornia_selc.SELCRefiner`) its matches are refined before they are returned. The
    ``keypoints0`` argument of the evaluation's call is ignored: the method returns its own ``keypoints0``,
    and the evaluation scores all of its matches.

    Args:
        matcher: the matcher module.
        refiner: refines the matches (``None``: the matcher's own).
        label: name in tables.
        channels: channels the matcher takes (1: gray, as kornia's LoFTR and SIFT; ``None``: as given).

    Shape:
        - image0, image1: :math:`(B,C,H,W)` in [0, 1]
        - output: ``keypoints0 (B,M,2)``, ``keypoints1 (B,M,2)`` (NaN in padding rows), ``valid (B,M)`` bool,
          ``refined (B,M)`` bool (all ``False`` without a refiner); ``M`` the most matches of a pair.

    Example:
        >>> import skimage.data
        >>> image = torch.from_numpy(skimage.data.camera()[:200, :200]).float()[None, None] / 255
        >>> method = MatcherMethod(OpenCVMatcher("orb", 200), label="ORB")
        >>> out = method(image, torch.roll(image, 3, dims=-1))
        >>> shift = (out["keypoints1"] - out["keypoints0"])[out["valid"]]
        >>> bool(((shift - torch.tensor([3.0, 0.0])).norm(dim=-1) < 1.5).float().mean() > 0.9)
        True
    """

    #: The evaluation scores this method's own ``keypoints0`` (see :mod:`kornia_selc.eval.hpatches`).
    own_keypoints = True

    def __init__(
        self,
        matcher: nn.Module,
        refiner: Optional[nn.Module] = None,
        label: Optional[str] = None,
        channels: Optional[int] = 1,
    ) -> None:
        super().__init__()
        if not callable(matcher):
            raise ValueRangeError(f"matcher must be a callable module, got {type(matcher).__name__}")
        self.matcher = matcher
        self.refiner = refiner
        name = label or type(matcher).__name__
        self.label = f"{name} + SELC refiner" if refiner is not None and label is None else name
        self.channels = channels

    def _pair(self, image0: torch.Tensor, image1: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        data = {"image0": to_channels(image0, self.channels), "image1": to_channels(image1, self.channels)}
        matches = self.matcher(data)
        if self.refiner is not None:
            matches = self.refiner(matches, image0, image1)
        refined = matches.get("refined")
        if refined is None:
            refined = torch.zeros(matches["keypoints0"].shape[0], dtype=torch.bool, device=image0.device)
        return matches["keypoints0"], matches["keypoints1"], refined

    def forward(
        self, image0: torch.Tensor, image1: torch.Tensor, keypoints0: Optional[torch.Tensor] = None
    ) -> dict[str, torch.Tensor]:
        """Match ``image0`` to ``image1`` (both :math:`(B,C,H,W)`); ``keypoints0`` is ignored."""
        image0 = check_image(image0, "image0", channels=(1, 3))
        image1 = check_image(image1, "image1", channels=(1, 3))
        if image0.shape[0] != image1.shape[0]:
            raise ShapeError(f"image0 {tuple(image0.shape)} and image1 {tuple(image1.shape)} must agree in B")
        check_same_device(("image0", image0), ("image1", image1))
        with torch.inference_mode():
            found = [self._pair(image0[i : i + 1], image1[i : i + 1]) for i in range(image0.shape[0])]
        b, m = len(found), max((int(f[0].shape[0]) for f in found), default=0)
        out = {
            "keypoints0": image0.new_full((b, m, 2), float("nan")),
            "keypoints1": image0.new_full((b, m, 2), float("nan")),
            "valid": torch.zeros((b, m), dtype=torch.bool, device=image0.device),
            "refined": torch.zeros((b, m), dtype=torch.bool, device=image0.device),
        }
        for i, (kp0, kp1, refined) in enumerate(found):
            n = int(kp0.shape[0])
            out["keypoints0"][i, :n] = kp0.to(image0.dtype)
            out["keypoints1"][i, :n] = kp1.to(image0.dtype)
            out["valid"][i, :n] = True
            out["refined"][i, :n] = refined
        return out


def build_matcher(
    name: str,
    refiner: Optional[nn.Module] = None,
    max_features: int = 1000,
    kornia_weights: Optional[PathLike] = None,
) -> MatcherMethod:
    """The :class:`MatcherMethod` of a name of :data:`MATCHER_NAMES` (without the ``+selc`` suffix).

    - ``"kornia-sift"``: ``LocalFeatureMatcher(SIFTFeature(max_features), DescriptorMatcher("snn", 0.9))``.
    - ``"loftr"``: kornia's outdoor LoFTR, weights from disk only (:func:`load_loftr`).
    - ``"opencv-orb"`` / ``"opencv-sift"``: :class:`OpenCVMatcher`.
    - ``"disk-lightglue"``, ``"xfeat-mnn"``, ``"xfeat-lighterglue"``: the pretrained peers
      (:meth:`kornia_selc.peers.PeerMatcher.from_pretrained`, ``max_features`` keypoints per image).

    Raises:
        WeightsError: ``"loftr"`` without its weights on disk, or a peer whose wheel is not installed.

    Example:
        >>> build_matcher("opencv-sift").label
        'OpenCV SIFT + ratio 0.8 (own matches)'
    """
    if name not in MATCHER_NAMES:
        raise ValueRangeError(f"name must be one of {MATCHER_NAMES}, got {name!r}")
    check_positive(max_features, "max_features", integer=True)
    matcher: nn.Module
    if name == "kornia-sift":
        matcher = kornia.feature.LocalFeatureMatcher(
            kornia.feature.SIFTFeature(max_features), kornia.feature.DescriptorMatcher("snn", 0.9)
        )
        label = f"kornia SIFT({max_features}) + SNN 0.9"
    elif name == "loftr":
        matcher, label = load_loftr(kornia_weights), "kornia LoFTR (outdoor)"
    elif name in _PEER_LABELS:
        from ..peers import PeerMatcher

        matcher = PeerMatcher.from_pretrained(name, num_features=max_features)
        label = f"{_PEER_LABELS[name]} ({max_features})"
    else:
        kind = name.split("-", 1)[1]
        matcher = OpenCVMatcher(kind, max_features)
        label = f"OpenCV {kind.upper()} + " + ("MNN" if kind == "orb" else "ratio 0.8")
    suffix = " + SELC refiner" if refiner is not None else ""
    return MatcherMethod(matcher.eval(), refiner, label=f"{label}{suffix} (own matches)")
