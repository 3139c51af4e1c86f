"""HPatches matching accuracy, "FAST + X" (paper Sec. VI-C, Table I), on the real folder or the synthetic one.

Protocol (D2-Net's, with FAST keypoints for every method): in each sequence, FAST keypoints (NMS, the
strongest ``max_keypoints``) are detected in image 1; every method places them in images 2..6; the true
positions come from the ground-truth homographies ``H_1_k``. MMA and recall at 1..10 px
(:mod:`kornia_selc.eval.metrics`) are averaged over the pairs of each split: ``i_`` illumination, ``v_``
viewpoint and, in the synthetic stand-in written by :func:`kornia_selc.data.write_hpatches`, ``l_`` low
quality. The eight over-size sequences of the D2-Net protocol are dropped with ``exclude_oversize=True``.

A matcher that detects its own keypoints (:class:`~kornia_selc.eval.matchers.MatcherMethod`: kornia's SIFT or
LoFTR, OpenCV's ORB / SIFT, with or without SELC refinement) returns its own ``keypoints0`` with its matches;
the true positions are then those of *its* keypoints, so its MMA is over all of its matches and its recall
over those of its matches whose true position lies in the image (not comparable with the FAST methods'
recall, whose denominator is the FAST points).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Mapping
from typing import Any, Callable, Optional, Sequence, Union

import torch
from torch import nn

from .._checks import check_names, check_path, check_positive
from ..config import MatchConfig
from ..errors import DTypeError, ValueRangeError
from .methods import REFINED_SUFFIX, FastConfig, build_methods
from .metrics import DEFAULT_THRESHOLDS, MatchingAccuracy, _check_thresholds, points_in_image

__all__ = ["DEFAULT_METHODS", "SPLIT_NAMES", "describe_descriptor", "evaluate_hpatches"]

logger = logging.getLogger(__name__)

#: Methods run by default (the kornia learned features join when their weights are on disk).
DEFAULT_METHODS: tuple[str, ...] = ("selc", "selc-pyramid", "lk", "orb", "sift", "xfeat")

#: Sequence-name prefixes and the splits they belong to.
SPLIT_NAMES: dict[str, str] = {"i": "illumination", "v": "viewpoint", "l": "low quality"}

PathLike = Union[str, "os.PathLike[str]"]


def describe_descriptor(descriptor: Optional[nn.Module], source: Optional[str] = None) -> str:
    """A one-line description of a descriptor for reports: where its weights came from and its size.

    Example:
        >>> from torch import nn
        >>> describe_descriptor(nn.Conv2d(1, 8, 3), "random init")
        'Conv2d (random init), 80 parameters'
    """
    if descriptor is None:
        return "none"
    _check_module(descriptor, "descriptor")
    if source is not None and not isinstance(source, str):
        raise DTypeError(f"source must be a str or None, got {type(source).__name__}")
    params = sum(p.numel() for p in descriptor.parameters())
    text = type(descriptor).__name__
    if source:
        text += f" ({source})"
    return f"{text}, {params:,} parameters"


def _check_module(value: object, name: str) -> None:
    if not isinstance(value, nn.Module):
        raise DTypeError(f"{name} must be a torch.nn.Module, got {type(value).__name__}")


def _uses_selc(name: str) -> bool:
    return name.startswith("selc") or name.endswith(REFINED_SUFFIX)


def _descriptor_of(method: nn.Module) -> Optional[nn.Module]:
    """The SELC descriptor module a method (or its refiner) runs, if it is a module."""
    refiner = getattr(method, "refiner", None)
    found = getattr(method if refiner is None else refiner, "descriptor", None)
    return found if isinstance(found, nn.Module) else None


def _split_of(name: str) -> str:
    prefix = name.split("_", 1)[0]
    return prefix if prefix in SPLIT_NAMES else "other"


def _config_of(module: nn.Module) -> dict[str, Any]:
    """``{"config": ...}`` of a method that matches with a :class:`~kornia_selc.config.MatchConfig`."""
    config = getattr(module, "config", None)
    return {"config": config.to_dict()} if isinstance(config, MatchConfig) else {}


def evaluate_hpatches(
    root: PathLike,
    methods: Union[Sequence[str], Mapping[str, nn.Module]] = DEFAULT_METHODS,
    descriptor: Optional[nn.Module] = None,
    max_keypoints: int = 500,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
    splits: Optional[Sequence[str]] = None,
    exclude_oversize: bool = False,
    fast_min_distance: float = 10.0,
    fast_threshold: int = 20,
    config: Union[MatchConfig, str, None] = None,
    lk_fb_threshold: float = 1.0,
    kornia_weights: Optional[PathLike] = None,
    max_sequences: Optional[int] = None,
    device: Union[str, torch.device] = "cpu",
    descriptor_source: Optional[str] = None,
    progress: Optional[Callable[[str], None]] = None,
    max_features: int = 1000,
) -> dict[str, Any]:
    """Evaluate matching methods on an HPatches folder (real or synthetic) with the "FAST + X" protocol.

    Args:
        root: the folder holding ``<prefix>_<name>/1.ppm .. 6.ppm`` and ``H_1_2 .. H_1_6``.
        methods: method names (see :data:`~kornia_selc.eval.methods.METHOD_NAMES`) or a mapping name ->
            module with the call of :mod:`kornia_selc.eval.methods` (``(image0, image1, keypoints0) ->
            {"keypoints1", "valid"}``; a ``label`` attribute names it in tables).
        descriptor: the SELC descriptor (default :meth:`~kornia_selc.SELCDescriptor.from_pretrained`, which
            raises a :class:`~kornia_selc.WeightsError` naming the missing file).
        max_keypoints: FAST keypoints kept in image 1 (top by response after NMS).
        thresholds: pixel thresholds of MMA and recall.
        splits: split prefixes to evaluate (``"i"``, ``"v"``, ``"l"``; default all present).
        exclude_oversize: drop the eight over-size sequences of the D2-Net protocol.
        fast_min_distance: smallest distance between two FAST keypoints in pixels.
        fast_threshold: FAST threshold on the 0..255 scale.
        config: settings of the SELC methods (:func:`~kornia_selc.eval.methods.build_methods`; default the
            ``"wide"`` preset, whose 256 px window covers HPatches-style motion at 480x640).
        lk_fb_threshold: forward-backward threshold of the LK baseline in pixels.
        kornia_weights: extra folder where kornia weights may be (see
            :func:`~kornia_selc.eval.methods.find_kornia_weights`); absent weights skip the method.
        max_sequences: evaluate at most the first ``max_sequences`` sequences of each split.
        device: where the images go before the methods run (the OpenCV methods work on CPU copies).
        descriptor_source: how the descriptor was obtained, for the report (e.g. ``"weights selc.pt"``).
        progress: called with a short message after each sequence (e.g. ``print`` or a tqdm ``write``).
        max_features: keypoints per image of the matchers with their own keypoints (``kornia-sift``, ...).

    Returns:
        dict with ``benchmark``, ``root``, ``protocol`` (settings), ``descriptor`` (description),
        ``splits`` (the evaluated split keys, plus ``"all"``), ``num_sequences`` per split, ``methods``
        (name -> ``label``, ``keypoints`` (``"FAST (protocol)"`` or ``"own matches"``), ``ms_per_pair``, the
        SELC methods' ``config`` and
        ``splits``: split -> the :meth:`MatchingAccuracy.compute`
        summary with ``mma`` and ``recall`` at each threshold) and ``skipped`` (name -> reason).

    Example:
        >>> import tempfile
        >>> from kornia_selc.data import write_hpatches
        >>> root = tempfile.mkdtemp()
        >>> _ = write_hpatches(root, photos=["camera"], image_size=(96, 128), seed=0)
        >>> res = evaluate_hpatches(root, methods=["lk"], max_keypoints=20)
        >>> sorted(res["methods"]["lk"]["splits"]) == sorted(res["splits"])
        True
    """
    from ..data import HPatchesDataset, warp_points

    check_positive(max_keypoints, "max_keypoints", integer=True)
    if max_sequences is not None:
        check_positive(max_sequences, "max_sequences", integer=True)
    if descriptor is not None:
        _check_module(descriptor, "descriptor")
    if kornia_weights is not None:
        check_path(kornia_weights, "kornia_weights")
    if descriptor_source is not None and not isinstance(descriptor_source, str):
        raise DTypeError(f"descriptor_source must be a str or None, got {type(descriptor_source).__name__}")
    if progress is not None and not callable(progress):
        raise DTypeError(f"progress must be a callable or None, got {type(progress).__name__}")
    ts = _check_thresholds(thresholds)
    if isinstance(methods, Mapping):
        for key, module in methods.items():
            _check_module(module, f"methods[{key!r}]")
    else:
        methods = check_names(methods, "methods")
    if splits is not None:
        splits = check_names(splits, "splits")
        bad = [s for s in splits if s not in SPLIT_NAMES]
        if bad:
            raise ValueRangeError(f"splits must be among {tuple(SPLIT_NAMES)}, got {list(splits)}")
    fast = FastConfig(max_keypoints, fast_min_distance, fast_threshold)
    if isinstance(methods, Mapping):
        runners: dict[str, nn.Module] = dict(methods)
        skipped: dict[str, str] = {}
        if not runners:
            raise ValueRangeError("methods must hold at least one method")
    else:
        runners, skipped = build_methods(
            list(methods),
            descriptor,
            fast=fast,
            config=config,
            lk_fb_threshold=lk_fb_threshold,
            kornia_weights=kornia_weights,
            max_features=max_features,
        )
        users = [m for n, m in runners.items() if _uses_selc(n)]
        if descriptor is None and users:
            descriptor = _descriptor_of(users[0])
            descriptor_source = descriptor_source or "shipped weights (from_pretrained)"
    for name, reason in skipped.items():
        logger.warning("skipping %s: %s", name, reason)
    for module in runners.values():
        module.eval()

    dataset = HPatchesDataset(root, split="all", exclude_oversize=exclude_oversize)
    accs: dict[str, dict[str, MatchingAccuracy]] = {n: {} for n in runners}
    seconds = dict.fromkeys(runners, 0.0)
    num_sequences: dict[str, int] = {}
    num_pairs = 0
    for index, name in enumerate(dataset.names):
        split = _split_of(name)
        if splits is not None and split not in splits:
            continue
        if max_sequences is not None and num_sequences.get(split, 0) >= max_sequences:
            continue
        item = dataset[index]
        num_sequences[split] = num_sequences.get(split, 0) + 1
        images = [img.to(device) for img in item["images"]]
        homographies = item["homographies"].to(device)
        keypoints0 = fast.detect(images[0]).to(device)[None]
        for k in range(1, len(images)):
            target = warp_points(keypoints0, homographies[k - 1])
            in_view = points_in_image(target, images[k].shape[-2], images[k].shape[-1])
            for mname, module in runners.items():
                start = time.perf_counter()
                out = module(images[0][None], images[k][None], keypoints0)
                seconds[mname] += time.perf_counter() - start
                truth, view = target, in_view
                if "keypoints0" in out:  # a matcher with its own keypoints: the truth of its keypoints
                    truth = warp_points(out["keypoints0"], homographies[k - 1])
                    view = points_in_image(truth, images[k].shape[-2], images[k].shape[-1])
                for key in (split, "all"):
                    acc = accs[mname].setdefault(key, MatchingAccuracy(ts))
                    acc.update(out["keypoints1"], truth, out["valid"], view)
            num_pairs += 1
        if progress is not None:
            progress(f"{name}: {len(images) - 1} pairs, {keypoints0.shape[1]} keypoints")
    if num_pairs == 0:
        raise ValueRangeError(f"no sequence of the splits {list(splits or SPLIT_NAMES)} in {root}")
    present = [s for s in (*SPLIT_NAMES, "other") if s in num_sequences]
    num_sequences["all"] = sum(num_sequences.values())
    return {
        "benchmark": "hpatches",
        "root": str(root),
        "protocol": {
            "pairs": "image 1 against images 2..6 of each sequence",
            "keypoints": "FAST with NMS in image 1, strongest first",
            "max_keypoints": fast.max_points,
            "fast_min_distance": fast.min_distance,
            "fast_threshold": fast.threshold,
            "thresholds": list(ts),
            "exclude_oversize": exclude_oversize,
            "num_pairs": num_pairs,
        },
        "descriptor": describe_descriptor(descriptor, descriptor_source),
        "splits": [*present, "all"],
        "num_sequences": num_sequences,
        "methods": {
            name: {
                "label": str(getattr(module, "label", name)),
                "keypoints": "own matches" if getattr(module, "own_keypoints", False) else "FAST (protocol)",
                "ms_per_pair": 1000.0 * seconds[name] / max(num_pairs, 1),
                **_config_of(module),
                "splits": {key: acc.compute() for key, acc in accs[name].items()},
            }
            for name, module in runners.items()
        },
        "skipped": skipped,
    }
