"""``calc_optical_flow``: a drop-in replacement for :func:`cv2.calcOpticalFlowPyrLK` backed by SELC.

A front end written around OpenCV's pyramidal Lucas-Kanade changes one line::

    next_pts, status, err = cv2.calcOpticalFlowPyrLK(prev, nxt, prev_pts, None, **lk_params)
    next_pts, status, err = kornia_selc.calc_optical_flow(prev, nxt, prev_pts, None, **lk_params)

The inputs and outputs are OpenCV's: 8-bit grayscale or BGR images, ``(N,1,2)`` float32 points; the result
is ``next_pts (N,1,2) float32``, ``status (N,1) uint8`` and ``err (N,1) float32``. Each call matches one
pair with :func:`~kornia_selc.local_match` (coarse-to-fine, mutual check), describing four patches per point
(two images, two levels); for a video, :class:`~kornia_selc.tracker.SELCTracker` reuses each frame's
descriptor maps and describes about one patch per point and frame.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any, Optional, Union

import cv2
import numpy as np
import torch
from torch import nn

from ._checks import check_positive
from .errors import DeviceError, DTypeError, ShapeError, ValueRangeError
from .matching import LocalMatcher
from .tracker import _module_device_dtype, default_window_size

__all__ = ["calc_optical_flow", "clear_matcher_cache"]

_CACHE_SIZE = 8
_MATCHERS: OrderedDict[tuple[Any, ...], LocalMatcher] = OrderedDict()
_PRETRAINED: dict[str, nn.Module] = {}
_LOCK = threading.Lock()


def clear_matcher_cache() -> None:
    """Forget the matchers (and the shipped descriptor) that :func:`calc_optical_flow` keeps between calls."""
    with _LOCK:
        _MATCHERS.clear()
        _PRETRAINED.clear()


def _pretrained(device: torch.device) -> nn.Module:
    key = str(device)
    if key not in _PRETRAINED:
        from .descriptor import SELCDescriptor

        _PRETRAINED[key] = SELCDescriptor.from_pretrained(map_location=device).eval()
    return _PRETRAINED[key]


def _matcher(
    descriptor: Optional[nn.Module], device: torch.device, settings: tuple[Any, ...]
) -> LocalMatcher:
    """One cached :class:`LocalMatcher` per (descriptor, device, settings); least recently used go first."""
    with _LOCK:
        net = _pretrained(device) if descriptor is None else descriptor
        key = (id(net), str(device), *settings)
        matcher = _MATCHERS.get(key)
        if matcher is None or matcher.descriptor is not net:
            patch_size, window_size, min_confidence, mutual_threshold, subpixel = settings
            matcher = LocalMatcher(
                net.eval(),
                patch_size=patch_size,
                window_size=window_size,
                mutual_check=True,
                mutual_threshold=mutual_threshold,
                min_confidence=min_confidence,
                subpixel=subpixel,
            )
            _MATCHERS[key] = matcher
        _MATCHERS.move_to_end(key)
        while len(_MATCHERS) > _CACHE_SIZE:
            _MATCHERS.popitem(last=False)
        return matcher


def _image(image: object, name: str, channels: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """OpenCV image (uint8 gray ``HxW`` or BGR ``HxWx3``; float in [0, 1] also accepted) -> ``(1,C,H,W)``."""
    if not isinstance(image, np.ndarray):
        raise DTypeError(
            f"{name} must be a numpy image (uint8 gray or BGR, as for cv2.calcOpticalFlowPyrLK), "
            f"got {type(image).__name__}"
        )
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (3, 4)):
        raise ShapeError(f"{name} must be an HxW gray or HxWx3 BGR image, got shape {image.shape}")
    if image.shape[0] < 1 or image.shape[1] < 1:
        raise ShapeError(f"{name} must have a non-empty spatial size, got shape {image.shape}")
    if image.dtype == np.uint8:
        scale = 1.0 / 255.0
    elif np.issubdtype(image.dtype, np.floating):
        scale = 1.0
        image = image.astype(np.float32, copy=False)
    else:
        raise DTypeError(f"{name} must be uint8 (or float in [0, 1]), got dtype {image.dtype}")
    image = np.ascontiguousarray(image)
    if image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if channels == 1:
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        t = torch.from_numpy(np.ascontiguousarray(gray))[None, None]
    else:
        rgb = (
            cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
            if image.ndim == 3
            else np.repeat(image[..., None], 3, axis=2)
        )
        t = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None]
    return t.to(device).to(dtype) * scale


def _points(points: object, name: str, n: Optional[int] = None) -> np.ndarray:
    """OpenCV points ``(N,1,2)`` or ``(N,2)`` -> float32 ``(N,2)``."""
    if isinstance(points, torch.Tensor):
        points = points.detach().cpu().numpy()
    if not isinstance(points, np.ndarray):
        raise DTypeError(f"{name} must be a numpy array of shape (N,1,2), got {type(points).__name__}")
    if not np.issubdtype(points.dtype, np.floating):
        raise DTypeError(
            f"{name} must be a floating point array (float32 as for OpenCV), got dtype {points.dtype}"
        )
    if points.size == 0 and n is None:
        return np.zeros((0, 2), np.float32)
    if points.shape[-1] != 2 or points.ndim not in (2, 3) or (points.ndim == 3 and points.shape[1] != 1):
        raise ShapeError(f"{name} must have shape (N,1,2) or (N,2), got {points.shape}")
    flat = points.reshape(-1, 2).astype(np.float32)
    if n is not None and flat.shape[0] != n:
        raise ShapeError(f"{name} must have {n} points like prev_pts, got shape {points.shape}")
    return flat


def _fill(out: Optional[np.ndarray], value: np.ndarray) -> np.ndarray:
    """Write ``value`` into a caller-provided output array of the same shape and dtype, as OpenCV does."""
    if isinstance(out, np.ndarray) and out.shape == value.shape and out.dtype == value.dtype:
        out[...] = value
        return out
    return value


def calc_optical_flow(
    prev_img: np.ndarray,
    next_img: np.ndarray,
    prev_pts: np.ndarray,
    next_pts: Optional[np.ndarray] = None,
    status: Optional[np.ndarray] = None,
    err: Optional[np.ndarray] = None,
    winSize: Union[tuple[int, int], int] = (21, 21),
    maxLevel: int = 3,
    criteria: Optional[tuple[int, int, float]] = None,
    flags: int = 0,
    minEigThreshold: float = 1e-4,
    *,
    descriptor: Optional[nn.Module] = None,
    patch_size: int = 32,
    window_size: Optional[int] = None,
    min_confidence: float = 0.8,
    mutual_threshold: float = 1.0,
    subpixel: str = "soft",
    device: Optional[Union[str, torch.device]] = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Track ``prev_pts`` from ``prev_img`` into ``next_img``, with the call and results of OpenCV's LK.

    The positional and keyword arguments are those of :func:`cv2.calcOpticalFlowPyrLK`, so ``**lk_params``
    dictionaries written for OpenCV work unchanged:

    - ``next_pts`` with ``flags & cv2.OPTFLOW_USE_INITIAL_FLOW``: initial guesses, the centres of the search
      (as OpenCV's initial flow); otherwise the search starts at ``prev_pts`` and ``next_pts`` is ignored.
    - ``maxLevel``: ``0`` matches at full resolution only; ``> 0`` (OpenCV's default is 3) adds the coarse
      level, a ``window_size`` window (default :func:`~kornia_selc.tracker.default_window_size`, e.g.
      128 px at 1080p) resampled to ``patch_size``, so motions up to about half that window are found.
    - ``status`` and ``err`` arrays of the right shape and dtype are filled in place, as OpenCV does.
    - ``winSize``, ``criteria`` and ``minEigThreshold`` are accepted and not used: the search range is set by
      ``patch_size`` / ``window_size``, there are no iterations, and points are rejected by the checks
      below instead of the eigenvalue test. ``cv2.OPTFLOW_LK_GET_MIN_EIGENVALS`` is ignored.

    ``status`` is 1 when the match passes all checks: peak similarity at least ``min_confidence``, mutual
    check (matching the found point back lands within ``mutual_threshold`` pixels of the source point), and
    both points inside their images. ``err`` is ``1 - peak similarity`` (the cosine similarity of the
    descriptors, so ``err`` lies in ``[0, 2]``; 0 is a perfect match), reported for every point as OpenCV
    reports its patch difference; it is not in pixels.

    The descriptor runs under :func:`torch.inference_mode`. The matcher (and the shipped descriptor) is
    created once per (descriptor, device, settings) and reused by later calls (:func:`clear_matcher_cache`
    frees it).

    Args:
        prev_img: first image, ``HxW`` uint8 gray or ``HxWx3`` uint8 BGR (float in [0, 1] also accepted).
        next_img: second image, same kind.
        prev_pts: points ``(N,1,2)`` (or ``(N,2)``) float32, (x, y) pixels.
        next_pts: initial guesses ``(N,1,2)``, used with ``cv2.OPTFLOW_USE_INITIAL_FLOW``.
        status: optional output array ``(N,1)`` uint8.
        err: optional output array ``(N,1)`` float32.
        winSize: accepted for compatibility.
        maxLevel: 0 for a single level, more for the coarse-to-fine pyramid.
        criteria: accepted for compatibility.
        flags: ``cv2.OPTFLOW_USE_INITIAL_FLOW`` or 0.
        minEigThreshold: accepted for compatibility.
        descriptor: dense patch descriptor (default: the shipped :class:`~kornia_selc.SELCDescriptor`).
        patch_size: patch side ``P``.
        window_size: coarse window in pixels (default from the resolution).
        min_confidence: smallest peak similarity with ``status == 1``.
        mutual_threshold: largest back-match error in pixels with ``status == 1``.
        subpixel: ``"soft"`` or ``"quadratic"`` peak refinement.
        device: where to run; default: the descriptor's device (CPU for the shipped one).

    Returns:
        ``(next_pts (N,1,2) float32, status (N,1) uint8, err (N,1) float32)``; ``next_pts`` has the layout of
        ``prev_pts`` (``(N,2)`` for ``(N,2)`` input), as in OpenCV. With no points the three arrays are empty
        (OpenCV returns ``None``).

    Example:
        >>> import numpy as np, skimage.data
        >>> prev = skimage.data.camera()[100:300, 100:340]
        >>> nxt = np.roll(prev, 2, axis=1)
        >>> pts = np.array([[[120.0, 100.0]], [[60.0, 50.0]]], np.float32)
        >>> p1, st, err = calc_optical_flow(prev, nxt, pts, None, descriptor=SELCDescriptor())
        >>> p1.shape, p1.dtype, st.shape, st.dtype, err.shape, err.dtype
        ((2, 1, 2), dtype('float32'), (2, 1), dtype('uint8'), (2, 1), dtype('float32'))
    """
    del winSize, criteria, minEigThreshold
    check_positive(maxLevel, "maxLevel", integer=True, allow_zero=True)
    check_positive(patch_size, "patch_size", integer=True)
    if window_size is not None:
        check_positive(window_size, "window_size", integer=True)
    if not isinstance(flags, (int, np.integer)) or isinstance(flags, bool):
        raise DTypeError(f"flags must be an int (cv2.OPTFLOW_* constants), got {type(flags).__name__}")
    if subpixel not in ("soft", "quadratic"):
        raise ValueRangeError(f"subpixel must be 'soft' or 'quadratic', got {subpixel!r}")
    if descriptor is not None and not isinstance(descriptor, nn.Module):
        raise DTypeError(f"descriptor must be a torch.nn.Module, got {type(descriptor).__name__}")
    points0 = _points(prev_pts, "prev_pts")
    n = int(points0.shape[0])
    layout = (n, 2) if isinstance(prev_pts, np.ndarray) and prev_pts.ndim == 2 else (n, 1, 2)
    use_initial = bool(int(flags) & cv2.OPTFLOW_USE_INITIAL_FLOW)
    guess = None
    if use_initial:
        if next_pts is None:
            raise ValueRangeError("flags has cv2.OPTFLOW_USE_INITIAL_FLOW but next_pts is None")
        guess = _points(next_pts, "next_pts", n)
    own_device, dtype = _module_device_dtype(descriptor) if descriptor is not None else (None, torch.float32)
    dev = torch.device(device) if device is not None else (own_device or torch.device("cpu"))
    if own_device is not None and own_device != dev:
        raise DeviceError(f"descriptor is on {own_device} but device is {dev}; move it or pass its device")
    channels = int(getattr(descriptor, "in_channels", 1)) if descriptor is not None else 1
    image0 = _image(prev_img, "prev_img", channels, dev, dtype)
    image1 = _image(next_img, "next_img", channels, dev, dtype)
    if image0.shape != image1.shape:
        raise ShapeError(
            f"prev_img {tuple(prev_img.shape)} and next_img {tuple(next_img.shape)} must have one size"
        )
    if n == 0:
        return (
            np.zeros(layout, np.float32),
            _fill(status, np.zeros((0, 1), np.uint8)),
            _fill(err, np.zeros((0, 1), np.float32)),
        )
    h, w = int(image0.shape[-2]), int(image0.shape[-1])
    window = None
    if maxLevel > 0:
        window = window_size if window_size is not None else default_window_size(h, w, patch_size)
        if window <= patch_size:
            window = None
    matcher = _matcher(
        descriptor, dev, (patch_size, window, float(min_confidence), float(mutual_threshold), subpixel)
    )
    kps0 = torch.from_numpy(points0).to(dev, dtype)[None]
    init = None if guess is None else torch.from_numpy(guess).to(dev, dtype)[None]
    with torch.inference_mode():
        out = matcher(image0, image1, kps0, init)
    p1 = out["keypoints1"][0].float().cpu().numpy().reshape(layout)
    st = out["valid"][0].cpu().numpy().astype(np.uint8).reshape(n, 1)
    e = (1.0 - out["confidence"][0].float()).cpu().numpy().astype(np.float32).reshape(n, 1)
    if isinstance(next_pts, np.ndarray) and next_pts.shape == p1.shape and next_pts.dtype == np.float32:
        next_pts[...] = p1
        p1 = next_pts
    return p1, _fill(status, st), _fill(err, e)
