"""``calc_optical_flow``: a drop-in replacement for :func:`cv2.calcOpticalFlowPyrLK` backed by SELC.

A front end written around OpenCV's pyramidal Lucas-Kanade changes one line::

    next_pts, status, err = cv2.calcOpticalFlowPyrLK(prev, nxt, prev_pts, None, **lk_params)
    next_pts, status, err = kornia_selc.calc_optical_flow(prev, nxt, prev_pts, None, **lk_params)

The inputs and outputs are OpenCV's: 8-bit grayscale or BGR images, ``(N,1,2)`` float32 points; the result
is ``next_pts (N,1,2) float32``, ``status (N,1) uint8`` and ``err (N,1) float32``. Each call matches one
pair with the search levels of :mod:`kornia_selc.pyramid` (coarse to fine, mutual check); for a video,
:class:`~kornia_selc.SELCTracker` reuses each frame's descriptor maps and describes about one patch per point
and frame.

``maxLevel`` means what it means for OpenCV, the search range: LK with a ``winSize`` window on
``maxLevel + 1`` pyramid levels follows motions up to about ``winSize / 2 * 2**maxLevel`` pixels (84 px for
21x21 and ``maxLevel=3``). :func:`lk_search_pyramid` builds SELC levels that reach at least as far: the
coarsest window is chosen from that reach, and levels are added until neighbouring levels differ by at most a
factor 4 in scale.
"""

from __future__ import annotations

import functools
import itertools
import math
import threading
import weakref
from collections import OrderedDict
from typing import Any, Optional, Union, cast

import cv2
import numpy as np
import torch

from ._checks import check_bool, check_device, check_positive, check_writable, checks
from ._threads import check_threads
from ._threads import torch_threads as _torch_threads
from .backends import BACKENDS, DenseDescriptor, make_backend
from .config import MatchConfig, merge_config
from .errors import DeviceError, DTypeError, ShapeError, ValueRangeError
from .frames import as_image, gray_u8
from .matching import match_pyramid
from .pyramid import SearchPyramid, build_pyramid
from .supervision.lk import LKRunMemo, bidirectional_lk_u8

__all__ = ["calc_optical_flow", "clear_matcher_cache", "lk_reach", "lk_search_pyramid"]

_CACHE_SIZE = 8
#: (id of the descriptor, device, backend) -> (a weak reference to that descriptor, its backend): the reference
#: tells a live descriptor from a new one that reuses a freed one's id
_BACKENDS: OrderedDict[tuple[Any, ...], tuple[weakref.ref, DenseDescriptor]] = OrderedDict()
_PRETRAINED: dict[str, torch.nn.Module] = {}
_LOCK = threading.Lock()
#: per thread, the backward LK run of its last ``lk_pass`` call (OpenCV's forward-backward idiom reuses it)
_LK_RUNS = threading.local()

#: Largest scale ratio between neighbouring search levels built for a ``maxLevel``.
_LEVEL_RATIO = 4.0


def clear_matcher_cache() -> None:
    """Forget the descriptors and backends that :func:`calc_optical_flow` keeps between calls (and this thread's
    last Lucas-Kanade pass of ``lk_pass``)."""
    with _LOCK:
        _BACKENDS.clear()
        _PRETRAINED.clear()
    _LK_RUNS.__dict__.clear()  # this thread's copies of its last pair


def lk_reach(win_size: Union[int, tuple[int, int]], max_level: int) -> float:
    """How far (pixels) OpenCV's pyramidal LK follows a motion: ``max(winSize) / 2 * 2**maxLevel``.

    Example:
        >>> lk_reach((21, 21), 3)
        84.0
    """
    side = max(win_size) if isinstance(win_size, (tuple, list)) else win_size
    return float(side) / 2.0 * float(2**max_level)


def lk_search_pyramid(
    image_size: tuple[int, int], config: MatchConfig, win_size: Union[int, tuple[int, int]], max_level: int
) -> SearchPyramid:
    """SELC search levels that reach at least as far as LK with ``win_size`` and ``max_level``.

    ``max_level == 0`` is the fine level only. Otherwise, unless the config sets ``window_size``, the
    coarsest window makes the pyramid's reach at least :func:`lk_reach`, and the number of levels grows (from
    the config's ``levels``) until neighbouring scales differ by at most a factor 4. The levels of recent
    arguments are kept (a video calls with the same ones every frame).

    Example:
        >>> pyramid = lk_search_pyramid((480, 640), MatchConfig(patch_size=(16, 32)), (21, 21), 3)
        >>> [(lv.patch_size, round(lv.scale, 2)) for lv in pyramid.levels], pyramid.reach >= 84
        ([(32, 7.0), (32, 2.65), (16, 1.0)], True)
    """
    side = cast(tuple[int, int], tuple(win_size)) if isinstance(win_size, (tuple, list)) else win_size
    key = ((int(image_size[0]), int(image_size[1])), config, side, int(max_level))
    try:
        hash(key)
    except TypeError:  # a config holding a list: built each time
        return _lk_search_pyramid.__wrapped__(*key)
    return _lk_search_pyramid(*key)


@functools.lru_cache(maxsize=32)
def _lk_search_pyramid(
    image_size: tuple[int, int], config: MatchConfig, win_size: Union[int, tuple[int, int]], max_level: int
) -> SearchPyramid:
    pyr = config
    # levels past the image's size reach no farther (OpenCV stops its pyramid there too)
    max_level = min(max_level, 64)
    while max_level > 1 and lk_reach(win_size, max_level - 1) >= max(image_size):
        max_level -= 1
    if max_level == 0:
        return build_pyramid(image_size, config.replace(levels=1))
    if config.window_size is not None:
        return build_pyramid(image_size, pyr)
    coarse = pyr.coarse_patch_size
    per_scale_reach = coarse // 2 - pyr.margin_for(coarse)
    scale = max(2.0, math.ceil(lk_reach(win_size, max_level) / per_scale_reach))
    levels = max(pyr.levels, 1 + math.ceil(math.log(scale) / math.log(_LEVEL_RATIO) - 1e-9))
    return build_pyramid(image_size, config.replace(window_size=int(scale * coarse), levels=levels))


def _device(device: Optional[Union[str, torch.device]], descriptor: Optional[torch.nn.Module]) -> torch.device:
    own = None
    if descriptor is not None:
        own = next((t.device for t in itertools.chain(descriptor.parameters(), descriptor.buffers())), None)
    if device is None:
        return own if own is not None else torch.device("cpu")
    dev = check_device(device)
    if own is not None and own != dev:
        raise DeviceError(f"descriptor is on {own} but device is {dev}; move it or pass its device")
    return dev


def _backend(descriptor: Optional[torch.nn.Module], device: torch.device, backend: str) -> DenseDescriptor:
    """One backend per (descriptor, device, backend name); the least recently used go first."""
    with _LOCK:
        if descriptor is None:
            key_dev = str(device)
            if key_dev not in _PRETRAINED:
                from .descriptor import SELCDescriptor

                _PRETRAINED[key_dev] = SELCDescriptor.from_pretrained().to(device).eval()
            descriptor = _PRETRAINED[key_dev]
        key = (id(descriptor), str(device), backend)
        entry = _BACKENDS.get(key)
        if entry is None or entry[0]() is not descriptor:  # none yet, or that of a freed descriptor with its id
            entry = (weakref.ref(descriptor), make_backend(descriptor, backend))
            _BACKENDS[key] = entry
        _BACKENDS.move_to_end(key)
        while len(_BACKENDS) > _CACHE_SIZE:
            _BACKENDS.popitem(last=False)
        return entry[1]


def _points(points: object, name: str, n: Optional[int] = None) -> np.ndarray:
    """OpenCV points ``(N,1,2)`` or ``(N,2)`` -> float32 ``(N,2)``."""
    if isinstance(points, torch.Tensor):
        points = points.detach().cpu().numpy()
    if not isinstance(points, np.ndarray):
        raise DTypeError(f"{name} must be a numpy array of shape (N,1,2), got {type(points).__name__}")
    if not np.issubdtype(points.dtype, np.floating):
        raise DTypeError(f"{name} must be a floating point array (float32 as for OpenCV), got dtype {points.dtype}")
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


def _lk_pass(
    gray0: np.ndarray,
    gray1: np.ndarray,
    points0: np.ndarray,
    guess: Optional[np.ndarray],
    win_size: Union[tuple[int, int], int],
    max_level: int,
    criteria: Optional[tuple[int, int, float]],
    fb_threshold: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OpenCV's LK forward and backward with the caller's arguments on the 8-bit gray images: positions, the
    points it keeps (forward-backward error at most ``fb_threshold``) and the errors, as numpy arrays. The thread's
    :class:`~kornia_selc.supervision.lk.LKRunMemo` keeps the backward run: a call back from ``gray1`` to ``gray0``
    from the points this one returned (OpenCV's forward-backward idiom) takes its forward run from it."""
    side = max(win_size) if isinstance(win_size, (tuple, list)) else int(win_size)
    extra: dict[str, Any] = {}
    if criteria is not None:
        extra = {"max_iterations": int(criteria[1]), "epsilon": float(criteria[2])}
    memo = getattr(_LK_RUNS, "memo", None)
    if memo is None:
        memo = _LK_RUNS.memo = LKRunMemo()
    return bidirectional_lk_u8(
        gray0,
        gray1,
        points0,
        guess,
        win_size=side,
        levels=min(max_level, 15) + 1,  # OpenCV builds no level smaller than its window anyway
        fb_threshold=fb_threshold,
        memo=memo,
        **extra,
    )


def _same_size(prev_img: np.ndarray, next_img: np.ndarray, shape0: tuple[int, ...], shape1: tuple[int, ...]) -> None:
    if tuple(shape0) != tuple(shape1):
        raise ShapeError(f"prev_img {tuple(prev_img.shape)} and next_img {tuple(next_img.shape)} must have one size")


def _float_images(
    prev_img: np.ndarray, next_img: np.ndarray, run: DenseDescriptor, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor]:
    """Both images as checked ``(1,C,H,W)`` tensors on ``device`` in the descriptor's channels and dtype."""
    image0 = as_image(prev_img, "prev_img", "bgr", run.in_channels, device, run.dtype)
    image1 = as_image(next_img, "next_img", "bgr", run.in_channels, device, run.dtype)
    _same_size(prev_img, next_img, image0.shape, image1.shape)
    return image0, image1


def _lk_pass_floats(
    prev_img: np.ndarray, next_img: np.ndarray, run: DenseDescriptor, device: torch.device, swapped: bool
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`_float_images` of an ``lk_pass`` call; ``swapped``: its images are the last call's, swapped (its
    :class:`~kornia_selc.supervision.lk.LKRunMemo` compared their pixels), whose float copies are taken where
    both are 8-bit gray (a float copy is a function of those pixels alone). The copies are kept for the next call."""
    gray = prev_img.dtype == np.uint8 and prev_img.ndim == 2 and next_img.dtype == np.uint8 and next_img.ndim == 2
    key = (device, run.dtype, run.in_channels)
    last = getattr(_LK_RUNS, "floats", None)
    if swapped and gray and last is not None and last[2] == key:
        image0, image1 = last[1], last[0]
    else:
        image0, image1 = _float_images(prev_img, next_img, run, device)
    _LK_RUNS.floats = (image0, image1, key) if gray else None
    return image0, image1


def _check_lk_args(win_size: object, max_level: object, flags: object) -> None:
    sides = win_size if isinstance(win_size, (tuple, list)) else (win_size,)
    if len(sides) not in (1, 2):
        raise ShapeError(f"winSize must be an int or (width, height), got {win_size!r}")
    for side in sides:
        check_positive(side, "winSize", integer=True)
    check_positive(max_level, "maxLevel", integer=True, allow_zero=True)
    if not isinstance(flags, (int, np.integer)) or isinstance(flags, bool):
        raise DTypeError(f"flags must be an int (cv2.OPTFLOW_* constants), got {type(flags).__name__}")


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
    descriptor: Optional[torch.nn.Module] = None,
    config: Union[MatchConfig, str, None] = None,
    backend: str = "auto",
    device: Optional[Union[str, torch.device]] = None,
    lk_pass: bool = False,
    lk_pass_fb: float = 0.25,
    torch_threads: Optional[int] = 1,
    **overrides: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Track ``prev_pts`` from ``prev_img`` into ``next_img``, with the call and results of OpenCV's LK.

    The positional and keyword arguments are those of :func:`cv2.calcOpticalFlowPyrLK`, so ``**lk_params``
    dictionaries written for OpenCV work unchanged:

    - ``next_pts`` with ``flags & cv2.OPTFLOW_USE_INITIAL_FLOW``: initial guesses, the centres of the search
      (as OpenCV's initial flow); otherwise the search starts at ``prev_pts`` and ``next_pts`` is ignored.
    - ``winSize`` and ``maxLevel`` set the search range as in OpenCV (:func:`lk_search_pyramid`): with
      ``maxLevel=3`` and 21x21 it reaches at least 84 px; ``maxLevel=0`` matches at full resolution only.
    - ``status`` and ``err`` arrays of the right shape and dtype are filled in place, as OpenCV does.
    - ``criteria`` and ``minEigThreshold`` are accepted and not used: points are accepted by the checks below
      instead of LK's iterations and eigenvalue test. ``cv2.OPTFLOW_LK_GET_MIN_EIGENVALS`` is ignored.

    ``status`` is 1 when the match passes all checks of :func:`~kornia_selc.local_match`: peak similarity at
    least ``min_confidence``, peak inside its patch, mutual check (matching the found point back lands within
    ``mutual_threshold`` pixels of the source point), and both points inside their images. ``err`` is
    ``1 - peak similarity`` (similarities lie in [-1, 1], so ``err`` lies in ``[0, 2]``; 0 is a perfect match),
    reported for every point as OpenCV reports its patch difference; it is not in pixels. A point that is
    not finite gets status 0 and ``err`` infinity.

    With ``lk_pass=True`` the points go first through OpenCV's LK itself, forward and backward with these
    ``winSize`` / ``maxLevel`` / ``criteria`` (:func:`~kornia_selc.supervision.bidirectional_lk`); a point that
    comes back within ``lk_pass_fb`` pixels keeps LK's result (status 1, ``err`` its forward-backward error in
    pixels, at most ``lk_pass_fb``), and only the others (LK failed or unsure: blur, noise, light change) go
    through the descriptor. On easy frames this costs about two LK calls; where LK breaks it is SELC. In OpenCV's
    forward-backward idiom (``p0r = calc_optical_flow(next, prev, p1, ...)`` right after the call that returned
    ``p1``, as OpenCV's ``lk_track.py`` sample does) the second call reuses the first one's backward LK run for the
    points LK kept, which is its own forward run (the same images, which are compared, and points), so the pair costs
    three LK runs instead of four, and for 8-bit gray images it takes the first call's float copies of them, with
    the same results (each thread keeps its last pair's copies until its next call; :func:`clear_matcher_cache`
    frees them).

    The descriptor runs under :func:`torch.inference_mode` on ``backend`` (:mod:`kornia_selc.backends`); it
    (and the shipped descriptor) is prepared once per (descriptor, device, backend) and reused by later calls
    (:func:`clear_matcher_cache` frees it).

    Args:
        prev_img: first image, ``HxW`` uint8 gray or ``HxWx3`` uint8 BGR (float in [0, 1] also accepted).
        next_img: second image, same kind.
        prev_pts: points ``(N,1,2)`` (or ``(N,2)``) float32, (x, y) pixels.
        next_pts: initial guesses ``(N,1,2)``, used with ``cv2.OPTFLOW_USE_INITIAL_FLOW``.
        status: optional output array ``(N,1)`` uint8.
        err: optional output array ``(N,1)`` float32.
        winSize: LK's window; with ``maxLevel`` it sets the search range.
        maxLevel: 0 for a single level, more for the coarse-to-fine search.
        criteria: accepted for compatibility.
        flags: ``cv2.OPTFLOW_USE_INITIAL_FLOW`` or 0.
        minEigThreshold: accepted for compatibility.
        descriptor: dense patch descriptor (default: the shipped :class:`~kornia_selc.SELCDescriptor`).
        config: a :class:`~kornia_selc.config.MatchConfig` or preset name (default ``"default"``).
        backend: inference backend (``"auto"``, ``"eager"``, ``"compile"``, ``"onnxruntime"``).
        device: where to run; default: the descriptor's device (CPU for the shipped one).
        lk_pass: follow the points with bidirectional LK first and match only the unsure ones (see above).
        lk_pass_fb: largest forward-backward error (pixels) of a point LK's pass keeps.
        torch_threads: torch's intra-op threads during the call, restored after it (``None``: torch's setting);
            one by default, as :class:`~kornia_selc.tracker.TrackerConfig`'s (many small operators, which more
            threads slow down when other work shares the cores).
        overrides: config fields, e.g. ``patch_size=(16, 32)``, ``min_confidence=0.6``.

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
    del minEigThreshold
    _check_lk_args(winSize, maxLevel, flags)
    check_bool(lk_pass, "lk_pass")
    check_positive(lk_pass_fb, "lk_pass_fb")
    if torch_threads is not None:
        check_threads(torch_threads, "torch_threads")
    for name, array in (("next_pts", next_pts), ("status", status), ("err", err)):
        check_writable(array, name)
    cfg = merge_config(MatchConfig, config, **overrides)
    if backend not in BACKENDS:
        raise ValueRangeError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if descriptor is not None and not isinstance(descriptor, torch.nn.Module):
        raise DTypeError(f"descriptor must be a torch.nn.Module, got {type(descriptor).__name__}")
    points0 = _points(prev_pts, "prev_pts")
    n = int(points0.shape[0])
    layout = (n, 2) if isinstance(prev_pts, np.ndarray) and prev_pts.ndim == 2 else (n, 1, 2)
    guess = None
    if int(flags) & cv2.OPTFLOW_USE_INITIAL_FLOW:
        if next_pts is None:
            raise ValueRangeError("flags has cv2.OPTFLOW_USE_INITIAL_FLOW but next_pts is None")
        guess = _points(next_pts, "next_pts", n)
    for name, image in (("prev_img", prev_img), ("next_img", next_img)):
        if not isinstance(image, np.ndarray):
            raise DTypeError(
                f"{name} must be a numpy image (uint8 gray or BGR, as for cv2.calcOpticalFlowPyrLK), "
                f"got {type(image).__name__}"
            )
    with _torch_threads(torch_threads):  # the backend's preparation too (its probe, its session)
        dev = _device(device, descriptor)
        run = _backend(descriptor, dev, backend)
        p1 = np.zeros((n, 2), np.float32)
        st = np.zeros(n, np.uint8)
        e = np.full(n, np.inf, np.float32)
        hard = np.arange(n)
        if n == 0:
            _float_images(prev_img, next_img, run, dev)  # checked all the same
            return (
                np.zeros(layout, np.float32),
                _fill(status, np.zeros((0, 1), np.uint8)),
                _fill(err, np.zeros((0, 1), np.float32)),
            )
        if lk_pass:  # LK reads the 8-bit images; the float ones are made below only for the points left
            gray0, gray1 = gray_u8(prev_img, "prev_img", "bgr")[0], gray_u8(next_img, "next_img", "bgr")[0]
            _same_size(prev_img, next_img, gray0.shape, gray1.shape)
            lk_p1, lk_ok, lk_fb = _lk_pass(gray0, gray1, points0, guess, winSize, int(maxLevel), criteria, lk_pass_fb)
            p1[lk_ok], st[lk_ok], e[lk_ok] = lk_p1[lk_ok], 1, lk_fb[lk_ok]
            hard = np.flatnonzero(~lk_ok)
            if hard.size == 0:
                _LK_RUNS.floats = None  # no float copies of this call's images to keep
        if hard.size > 0:
            if lk_pass:
                image0, image1 = _lk_pass_floats(prev_img, next_img, run, dev, _LK_RUNS.memo.swapped)
            else:
                image0, image1 = _float_images(prev_img, next_img, run, dev)
            size = (int(image0.shape[-2]), int(image0.shape[-1]))
            pyramid = lk_search_pyramid(size, cfg, winSize, int(maxLevel))
            kps0 = torch.from_numpy(points0[hard]).to(dev)[None]  # float32 positions whatever the descriptor's dtype
            init = None if guess is None else torch.from_numpy(guess[hard]).to(dev)[None]
            with torch.inference_mode(), checks(False):  # the arguments are checked above
                out = match_pyramid(pyramid, run, image0, image1, kps0, init, cfg)
            p1[hard] = out["keypoints1"][0].float().cpu().numpy()
            st[hard] = out["valid"][0].cpu().numpy().astype(np.uint8)
            e[hard] = (1.0 - out["confidence"][0].float()).cpu().numpy()
        e[~np.isfinite(points0).all(axis=1)] = np.inf  # no patch to compare: no error, as for a lost point
        result = p1.reshape(layout)
        if isinstance(next_pts, np.ndarray) and next_pts.shape == result.shape and next_pts.dtype == np.float32:
            next_pts[...] = result
            result = next_pts
        return result, _fill(status, st.reshape(n, 1)), _fill(err, e.reshape(n, 1))
