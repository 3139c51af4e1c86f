"""Bidirectional Lucas-Kanade pseudo ground truth between two images, and multi-frame LK tracks."""

from __future__ import annotations

import functools
from typing import Any, NamedTuple, Optional, Sequence, Union

import cv2
import numpy as np
import torch
from torch import nn

from .._checks import check_bool, check_floating, check_positive, check_range, check_same_device, check_tensor
from ..detection import (
    FastDetector,
    ImageLike,
    PointsLike,
    detect_fast,
    gray_batch,
    points_to_numpy,
    result_device_dtype,
)
from ..errors import DTypeError, ShapeError, ValueRangeError
from ..frames import gray_u8

__all__ = ["MIN_NCC", "BidirectionalLK", "LKRunMemo", "bidirectional_lk", "bidirectional_lk_u8", "track_sequence"]


#: Default smallest NCC of the LK windows of a kept pair: no test (see :func:`bidirectional_lk`).
MIN_NCC: Optional[float] = None


# ------------------------------------------------------------------------------------ bidirectional LK
class _LKConfig(NamedTuple):
    win_size: int = 21
    levels: int = 3
    fb_threshold: float = 0.5
    max_iterations: int = 30
    epsilon: float = 0.01
    min_ncc: Optional[float] = None

    def check(self) -> _LKConfig:
        check_range(self.win_size, "win_size", 3, 1001, integer=True)
        check_range(self.levels, "levels", 1, 16, integer=True)
        check_positive(self.fb_threshold, "fb_threshold")
        check_positive(self.max_iterations, "max_iterations", integer=True)
        check_positive(self.epsilon, "epsilon")
        if self.min_ncc is not None:
            if isinstance(self.min_ncc, bool) or not isinstance(self.min_ncc, (int, float)):
                raise DTypeError(f"min_ncc must be a number or None, got {type(self.min_ncc).__name__}")
            if not -1.0 < self.min_ncc <= 1.0:
                raise ValueRangeError(f"min_ncc must be in (-1, 1], got {self.min_ncc}")
        return self


@functools.lru_cache(maxsize=32, typed=True)
def _lk_config(
    win_size: int, levels: int, fb_threshold: float, max_iterations: int, epsilon: float, min_ncc: Optional[float]
) -> _LKConfig:
    """The checked settings of :func:`bidirectional_lk`, checked once per set of values (a video's per-frame
    calls pass the same ones); a value out of range raises, as the check does."""
    return _LKConfig(win_size, levels, fb_threshold, max_iterations, epsilon, min_ncc).check()


def _checked_config(*values: object) -> _LKConfig:
    """:func:`_lk_config` of ``values``; an unhashable one (which no check accepts) is checked directly."""
    try:
        hash(values)
    except TypeError:
        return _LKConfig(*values).check()  # type: ignore[arg-type]
    return _lk_config(*values)  # type: ignore[arg-type]


def _check_u8_pair(gray0: Any, gray1: Any, points0: Any, points1_init: Any, memo: object) -> None:
    """The inputs of :func:`bidirectional_lk_u8`: a few attribute tests, no copy."""
    for name, image in (("gray0", gray0), ("gray1", gray1)):
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 2:
            shown = type(image).__name__
            if isinstance(image, np.ndarray):
                shown = f"{image.dtype} array of shape {image.shape}"
            raise DTypeError(f"{name} must be an 8-bit gray HxW numpy image, got {shown}")
    if gray0.shape != gray1.shape:
        raise ShapeError(f"gray0 {gray0.shape} and gray1 {gray1.shape} must have one size")
    for name, points in (("points0", points0), ("points1_init", points1_init)):
        if points is None and name == "points1_init":
            continue
        if not isinstance(points, np.ndarray) or points.dtype != np.float32:
            shown = f"{points.dtype} array" if isinstance(points, np.ndarray) else type(points).__name__
            raise DTypeError(f"{name} must be a float32 numpy array of shape (N,2), got {shown}")
        if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] != points0.shape[0]:
            raise ShapeError(f"{name} must have shape (N,2) with N the points of points0, got {points.shape}")
    if memo is not None and not isinstance(memo, LKRunMemo):
        raise DTypeError(f"memo must be an LKRunMemo or None, got {type(memo).__name__}")


def _inside(points: np.ndarray, height: int, width: int) -> np.ndarray:
    x, y = points[:, 0], points[:, 1]
    return np.isfinite(points).all(axis=1) & (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)


def _windows(gray: np.ndarray, points: np.ndarray, size: int) -> np.ndarray:
    """Bilinear ``size x size`` windows centred at ``points (N,2)`` -> ``(N,size*size)`` float32."""
    r = (size - 1) / 2.0
    d = np.linspace(-r, r, size, dtype=np.float32)
    map_x = (points[:, 0, None, None] + d[None, None, :]).astype(np.float32)
    map_y = (points[:, 1, None, None] + d[None, :, None]).astype(np.float32)
    map_x, map_y = np.broadcast_arrays(map_x, map_y)
    n = points.shape[0]
    out = cv2.remap(
        gray.astype(np.float32),
        np.ascontiguousarray(map_x.reshape(n * size, size)),
        np.ascontiguousarray(map_y.reshape(n * size, size)),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REFLECT101,
    )
    return out.reshape(n, size * size)


def _ncc(gray0: np.ndarray, gray1: np.ndarray, p0: np.ndarray, p1: np.ndarray, size: int) -> np.ndarray:
    """Zero-mean normalised cross-correlation of the windows at ``p0`` and ``p1`` (0 for a flat window)."""
    a = _windows(gray0, p0, size)
    b = _windows(gray1, p1, size)
    a = a - a.mean(axis=1, keepdims=True)
    b = b - b.mean(axis=1, keepdims=True)
    den = np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    return np.where(den > 1e-6, (a * b).sum(axis=1) / np.maximum(den, 1e-6), 0.0).astype(np.float32)


def _same_image(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two uint8 images hold the same pixels (a sample of rows first: other frames differ there)."""
    return a.shape == b.shape and np.array_equal(a[::16], b[::16]) and np.array_equal(a, b)


class LKRunMemo:
    """The backward run of the last bidirectional LK call (copies of its images, its start points, settings
    and results), for OpenCV's forward-backward idiom: a second call with the images swapped, from the points
    the first call returned (``p0r = flow(img1, img0, p1)``, as in OpenCV's ``lk_track.py`` sample). That
    call's forward run, for every point it starts where the first call's backward run started, is that run:
    the same images, start and settings give OpenCV's same result (each point is tracked on its own), so
    :func:`bidirectional_lk_u8` takes it from the memo and runs LK only for the other points, and sets
    :attr:`swapped` (:func:`~kornia_selc.calc_optical_flow` then takes the first call's float copies of 8-bit
    gray images too). A call whose images differ (a video's next pair) runs as it would without the memo.

    Example:
        >>> import numpy as np, skimage.data
        >>> img0 = skimage.data.camera()
        >>> img1 = np.roll(img0, 3, axis=1)
        >>> memo, pts = LKRunMemo(), np.float32([[200.0, 63.0], [300.0, 250.0]])
        >>> p1, valid, _ = bidirectional_lk_u8(img0, img1, pts, memo=memo)
        >>> back, valid_back, _ = bidirectional_lk_u8(img1, img0, p1, memo=memo)
        >>> memo.reused, bool(valid_back.all()), bool(np.abs(back - pts).max() < 0.05)
        (2, True, True)
    """

    def __init__(self) -> None:
        self._run: Optional[tuple[np.ndarray, np.ndarray, np.ndarray, _LKConfig, np.ndarray, np.ndarray]] = None
        #: points whose forward run the last call took from the memo
        self.reused = 0
        #: whether the last call's images were the kept run's, pixel for pixel (its images swapped)
        self.swapped = False

    def keep(
        self,
        src: np.ndarray,
        dst: np.ndarray,
        start: np.ndarray,
        cfg: _LKConfig,
        found: np.ndarray,
        status: np.ndarray,
    ) -> None:
        """Remember a run of LK from ``src`` into ``dst``: its start points ``(N,1,2)`` and results. After a
        :meth:`recall` that found the call's images to be the kept run's swapped (:attr:`swapped`), ``src`` and
        ``dst`` hold the pixels of the kept ``dst`` and ``src``, whose copies are kept instead of new ones."""
        run = self._run
        if self.swapped and run is not None:
            self._run = (run[1], run[0], start.copy(), cfg, found, status)
        else:
            self._run = (src.copy(), dst.copy(), start.copy(), cfg, found, status)

    def recall(
        self, src: np.ndarray, dst: np.ndarray, start: np.ndarray, cfg: _LKConfig
    ) -> Optional[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """For a run from ``src`` into ``dst`` (no initial guesses) of the points ``start (N,1,2)``: the rows the
        kept run started alike, and its results ``(N,1,2)`` and statuses ``(N,1)`` (copies); ``None`` when
        none applies. Sets :attr:`swapped`."""
        run = self._run
        self.swapped = run is not None and _same_image(run[1], dst) and _same_image(run[0], src)
        if not self.swapped or run is None or run[3] != cfg or run[2].shape != start.shape:
            return None
        rows = (run[2] == start).all(axis=(1, 2))
        if not rows.any():
            return None
        return rows, run[4].copy(), run[5].copy()


def _lk_one(
    gray0: np.ndarray,
    gray1: np.ndarray,
    points0: np.ndarray,
    init: Optional[np.ndarray],
    cfg: _LKConfig,
    memo: Optional[LKRunMemo] = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bidirectional LK on one uint8 pair; returns ``points1 (N,2)``, ``valid (N,)``, ``fb_error (N,)``. With a
    ``memo``, the forward run of the points it knows is taken from it, and the backward run is kept in it."""
    n = points0.shape[0]
    if memo is not None:
        memo.reused, memo.swapped = 0, False
    if n == 0:
        return np.zeros((0, 2), np.float32), np.zeros((0,), bool), np.zeros((0,), np.float32)
    h0, w0 = gray0.shape
    h1, w1 = gray1.shape
    usable = _inside(points0, h0, w0)
    p0 = np.where(usable[:, None], points0, 0.0).astype(np.float32).reshape(-1, 1, 2)
    win = (int(cfg.win_size), int(cfg.win_size))
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, int(cfg.max_iterations), float(cfg.epsilon))

    def lk(src: np.ndarray, dst: np.ndarray, pts: np.ndarray, guess: Optional[np.ndarray]) -> tuple:
        flags = 0 if guess is None else cv2.OPTFLOW_USE_INITIAL_FLOW
        nxt = pts.copy() if guess is None else guess
        return cv2.calcOpticalFlowPyrLK(
            src, dst, pts, nxt, winSize=win, maxLevel=int(cfg.levels) - 1, criteria=criteria, flags=flags
        )

    guess = None
    if init is not None:
        guess = np.where(np.isfinite(init), init, points0).astype(np.float32).reshape(-1, 1, 2)
    known = memo.recall(gray0, gray1, p0, cfg) if memo is not None and guess is None else None
    if known is None:
        p1, st1, _ = lk(gray0, gray1, p0, guess)
    else:  # the memo's run for the points it started alike, LK for the others
        rows, p1, st1 = known
        todo = np.flatnonzero(~rows)
        if todo.size > 0:
            p1[todo], st1[todo], _ = lk(gray0, gray1, p0[todo], None)
        memo.reused = int(rows.sum())  # type: ignore[union-attr]
    start = np.ascontiguousarray(p1, dtype=np.float32)
    p0b, st0, _ = lk(gray1, gray0, start, None)
    if memo is not None:
        memo.keep(gray1, gray0, start, cfg, p0b, st0)
    p1 = p1.reshape(n, 2).astype(np.float32)
    ok = usable & (st1.reshape(n) == 1) & (st0.reshape(n) == 1)
    fb = np.linalg.norm(p0b.reshape(n, 2) - points0, axis=1).astype(np.float32)
    fb = np.where(ok, fb, np.float32(np.inf)).astype(np.float32)
    valid = ok & (fb <= cfg.fb_threshold) & _inside(p1, h1, w1)
    if cfg.min_ncc is not None and valid.any():
        idx = np.flatnonzero(valid)
        valid[idx] = _ncc(gray0, gray1, points0[idx], p1[idx], cfg.win_size) >= cfg.min_ncc
    return p1, valid, fb


def bidirectional_lk_u8(
    gray0: np.ndarray,
    gray1: np.ndarray,
    points0: np.ndarray,
    points1_init: Optional[np.ndarray] = None,
    win_size: int = 21,
    levels: int = 3,
    fb_threshold: float = 0.5,
    max_iterations: int = 30,
    epsilon: float = 0.01,
    min_ncc: Optional[float] = MIN_NCC,
    memo: Optional[LKRunMemo] = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`bidirectional_lk` of one pair that its caller has checked, for per-frame loops: ``gray0`` and
    ``gray1`` 8-bit gray ``HxW`` numpy images of one size, ``points0`` and ``points1_init`` float32 ``(N,2)``
    numpy arrays. The inputs get a few attribute tests and the LK settings their check once per set of values
    (a wrong type or shape raises :class:`~kornia_selc.errors.DTypeError` or
    :class:`~kornia_selc.errors.ShapeError`, naming the argument). Returns numpy arrays ``points1 (N,2)``,
    ``valid (N,)`` and ``fb_error (N,)``, the values :func:`bidirectional_lk` gives. With a ``memo``
    (:class:`LKRunMemo`), OpenCV's forward-backward idiom runs three LK passes instead of four, with the same
    results.

    Example:
        >>> import numpy as np, skimage.data
        >>> img0 = skimage.data.camera()
        >>> pts = np.float32([[200.0, 63.0], [300.0, 250.0]])
        >>> pts1, valid, fb = bidirectional_lk_u8(img0, np.roll(img0, 3, axis=1), pts)
        >>> bool(valid.all()), bool(np.allclose(pts1 - pts, [3.0, 0.0], atol=0.05))
        (True, True)
    """
    _check_u8_pair(gray0, gray1, points0, points1_init, memo)
    cfg = _checked_config(win_size, levels, fb_threshold, max_iterations, epsilon, min_ncc)
    return _lk_one(gray0, gray1, points0, points1_init, cfg, memo)


def bidirectional_lk(
    image0: ImageLike,
    image1: ImageLike,
    points0: PointsLike,
    points1_init: Optional[PointsLike] = None,
    win_size: int = 21,
    levels: int = 3,
    fb_threshold: float = 0.5,
    max_iterations: int = 30,
    epsilon: float = 0.01,
    min_ncc: Optional[float] = MIN_NCC,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    r"""Track points from ``image0`` to ``image1`` with forward-backward checked pyramidal Lucas-Kanade.

    OpenCV's ``cv2.calcOpticalFlowPyrLK`` tracks each point forward (``image0 -> image1``), then tracks
    the result backward (``image1 -> image0``, started from the forward result, without an initial guess,
    so the two runs are independent). A point is kept when both runs succeed (OpenCV status 1), the
    backward result returns within ``fb_threshold`` pixels of the start (0.5 px by default, as VINS front
    ends use), and the forward result lies inside ``image1``. The kept pairs are the pseudo ground truth
    of the supervised losses (paper Sec. III-A).

    Args:
        image0: source image, ``(C,H,W)`` / ``(B,C,H,W)`` float tensor in [0, 1] or numpy ``HxW`` /
            ``HxWx3`` (uint8, or float in [0, 1]).
        image1: target image, in the same form as ``image0``.
        points0: points in ``image0``, ``(N,2)`` (``(B,N,2)`` for a batch), (x, y) pixels.
        points1_init: optional initial guesses in ``image1`` (same shape as ``points0``), e.g. a motion
            prior; OpenCV's ``OPTFLOW_USE_INITIAL_FLOW``.
        win_size: side of the LK window at each pyramid level (default 21).
        levels: pyramid levels including full resolution (default 3, OpenCV ``maxLevel = levels - 1``).
        fb_threshold: largest forward-backward error in pixels of a kept point.
        max_iterations: LK iterations per level.
        epsilon: LK stopping threshold on the update, in pixels.
        min_ncc: if set, a pair is also dropped when the zero-mean normalised cross-correlation of the
            ``win_size`` windows around the two points is below it (a flat window counts as 0). Off by
            default, as in the paper's pipeline. It removes points on content that changed between the
            frames, which the forward-backward check can miss (LK may converge to the same wrong local
            minimum both ways), and halves the share of kept points more than 3 px off, at the cost of
            good points in blurred or noisy images; see the measurements in the documentation.

    Returns:
        ``(points1, valid, fb_error)``: tracked points ``(N,2)``, keep mask ``(N,)`` bool and the
        forward-backward error ``(N,)`` in pixels (``inf`` where OpenCV failed), each with a leading ``B``
        for a batch. On the device and in the dtype of ``points0`` (or of ``image0`` when only that is a
        tensor; CPU ``float32`` otherwise). Points outside ``image0`` are not tracked and come back invalid.

    Example:
        >>> import numpy as np, skimage.data
        >>> img0 = skimage.data.camera()
        >>> img1 = np.roll(img0, (2, 3), axis=(0, 1))  # moves content by x=+3, y=+2
        >>> pts = torch.tensor([[200.0, 63.0], [300.0, 250.0]])
        >>> pts1, valid, fb = bidirectional_lk(img0, img1, pts)
        >>> bool(valid.all()), bool(((pts1 - pts) - torch.tensor([3.0, 2.0])).abs().max() < 0.1)
        (True, True)
    """
    cfg = _checked_config(win_size, levels, fb_threshold, max_iterations, epsilon, min_ncc)
    for name, value in (("image0", image0), ("image1", image1), ("points0", points0), ("points1_init", points1_init)):
        if isinstance(value, torch.Tensor):
            check_tensor(value, name)  # refuses 'meta' tensors, which hold no pixels
    gray0, batched = gray_batch(image0, "image0")
    gray1, batched1 = gray_batch(image1, "image1")
    if batched != batched1 or gray0.shape[0] != gray1.shape[0]:
        raise ShapeError(
            f"image0 and image1 must both be single images or batches of one size, got "
            f"{tuple(getattr(image0, 'shape', ()))} and {tuple(getattr(image1, 'shape', ()))}"
        )
    if gray0.shape != gray1.shape:
        raise ShapeError(
            f"image0 and image1 must have one size (Lucas-Kanade tracks between equal frames), got "
            f"{gray0.shape[-2:]} and {gray1.shape[-2:]}"
        )
    if isinstance(image0, torch.Tensor) and isinstance(image1, torch.Tensor):
        check_same_device(("image0", image0), ("image1", image1))
    pts0 = points_to_numpy(points0, "points0", gray0.shape[0], batched)
    inits: list[Optional[np.ndarray]] = [None] * len(pts0)
    if points1_init is not None:
        inits = list(points_to_numpy(points1_init, "points1_init", gray0.shape[0], batched))
        for p, i in zip(pts0, inits):
            if i is not None and i.shape != p.shape:
                raise ShapeError(f"points1_init must have the shape of points0 {p.shape}, got {i.shape}")
    res = [_lk_one(g0, g1, p, i, cfg) for g0, g1, p, i in zip(gray0, gray1, pts0, inits)]
    device, dtype = result_device_dtype(points0, image0)
    p1 = torch.from_numpy(np.stack([r[0] for r in res])).to(device, dtype)
    valid = torch.from_numpy(np.stack([r[1] for r in res])).to(device)
    fb = torch.from_numpy(np.stack([r[2] for r in res])).to(device, dtype)
    if not batched:
        return p1[0], valid[0], fb[0]
    return p1, valid, fb


class BidirectionalLK(nn.Module):
    r"""Module form of :func:`bidirectional_lk`.

    Args:
        win_size: LK window side (default 21).
        levels: pyramid levels including full resolution (default 3).
        fb_threshold: largest forward-backward error of a kept point in pixels (default 0.5).
        max_iterations: LK iterations per level (default 30).
        epsilon: LK stopping threshold in pixels (default 0.01).
        min_ncc: smallest window NCC of a kept pair (``None``: no test).

    Shape:
        - image0, image1: :math:`(C,H,W)` / :math:`(B,C,H,W)` tensors or numpy images
        - points0, points1_init: :math:`(N,2)` (:math:`(B,N,2)` for a batch)
        - output: ``(points1 (N,2), valid (N,), fb_error (N,))``, with a leading ``B`` for a batch

    Example:
        >>> lk = BidirectionalLK(fb_threshold=1.0)
        >>> image = torch.rand(1, 64, 64)
        >>> points1, valid, fb_error = lk(image, image, torch.tensor([[32.0, 32.0]]))
        >>> bool(valid[0]), float(fb_error[0]) < 1e-3
        (True, True)
    """

    def __init__(
        self,
        win_size: int = 21,
        levels: int = 3,
        fb_threshold: float = 0.5,
        max_iterations: int = 30,
        epsilon: float = 0.01,
        min_ncc: Optional[float] = MIN_NCC,
    ) -> None:
        super().__init__()
        self.config = _LKConfig(win_size, levels, fb_threshold, max_iterations, epsilon, min_ncc).check()

    def forward(
        self,
        image0: ImageLike,
        image1: ImageLike,
        points0: PointsLike,
        points1_init: Optional[PointsLike] = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return bidirectional_lk(image0, image1, points0, points1_init, *self.config)

    def extra_repr(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.config._asdict().items())


# ------------------------------------------------------------------------------------- multi-frame tracks
def _frames_to_gray(frames: object) -> tuple[np.ndarray, tuple[torch.device, torch.dtype]]:
    if isinstance(frames, torch.Tensor):
        check_floating(frames, "frames")
        if frames.dim() != 4:
            raise ShapeError(f"frames must have shape (T,C,H,W), got {tuple(frames.shape)}")
        return gray_u8(frames, "frames"), (frames.device, frames.dtype)
    if not isinstance(frames, (list, tuple)):
        raise DTypeError(f"frames must be a (T,C,H,W) tensor or a list of frames, got {type(frames).__name__}")
    grays = []
    for t, frame in enumerate(frames):
        if isinstance(frame, torch.Tensor) and frame.dim() == 4 and frame.shape[0] == 1:
            frame = frame[0]
        if isinstance(frame, torch.Tensor) and frame.dim() != 3:
            raise ShapeError(f"frames[{t}] must have shape (C,H,W) or (1,C,H,W), got {tuple(frame.shape)}")
        grays.append(gray_u8(frame, f"frames[{t}]")[0])
    if len({g.shape for g in grays}) > 1:
        raise ShapeError(f"all frames must have one size, got {sorted({g.shape for g in grays})}")
    ref = result_device_dtype(*frames)
    if not grays:
        return np.zeros((0, 1, 1), np.uint8), ref
    return np.stack(grays), ref


def track_sequence(
    frames: Union[torch.Tensor, Sequence[ImageLike]],
    max_points: int = 500,
    min_distance: float = 10.0,
    threshold: int = 20,
    win_size: int = 21,
    levels: int = 3,
    fb_threshold: float = 0.5,
    min_ncc: Optional[float] = MIN_NCC,
    min_length: int = 3,
    redetect: bool = False,
) -> dict[str, torch.Tensor]:
    r"""Multi-frame pseudo ground truth: FAST in the first frame, bidirectional LK frame to frame.

    Each track is followed with :func:`bidirectional_lk` from frame ``t-1`` to ``t`` until the
    forward-backward check fails once; it then ends for good (no re-association). Only tracks seen in at
    least ``min_length`` consecutive frames are returned (3 by default, paper Sec. VI-B). With
    ``redetect`` the live tracks are topped up to ``max_points`` in every frame with new FAST corners at
    least ``min_distance`` away from them, as VINS front ends do; the new tracks get new ids.

    Args:
        frames: ``(T,C,H,W)`` float tensor in [0, 1], or a list of frames in any form
            :func:`detect_fast` takes (``(C,H,W)`` tensors, numpy images).
        max_points: FAST corners detected in the first frame (and live tracks kept with ``redetect``).
        min_distance: smallest distance between corners in pixels.
        threshold: FAST threshold on the 0..255 scale.
        win_size: LK window side.
        levels: LK pyramid levels.
        fb_threshold: forward-backward threshold in pixels.
        min_ncc: smallest window NCC of a kept step (see :func:`bidirectional_lk`).
        min_length: fewest frames a returned track is seen in.
        redetect: refill lost tracks with new corners in every frame.

    Returns:
        dict with ``positions (T,N,2)`` (x, y pixels, NaN where the track is not seen), ``valid (T,N)``
        bool and ``ids (N,)`` int64 (the order of creation; ids of dropped short tracks are skipped).
        Positions are on the device and in the dtype of a tensor ``frames`` (CPU ``float32`` otherwise).

    Example:
        >>> import numpy as np, skimage.data
        >>> img = skimage.data.camera()
        >>> frames = [np.roll(img, (0, 2 * t), axis=(0, 1)) for t in range(4)]
        >>> tracks = track_sequence(frames, max_points=50)
        >>> tracks["positions"].shape[0], bool(tracks["valid"].sum(0).min() >= 3)
        (4, True)
    """
    fast = FastDetector(max_points, min_distance, threshold, nms=True)
    cfg = _LKConfig(win_size, levels, fb_threshold, min_ncc=min_ncc).check()
    check_positive(min_length, "min_length", integer=True)
    check_bool(redetect, "redetect")
    grays, (device, dtype) = _frames_to_gray(frames)
    t_count = grays.shape[0]
    if t_count == 0:
        return {
            "positions": torch.zeros((0, 0, 2), device=device, dtype=dtype),
            "valid": torch.zeros((0, 0), dtype=torch.bool, device=device),
            "ids": torch.zeros((0,), dtype=torch.long, device=device),
        }
    pts = fast(grays[0])[0].numpy()
    columns: list[np.ndarray] = []  # per track: (T,2) positions, NaN where unseen
    live = np.arange(len(pts))
    for p in pts:
        col = np.full((t_count, 2), np.nan, np.float32)
        col[0] = p
        columns.append(col)
    live_pts = pts
    for t in range(1, t_count):
        p1, ok, _ = _lk_one(grays[t - 1], grays[t], live_pts, None, cfg)
        live, live_pts = live[ok], p1[ok]
        for k, p in zip(live, live_pts):
            columns[k][t] = p
        if redetect and len(live) < max_points:
            new = detect_fast(
                grays[t],
                max_points=max_points - len(live),
                min_distance=min_distance,
                threshold=threshold,
                existing=live_pts,
            )[0].numpy()
            start = len(columns)
            for p in new:
                col = np.full((t_count, 2), np.nan, np.float32)
                col[t] = p
                columns.append(col)
            live = np.concatenate([live, np.arange(start, start + len(new))])
            live_pts = np.concatenate([live_pts, new]).astype(np.float32)
    positions = np.stack(columns, axis=1) if columns else np.zeros((t_count, 0, 2), np.float32)
    seen = np.isfinite(positions[..., 0]) & np.isfinite(positions[..., 1])
    keep = seen.sum(axis=0) >= min_length  # tracks are contiguous: frames seen = consecutive frames
    return {
        "positions": torch.from_numpy(positions[:, keep]).to(device, dtype),
        "valid": torch.from_numpy(seen[:, keep]).to(device),
        "ids": torch.from_numpy(np.flatnonzero(keep)).to(device, torch.long),
    }
