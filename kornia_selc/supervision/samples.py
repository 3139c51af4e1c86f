"""Patch samples for the losses: pairs (Eq. 14-15) and clips (Eq. 16-17) around LK-tracked points."""

from __future__ import annotations

from typing import Optional, Sequence

import torch

from .._checks import check_floating, check_positive, check_same_device, check_tensor
from ..errors import DTypeError, ShapeError, ValueRangeError
from ..patches import extract_patches

__all__ = ["concat_samples", "make_pair_samples", "make_sequence_samples"]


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
    if not isinstance(samples, (list, tuple)) or not all(isinstance(s, dict) for s in samples):
        raise DTypeError(f"samples must be a list of sample dicts, got {type(samples).__name__}")
    if not samples:
        raise ValueRangeError("samples must hold at least one dict")
    keys = set(samples[0])
    for i, s in enumerate(samples[1:], 1):
        if set(s) != keys:
            raise ShapeError(f"samples[{i}] has keys {sorted(s)}, expected {sorted(keys)}")
    return {key: torch.cat([s[key] for s in samples], dim=0) for key in samples[0]}
