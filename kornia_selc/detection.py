"""Corners for front ends and training: FAST (OpenCV's segment test, with an adaptive threshold) or Shi-Tomasi
(the smallest eigenvalue of the structure tensor), strongest first, spread by a distance.

Detection runs in OpenCV on an 8-bit gray copy of each image made by :func:`kornia_selc.frames.gray_u8`,
the package's one conversion: uint8 gray numpy images are used as they are, everything else becomes
ITU-R BT.601 luma (:math:`0.299 R + 0.587 G + 0.114 B`, :func:`kornia.color.rgb_to_grayscale`) scaled by
255 and rounded. Colour numpy images are RGB unless ``color_order="bgr"`` says otherwise. The corners come
back as tensors on the device and in the dtype of a tensor input (CPU ``float32`` for numpy input).

The tracker re-detects with :func:`detect_fast` or :func:`detect_shi_tomasi` (``existing`` keeps new corners
away from live tracks; ``TrackerConfig.detector`` chooses), and :mod:`kornia_selc.supervision` detects the
corners its Lucas-Kanade pseudo ground truth follows.
:class:`FastFeatures` describes the corners with a kornia patch descriptor (SIFT by default), giving the
input of kornia's LightGlue without any download.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Optional, Union

import cv2
import kornia.feature as KF
import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import nn

from ._checks import check_bool, check_floating, check_positive, check_range, check_tensor
from .errors import DTypeError, ShapeError, ValueRangeError
from .frames import gray_u8

__all__ = [
    "Box",
    "FastDetector",
    "FastFeatures",
    "ImageLike",
    "PointsLike",
    "DETECTORS",
    "check_fast_args",
    "check_quality",
    "detect_fast",
    "detect_shi_tomasi",
    "gray_batch",
    "points_to_numpy",
    "result_device_dtype",
]

ImageLike = Union[torch.Tensor, np.ndarray]
PointsLike = Union[torch.Tensor, np.ndarray]

#: Largest stencil radius (pixels) of the keep-away test; larger distances use the pairwise test.
_STENCIL_MAX_RADIUS = 64

#: Corner detectors of the tracker's re-detection (``TrackerConfig.detector``).
DETECTORS = ("fast", "shi-tomasi")


# --------------------------------------------------------------------------------------------- helpers
def gray_batch(image: object, name: str = "image", color_order: str = "rgb") -> tuple[np.ndarray, bool]:
    """8-bit gray copies ``(B,H,W)`` of an image (see :func:`kornia_selc.frames.gray_u8`) and whether it was a batch.

    A ``(B,C,H,W)`` tensor is a batch; a ``(C,H,W)`` tensor or a numpy image is one image (``B = 1``).

    Example:
        >>> gray, batched = gray_batch(torch.rand(2, 3, 8, 8))
        >>> gray.shape, gray.dtype, batched
        ((2, 8, 8), dtype('uint8'), True)
    """
    batched = isinstance(image, torch.Tensor) and image.dim() == 4
    return gray_u8(image, name, color_order), batched


def points_to_numpy(points: object, name: str, batch: int, batched: bool) -> list[np.ndarray]:
    """``(N,2)`` (``(B,N,2)`` for a batch) tensor or array -> list of ``B`` float32 ``(N,2)`` arrays.

    Example:
        >>> [p.shape for p in points_to_numpy(torch.zeros(2, 5, 2), "points", 2, batched=True)]
        [(5, 2), (5, 2)]
    """
    if isinstance(points, torch.Tensor):
        check_floating(check_tensor(points, name), name)
        arr = points.detach().to("cpu", torch.float32).numpy()
    elif isinstance(points, np.ndarray):
        if not np.issubdtype(points.dtype, np.floating):
            raise DTypeError(f"{name} must be a floating point array, got dtype {points.dtype}")
        arr = points.astype(np.float32)
    else:
        raise DTypeError(f"{name} must be a torch.Tensor or numpy array, got {type(points).__name__}")
    expected = "(B,N,2)" if batched else "(N,2)"
    if arr.ndim != (3 if batched else 2) or arr.shape[-1] != 2:
        raise ShapeError(f"{name} must have shape {expected} (x, y), got {tuple(arr.shape)}")
    if batched and arr.shape[0] != batch:
        raise ShapeError(f"{name} must have batch size {batch}, got shape {tuple(arr.shape)}")
    return [np.ascontiguousarray(a) for a in (arr if batched else arr[None])]


def result_device_dtype(*candidates: object) -> tuple[torch.device, torch.dtype]:
    """Device and dtype of the first floating point tensor among ``candidates`` (CPU float32 otherwise).

    Example:
        >>> result_device_dtype(None, torch.zeros(1, dtype=torch.float64))
        (device(type='cpu'), torch.float64)
    """
    for c in candidates:
        if isinstance(c, torch.Tensor) and c.is_floating_point():
            return c.device, c.dtype
    return torch.device("cpu"), torch.float32


def _check_regions(regions: object) -> None:
    if regions is None:
        return
    boxes = regions if isinstance(regions, (list, tuple)) else None
    if boxes is None or not all(isinstance(b, (list, tuple)) and len(b) == 4 for b in boxes):
        raise DTypeError(f"regions must be a list of (x0, y0, x1, y1) boxes, got {regions!r}")


def check_fast_args(max_points: object, min_distance: object, threshold: object) -> None:
    """Check the settings of :func:`detect_fast` (typed errors naming the argument)."""
    check_positive(max_points, "max_points", integer=True)
    check_positive(min_distance, "min_distance", allow_zero=True)
    check_positive(threshold, "threshold", integer=True)


# ----------------------------------------------------------------------------------------- keep-away
@functools.lru_cache(maxsize=8)
def _disk(min_distance: float) -> tuple[np.ndarray, int]:
    """Boolean stencil of the integer offsets closer than ``min_distance`` to the centre, and its radius (shared:
    read only)."""
    r = max(int(math.ceil(min_distance)) - 1, 0)
    d = np.arange(-r, r + 1)
    disk = (d[None, :] ** 2 + d[:, None] ** 2) < min_distance**2
    disk.setflags(write=False)
    return disk, r


def _stamp(mask: np.ndarray, x: int, y: int, disk: np.ndarray, r: int) -> None:
    h, w = mask.shape
    x0, x1, y0, y1 = max(x - r, 0), min(x + r + 1, w), max(y - r, 0), min(y + r + 1, h)
    if x0 < x1 and y0 < y1:
        mask[y0:y1, x0:x1] |= disk[y0 - (y - r) : y1 - (y - r), x0 - (x - r) : x1 - (x - r)]


#: Largest image area times stencil pixels of a keep-away test by a blocker mask (a dilation of the blockers'
#: pixels by the stencil costs about that many operations: about 0.2 ms at 176x144); a larger test asks a
#: k-d tree instead.
_MASK_BUDGET = 8_000_000

#: The last blocker mask: ``(key, mask)``. The re-detection of one frame tests several candidate sets (its
#: cells, the whole image, two thresholds) against the same blockers, which then are dilated once.
_last_mask: tuple[Optional[tuple], Optional[np.ndarray]] = (None, None)


def _blocker_mask(blockers: np.ndarray, shape: tuple[int, int], min_distance: float) -> Optional[np.ndarray]:
    """The pixels of a ``shape`` image closer than ``min_distance`` to one of the integer ``blockers (K,2)``
    (the blockers' pixels dilated by the stencil of :func:`_disk`: exact), or ``None`` when the dilation
    would cost more than ``_MASK_BUDGET``."""
    global _last_mask
    disk, r = _disk(min_distance)
    h, w = shape
    if h * w * int(disk.sum()) > _MASK_BUDGET:
        return None
    key = (blockers.tobytes(), (h, w), float(min_distance))  # blockers: int64 (K,2), so the bytes give K
    cached_key, cached = _last_mask
    if cached_key == key and cached is not None:
        return cached
    # the blockers up to r pixels outside the image still reach into it: dilate a canvas padded by r
    seeds = np.zeros((h + 2 * r, w + 2 * r), np.uint8)
    x, y = blockers[:, 0] + r, blockers[:, 1] + r
    on = (x >= 0) & (x < w + 2 * r) & (y >= 0) & (y < h + 2 * r)
    seeds[y[on], x[on]] = 1
    mask = cv2.dilate(seeds, disk.astype(np.uint8))[r : r + h, r : r + w].astype(bool)
    _last_mask = (key, mask)
    return mask


def _free_of(
    ixy: np.ndarray, blockers: np.ndarray, min_distance: float, shape: Optional[tuple[int, int]] = None
) -> np.ndarray:
    """Which integer points ``ixy (M,2)`` have no ``blockers (K,2)`` closer than ``min_distance``, exactly.

    With the image ``shape`` (the points inside it) and a small enough stencil, the blockers' stencils are
    painted into a mask once and each point looks up its pixel. Otherwise a k-d tree gives each point its
    nearest blocker (float distances are monotone in the exact integer squared distance, so the nearest one
    has the smallest); the test is made on that pair's integer squared distance.
    """
    free = np.ones(len(ixy), dtype=bool)
    if len(blockers) == 0 or len(ixy) == 0:
        return free
    if shape is not None and bool(((ixy >= 0) & (ixy < (shape[1], shape[0]))).all()):  # the points inside the image
        mask = _blocker_mask(blockers, shape, min_distance)
        if mask is not None:
            return ~mask[ixy[:, 1], ixy[:, 0]]
    dist, nearest = cKDTree(blockers).query(ixy, k=1, distance_upper_bound=min_distance + 1.0)
    close = np.isfinite(dist)
    d2 = ((ixy[close] - blockers[nearest[close]]) ** 2).sum(axis=1)
    free[close] = d2 >= min_distance**2
    return free


def _spread_stencil(
    ixy: np.ndarray, shape: tuple[int, int], min_distance: float, max_points: int, blockers: np.ndarray
) -> list[int]:
    """Greedy keep-away with a stencil painted into an image-sized mask (small ``min_distance``)."""
    taken = np.zeros(shape, dtype=bool)
    disk, r = _disk(min_distance)
    keep: list[int] = []
    for i in np.flatnonzero(_free_of(ixy, blockers, min_distance, shape)):  # the candidates the blockers leave free
        x, y = ixy[i]
        if taken[y, x]:
            continue
        keep.append(int(i))
        if len(keep) == max_points:
            break
        _stamp(taken, int(x), int(y), disk, r)
    return keep


def _spread_pairwise(ixy: np.ndarray, min_distance: float, max_points: int, blockers: np.ndarray) -> list[int]:
    """The same greedy test by distances to the kept points: memory independent of ``min_distance``.

    A large distance keeps few points, so the list each candidate is compared with stays short. Squared
    distances of the rounded points are integers, exact in float64, so the test is exact.
    """
    limit = min_distance**2
    free = _free_of(ixy, blockers, min_distance)
    ixy = ixy.astype(np.float64)  # exact for integer pixels
    kept = np.zeros((min(max_points, len(ixy)), 2), np.float64)
    keep: list[int] = []
    for i in np.flatnonzero(free):
        if keep and bool((((kept[: len(keep)] - ixy[i]) ** 2).sum(-1) < limit).any()):
            continue
        kept[len(keep)] = ixy[i]
        keep.append(int(i))
        if len(keep) == max_points:
            break
    return keep


#: Margin (pixels) searched around a region: FAST's circle (3) plus non-maximum suppression's neighbour (1).
_FAST_MARGIN = 4

Box = tuple[int, int, int, int]


def _fast_in(fast: cv2.FastFeatureDetector, gray: np.ndarray, regions: Optional[list[Box]]) -> list:
    """FAST keypoints of ``gray``, or of the ``(y0, y1, x0, x1)`` regions only: each is searched with a margin,
    so a corner inside it is found as a search of the whole image finds it (same test, same suppression)."""
    if regions is None:
        return list(fast.detect(gray, None))
    h, w = gray.shape
    found = []
    for y0, y1, x0, x1 in regions:
        ys, xs = max(y0 - _FAST_MARGIN, 0), max(x0 - _FAST_MARGIN, 0)
        crop = np.ascontiguousarray(gray[ys : min(y1 + _FAST_MARGIN, h), xs : min(x1 + _FAST_MARGIN, w)])
        for k in fast.detect(crop, None):
            x, y = k.pt[0] + xs, k.pt[1] + ys
            if x0 <= x < x1 and y0 <= y < y1:
                found.append(cv2.KeyPoint(x, y, k.size, k.angle, k.response, k.octave, k.class_id))
    return found


def _fast_candidates(
    gray: np.ndarray, threshold: int, nms: bool, regions: Optional[list[Box]]
) -> tuple[np.ndarray, np.ndarray]:
    """FAST corners ``(M,2)`` and responses ``(M,)`` of ``gray`` (or of its ``regions``), in no order."""
    fast = cv2.FastFeatureDetector.create(threshold=int(threshold), nonmaxSuppression=bool(nms))
    kps = _fast_in(fast, gray, regions)
    if not kps:
        return np.zeros((0, 2), np.float32), np.zeros((0,), np.float32)
    pts = np.asarray(cv2.KeyPoint.convert(kps), dtype=np.float32).reshape(-1, 2)
    return pts, np.array([k.response for k in kps], dtype=np.float32)


#: Pixels at the image edge where Shi-Tomasi finds no corner (as FAST, whose circle has radius 3).
_EDGE = 3


def _shi_tomasi_candidates(
    gray: np.ndarray, quality: float, regions: Optional[list[Box]]
) -> tuple[np.ndarray, np.ndarray]:
    """Local maxima (3x3) of the smallest structure-tensor eigenvalue (3x3 blocks, 3x3 Sobel) of at least
    ``quality`` times the image's largest, as ``cv2.goodFeaturesToTrack`` selects them; responses on the
    0..255 intensity scale. The eigenvalues are computed on the whole image, so ``regions`` select the
    candidates a search of the whole image finds."""
    eig = np.asarray(cv2.cornerMinEigenVal(np.asarray(gray, np.uint8), 3, ksize=3))
    peak = float(eig.max()) if eig.size else 0.0
    if peak <= 0:
        return np.zeros((0, 2), np.float32), np.zeros((0,), np.float32)
    keep = (eig >= quality * peak) & (eig >= cv2.dilate(eig, np.ones((3, 3), np.uint8))) & (eig > 0)
    inner = np.zeros_like(keep)
    inner[_EDGE : keep.shape[0] - _EDGE, _EDGE : keep.shape[1] - _EDGE] = True
    if regions is not None:
        boxes = np.zeros_like(keep)
        for y0, y1, x0, x1 in regions:
            boxes[y0:y1, x0:x1] = True
        inner &= boxes
    ys, xs = np.nonzero(keep & inner)
    return np.stack([xs, ys], axis=1).astype(np.float32), (eig[ys, xs] * 255.0).astype(np.float32)


def _spread(
    pts: np.ndarray,
    resp: np.ndarray,
    shape: tuple[int, int],
    max_points: int,
    min_distance: float,
    existing: Optional[np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """Candidates on integer pixels, strongest first, kept ``min_distance`` apart and from ``existing``."""
    if pts.shape[0] == 0:
        return pts, resp
    blockers = np.zeros((0, 2), np.int64)
    if existing is not None:
        blockers = np.rint(existing[np.isfinite(existing).all(axis=1)]).astype(np.int64)
    order = np.lexsort((pts[:, 0], pts[:, 1], -resp))  # strongest first, ties in raster order
    pts, resp = pts[order], resp[order]
    if min_distance <= 0:
        return pts[:max_points], resp[:max_points]
    # Greedy, strongest first (as VINS front ends do): a point is kept when no kept or existing point lies
    # closer than min_distance. FAST corners sit on integer pixels and existing points are rounded, so both
    # tests below are exact and give the same corners.
    ixy = np.rint(pts).astype(np.int64)
    if math.ceil(min_distance) - 1 <= _STENCIL_MAX_RADIUS:
        keep = _spread_stencil(ixy, shape, min_distance, max_points, blockers)
    else:
        keep = _spread_pairwise(ixy, min_distance, max_points, blockers)
    return pts[keep], resp[keep]


def _detect_one(
    gray: np.ndarray,
    max_points: int,
    min_distance: float,
    threshold: int,
    nms: bool,
    existing: Optional[np.ndarray],
    regions: Optional[list[Box]] = None,
    min_threshold: Optional[int] = None,
) -> tuple[np.ndarray, np.ndarray]:
    candidates = _fast_candidates(gray, threshold, nms, regions)
    low = min_threshold if min_threshold is not None and min_threshold < threshold else None
    if low is None or candidates[0].shape[0] >= max_points:  # else too few to fill max_points, whatever is kept
        found = _spread(*candidates, gray.shape, max_points, min_distance, existing)
        if low is None or found[0].shape[0] >= max_points:
            return found
    # A corner's FAST response does not depend on the threshold, so the corners of a lower threshold, strongest
    # first, begin with those of the higher one: one search at the floor gives what lowering the threshold step
    # by step gives.
    return _spread(*_fast_candidates(gray, low, nms, regions), gray.shape, max_points, min_distance, existing)


def _detect_batch(
    image: ImageLike,
    existing: Optional[PointsLike],
    color_order: str,
    regions: Optional[list[Box]],
    one: Any,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Run ``one(gray, existing)`` on each image of ``image``; the rows of a batch are padded with zeros."""
    grays, batched = gray_batch(image, "image", color_order)
    ex: list[Optional[np.ndarray]] = [None] * grays.shape[0]
    if existing is not None:
        ex = list(points_to_numpy(existing, "existing", grays.shape[0], batched))
    if regions is not None and grays.shape[0] != 1:
        raise ShapeError(f"regions apply to one image, got a batch of {grays.shape[0]}")
    results = [one(g, e) for g, e in zip(grays, ex)]
    device, dtype = result_device_dtype(image)
    if not batched:
        pts, resp = results[0]
        return torch.from_numpy(pts).to(device, dtype), torch.from_numpy(resp).to(device, dtype)
    n = max((len(p) for p, _ in results), default=0)  # an empty batch has no corners
    kps = np.zeros((len(results), n, 2), np.float32)
    resps = np.zeros((len(results), n), np.float32)
    for b, (p, r) in enumerate(results):
        kps[b, : len(p)] = p
        resps[b, : len(r)] = r
    return torch.from_numpy(kps).to(device, dtype), torch.from_numpy(resps).to(device, dtype)


# ------------------------------------------------------------------------------------------------ API
def detect_fast(
    image: ImageLike,
    max_points: int = 500,
    min_distance: float = 10.0,
    threshold: int = 20,
    nms: bool = True,
    existing: Optional[PointsLike] = None,
    color_order: str = "rgb",
    regions: Optional[list[Box]] = None,
    min_threshold: Optional[int] = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    r"""FAST corners (OpenCV ``cv2.FastFeatureDetector``, 9-16 segment test) with NMS, strongest first.

    Candidates are sorted by their FAST response and taken greedily: a corner is kept when no kept corner
    (and no point of ``existing``) lies closer than ``min_distance`` pixels, until ``max_points`` are kept.
    This is how VINS-style front ends spread the points over the image and refill lost tracks. Any
    ``min_distance`` works: one larger than the image keeps just the strongest corner.

    With ``min_threshold``, the threshold adapts to the image: when ``threshold`` gives fewer than
    ``max_points`` corners, the weaker corners down to ``min_threshold`` fill up the count (the corners of
    ``threshold`` come first, unchanged: the result of lowering the threshold step by step to the floor).

    Args:
        image: a ``(C,H,W)`` or ``(B,C,H,W)`` float tensor in [0, 1] (C = 1 or 3, RGB), or a numpy ``HxW`` /
            ``HxWx3`` uint8 image or float image in [0, 1] (see the module docstring for the gray formula).
        max_points: most corners returned per image.
        min_distance: smallest distance in pixels between two returned corners (0 disables the test).
        threshold: FAST intensity threshold on the 0..255 scale.
        nms: non-maximum suppression of adjacent corners (OpenCV's ``nonmaxSuppression``).
        existing: points that new corners must keep ``min_distance`` away from, e.g. live tracks:
            ``(K,2)`` for one image or ``(B,K,2)`` for a batch, (x, y) pixels (rounded to the nearest pixel
            for the test). Rows with NaN are ignored.
        color_order: channel order of a colour numpy image, ``"rgb"`` or ``"bgr"``.
        regions: search only these ``(y0, y1, x0, x1)`` boxes (pixel rows ``y0 <= y < y1``, columns
            ``x0 <= x < x1``) of a single image; a corner in a box is found exactly as a search of the whole
            image finds it, at a cost that follows the boxes' area. ``None``: the whole image.
        min_threshold: floor of the adaptive threshold (``None``: no adaptation).

    Returns:
        ``(keypoints, responses)``: ``(N,2)`` (x, y) pixels and ``(N,)`` FAST responses for one image, or
        ``(B,N,2)`` and ``(B,N)`` for a batch, where ``N`` is the largest count in the batch and the rows of
        images with fewer corners are padded with zeros; FAST responses are at least ``threshold``, so
        ``responses > 0`` marks the real corners. On the device and in the dtype of a tensor ``image``, CPU
        ``float32`` for numpy input.

    Example:
        >>> import skimage.data
        >>> kps, resp = detect_fast(skimage.data.camera(), max_points=100, min_distance=8.0)
        >>> kps.shape, bool((resp[:-1] >= resp[1:]).all())
        (torch.Size([100, 2]), True)
        >>> detect_fast(skimage.data.camera(), min_distance=1e6)[0].shape  # only the strongest corner
        torch.Size([1, 2])
        >>> flat = skimage.data.camera() // 8 + 100  # low contrast: few corners at threshold 20
        >>> len(detect_fast(flat, 300, 8.0)[0]), len(detect_fast(flat, 300, 8.0, min_threshold=3)[0])
        (3, 300)
    """
    check_fast_args(max_points, min_distance, threshold)
    check_bool(nms, "nms")
    _check_regions(regions)
    if min_threshold is not None:
        check_positive(min_threshold, "min_threshold", integer=True)
    low = None if min_threshold is None else int(min_threshold)
    args = (int(max_points), float(min_distance), int(threshold), nms)
    return _detect_batch(image, existing, color_order, regions, lambda g, e: _detect_one(g, *args, e, regions, low))


def detect_shi_tomasi(
    image: ImageLike,
    max_points: int = 500,
    min_distance: float = 10.0,
    quality: float = 0.0003,
    existing: Optional[PointsLike] = None,
    color_order: str = "rgb",
    regions: Optional[list[Box]] = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    r"""Shi-Tomasi corners ("good features to track"), strongest first, spread as :func:`detect_fast` does.

    The response is the smallest eigenvalue of each pixel's structure tensor (OpenCV
    ``cv2.cornerMinEigenVal``, 3x3 blocks), as in ``cv2.goodFeaturesToTrack``; candidates are its 3x3 local
    maxima of at least ``quality`` times the image's largest, at least 3 pixels from the edge, taken greedily
    strongest first with the keep-away test of :func:`detect_fast` (``min_distance``, ``existing``). It finds
    corners where FAST's segment test finds few (low contrast, blur).

    Args:
        image: as for :func:`detect_fast`.
        max_points: most corners returned per image.
        min_distance: smallest distance in pixels between two returned corners (0 disables the test).
        quality: smallest response, relative to the image's largest, in (0, 1].
        existing: points that new corners keep ``min_distance`` away from (see :func:`detect_fast`).
        color_order: channel order of a colour numpy image, ``"rgb"`` or ``"bgr"``.
        regions: search only these ``(y0, y1, x0, x1)`` boxes of a single image (the responses are computed on
            the whole image, so a corner in a box is the one a search of the whole image finds).

    Returns:
        ``(keypoints, responses)`` as :func:`detect_fast` returns them (responses on the 0..255 intensity
        scale, positive for the real corners).

    Example:
        >>> import skimage.data
        >>> kps, resp = detect_shi_tomasi(skimage.data.camera(), max_points=100, min_distance=8.0)
        >>> kps.shape, bool((resp[:-1] >= resp[1:]).all()), bool((resp > 0).all())
        (torch.Size([100, 2]), True, True)
    """
    check_positive(max_points, "max_points", integer=True)
    check_positive(min_distance, "min_distance", allow_zero=True)
    check_quality(quality)
    n, distance, q = int(max_points), float(min_distance), float(quality)

    def one(gray: np.ndarray, ex: Optional[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        return _spread(*_shi_tomasi_candidates(gray, q, regions), gray.shape, n, distance, ex)

    return _detect_batch(image, existing, color_order, regions, one)


def check_quality(quality: object, name: str = "quality") -> None:
    """Check a Shi-Tomasi quality level: a number in (0, 1] (typed errors naming ``name``)."""
    check_range(quality, name, 0.0, 1.0)
    if float(quality) <= 0:  # type: ignore[arg-type]
        raise ValueRangeError(f"{name} must be in (0, 1], got {quality}")


class FastDetector(nn.Module):
    r"""Module form of :func:`detect_fast`: stores the settings, detects on each call.

    Args:
        max_points: most corners returned per image (default 500, the evaluation protocol's top 500).
        min_distance: smallest distance between two corners in pixels (default 10).
        threshold: FAST threshold on the 0..255 scale (default 20).
        nms: non-maximum suppression (default on).

    Shape:
        - image: :math:`(C,H,W)` or :math:`(B,C,H,W)` tensor, or numpy ``HxW`` / ``HxWx3``
        - output: ``(keypoints (N,2), responses (N,))``, or ``(B,N,2)`` and ``(B,N)`` for a batch

    Example:
        >>> import skimage.data
        >>> image = torch.from_numpy(skimage.data.camera()).float()[None, None] / 255
        >>> kps, resp = FastDetector(max_points=50)(image)
        >>> kps.shape, resp.shape
        (torch.Size([1, 50, 2]), torch.Size([1, 50]))
    """

    def __init__(self, max_points: int = 500, min_distance: float = 10.0, threshold: int = 20, nms: bool = True):
        super().__init__()
        check_fast_args(max_points, min_distance, threshold)
        self.max_points = max_points
        self.min_distance = min_distance
        self.threshold = threshold
        self.nms = nms

    def forward(self, image: ImageLike, existing: Optional[PointsLike] = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Corners of ``image``, kept ``min_distance`` away from ``existing`` (see :func:`detect_fast`)."""
        return detect_fast(
            image,
            max_points=self.max_points,
            min_distance=self.min_distance,
            threshold=self.threshold,
            nms=self.nms,
            existing=existing,
        )

    def extra_repr(self) -> str:
        return (
            f"max_points={self.max_points}, min_distance={self.min_distance}, threshold={self.threshold}, "
            f"nms={self.nms}"
        )


class FastFeatures(nn.Module):
    r"""FAST corners described by a kornia patch descriptor: the per-image input dict of kornia's LightGlue.

    Each corner gets an upright local affine frame of radius ``scale`` pixels
    (:func:`kornia.feature.laf_from_center_scale_ori`), its patch is resampled to ``patch_size`` pixels and
    described (:func:`kornia.feature.get_laf_descriptors`). The default descriptor is kornia's hand-crafted
    :class:`~kornia.feature.SIFTDescriptor` (128-d RootSIFT), which needs no weights; any patch descriptor
    module ``(N,1,P,P) -> (N,D)`` fits (``HardNet``, ``TFeat``, ... with their weights). The corners are
    the ones Lucas-Kanade tracks well, which makes them the keypoints to pair with
    :func:`~kornia_selc.supervision.lk_match_targets`.

    Args:
        detector: the corner detector (default ``FastDetector(max_points=512, min_distance=8)``).
        descriptor: patch descriptor (default ``SIFTDescriptor(patch_size)``).
        patch_size: side of the resampled patches.
        scale: radius of each corner's region in image pixels.

    Shape:
        - image: :math:`(1,C,H,W)` or :math:`(C,H,W)` float in [0, 1] (LightGlue takes no padded batches)
        - output: dict with ``keypoints`` :math:`(1,N,2)`, ``descriptors`` :math:`(1,N,D)`, ``scales``
          and ``oris`` :math:`(1,N)` (``scale`` and 0, for LightGlue configurations with ``add_scale_ori``),
          ``lafs`` :math:`(1,N,2,3)` and ``image_size`` :math:`(1,2)` as ``(W, H)``.

    Example:
        >>> import skimage.data
        >>> image = torch.from_numpy(skimage.data.camera()).float()[None, None] / 255
        >>> feats = FastFeatures(FastDetector(max_points=64))(image)
        >>> feats["keypoints"].shape, feats["descriptors"].shape, feats["image_size"].tolist()
        (torch.Size([1, 64, 2]), torch.Size([1, 64, 128]), [[512.0, 512.0]])
    """

    def __init__(
        self,
        detector: Optional[FastDetector] = None,
        descriptor: Optional[nn.Module] = None,
        patch_size: int = 32,
        scale: float = 8.0,
    ) -> None:
        super().__init__()
        check_positive(patch_size, "patch_size", integer=True)
        check_positive(scale, "scale")
        self.detector = detector if detector is not None else FastDetector(max_points=512, min_distance=8.0)
        self.descriptor = descriptor if descriptor is not None else KF.SIFTDescriptor(patch_size)
        self.patch_size = int(patch_size)
        self.scale = float(scale)

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        """Corners and descriptors of one image (see the class docstring for the keys)."""
        if isinstance(image, torch.Tensor) and image.dim() == 3:
            image = image[None]
        if not isinstance(image, torch.Tensor) or image.dim() != 4 or image.shape[0] != 1:
            shape = tuple(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
            raise ShapeError(f"image must be one (C,H,W) or (1,C,H,W) tensor, got {shape}")
        keypoints, responses = self.detector(image)
        keypoints = keypoints[:, responses[0] > 0]
        n = keypoints.shape[1]
        scales = keypoints.new_full((1, n), self.scale)
        lafs = KF.laf_from_center_scale_ori(keypoints, scales[..., None, None], keypoints.new_zeros((1, n, 1)))
        if n:
            descriptors = KF.get_laf_descriptors(image, lafs, self.descriptor, patch_size=self.patch_size)
        else:
            dim = self.descriptor(image.new_zeros((1, 1, self.patch_size, self.patch_size))).shape[-1]
            descriptors = image.new_zeros((1, 0, dim))
        size = image.new_tensor([[image.shape[-1], image.shape[-2]]])
        return {
            "keypoints": keypoints,
            "descriptors": descriptors,
            "scales": scales,
            "oris": keypoints.new_zeros((1, n)),
            "lafs": lafs,
            "image_size": size,
        }
