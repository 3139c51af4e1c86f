"""Match targets of a learned matcher from bidirectional LK, and chains of matches over frames."""

from __future__ import annotations

from typing import Optional, Sequence

import torch

from .._checks import check_keypoints, check_positive, check_same_device, check_tensor
from ..detection import ImageLike, gray_batch
from ..errors import DTypeError, ShapeError, ValueRangeError
from .lk import BidirectionalLK

__all__ = ["IGNORE", "UNMATCHED", "chain_matches", "lk_match_targets"]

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
    compute = torch.promote_types(keypoints0.dtype, torch.float32)  # distances in at least float32
    kp0, kp1 = keypoints0.detach().to(compute), keypoints1.detach().to(compute)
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
        "keypoints0_to_1": to1.to(keypoints0.dtype),
        "valid0": valid0,
        "keypoints1_to_0": to0.to(keypoints0.dtype),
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
