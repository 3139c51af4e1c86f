r"""Label-free losses for kornia's matchers: LoFTR-style match dicts and LightGlue's log assignment.

The targets come from :func:`~kornia_selc.supervision.lk_match_targets` (bidirectional Lucas-Kanade
pseudo ground truth, paper Sec. III-A) instead of the homographies or depth maps a matcher is usually
trained with, so any video can fine-tune a matcher:

- :func:`match_reprojection_loss`: the reprojection term (Eq. 2) on a LoFTR-style dict, the distance from
  each predicted ``keypoints1`` to the LK position of its ``keypoints0``; differentiable in ``keypoints1``
  (LoFTR's fine level, a refiner).
- :func:`assignment_nll_loss`: the negative log-likelihood of the LK-derived matches under LightGlue's
  ``log_assignment``, as glue-factory trains LightGlue.
- :func:`track_consistency_loss` and :func:`chain_consistency_loss`: the multi-frame consistency of
  Eq. 16 for any matcher's tracks over a clip: matching frame by frame and chaining must agree with
  matching the first and last frames directly.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional, Sequence

import torch

from .._checks import check_floating, check_range, check_same_device, check_tensor
from ..errors import DTypeError, ShapeError, ValueRangeError
from ..supervision import IGNORE, UNMATCHED, chain_matches
from ._common import (
    LossModule,
    MaskedOutput,
    TermsOutput,
    check_finite,
    check_reduction,
    check_threshold,
    distance,
    reduce,
)
from ._common import keep as within

__all__ = [
    "AssignmentNLLLoss",
    "ChainConsistencyLoss",
    "MatchReprojectionLoss",
    "TrackConsistencyLoss",
    "assignment_nll_loss",
    "chain_consistency_loss",
    "match_reprojection_loss",
    "track_consistency_loss",
]


# --------------------------------------------------------------------------------------------- checks
def _check_positions(x: object, name: str, shape: Optional[tuple[int, ...]] = None) -> torch.Tensor:
    x = check_tensor(x, name)
    if x.dim() < 1 or x.shape[-1] != 2 or (shape is not None and tuple(x.shape) != shape):
        expected = "(...,2)" if shape is None else str(shape).replace(" ", "")
        raise ShapeError(f"{name} must have shape {expected} (x, y), got {tuple(x.shape)}")
    check_floating(x, name)
    return x


def _check_mask(mask: object, name: str, shape: tuple[int, ...]) -> torch.Tensor:
    mask = check_tensor(mask, name)
    if tuple(mask.shape) != shape:
        raise ShapeError(f"{name} must have shape {shape}, got {tuple(mask.shape)}")
    if mask.dtype != torch.bool:
        raise DTypeError(f"{name} must be a bool tensor, got dtype {mask.dtype}")
    return mask


def _check_match_reprojection(dist_th: Optional[float], confidence_weighted: bool, reduction: str, **_: Any) -> None:
    check_threshold(dist_th, "dist_th")
    if not isinstance(confidence_weighted, bool):
        raise DTypeError(f"confidence_weighted must be a bool, got {type(confidence_weighted).__name__}")
    check_reduction(reduction)


def _check_nll(nll_balancing: float, reduction: str, **_: Any) -> None:
    check_range(nll_balancing, "nll_balancing", 0.0, 1.0)
    check_reduction(reduction)


def _check_track(dist_th: Optional[float], reduction: str, **_: Any) -> None:
    check_threshold(dist_th, "dist_th")
    check_reduction(reduction)


# ------------------------------------------------------------------------------------- reprojection
def match_reprojection_loss(
    matches: Mapping[str, torch.Tensor],
    target_keypoints1: torch.Tensor,
    valid: Optional[torch.Tensor] = None,
    dist_th: Optional[float] = None,
    confidence_weighted: bool = False,
    reduction: str = "mean",
    return_mask: bool = False,
) -> MaskedOutput:
    r"""Reprojection loss (Eq. 2) of a LoFTR-style match dict against pseudo ground-truth positions.

    .. math::

        \mathcal{L}_{rp} = \frac{1}{|K|} \sum_{i \in K} w_i \, \| \hat p_1^{(i)} - \tilde p_1^{(i)} \|

    over the kept matches :math:`K` (``valid``, and with ``dist_th`` the ones whose error is at most
    ``dist_th`` pixels: a larger error means the matcher picked another structure, and pulling it there
    would teach a wrong match), where :math:`\hat p_1` is the predicted ``matches["keypoints1"]``,
    :math:`\tilde p_1` the target (the LK position of ``keypoints0`` in image 1, from
    :func:`~kornia_selc.supervision.bidirectional_lk` or
    :func:`~kornia_selc.supervision.lk_match_targets`) and :math:`w_i` the detached ``confidence`` with
    ``confidence_weighted`` (1 otherwise). The distance is the one of
    :func:`~kornia_selc.losses.reprojection_loss` (finite gradient at zero), in image pixels. The gradient
    flows into ``keypoints1`` only: the matcher's sub-pixel positions (LoFTR's fine level, a refiner) learn,
    its choice of matches does not.

    Args:
        matches: dict with ``keypoints1 (M,2)`` (the prediction) and optionally ``keypoints0 (M,2)``,
            ``batch_indexes (M,)`` (checked for length) and ``confidence (M,)``, as kornia's ``LoFTR`` or
            ``LocalFeatureMatcher`` return it.
        target_keypoints1: the true position of each match in image 1 :math:`(M,2)`, pixels.
        valid: which targets exist :math:`(M,)` bool (default: all).
        dist_th: drop matches with an error above this many pixels (``None``: keep all).
        confidence_weighted: weigh each match by its (detached) ``confidence``.
        reduction: ``"mean"`` (over the kept matches; 0 when none is kept), ``"sum"`` or ``"none"``.
        return_mask: also return the :math:`(M,)` keep mask.

    Returns:
        the loss in pixels (:math:`(M,)` with ``reduction="none"``, dropped matches 0), and with
        ``return_mask`` the keep mask.

    Example:
        >>> kps1 = torch.tensor([[10.0, 10.0], [20.5, 20.0], [50.0, 5.0]], requires_grad=True)
        >>> matches = {"keypoints0": torch.zeros(3, 2), "keypoints1": kps1, "batch_indexes": torch.zeros(3)}
        >>> target = torch.tensor([[10.0, 11.0], [20.0, 20.0], [0.0, 0.0]])
        >>> loss = match_reprojection_loss(matches, target, valid=torch.tensor([True, True, False]))
        >>> loss.backward()
        >>> round(loss.item(), 3), kps1.grad[2].tolist()  # mean of 1 px and 0.5 px; no target for the third
        (0.75, [0.0, 0.0])
    """
    if not isinstance(matches, Mapping):
        raise DTypeError(f"matches must be a dict with 'keypoints1' (M,2), got {type(matches).__name__}")
    if "keypoints1" not in matches:
        raise ShapeError(f"matches must hold 'keypoints1' (M,2); it has {sorted(matches)}")
    pred = _check_positions(matches["keypoints1"], "matches['keypoints1']")
    if pred.dim() != 2:
        raise ShapeError(f"matches['keypoints1'] must have shape (M,2), got {tuple(pred.shape)}")
    m = pred.shape[0]
    target = _check_positions(target_keypoints1, "target_keypoints1", (m, 2))
    named = [("matches['keypoints1']", pred), ("target_keypoints1", target)]
    for key in ("keypoints0", "batch_indexes", "confidence"):
        if key in matches:
            value = check_tensor(matches[key], f"matches[{key!r}]")
            if value.shape[0] != m:
                raise ShapeError(f"matches[{key!r}] must have {m} rows (one per match), got {tuple(value.shape)}")
            named.append((f"matches[{key!r}]", value))
    keep = torch.ones(m, dtype=torch.bool, device=pred.device)
    if valid is not None:
        keep = _check_mask(valid, "valid", (m,)).clone()
        named.append(("valid", keep))
    check_same_device(*named)
    _check_match_reprojection(dist_th, confidence_weighted, reduction)
    weight = None
    if confidence_weighted:
        if "confidence" not in matches:
            raise ShapeError("confidence_weighted=True needs matches['confidence'] (M,)")
        weight = matches["confidence"].detach().to(pred.dtype)
        check_finite(weight, "matches['confidence']")
    check_finite(pred, "matches['keypoints1']")
    target = target.detach().to(pred.dtype)
    check_finite(target[keep], "target_keypoints1 (where valid)")  # an unknown target may be NaN
    error = distance(pred, torch.where(keep[:, None], target, pred.detach()))
    keep &= within(error, dist_th)
    loss = error if weight is None else error * weight
    out = reduce(loss, reduction, keep)
    return (out, keep) if return_mask else out


# -------------------------------------------------------------------------------------- assignment
def _check_indices(matches: object, name: str, shape: tuple[int, int], other: int) -> torch.Tensor:
    matches = check_tensor(matches, name)
    if tuple(matches.shape) != shape:
        raise ShapeError(f"{name} must have shape {shape} (from log_assignment), got {tuple(matches.shape)}")
    if matches.dtype not in (torch.int64, torch.int32, torch.int16, torch.int8, torch.uint8):
        raise DTypeError(f"{name} must be an integer tensor of match indices, got dtype {matches.dtype}")
    matches = matches.long()
    if matches.numel() and (int(matches.min()) < IGNORE or int(matches.max()) >= other):
        raise ValueRangeError(
            f"{name} must hold indices in [0, {other}) or -1 (unmatched) / -2 (unknown), "
            f"got values in [{int(matches.min())}, {int(matches.max())}]"
        )
    return matches


def assignment_nll_loss(
    log_assignment: torch.Tensor,
    matches0: torch.Tensor,
    matches1: torch.Tensor,
    nll_balancing: float = 0.5,
    reduction: str = "mean",
    return_terms: bool = False,
) -> TermsOutput:
    r"""Negative log-likelihood of target matches under LightGlue's soft assignment, as glue-factory trains it.

    For each image pair, with :math:`P` = ``log_assignment`` :math:`(M+1, N+1)` (the last row and column are
    the "unmatched" scores of kornia's :class:`~kornia.feature.LightGlue`), the positives
    :math:`\mathcal{M} = \{(i, j) : \text{matches0}_i = j\}` and the unmatched keypoints
    :math:`\mathcal{U}_0 = \{i : \text{matches0}_i = -1\}`, :math:`\mathcal{U}_1 = \{j : \text{matches1}_j = -1\}`:

    .. math::

        \mathcal{L}_{pos} = -\frac{1}{\max(|\mathcal{M}|, 1)} \sum_{(i,j) \in \mathcal{M}} P_{ij}, \qquad
        \mathcal{L}_{neg} = -\frac{\sum_{i \in \mathcal{U}_0} P_{i,N} + \sum_{j \in \mathcal{U}_1} P_{M,j}}
        {\max(|\mathcal{U}_0|, 1) + \max(|\mathcal{U}_1|, 1)}, \qquad
        \mathcal{L} = \lambda \mathcal{L}_{pos} + (1 - \lambda) \mathcal{L}_{neg}

    with :math:`\lambda` = ``nll_balancing`` (glue-factory's ``NLLLoss``, default 0.5). Unknown keypoints
    (``-2``) do not count. The targets are glue-factory's ``gt_matches0`` / ``gt_matches1``, here from
    :func:`~kornia_selc.supervision.lk_match_targets`. kornia's LightGlue returns ``log_assignment`` only
    when it does not prune points; for training build it with ``width_confidence=-1`` and
    ``depth_confidence=-1`` (every layer runs, so every layer learns).

    Args:
        log_assignment: :math:`(B,M+1,N+1)` log scores, e.g. ``LightGlue(...)(data)["log_assignment"]``.
        matches0: :math:`(B,M)` integer index of the match of each keypoint of image 0, -1 or -2.
        matches1: :math:`(B,N)` the same for image 1; every match must appear in both.
        nll_balancing: weight :math:`\lambda` of the positives, in [0, 1].
        reduction: ``"mean"`` (over the pairs), ``"sum"`` or ``"none"`` (:math:`(B,)`).
        return_terms: also return ``nll_pos``, ``nll_neg`` (reduced like the loss) and the counts
            ``num_matchable`` and ``num_unmatchable`` (mean per pair, as glue-factory logs them).

    Returns:
        the loss in nats, and with ``return_terms`` the dict of terms.

    Raises:
        ShapeError: shapes that do not fit ``log_assignment``.
        DTypeError: a non-float ``log_assignment`` or non-integer indices.
        ValueRangeError: indices out of range, or ``matches0`` and ``matches1`` that disagree.

    Example:
        >>> log_assignment = torch.log_softmax(torch.randn(1, 4, 3), dim=1).requires_grad_()
        >>> matches0 = torch.tensor([[1, -1, -2]])  # keypoint 0 <-> 1, keypoint 1 unmatched, 2 unknown
        >>> matches1 = torch.tensor([[-2, 0]])
        >>> loss = assignment_nll_loss(log_assignment, matches0, matches1)
        >>> loss.backward()
        >>> bool(loss > 0), log_assignment.grad[0, 2].abs().sum().item()  # unknown row: no gradient
        (True, 0.0)
    """
    if log_assignment is None:
        raise DTypeError(
            "log_assignment is None: kornia's LightGlue returns it only when it does not prune points; "
            "build it with width_confidence=-1 (and depth_confidence=-1) for training"
        )
    log_assignment = check_tensor(log_assignment, "log_assignment")
    if log_assignment.dim() != 3 or log_assignment.shape[1] < 1 or log_assignment.shape[2] < 1:
        raise ShapeError(f"log_assignment must have shape (B,M+1,N+1), got {tuple(log_assignment.shape)}")
    check_floating(log_assignment, "log_assignment")
    b, m, n = log_assignment.shape[0], log_assignment.shape[1] - 1, log_assignment.shape[2] - 1
    m0 = _check_indices(matches0, "matches0", (b, m), n)
    m1 = _check_indices(matches1, "matches1", (b, n), m)
    check_same_device(("log_assignment", log_assignment), ("matches0", m0), ("matches1", m1))
    _check_nll(nll_balancing, reduction)
    pos0, pos1 = m0 >= 0, m1 >= 0
    back = torch.gather(m1, 1, m0.clamp(min=0)) if n > 0 else torch.full_like(m0, IGNORE)
    rows = torch.arange(m, device=m0.device).expand(b, m)
    if bool((pos0 & (back != rows)).any()) or int(pos0.sum()) != int(pos1.sum()):
        raise ValueRangeError("matches0 and matches1 disagree: every match i -> j needs matches1[j] == i")
    scores = log_assignment[:, :m, :]
    pos_scores = torch.gather(scores, 2, m0.clamp(min=0)[..., None])[..., 0] if n > 0 else scores[..., 0] * 0
    zero = log_assignment.new_zeros(())
    num_pos = pos0.sum(1).to(log_assignment.dtype)
    nll_pos = -torch.where(pos0, pos_scores, zero).sum(1) / num_pos.clamp(min=1.0)
    neg0, neg1 = m0 == UNMATCHED, m1 == UNMATCHED
    num_neg0, num_neg1 = neg0.sum(1).to(log_assignment.dtype), neg1.sum(1).to(log_assignment.dtype)
    nll_neg0 = -torch.where(neg0, log_assignment[:, :m, n], zero).sum(1)
    nll_neg1 = -torch.where(neg1, log_assignment[:, m, :n], zero).sum(1)
    nll_neg = (nll_neg0 + nll_neg1) / (num_neg0.clamp(min=1.0) + num_neg1.clamp(min=1.0))
    nll = nll_balancing * nll_pos + (1.0 - nll_balancing) * nll_neg
    loss = reduce(nll, reduction)
    if not return_terms:
        return loss
    terms = {
        "nll_pos": reduce(nll_pos, reduction),
        "nll_neg": reduce(nll_neg, reduction),
        "num_matchable": num_pos.mean() if b else zero,
        "num_unmatchable": ((num_neg0 + num_neg1) / 2.0).mean() if b else zero,
    }
    return loss, terms


# ------------------------------------------------------------------------------------- multi-frame
def track_consistency_loss(
    chained: torch.Tensor,
    direct: torch.Tensor,
    valid: Optional[torch.Tensor] = None,
    dist_th: Optional[float] = 4.0,
    reduction: str = "mean",
    return_mask: bool = False,
) -> MaskedOutput:
    r"""Multi-frame consistency (Eq. 16) of any matcher's tracks: chained matches must land on direct ones.

    .. math::

        \mathcal{L}_{mrp} = \frac{1}{|K|} \sum_{i \in K} \| \hat p^{(i)}_{0 \to 1 \to \dots \to T}
        - \hat p^{(i)}_{0 \Rightarrow T} \|

    ``chained`` is where each point of frame 0 lands in frame :math:`T` when it is matched frame to frame
    (each step starting from the previous step's result), ``direct`` where matching frame 0 with frame
    :math:`T` puts it. A tracker without an anchor drifts along the chain; the direct match does not, so
    pulling the two together removes drift, as SELC's multi-frame loss does for its own patches. Both
    positions may carry a gradient (a refiner's or LoFTR's fine-level output). Pairs farther apart than
    ``dist_th`` are mis-tracks and are dropped (Eq. 16's threshold), as are the ones not ``valid``.

    Args:
        chained: positions in the last frame reached frame by frame :math:`(\dots,2)`, pixels.
        direct: positions in the last frame matched directly, same shape.
        valid: which tracks exist :math:`(\dots)` bool, e.g. alive in every frame (default: all).
        dist_th: mis-track threshold in pixels (``None``: keep all).
        reduction: ``"mean"`` (over the kept tracks), ``"sum"`` or ``"none"``.
        return_mask: also return the keep mask.

    Returns:
        the loss in pixels (shape of ``chained`` without the last axis for ``"none"``), and with
        ``return_mask`` the keep mask.

    Example:
        >>> chained = torch.tensor([[10.0, 10.0], [30.0, 30.0], [60.0, 60.0]], requires_grad=True)
        >>> direct = torch.tensor([[10.0, 12.0], [31.0, 30.0], [80.0, 60.0]])
        >>> loss, kept = track_consistency_loss(chained, direct, return_mask=True)
        >>> loss.backward()
        >>> round(loss.item(), 2), kept.tolist()  # the 20 px pair is a mis-track
        (1.5, [True, True, False])
    """
    chained = _check_positions(chained, "chained")
    direct = _check_positions(direct, "direct", tuple(chained.shape))
    named = [("chained", chained), ("direct", direct)]
    ok = torch.ones(chained.shape[:-1], dtype=torch.bool, device=chained.device)
    if valid is not None:
        ok = _check_mask(valid, "valid", tuple(chained.shape[:-1]))
        named.append(("valid", ok))
    check_same_device(*named)
    _check_track(dist_th, reduction)
    ok = ok & torch.isfinite(chained.detach()).all(-1) & torch.isfinite(direct.detach()).all(-1)
    safe = ok[..., None]  # lost tracks may be NaN: keep them out of the graph
    drift = distance(torch.where(safe, chained, 0.0), torch.where(safe, direct.to(chained.dtype), 0.0))
    mask = ok & within(drift, dist_th)
    loss = reduce(drift, reduction, mask)
    return (loss, mask) if return_mask else loss


def chain_consistency_loss(
    log_assignment: torch.Tensor,
    matches0: Sequence[torch.Tensor],
    matches1: Sequence[torch.Tensor],
    nll_balancing: float = 0.5,
    reduction: str = "mean",
    return_terms: bool = False,
) -> TermsOutput:
    r"""Multi-frame consistency (Eq. 16) for a matcher of keypoint sets (LightGlue): chains label the direct pair.

    The matches of consecutive frames ``0 -> 1 -> ... -> T`` (``matches0[t]`` / ``matches1[t]`` of the pair
    ``(t, t+1)``) are chained with :func:`~kornia_selc.supervision.chain_matches`; where a keypoint of frame 0
    reaches a keypoint of frame :math:`T` and back, that pair is a target of the direct pair ``(0, T)``,
    whose ``log_assignment`` is scored with :func:`assignment_nll_loss`. Short steps are easy (small
    motion), the direct pair is hard (large motion): the chain teaches the long baseline, and disagreeing
    chains (the discrete form of Eq. 16's drift) get no target. The chained matches may be the matcher's
    own (detached) predictions on the consecutive pairs or LK targets of each pair
    (:func:`~kornia_selc.supervision.lk_match_targets`).

    Args:
        log_assignment: :math:`(B,M+1,N+1)` of the direct pair ``(0, T)``.
        matches0: per consecutive pair, :math:`(B,N_t)` match index of each keypoint of frame ``t``.
        matches1: per consecutive pair, :math:`(B,N_{t+1})` match index of each keypoint of frame ``t+1``.
        nll_balancing: as for :func:`assignment_nll_loss`.
        reduction: as for :func:`assignment_nll_loss`.
        return_terms: as for :func:`assignment_nll_loss`.

    Returns:
        the loss (and the terms), as :func:`assignment_nll_loss`.

    Example:
        >>> log_assignment = torch.log_softmax(torch.randn(1, 3, 3), dim=1).requires_grad_()
        >>> m01, m10 = torch.tensor([[1, 0]]), torch.tensor([[1, 0, -1]])  # frame 0 <-> frame 1
        >>> m12, m21 = torch.tensor([[-1, 1, 0]]), torch.tensor([[2, 1]])  # frame 1 <-> frame 2
        >>> loss = chain_consistency_loss(log_assignment, [m01, m12], [m10, m21])
        >>> loss.backward()
        >>> loss.shape
        torch.Size([])
    """
    chained0, chained1 = chain_matches(matches0, matches1)
    return assignment_nll_loss(log_assignment, chained0, chained1, nll_balancing, reduction, return_terms)


# ------------------------------------------------------------------------------------------- modules
class MatchReprojectionLoss(LossModule, function=match_reprojection_loss, check=_check_match_reprojection):
    r"""Module form of :func:`match_reprojection_loss` (Eq. 2 on a match dict); settings as the function's.

    Args:
        **settings: ``dist_th`` (default none), ``confidence_weighted`` (off), ``reduction``,
            ``return_mask``.

    Example:
        >>> matches = {"keypoints1": torch.tensor([[1.0, 1.0]], requires_grad=True)}
        >>> MatchReprojectionLoss(dist_th=3.0)(matches, torch.tensor([[1.0, 2.0]])).item()
        1.0
    """

    inputs = ("valid",)

    def forward(
        self,
        matches: Mapping[str, torch.Tensor],
        target_keypoints1: torch.Tensor,
        valid: Optional[torch.Tensor] = None,
    ) -> MaskedOutput:
        """The loss of a match dict against its targets, as for the function."""
        return match_reprojection_loss(matches, target_keypoints1, valid, **self.settings)


class AssignmentNLLLoss(LossModule, function=assignment_nll_loss, check=_check_nll):
    r"""Module form of :func:`assignment_nll_loss`; settings as the function's.

    Args:
        **settings: ``nll_balancing`` (default 0.5), ``reduction``, ``return_terms``.

    Example:
        >>> criterion = AssignmentNLLLoss(reduction="none")
        >>> log_assignment = torch.log_softmax(torch.randn(2, 3, 3), dim=1)
        >>> criterion(log_assignment, torch.tensor([[0, 1], [-1, -2]]), torch.tensor([[0, 1], [-2, -1]])).shape
        torch.Size([2])
    """

    def forward(self, log_assignment: torch.Tensor, matches0: torch.Tensor, matches1: torch.Tensor) -> TermsOutput:
        """The loss of ``log_assignment (B,M+1,N+1)`` for ``matches0 (B,M)`` / ``matches1 (B,N)``."""
        return assignment_nll_loss(log_assignment, matches0, matches1, **self.settings)


class TrackConsistencyLoss(LossModule, function=track_consistency_loss, check=_check_track):
    r"""Module form of :func:`track_consistency_loss` (Eq. 16 on positions); settings as the function's.

    Args:
        **settings: ``dist_th`` (default 4 px), ``reduction``, ``return_mask``.

    Example:
        >>> round(TrackConsistencyLoss(dist_th=None)(torch.zeros(4, 2), torch.ones(4, 2)).item(), 4)  # sqrt(2)
        1.4142
    """

    inputs = ("valid",)

    def forward(
        self, chained: torch.Tensor, direct: torch.Tensor, valid: Optional[torch.Tensor] = None
    ) -> MaskedOutput:
        """The loss of chained against direct positions, as for the function."""
        return track_consistency_loss(chained, direct, valid, **self.settings)


class ChainConsistencyLoss(LossModule, function=chain_consistency_loss, check=_check_nll):
    r"""Module form of :func:`chain_consistency_loss` (Eq. 16 on keypoint matches); settings as the function's.

    Args:
        **settings: ``nll_balancing`` (default 0.5), ``reduction``, ``return_terms``.

    Example:
        >>> log_assignment = torch.log_softmax(torch.randn(1, 3, 4), dim=1)
        >>> m01, m10 = torch.tensor([[1, 0]]), torch.tensor([[1, 0, -1]])
        >>> ChainConsistencyLoss()(log_assignment, [m01], [m10]).shape
        torch.Size([])
    """

    def forward(
        self, log_assignment: torch.Tensor, matches0: Sequence[torch.Tensor], matches1: Sequence[torch.Tensor]
    ) -> TermsOutput:
        """The loss of the direct pair's ``log_assignment`` against the chained matches."""
        return chain_consistency_loss(log_assignment, matches0, matches1, **self.settings)
