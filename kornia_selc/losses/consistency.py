r"""Self-supervised consistency losses of SELC (paper Sec. III-D, Eq. 15-18).

They need no ground truth beyond a rough placement of the patches: the single consistency loss (Eq. 15)
asks that the match of a point does not depend on where the patches were cut (the :math:`M_1` randomly
shifted copies of :func:`~kornia_selc.supervision.make_pair_samples`), and the multiple consistency losses
(Eq. 16-17) ask that tracking a point frame by frame through :math:`M_2` frames
(:func:`~kornia_selc.supervision.make_sequence_samples`) lands where matching the first frame directly
lands, which removes drift.

Inputs are stacks of dense maps :math:`(N,M,D,P,P)`: ``N`` points, ``M`` patches each (shifted copies or
frames), square maps at the patch resolution and L2-normalised per pixel. Positions are in patch pixels;
the patch centres (image pixels) map them to the image. Where the paper takes an arg-max the position is
:func:`~kornia_selc.soft_argmax_refine` (``window``, ``temperature``; defaults 5 and 0.02 as the tracker),
so the losses have a gradient with respect to the descriptors.

The thresholded terms drop the pairs whose error exceeds the threshold: such a pair is a mis-track, and
pulling it together would teach the network the wrong match. ``"mean"`` averages over the kept pairs only
(0 when nothing is kept); ``"none"`` returns every pair with the dropped ones set to 0, and
``return_mask=True`` also returns the keep mask.
"""

from __future__ import annotations

from typing import Any, Optional

import torch

from .._checks import check_positive, check_same_device
from ..errors import ShapeError
from ..matching import sample_descriptors, similarity_map
from ..patches import patch_to_image
from ._common import (
    TEMPERATURE,
    WINDOW,
    LossModule,
    MaskedOutput,
    TermsOutput,
    attach,
    check_reduction,
    check_stack,
    check_stack_points,
    check_threshold,
    check_window,
    distance,
    keep,
    locate,
    reduce,
    thresholded,
)

__all__ = [
    "MultiConsistencyLoss",
    "MultiHeatmapConsistencyLoss",
    "SelfSupervisedLoss",
    "SingleConsistencyLoss",
    "multi_consistency_loss",
    "multi_heatmap_consistency_loss",
    "self_supervised_loss",
    "single_consistency_loss",
]


def _check_thresholded(
    dist_th: Optional[float], window: Optional[int], temperature: float, scale: float, reduction: str, **_: Any
) -> None:
    """Check the settings shared by the losses of Eq. 15-17."""
    check_threshold(dist_th, "dist_th")
    check_window(window)
    check_positive(temperature, "temperature")
    check_positive(scale, "scale")
    check_reduction(reduction)


def _check_mhm(mse_th: Optional[float], **settings: Any) -> None:
    check_threshold(mse_th, "mse_th")
    _check_thresholded(**settings)


# ------------------------------------------------------------------------------------- single (Eq. 15)
def _check_single(
    dense_a: object, dense_b: object, points_a: object, points_b: object, centers_a: object, centers_b: object
) -> tuple[torch.Tensor, ...]:
    dense_a = check_stack(dense_a, "dense_a")
    dense_b = check_stack(dense_b, "dense_b")
    n, m = dense_a.shape[:2]
    m2 = dense_b.shape[1]
    if dense_b.shape[0] != n or dense_b.shape[2] != dense_a.shape[2]:
        raise ShapeError(f"dense_a {tuple(dense_a.shape)} and dense_b {tuple(dense_b.shape)} must agree in N and D")
    if m < 2 and m2 < 2:
        raise ShapeError(
            f"single consistency needs at least two shifted patches per point in one image, got M={m} and M'={m2}"
        )
    pa = check_stack_points(points_a, "points_a", (n, m))
    pb = check_stack_points(points_b, "points_b", (n, m2))
    ca = check_stack_points(centers_a, "centers_a", (n, m))
    cb = check_stack_points(centers_b, "centers_b", (n, m2))
    check_same_device(
        ("dense_a", dense_a),
        ("dense_b", dense_b),
        ("points_a", pa),
        ("points_b", pb),
        ("centers_a", ca),
        ("centers_b", cb),
    )
    dt = dense_a.dtype
    return dense_a, dense_b, pa.to(dt), pb.to(dt), ca.to(dt), cb.to(dt)


def _cross_estimates(
    dense_src: torch.Tensor,
    points_src: torch.Tensor,
    dense_dst: torch.Tensor,
    centers_dst: torch.Tensor,
    window: Optional[int],
    temperature: float,
    scale: float,
) -> torch.Tensor:
    """Image position of the point of source copy ``i`` found in target copy ``j``, ``(N,M,M',2)``."""
    n, m, d = dense_src.shape[:3]
    m2, p = dense_dst.shape[1], dense_dst.shape[-1]
    desc = sample_descriptors(dense_src.flatten(0, 1), points_src.reshape(n * m, 2)).view(n, m, d)
    dst = dense_dst.flatten(0, 1)
    out = []
    for i in range(m):
        sim = similarity_map(dst, desc[:, i, None].expand(n, m2, d).reshape(n * m2, d))
        out.append(patch_to_image(locate(sim, window, temperature).view(n, m2, 2), centers_dst, p, scale))
    return torch.stack(out, dim=1)


def _single_distances(
    dense_a: torch.Tensor,
    dense_b: torch.Tensor,
    points_a: torch.Tensor,
    points_b: torch.Tensor,
    centers_a: torch.Tensor,
    centers_b: torch.Tensor,
    window: Optional[int],
    temperature: float,
    scale: float,
) -> torch.Tensor:
    """Distances between the estimates of consecutive source copies, ``(N,K)`` image pixels."""
    ab = _cross_estimates(dense_a, points_a, dense_b, centers_b, window, temperature, scale)  # (N,M,M',2)
    ba = _cross_estimates(dense_b, points_b, dense_a, centers_a, window, temperature, scale)  # (N,M',M,2)
    d_ab = distance(ab[:, :-1], ab[:, 1:]).flatten(1)
    d_ba = distance(ba[:, :-1], ba[:, 1:]).flatten(1)
    return attach(torch.cat([d_ab, d_ba], dim=1), dense_a, dense_b)


def single_consistency_loss(
    dense_a: torch.Tensor,
    dense_b: torch.Tensor,
    points_a: torch.Tensor,
    points_b: torch.Tensor,
    centers_a: torch.Tensor,
    centers_b: torch.Tensor,
    dist_th: Optional[float] = 4.0,
    window: Optional[int] = WINDOW,
    temperature: float = TEMPERATURE,
    scale: float = 1.0,
    reduction: str = "mean",
    return_mask: bool = False,
) -> MaskedOutput:
    r"""Single consistency loss (Eq. 15) over :math:`m` shifted patches in A and :math:`n` in B.

    .. math::

        \mathcal{L}_{srp} = \frac{1}{m+n} \sum_{i,j}
        \operatorname{dist}_{th}\big({}^{H_B^j}\tilde p_A^{(i)}, {}^{H_B^j}\tilde p_A^{(i+1)}\big)
        + \operatorname{dist}_{th}\big({}^{H_A^i}\tilde p_B^{(j)}, {}^{H_A^i}\tilde p_B^{(j+1)}\big)

    :math:`{}^{H_B^j}\tilde p_A^{(i)}` is the point of A seen from its shifted patch :math:`H_A^i`, found
    in the shifted patch :math:`H_B^j` (soft-argmax, not a hard arg-max, so that it has a gradient) and
    mapped to image pixels with the patch centre (:func:`~kornia_selc.patch_to_image`): the estimate of
    every target patch must not depend on which shifted source patch described the point. The pairs are
    the consecutive source copies ``(i, i+1)`` for every target copy, in both directions:
    :math:`n(m-1) + m(n-1)` pairs per point, which is :math:`m + n` for the paper's two copies, so
    ``"mean"`` over the kept pairs is the paper's normalisation there.

    Args:
        dense_a: maps of the shifted patches in A :math:`(N,m,D,P,P)`.
        dense_b: maps of the shifted patches in B :math:`(N,n,D,P,P)`.
        points_a: the point's position in each A patch :math:`(N,m,2)`, patch pixels.
        points_b: the matching point's position in each B patch :math:`(N,n,2)`.
        centers_a: image positions of the A patch centres :math:`(N,m,2)`.
        centers_b: image positions of the B patch centres :math:`(N,n,2)`.
        dist_th: pairs farther apart than this (image pixels) are dropped as mis-tracks; ``None`` keeps all.
        window: soft-argmax window (default 5).
        temperature: soft-argmax temperature (default 0.02).
        scale: image pixels per patch pixel of the patches (1 for full-resolution patches).
        reduction: ``"mean"`` (over kept pairs), ``"sum"`` or ``"none"``.
        return_mask: also return the keep mask.

    Returns:
        the loss in image pixels (:math:`(N,K)` with ``reduction="none"``, dropped pairs 0), and with
        ``return_mask`` the :math:`(N,K)` bool mask of kept pairs.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(3, 2, 8, 16, 16), dim=1).requires_grad_()
        >>> pts = torch.full((3, 2, 2), 8.0)
        >>> centers = torch.full((3, 2, 2), 50.0)
        >>> loss, kept = single_consistency_loss(dense, dense, pts, pts, centers, centers, return_mask=True)
        >>> loss.backward()
        >>> kept.shape
        torch.Size([3, 4])
    """
    dense_a, dense_b, pa, pb, ca, cb = _check_single(dense_a, dense_b, points_a, points_b, centers_a, centers_b)
    _check_thresholded(dist_th, window, temperature, scale, reduction)
    dist = _single_distances(dense_a, dense_b, pa, pb, ca, cb, window, temperature, scale)
    return thresholded(dist, dist_th, reduction, return_mask)


# ---------------------------------------------------------------------------------- multiple (Eq. 16-17)
def _check_multi(dense: object, points: object) -> tuple[torch.Tensor, torch.Tensor]:
    dense = check_stack(dense, "dense")
    n, m = dense.shape[:2]
    if m < 3:
        raise ShapeError(
            "multi-frame consistency needs at least 3 frames per point (frame by frame and direct "
            f"differ only from the third frame on), got dense of shape {tuple(dense.shape)}"
        )
    pts = check_stack_points(points, "points", (n,))
    check_same_device(("dense", dense), ("points", pts))
    return dense, pts.to(dense.dtype)


def _chain(
    dense: torch.Tensor, points: torch.Tensor, window: Optional[int], temperature: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Track frame by frame (1->2->...->M) and directly (1=>k) through the frames of each point.

    Returns:
        ``direct_sim (N,M-1,P,P)``, ``direct_pos (N,M-1,2)``, ``seq_sim``, ``seq_pos`` for frames 2..M, where
        the direct maps correlate the first frame's descriptor and the sequential ones the descriptor at the
        position found in the previous frame; positions are patch pixels of each frame's patch.
    """
    n, m, d, p, _ = dense.shape
    anchor = sample_descriptors(dense[:, 0], points)
    direct_sim = similarity_map(dense[:, 1:].flatten(0, 1), anchor.repeat_interleave(m - 1, dim=0))
    direct_pos = locate(direct_sim, window, temperature).view(n, m - 1, 2)
    direct_sim = direct_sim.view(n, m - 1, p, p)
    seq_sim, seq_pos = [direct_sim[:, 0]], [direct_pos[:, 0]]  # frame 2: both use the first descriptor
    for k in range(2, m):
        sim = similarity_map(dense[:, k], sample_descriptors(dense[:, k - 1], seq_pos[-1]))
        seq_sim.append(sim)
        seq_pos.append(locate(sim, window, temperature))
    return direct_sim, direct_pos, torch.stack(seq_sim, dim=1), torch.stack(seq_pos, dim=1)


def _multi_terms(
    dense: torch.Tensor, points: torch.Tensor, window: Optional[int], temperature: float, scale: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per point and frame 3..M: drift ``(N,M-2)`` in image pixels and map MSE ``(N,M-2)``."""
    direct_sim, direct_pos, seq_sim, seq_pos = _chain(dense, points, window, temperature)
    # both estimates of frame k lie in the same patch of frame k, so image pixels = patch pixels * scale
    drift = distance(seq_pos[:, 1:], direct_pos[:, 1:]) * scale
    mse = ((direct_sim[:, 1:] - seq_sim[:, 1:]) ** 2).mean(dim=(-2, -1))
    return attach(drift, dense), attach(mse, dense)


def multi_consistency_loss(
    dense: torch.Tensor,
    points: torch.Tensor,
    dist_th: Optional[float] = 4.0,
    window: Optional[int] = WINDOW,
    temperature: float = TEMPERATURE,
    scale: float = 1.0,
    reduction: str = "mean",
    return_mask: bool = False,
) -> MaskedOutput:
    r"""Multiple (sparse) consistency loss (Eq. 16): frame-by-frame tracking must agree with direct matching.

    .. math::

        \mathcal{L}_{mrp} = \frac{1}{m} \sum_{i}
        \operatorname{dist}_{th}\big({}^{H_{M_j}}\tilde p_{1 \to M},\
        {}^{H_{M_j}}\tilde p_{1 \Rightarrow M}\big)

    For each point the first frame's descriptor (sampled at ``points``) is found in frame 2, the
    descriptor there is found in frame 3, and so on (:math:`1 \to M`, as a tracker without anchor drifts);
    the direct estimate (:math:`1 \Rightarrow M`) correlates the first descriptor with each frame's map.
    Both are soft-argmax positions (the gradient also flows through the sampling positions of the chain).
    The distance is taken in every frame from the third on (in frame 2 both are the same estimate), so
    each point gives :math:`M - 2` pairs.

    Args:
        dense: maps of the point's patches in :math:`M \geq 3` consecutive frames :math:`(N,M,D,P,P)`.
        points: the point's position in the first frame's patch :math:`(N,2)`, patch pixels.
        dist_th: pairs farther apart than this (image pixels) are dropped as mis-tracks; ``None`` keeps all.
        window: soft-argmax window (default 5).
        temperature: soft-argmax temperature (default 0.02).
        scale: image pixels per patch pixel.
        reduction: ``"mean"`` (over kept pairs), ``"sum"`` or ``"none"``.
        return_mask: also return the keep mask.

    Returns:
        the loss in image pixels (:math:`(N,M-2)` with ``reduction="none"``), and with ``return_mask`` the
        :math:`(N,M-2)` keep mask.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 4, 8, 16, 16), dim=2).requires_grad_()
        >>> loss = multi_consistency_loss(dense, torch.full((2, 2), 8.0))
        >>> loss.backward()
        >>> loss.item() < 1e-3  # the same map in every frame: no drift
        True
    """
    dense, pts = _check_multi(dense, points)
    _check_thresholded(dist_th, window, temperature, scale, reduction)
    drift, _ = _multi_terms(dense, pts, window, temperature, scale)
    return thresholded(drift, dist_th, reduction, return_mask)


def _mhm_mask(
    drift: torch.Tensor, mse: torch.Tensor, dist_th: Optional[float], mse_th: Optional[float]
) -> torch.Tensor:
    return keep(drift, dist_th) & keep(mse, mse_th)


def multi_heatmap_consistency_loss(
    dense: torch.Tensor,
    points: torch.Tensor,
    dist_th: Optional[float] = 4.0,
    mse_th: Optional[float] = None,
    window: Optional[int] = WINDOW,
    temperature: float = TEMPERATURE,
    scale: float = 1.0,
    reduction: str = "mean",
    return_mask: bool = False,
) -> MaskedOutput:
    r"""Multiple (dense) consistency loss (Eq. 17): the anchor's similarity map must match the tracked one.

    .. math::

        \mathcal{L}_{mhm} = \left\| \left(C^{d_{\tilde p_1}}_{D_{M_i}} -
        C^{d_{\tilde p_{M_i - 1}}}_{D_{M_i}}\right)_{th} \right\|_{mse}

    In each frame :math:`M_i` from the third on, the map of the first frame's descriptor (the anchor) is
    compared with the map of the descriptor at the position tracked frame by frame into the previous frame
    (the chain of :func:`multi_consistency_loss`). The threshold :math:`(\cdot)_{th}` drops the mis-tracked
    pairs: those where the two maps peak more than ``dist_th`` image pixels apart (the chain has jumped to
    another structure) and, if ``mse_th`` is given, those whose MSE exceeds it.

    Args:
        dense: maps of the point's patches in :math:`M \geq 3` consecutive frames :math:`(N,M,D,P,P)`.
        points: the point's position in the first frame's patch :math:`(N,2)`, patch pixels.
        dist_th: largest distance between the two peaks (image pixels) of a kept pair; ``None``: no limit.
        mse_th: largest MSE of a kept pair; ``None`` (default): no limit.
        window: soft-argmax window of the peaks (default 5).
        temperature: soft-argmax temperature (default 0.02).
        scale: image pixels per patch pixel.
        reduction: ``"mean"`` (over kept pairs), ``"sum"`` or ``"none"``.
        return_mask: also return the keep mask.

    Returns:
        the loss (:math:`(N,M-2)` with ``reduction="none"``), and with ``return_mask`` the keep mask.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 3, 8, 16, 16), dim=2).requires_grad_()
        >>> loss, kept = multi_heatmap_consistency_loss(dense, torch.full((2, 2), 8.0), return_mask=True)
        >>> loss.backward()
        >>> kept.shape
        torch.Size([2, 1])
    """
    dense, pts = _check_multi(dense, points)
    _check_mhm(mse_th, dist_th=dist_th, window=window, temperature=temperature, scale=scale, reduction=reduction)
    drift, mse = _multi_terms(dense, pts, window, temperature, scale)
    mask = _mhm_mask(drift, mse, dist_th, mse_th)
    loss = reduce(mse, reduction, mask)
    return (loss, mask) if return_mask else loss


# ----------------------------------------------------------------------------------------- Eq. 18
def check_self_supervised_args(
    epsilon: float,
    zeta: float,
    eta: float,
    dist_th: Optional[float],
    mse_th: Optional[float],
    window: Optional[int],
    temperature: float,
    scale: float,
    reduction: str = "mean",
    **_: Any,
) -> None:
    """Check the settings of :func:`self_supervised_loss` (shared with the module and :class:`SELCLoss`)."""
    for value, name in ((epsilon, "epsilon"), (zeta, "zeta"), (eta, "eta")):
        check_positive(value, name, allow_zero=True)
    check_reduction(reduction, ("mean", "sum"))
    _check_mhm(mse_th, dist_th=dist_th, window=window, temperature=temperature, scale=scale, reduction=reduction)


def self_supervised_loss(
    dense_a: torch.Tensor,
    dense_b: torch.Tensor,
    points_a: torch.Tensor,
    points_b: torch.Tensor,
    centers_a: torch.Tensor,
    centers_b: torch.Tensor,
    dense_seq: torch.Tensor,
    points_seq: torch.Tensor,
    epsilon: float = 1.0,
    zeta: float = 5.0,
    eta: float = 5.0,
    dist_th: Optional[float] = 4.0,
    mse_th: Optional[float] = None,
    window: Optional[int] = WINDOW,
    temperature: float = TEMPERATURE,
    scale: float = 1.0,
    reduction: str = "mean",
    return_terms: bool = False,
) -> TermsOutput:
    r"""Self-supervised loss (Eq. 18), with the paper's weights as defaults.

    .. math::

        \mathcal{L}_{self} = \epsilon \mathcal{L}_{srp} + \zeta \mathcal{L}_{mrp} + \eta \mathcal{L}_{mhm},
        \qquad \epsilon = 1,\ \zeta = 5,\ \eta = 5

    :math:`\mathcal{L}_{srp}` (:func:`single_consistency_loss`) comes from the shifted pair patches,
    :math:`\mathcal{L}_{mrp}` and :math:`\mathcal{L}_{mhm}` (:func:`multi_consistency_loss`,
    :func:`multi_heatmap_consistency_loss`) from the frame clips, which may hold other points than the
    pairs; the frame-by-frame chain is computed once for both. Each term is reduced on its own (the terms
    have different shapes), so ``reduction`` is ``"mean"`` or ``"sum"``.

    Args:
        dense_a: maps of the shifted A patches :math:`(N,m,D,P,P)`.
        dense_b: maps of the shifted B patches :math:`(N,n,D,P,P)`.
        points_a: positions in the A patches :math:`(N,m,2)`.
        points_b: positions in the B patches :math:`(N,n,2)`.
        centers_a: A patch centres :math:`(N,m,2)`, image pixels.
        centers_b: B patch centres :math:`(N,n,2)`.
        dense_seq: maps of the clips :math:`(K,M,D,P,P)`, :math:`M \geq 3`.
        points_seq: positions in the first patch of each clip :math:`(K,2)`.
        epsilon: weight of :math:`\mathcal{L}_{srp}`.
        zeta: weight of :math:`\mathcal{L}_{mrp}`.
        eta: weight of :math:`\mathcal{L}_{mhm}`.
        dist_th: distance threshold of the three terms (image pixels).
        mse_th: MSE threshold of :math:`\mathcal{L}_{mhm}` (``None``: none).
        window: soft-argmax window.
        temperature: soft-argmax temperature.
        scale: image pixels per patch pixel.
        reduction: ``"mean"`` or ``"sum"``.
        return_terms: also return the unweighted terms and the share of pairs each one kept
            (``srp_kept``, ``mrp_kept``, ``mhm_kept``, in [0, 1]).

    Returns:
        the loss, and with ``return_terms`` a dict with ``srp``, ``mrp``, ``mhm`` and the kept shares.

    Example:
        >>> pair = torch.nn.functional.normalize(torch.randn(2, 2, 8, 16, 16), dim=2).requires_grad_()
        >>> clip = torch.nn.functional.normalize(torch.randn(3, 3, 8, 16, 16), dim=2).requires_grad_()
        >>> pts, centers = torch.full((2, 2, 2), 8.0), torch.full((2, 2, 2), 40.0)
        >>> loss = self_supervised_loss(pair, pair, pts, pts, centers, centers, clip, torch.full((3, 2), 8.0))
        >>> loss.backward()
        >>> loss.shape
        torch.Size([])
    """
    dense_a, dense_b, pa, pb, ca, cb = _check_single(dense_a, dense_b, points_a, points_b, centers_a, centers_b)
    dense_seq, pts = _check_multi(dense_seq, points_seq)
    check_same_device(("dense_a", dense_a), ("dense_seq", dense_seq))
    check_self_supervised_args(epsilon, zeta, eta, dist_th, mse_th, window, temperature, scale, reduction)
    dist = _single_distances(dense_a, dense_b, pa, pb, ca, cb, window, temperature, scale)
    drift, mse = _multi_terms(dense_seq, pts, window, temperature, scale)
    masks = {
        "srp": keep(dist, dist_th),
        "mrp": keep(drift, dist_th),
        "mhm": _mhm_mask(drift, mse, dist_th, mse_th),
    }
    terms = {
        "srp": reduce(dist, reduction, masks["srp"]),
        "mrp": reduce(drift, reduction, masks["mrp"]),
        "mhm": reduce(mse, reduction, masks["mhm"]),
    }
    total = epsilon * terms["srp"] + zeta * terms["mrp"] + eta * terms["mhm"]
    if not return_terms:
        return total
    for name, mask in masks.items():
        terms[f"{name}_kept"] = mask.to(dense_a.dtype).mean() if mask.numel() else dense_a.new_zeros(())
    return total, terms


# ------------------------------------------------------------------------------------------- modules
class SingleConsistencyLoss(LossModule, function=single_consistency_loss, check=_check_thresholded):
    r"""Module form of :func:`single_consistency_loss` (Eq. 15); the settings are the function's keywords.

    Args:
        **settings: ``dist_th`` (default 4 px), ``window``, ``temperature``, ``scale``, ``reduction``,
            ``return_mask``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 2, 8, 16, 16), dim=2)
        >>> pts, centers = torch.full((2, 2, 2), 8.0), torch.full((2, 2, 2), 30.0)
        >>> SingleConsistencyLoss(dist_th=2.0)(dense, dense, pts, pts, centers, centers).shape
        torch.Size([])
    """

    def forward(
        self,
        dense_a: torch.Tensor,
        dense_b: torch.Tensor,
        points_a: torch.Tensor,
        points_b: torch.Tensor,
        centers_a: torch.Tensor,
        centers_b: torch.Tensor,
    ) -> MaskedOutput:
        """The loss of the shifted copies: maps ``(N,m,D,P,P)`` / ``(N,n,D,P,P)``, positions and centres
        ``(N,m,2)`` / ``(N,n,2)``, as for the function."""
        return single_consistency_loss(
            dense_a, dense_b, points_a, points_b, centers_a, centers_b, **self.settings
        )  # fmt: skip


class _ClipLoss(LossModule):
    """Module of a multi-frame loss on the maps of clips and the point in each clip's first patch."""

    def forward(self, dense: torch.Tensor, points: torch.Tensor) -> MaskedOutput:
        """The loss of a batch of clips: maps ``(N,M,D,P,P)`` and positions ``(N,2)``, as for the function."""
        return type(self).function(dense, points, **self.settings)  # type: ignore[no-any-return]


class MultiConsistencyLoss(_ClipLoss, function=multi_consistency_loss, check=_check_thresholded):
    r"""Module form of :func:`multi_consistency_loss` (Eq. 16); the settings are the function's keywords.

    Args:
        **settings: ``dist_th`` (default 4 px), ``window``, ``temperature``, ``scale``, ``reduction``,
            ``return_mask``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 3, 8, 16, 16), dim=2)
        >>> MultiConsistencyLoss(reduction="none")(dense, torch.full((2, 2), 8.0)).shape
        torch.Size([2, 1])
    """


class MultiHeatmapConsistencyLoss(_ClipLoss, function=multi_heatmap_consistency_loss, check=_check_mhm):
    r"""Module form of :func:`multi_heatmap_consistency_loss` (Eq. 17); the settings are the function's keywords.

    Args:
        **settings: ``dist_th`` (default 4 px), ``mse_th`` (default none), ``window``, ``temperature``,
            ``scale``, ``reduction``, ``return_mask``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 3, 8, 16, 16), dim=2)
        >>> MultiHeatmapConsistencyLoss(mse_th=0.5)(dense, torch.full((2, 2), 8.0)).shape
        torch.Size([])
    """


class SelfSupervisedLoss(LossModule, function=self_supervised_loss, check=check_self_supervised_args):
    r"""Module form of :func:`self_supervised_loss` (Eq. 18); the settings are the function's keywords.

    Args:
        **settings: any keyword argument of :func:`self_supervised_loss` (the weights ``epsilon``, ``zeta``,
            ``eta``, the thresholds, the soft-argmax settings, ``scale``, ``reduction``, ``return_terms``).

    Example:
        >>> criterion = SelfSupervisedLoss(zeta=1.0, eta=1.0)
        >>> pair = torch.nn.functional.normalize(torch.randn(2, 2, 8, 16, 16), dim=2)
        >>> clip = torch.nn.functional.normalize(torch.randn(2, 3, 8, 16, 16), dim=2)
        >>> pts, centers = torch.full((2, 2, 2), 8.0), torch.full((2, 2, 2), 40.0)
        >>> criterion(pair, pair, pts, pts, centers, centers, clip, torch.full((2, 2), 8.0)).shape
        torch.Size([])
    """

    def forward(
        self,
        dense_a: torch.Tensor,
        dense_b: torch.Tensor,
        points_a: torch.Tensor,
        points_b: torch.Tensor,
        centers_a: torch.Tensor,
        centers_b: torch.Tensor,
        dense_seq: torch.Tensor,
        points_seq: torch.Tensor,
    ) -> TermsOutput:
        """The loss of one batch: the pair stacks and the clips, as for the function."""
        return self_supervised_loss(
            dense_a, dense_b, points_a, points_b, centers_a, centers_b, dense_seq, points_seq, **self.settings
        )
