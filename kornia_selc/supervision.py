"""Label-free supervision: FAST keypoints, bidirectional Lucas-Kanade pseudo ground truth, multi-frame
tracks, and the patch samples the losses of :mod:`kornia_selc.losses` train on (paper Sec. III-A, VI-B).

The pipeline of one training pair is::

    keypoints, _ = detect_fast(image_a)                                  # FAST + NMS, strongest first
    points_b, valid, _ = bidirectional_lk(image_a, image_b, keypoints)   # forward-backward checked LK
    samples = make_pair_samples(image_a, image_b, keypoints[valid], points_b[valid])

and of one training clip::

    tracks = track_sequence(frames)                                      # tracks seen in >= 3 frames
    clips = make_sequence_samples(frames, tracks["positions"], tracks["valid"], num_frames=3)

and the match targets of a learned matcher such as kornia's LightGlue (:func:`lk_match_targets`)::

    targets = lk_match_targets(image0, image1, keypoints0, keypoints1)   # matches0 / matches1, -1 / -2

Detection and tracking run in OpenCV on 8-bit grayscale copies of the images, made by
:func:`kornia_selc.frames.gray_u8`: uint8 gray numpy images as they are, everything else as ITU-R BT.601
luma (:math:`0.299 R + 0.587 G + 0.114 B`, via kornia) times 255, rounded. Their results come back as
tensors on the device and in the dtype of the input tensor (CPU ``float32`` for numpy input). Nothing here
carries a gradient: the supervision is a fixed target. FAST detection lives in :mod:`kornia_selc.detection`
(the tracker uses it too); :func:`detect_fast` and :class:`FastDetector` are re-exported here.
"""

from __future__ import annotations

from typing import NamedTuple, Optional, Sequence, Union

import cv2
import numpy as np
import torch
from torch import nn

from ._checks import check_floating, check_keypoints, check_positive, check_same_device, check_tensor
from .detection import (
    FastDetector,
    ImageLike,
    PointsLike,
    detect_fast,
    gray_batch,
    points_to_numpy,
    result_device_dtype,
)
from .errors import DTypeError, ShapeError, ValueRangeError
from .frames import gray_u8
from .patches import extract_patches

__all__ = [
    "IGNORE",
    "UNMATCHED",
    "BidirectionalLK",
    "FastDetector",
    "bidirectional_lk",
    "chain_matches",
    "concat_samples",
    "detect_fast",
    "lk_match_targets",
    "make_pair_samples",
    "make_sequence_samples",
    "track_sequence",
]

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
        check_positive(self.win_size, "win_size", integer=True)
        if self.win_size < 3:
            raise ValueRangeError(f"win_size must be >= 3, got {self.win_size}")
        check_positive(self.levels, "levels", integer=True)
        check_positive(self.fb_threshold, "fb_threshold")
        check_positive(self.max_iterations, "max_iterations", integer=True)
        check_positive(self.epsilon, "epsilon")
        if self.min_ncc is not None:
            if isinstance(self.min_ncc, bool) or not isinstance(self.min_ncc, (int, float)):
                raise DTypeError(f"min_ncc must be a number or None, got {type(self.min_ncc).__name__}")
            if not -1.0 < self.min_ncc <= 1.0:
                raise ValueRangeError(f"min_ncc must be in (-1, 1], got {self.min_ncc}")
        return self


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


def _lk_one(
    gray0: np.ndarray, gray1: np.ndarray, points0: np.ndarray, init: Optional[np.ndarray], cfg: _LKConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bidirectional LK on one uint8 pair; returns ``points1 (N,2)``, ``valid (N,)``, ``fb_error (N,)``."""
    n = points0.shape[0]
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
    p1, st1, _ = lk(gray0, gray1, p0, guess)
    p0b, st0, _ = lk(gray1, gray0, np.ascontiguousarray(p1, dtype=np.float32), None)
    p1 = p1.reshape(n, 2).astype(np.float32)
    ok = usable & (st1.reshape(n) == 1) & (st0.reshape(n) == 1)
    fb = np.linalg.norm(p0b.reshape(n, 2) - points0, axis=1).astype(np.float32)
    fb = np.where(ok, fb, np.float32(np.inf)).astype(np.float32)
    valid = ok & (fb <= cfg.fb_threshold) & _inside(p1, h1, w1)
    if cfg.min_ncc is not None and valid.any():
        idx = np.flatnonzero(valid)
        valid[idx] = _ncc(gray0, gray1, points0[idx], p1[idx], cfg.win_size) >= cfg.min_ncc
    return p1, valid, fb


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
    cfg = _LKConfig(win_size, levels, fb_threshold, max_iterations, epsilon, min_ncc).check()
    gray0, batched = gray_batch(image0, "image0")
    gray1, batched1 = gray_batch(image1, "image1")
    if batched != batched1 or gray0.shape[0] != gray1.shape[0]:
        raise ShapeError(
            f"image0 and image1 must both be single images or batches of one size, got "
            f"{tuple(getattr(image0, 'shape', ()))} and {tuple(getattr(image1, 'shape', ()))}"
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


# ----------------------------------------------------------------------------------- matcher targets
#: Match index of a keypoint without a match (glue-factory's convention, also kornia LightGlue's output).
UNMATCHED = -1
#: Match index of a keypoint whose status is unknown: the losses ignore it.
IGNORE = -2


def _either(a: torch.Tensor, b: torch.Tensor, reduce_both: str) -> torch.Tensor:
    """Combine two distance matrices where ``inf`` means "no estimate": the one estimate where only one
    exists, ``max`` or ``min`` of the two where both do."""
    both = torch.maximum(a, b) if reduce_both == "max" else torch.minimum(a, b)
    return torch.where(torch.isinf(a) | torch.isinf(b), torch.minimum(a, b), both)


def lk_match_targets(
    image0: ImageLike,
    image1: ImageLike,
    keypoints0: torch.Tensor,
    keypoints1: torch.Tensor,
    match_threshold: float = 3.0,
    unmatched_threshold: float = 6.0,
    lk: Optional[BidirectionalLK] = None,
) -> dict[str, torch.Tensor]:
    r"""Match targets for two keypoint sets from bidirectional Lucas-Kanade, for training a matcher without labels.

    The pseudo ground truth of :func:`bidirectional_lk` stands in for the homography or depth that
    glue-factory uses to label LightGlue's training pairs. ``keypoints0`` are tracked into ``image1`` and
    ``keypoints1`` back into ``image0`` (each forward-backward checked); with :math:`d_{01}(i, j)` the
    distance from the track of keypoint0 ``i`` to keypoint1 ``j`` and :math:`d_{10}(i, j)` the distance
    from keypoint0 ``i`` to the track of keypoint1 ``j`` (no value where a track failed):

    - ``(i, j)`` is a **match** when every available distance is below ``match_threshold`` and neither ``i``
      nor ``j`` has another candidate below it (an ambiguous pair is not a match);
    - ``i`` is **unmatched** (``-1``) when its own track is valid and every available distance to every
      keypoint1 is above ``unmatched_threshold`` (likewise for ``j`` with its track);
    - everything else is **unknown** (``-2``): a track that failed (flat texture, occlusion, the point
      leaves the image), a nearest keypoint between the two thresholds, an ambiguous pair, a non-finite
      (padding) keypoint. The losses ignore unknown keypoints.

    Args:
        image0: first images ``(B,C,H,W)`` (or one image ``(C,H,W)`` / numpy, as :func:`bidirectional_lk`).
        image1: second images, in the same form.
        keypoints0: keypoints of ``image0`` ``(B,M,2)``, (x, y) pixels.
        keypoints1: keypoints of ``image1`` ``(B,N,2)``.
        match_threshold: largest distance (pixels) of a match.
        unmatched_threshold: smallest distance (pixels) to every other keypoint of an unmatched keypoint;
            at least ``match_threshold``.
        lk: the tracker of the pseudo ground truth (default ``BidirectionalLK()``: 21 px window, 3 levels,
            0.5 px forward-backward threshold).

    Returns:
        dict with, on the device of ``keypoints0``:

        - ``matches0`` ``(B,M)`` int64: index of the match of each keypoint0 in ``keypoints1``, -1 or -2;
        - ``matches1`` ``(B,N)`` int64: the same for each keypoint1;
        - ``assignment`` ``(B,M,N)`` bool: the matches as a matrix (glue-factory's ``gt_assignment``);
        - ``keypoints0_to_1`` ``(B,M,2)``: the LK position of each keypoint0 in ``image1`` and ``valid0``
          ``(B,M)`` bool its validity (the targets of
          :func:`~kornia_selc.losses.match_reprojection_loss`);
        - ``keypoints1_to_0`` ``(B,N,2)`` and ``valid1`` ``(B,N)``: the same for keypoints1 in ``image0``.

        Positions are in the dtype of ``keypoints0``.

    Raises:
        ShapeError: keypoints not ``(B,M,2)`` / ``(B,N,2)`` with the images' ``B``, or images of two batch sizes.
        DTypeError: non-float keypoints, or images of a type :func:`bidirectional_lk` does not take.
        ValueRangeError: thresholds not positive, or ``unmatched_threshold < match_threshold``.

    Example:
        >>> import numpy as np, skimage.data
        >>> img0 = skimage.data.camera()
        >>> img1 = np.roll(img0, (2, 3), axis=(0, 1))  # content moves by x=+3, y=+2
        >>> kps0 = torch.tensor([[[200.0, 63.0], [300.0, 250.0], [100.0, 400.0]]])
        >>> kps1 = torch.tensor([[[303.0, 252.0], [203.0, 65.0], [250.0, 400.0]]])
        >>> targets = lk_match_targets(img0, img1, kps0, kps1)
        >>> targets["matches0"].tolist(), targets["matches1"].tolist()
        ([[1, 0, -1]], [[1, 0, -1]])
    """
    check_positive(match_threshold, "match_threshold")
    check_positive(unmatched_threshold, "unmatched_threshold")
    if unmatched_threshold < match_threshold:
        raise ValueRangeError(
            f"unmatched_threshold ({unmatched_threshold}) must be >= match_threshold ({match_threshold})"
        )
    if lk is None:
        lk = BidirectionalLK()
    elif not isinstance(lk, BidirectionalLK):
        raise DTypeError(f"lk must be a BidirectionalLK, got {type(lk).__name__}")
    gray0, _ = gray_batch(image0, "image0")
    gray1, _ = gray_batch(image1, "image1")
    if gray0.shape[0] != gray1.shape[0]:
        raise ShapeError(f"image0 and image1 must have one batch size, got {gray0.shape[0]} and {gray1.shape[0]}")
    b = gray0.shape[0]
    keypoints0 = check_keypoints(keypoints0, "keypoints0", batch=b)
    keypoints1 = check_keypoints(keypoints1, "keypoints1", batch=b)
    check_same_device(("keypoints0", keypoints0), ("keypoints1", keypoints1))
    kp0, kp1 = keypoints0.detach(), keypoints1.detach().to(keypoints0.dtype)
    tracks = [(lk(g0, g1, p0), lk(g1, g0, p1)) for g0, g1, p0, p1 in zip(gray0, gray1, kp0, kp1)]
    to1 = torch.stack([f[0] for f, _ in tracks]).to(kp0)  # (B,M,2)
    to0 = torch.stack([r[0] for _, r in tracks]).to(kp0)  # (B,N,2)
    valid0 = torch.stack([f[1] for f, _ in tracks]).to(kp0.device) & torch.isfinite(kp0).all(-1)
    valid1 = torch.stack([r[1] for _, r in tracks]).to(kp0.device) & torch.isfinite(kp1).all(-1)
    inf = torch.tensor(float("inf"), dtype=kp0.dtype, device=kp0.device)
    finite1 = torch.isfinite(kp1).all(-1)
    finite0 = torch.isfinite(kp0).all(-1)
    d01 = torch.cdist(torch.where(valid0[..., None], to1, 0.0), torch.where(finite1[..., None], kp1, 0.0))
    d01 = torch.where(valid0[:, :, None] & finite1[:, None, :], d01, inf)
    d10 = torch.cdist(torch.where(finite0[..., None], kp0, 0.0), torch.where(valid1[..., None], to0, 0.0))
    d10 = torch.where(finite0[:, :, None] & valid1[:, None, :], d10, inf)
    close = _either(d01, d10, "max") < match_threshold  # every estimate agrees: close
    assignment = close & (close.sum(2, keepdim=True) == 1) & (close.sum(1, keepdim=True) == 1)
    near = _either(d01, d10, "min")  # smallest estimate: far only if every estimate is far
    far0 = valid0 & (near > unmatched_threshold).all(2)
    far1 = valid1 & (near > unmatched_threshold).all(1)
    matches0 = _indices(assignment, far0, dim=2)
    matches1 = _indices(assignment, far1, dim=1)
    return {
        "matches0": matches0,
        "matches1": matches1,
        "assignment": assignment,
        "keypoints0_to_1": to1,
        "valid0": valid0,
        "keypoints1_to_0": to0,
        "valid1": valid1,
    }


def _indices(assignment: torch.Tensor, unmatched: torch.Tensor, dim: int) -> torch.Tensor:
    """Match index along ``dim`` of each row (or column) of a one-to-one ``assignment``; -1 / -2 elsewhere."""
    if assignment.shape[dim] == 0:  # nothing on the other side
        index = torch.zeros(unmatched.shape, dtype=torch.long, device=unmatched.device)
    else:
        index = assignment.to(torch.uint8).argmax(dim=dim)
    fill = torch.where(unmatched, torch.full_like(index, UNMATCHED), torch.full_like(index, IGNORE))
    return torch.where(assignment.any(dim=dim), index, fill)


def _check_match_list(matches: object, name: str) -> list[torch.Tensor]:
    if not isinstance(matches, (list, tuple)) or not matches:
        raise DTypeError(f"{name} must be a non-empty list of (B,N) index tensors, got {type(matches).__name__}")
    out = []
    for t, m in enumerate(matches):
        m = check_tensor(m, f"{name}[{t}]")
        if m.dim() != 2:
            raise ShapeError(f"{name}[{t}] must have shape (B,N), got {tuple(m.shape)}")
        if m.is_floating_point() or m.dtype == torch.bool:
            raise DTypeError(f"{name}[{t}] must be an integer tensor of match indices, got dtype {m.dtype}")
        out.append(m.long())
    return out


def _follow(index: torch.Tensor, step: torch.Tensor) -> torch.Tensor:
    """Where ``index`` points at a keypoint, the index ``step`` gives it; a broken chain becomes unknown."""
    if step.shape[1] == 0:
        return torch.full_like(index, IGNORE)
    nxt = torch.gather(step, 1, index.clamp(min=0))
    return torch.where(index >= 0, nxt, torch.full_like(index, IGNORE))


def _agree(fwd: torch.Tensor, bwd: torch.Tensor) -> torch.Tensor:
    """``fwd`` where its match points back to it through ``bwd``; -2 where they disagree."""
    if bwd.shape[1] == 0:
        return torch.where(fwd >= 0, torch.full_like(fwd, IGNORE), fwd)
    back = torch.gather(bwd, 1, fwd.clamp(min=0))
    own = torch.arange(fwd.shape[1], device=fwd.device).expand_as(fwd)
    bad = (fwd >= 0) & (back != own)
    # a keypoint called unmatched here that the other side's chain claims is disputed as well
    claimed = torch.zeros_like(fwd, dtype=torch.bool)
    if bwd.numel():
        claimed.scatter_(1, bwd.clamp(min=0), bwd >= 0)
    bad |= (fwd == UNMATCHED) & claimed
    return torch.where(bad, torch.full_like(fwd, IGNORE), fwd)


def chain_matches(
    matches0: Sequence[torch.Tensor], matches1: Sequence[torch.Tensor]
) -> tuple[torch.Tensor, torch.Tensor]:
    r"""Compose the matches of consecutive frames ``0 -> 1 -> ... -> T`` into matches of the pair ``(0, T)``.

    ``matches0[t]`` :math:`(B,N_t)` holds, for each keypoint of frame ``t``, the index of its match in frame
    ``t+1`` (-1 unmatched, -2 unknown), and ``matches1[t]`` :math:`(B,N_{t+1})` the reverse, as kornia's
    LightGlue or :func:`lk_match_targets` return them. A keypoint of frame 0 is followed link by link
    forward, a keypoint of frame ``T`` backward, and a pair is kept only where both chains agree (the
    discrete form of the multi-frame consistency of Eq. 16). A chain broken at an earlier link is unknown
    (-2: the point may come back); one that reaches frame ``T-1`` and is unmatched there stays -1. A single
    pair comes back with its disagreements set to -2.

    Args:
        matches0: per consecutive pair, :math:`(B,N_t)` integer indices into frame ``t+1``.
        matches1: per consecutive pair, :math:`(B,N_{t+1})` integer indices into frame ``t``.

    Returns:
        ``(matches0, matches1)`` of the pair ``(0, T)``: :math:`(B,N_0)` and :math:`(B,N_T)` int64.

    Example:
        >>> m01, m10 = torch.tensor([[1, 0, -1]]), torch.tensor([[1, 0]])        # frame 0 <-> frame 1
        >>> m12, m21 = torch.tensor([[0, -1]]), torch.tensor([[0, -1, -2]])      # frame 1 <-> frame 2
        >>> chain_matches([m01, m12], [m10, m21])
        (tensor([[-1,  0, -2]]), tensor([[ 1, -2, -2]]))
    """
    fwd_steps = _check_match_list(matches0, "matches0")
    bwd_steps = _check_match_list(matches1, "matches1")
    if len(fwd_steps) != len(bwd_steps):
        raise ShapeError(f"matches0 and matches1 must list the same pairs, got {len(fwd_steps)} and {len(bwd_steps)}")
    for t, (f, b) in enumerate(zip(fwd_steps, bwd_steps)):
        nxt = fwd_steps[t + 1].shape[1] if t + 1 < len(fwd_steps) else b.shape[1]
        if b.shape[0] != f.shape[0] or b.shape[1] != nxt or (t > 0 and f.shape[1] != bwd_steps[t - 1].shape[1]):
            raise ShapeError(
                f"pair {t}: matches0[{t}] {tuple(f.shape)} and matches1[{t}] {tuple(b.shape)} do not chain "
                "(matches1[t] must have the keypoints of frame t+1, matches0[t+1] too)"
            )
        check_same_device(("matches0[0]", fwd_steps[0]), (f"matches0[{t}]", f), (f"matches1[{t}]", b))
        for name, m, other in ((f"matches0[{t}]", f, b.shape[1]), (f"matches1[{t}]", b, f.shape[1])):
            if m.numel() and (int(m.min()) < IGNORE or int(m.max()) >= other):
                raise ValueRangeError(f"{name} must hold indices in [0, {other}), -1 or -2")
    fwd = fwd_steps[0]
    for step in fwd_steps[1:]:
        fwd = _follow(fwd, step)
    bwd = bwd_steps[-1]
    for step in reversed(bwd_steps[:-1]):
        bwd = _follow(bwd, step)
    return _agree(fwd, bwd), _agree(bwd, fwd)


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


# ------------------------------------------------------------------------------------- training samples
def _check_sample_args(patch_size: int, max_offset: float, margin: float) -> float:
    check_positive(patch_size, "patch_size", integer=True)
    if patch_size < 8:
        raise ValueRangeError(f"patch_size must be >= 8, got {patch_size}")
    check_positive(max_offset, "max_offset", allow_zero=True)
    check_positive(margin, "margin", allow_zero=True)
    room = patch_size // 2 - margin
    if room < 0:
        raise ValueRangeError(f"margin {margin} leaves no room inside a {patch_size}x{patch_size} patch")
    return float(min(max_offset, room))


def _single_image(image: object, name: str) -> torch.Tensor:
    image = check_tensor(image, name)
    if image.dim() == 4 and image.shape[0] == 1:
        image = image[0]
    if image.dim() != 3:
        raise ShapeError(f"{name} must have shape (C,H,W) or (1,C,H,W), got {tuple(image.shape)}")
    check_floating(image, name)
    return image


def _points(points: object, name: str, num: Optional[int] = None) -> torch.Tensor:
    points = check_tensor(points, name)
    if points.dim() != 2 or points.shape[-1] != 2 or (num is not None and points.shape[0] != num):
        expected = f"({'N' if num is None else num},2)"
        raise ShapeError(f"{name} must have shape {expected} (x, y), got {tuple(points.shape)}")
    check_floating(points, name)
    return points


def _random_offsets(
    shape: tuple[int, ...], bound: float, generator: Optional[torch.Generator], like: torch.Tensor
) -> torch.Tensor:
    """Uniform offsets in ``[-bound, bound]`` per axis, drawn from ``generator`` (on its device)."""
    dev = generator.device if generator is not None else like.device
    u = torch.rand(shape + (2,), generator=generator, device=dev, dtype=torch.float64)
    return ((2.0 * u - 1.0) * bound).to(like.device, like.dtype)


def make_pair_samples(
    image_a: torch.Tensor,
    image_b: torch.Tensor,
    points_a: torch.Tensor,
    points_b: torch.Tensor,
    patch_size: int = 64,
    num_offsets: int = 2,
    max_offset: float = 12.0,
    margin: float = 8.0,
    generator: Optional[torch.Generator] = None,
) -> dict[str, torch.Tensor]:
    r"""Patch pairs for the supervised (Eq. 14) and single-consistency (Eq. 15) losses.

    For each pseudo ground-truth pair ``(points_a[n], points_b[n])`` it cuts ``num_offsets`` (the paper's
    :math:`M_1`) patches around the point in each image with :func:`~kornia_selc.extract_patches`; each
    copy is centred at the point plus its own random offset, uniform in
    ``[-b, b]`` per axis with ``b = min(max_offset, patch_size // 2 - margin)``, independently in A and B,
    so the point sits anywhere within ``b`` pixels of the patch centre and at least ``margin`` pixels from
    the patch border. Random offsets in both images keep the true match away from a fixed patch position,
    which a network could otherwise learn to point at. The point's position inside a patch is
    ``image_to_patch(points_a[:, None], centers_a, patch_size)``. Runs without gradient.

    Args:
        image_a: first image ``(C,H,W)`` (or ``(1,C,H,W)``), float in [0, 1].
        image_b: second image, same channels.
        points_a: points in ``image_a`` ``(N,2)``, (x, y) pixels.
        points_b: their matches in ``image_b`` ``(N,2)`` (e.g. from :func:`bidirectional_lk`).
        patch_size: side ``P`` of the patches (64, as the paper trains).
        num_offsets: copies :math:`M_1` per point and image.
        max_offset: largest offset of a patch centre from the point, per axis, in pixels.
        margin: smallest distance in pixels between the point and the patch border.
        generator: random generator of the offsets (for reproducible samples).

    Returns:
        dict with ``patches_a``, ``patches_b`` :math:`(N,M_1,C,P,P)`, ``centers_a``, ``centers_b``
        :math:`(N,M_1,2)` (patch centres, image pixels) and ``points_a``, ``points_b`` :math:`(N,2)` (image
        pixels), on the device and in the dtype of ``image_a``.

    Example:
        >>> image = torch.rand(1, 120, 160)
        >>> pts = torch.tensor([[40.0, 50.0], [100.0, 60.0]])
        >>> s = make_pair_samples(image, image, pts, pts + 1.5, patch_size=32, max_offset=6.0)
        >>> s["patches_a"].shape, s["centers_b"].shape
        (torch.Size([2, 2, 1, 32, 32]), torch.Size([2, 2, 2]))
        >>> bool((image_to_patch(s["points_a"][:, None], s["centers_a"], 32) - 16).abs().max() <= 6.0)
        True
    """
    bound = _check_sample_args(patch_size, max_offset, margin)
    check_positive(num_offsets, "num_offsets", integer=True)
    image_a = _single_image(image_a, "image_a")
    image_b = _single_image(image_b, "image_b")
    if image_a.shape[0] != image_b.shape[0]:
        raise ShapeError(f"image_a {tuple(image_a.shape)} and image_b {tuple(image_b.shape)} must agree in C")
    points_a = _points(points_a, "points_a")
    points_b = _points(points_b, "points_b", points_a.shape[0])
    check_same_device(("image_a", image_a), ("image_b", image_b), ("points_a", points_a), ("points_b", points_b))
    n, m = points_a.shape[0], int(num_offsets)
    with torch.no_grad():
        pa = points_a.to(image_a.dtype)
        pb = points_b.to(image_a.dtype)
        off = _random_offsets((2, n, m), bound, generator, pa)
        centers_a = pa[:, None] + off[0]
        centers_b = pb[:, None] + off[1]
        patches_a = extract_patches(
            image_a[None], pa.repeat_interleave(m, 0)[None], patch_size, offsets=off[0].reshape(1, n * m, 2)
        )
        patches_b = extract_patches(
            image_b[None].to(image_a.dtype),
            pb.repeat_interleave(m, 0)[None],
            patch_size,
            offsets=off[1].reshape(1, n * m, 2),
        )
    c, p = image_a.shape[0], int(patch_size)
    return {
        "patches_a": patches_a.reshape(n, m, c, p, p),
        "patches_b": patches_b.reshape(n, m, c, p, p),
        "centers_a": centers_a,
        "centers_b": centers_b,
        "points_a": pa,
        "points_b": pb,
    }


def make_sequence_samples(
    frames: torch.Tensor,
    positions: torch.Tensor,
    valid: torch.Tensor,
    num_frames: int = 3,
    patch_size: int = 64,
    max_offset: float = 12.0,
    margin: float = 8.0,
    generator: Optional[torch.Generator] = None,
) -> dict[str, torch.Tensor]:
    r"""Patch clips of :math:`M_2` consecutive frames for the multi-frame losses (Eq. 16-17).

    Every track seen in at least ``num_frames`` consecutive frames gives one clip: a window of
    ``num_frames`` consecutive frames where it is seen (drawn at random among its windows), and in each
    frame a patch around the tracked position plus a random offset (bounded as in
    :func:`make_pair_samples`). The multi-frame losses use the tracked position only in the clip's first
    frame; the later positions only place the patches, so the match lies inside them. Runs without
    gradient.

    Args:
        frames: ``(T,C,H,W)`` float in [0, 1].
        positions: track positions ``(T,N,2)`` (x, y pixels), e.g. from :func:`track_sequence`.
        valid: ``(T,N)`` bool, where each track is seen.
        num_frames: clip length :math:`M_2` (at least 2; the multi-frame losses need 3).
        patch_size: side ``P`` of the patches.
        max_offset: largest offset of a patch centre from the tracked position, per axis, in pixels.
        margin: smallest distance in pixels between the tracked position and the patch border.
        generator: random generator of the windows and offsets.

    Returns:
        dict with ``patches`` :math:`(K,M_2,C,P,P)`, ``centers`` :math:`(K,M_2,2)` (patch centres, image
        pixels), ``points`` :math:`(K,M_2,2)` (tracked positions, image pixels), ``frames``
        :math:`(K,M_2)` int64 frame indices and ``track`` :math:`(K,)` int64 column of the track in
        ``positions``; ``K`` is the number of tracks long enough.

    Example:
        >>> frames = torch.rand(5, 1, 80, 80)
        >>> positions = torch.tensor([[40.0, 40.0]]).expand(5, 1, 2)
        >>> valid = torch.tensor([[True], [True], [True], [False], [True]])
        >>> s = make_sequence_samples(frames, positions, valid, num_frames=3, patch_size=32)
        >>> s["patches"].shape, s["frames"].tolist()
        (torch.Size([1, 3, 1, 32, 32]), [[0, 1, 2]])
    """
    bound = _check_sample_args(patch_size, max_offset, margin)
    check_positive(num_frames, "num_frames", integer=True)
    if num_frames < 2:
        raise ValueRangeError(f"num_frames must be >= 2, got {num_frames}")
    frames = check_tensor(frames, "frames")
    if frames.dim() != 4:
        raise ShapeError(f"frames must have shape (T,C,H,W), got {tuple(frames.shape)}")
    check_floating(frames, "frames")
    t_count, c = frames.shape[:2]
    positions = check_tensor(positions, "positions")
    if positions.dim() != 3 or positions.shape[0] != t_count or positions.shape[-1] != 2:
        raise ShapeError(f"positions must have shape ({t_count},N,2), got {tuple(positions.shape)}")
    check_floating(positions, "positions")
    valid = check_tensor(valid, "valid")
    if valid.shape != positions.shape[:2]:
        raise ShapeError(f"valid must have shape {tuple(positions.shape[:2])}, got {tuple(valid.shape)}")
    if valid.dtype != torch.bool:
        raise DTypeError(f"valid must be a bool tensor, got dtype {valid.dtype}")
    check_same_device(("frames", frames), ("positions", positions), ("valid", valid))
    m, p = int(num_frames), int(patch_size)
    dev, dt = frames.device, frames.dtype
    seen = valid & torch.isfinite(positions).all(dim=-1)
    if t_count < m:
        windows = torch.zeros((0, positions.shape[1]), dtype=torch.bool, device=dev)
    else:
        windows = seen.unfold(0, m, 1).all(dim=-1)  # (T-M+1, N): window starting at t fully seen
    track = torch.nonzero(windows.any(dim=0)).flatten()
    k = int(track.numel())
    empty = {
        "patches": frames.new_zeros((0, m, c, p, p)),
        "centers": frames.new_zeros((0, m, 2)),
        "points": frames.new_zeros((0, m, 2)),
        "frames": torch.zeros((0, m), dtype=torch.long, device=dev),
        "track": track,
    }
    if k == 0:
        return empty
    with torch.no_grad():
        gdev = generator.device if generator is not None else dev
        score = torch.rand(windows.shape, generator=generator, device=gdev).to(dev)
        start = torch.where(windows, score, torch.full_like(score, -1.0))[:, track].argmax(dim=0)  # (K,)
        frame_idx = start[:, None] + torch.arange(m, device=dev)[None]  # (K,M)
        points = positions[frame_idx, track[:, None]].to(dt)  # (K,M,2)
        centers = points + _random_offsets((k, m), bound, generator, points)
        patches = frames.new_zeros((k, m, c, p, p))
        for t in torch.unique(frame_idx).tolist():
            sel = frame_idx == t
            patches[sel] = extract_patches(frames[t : t + 1], centers[sel][None], p)[0]
    return {**empty, "patches": patches, "centers": centers, "points": points, "frames": frame_idx}


def concat_samples(samples: Sequence[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Concatenate sample dicts of several pairs (or clips) along the first dimension, for one batch.

    Args:
        samples: dicts from :func:`make_pair_samples` (or :func:`make_sequence_samples`) with the same keys.

    Returns:
        one dict with every value concatenated along dimension 0.

    Example:
        >>> image = torch.rand(1, 64, 64)
        >>> one = make_pair_samples(image, image, torch.tensor([[32.0, 32.0]]), torch.tensor([[33.0, 32.0]]),
        ...                         patch_size=16, max_offset=2.0)
        >>> concat_samples([one, one])["patches_a"].shape
        torch.Size([2, 2, 1, 16, 16])
    """
    if not samples:
        raise ValueRangeError("samples must hold at least one dict")
    keys = set(samples[0])
    for i, s in enumerate(samples[1:], 1):
        if set(s) != keys:
            raise ShapeError(f"samples[{i}] has keys {sorted(s)}, expected {sorted(keys)}")
    return {key: torch.cat([s[key] for s in samples], dim=0) for key in samples[0]}
