r"""Supervised losses of SELC (paper Sec. III-C, Eq. 2-14), trained from pseudo ground-truth pairs.

Every loss takes the dense descriptor maps of the two patches of each pair, ``dense_a`` and ``dense_b``
:math:`(N,D,P,P)` (from :class:`~kornia_selc.SELCDescriptor` or any module with that output, L2-normalised
per pixel), and the true positions of the point in each patch, ``points_a`` and ``points_b`` :math:`(N,2)`
as (x, y) patch pixels (for instance :func:`~kornia_selc.image_to_patch` of the bidirectional
Lucas-Kanade pairs of :mod:`kornia_selc.supervision`). The descriptor of a point is sampled bilinearly
(:func:`~kornia_selc.sample_descriptors`) and correlated with the other map
(:func:`~kornia_selc.similarity_map`, Eq. 1): the map of the A descriptor over patch B should peak at
``points_b`` and the map of the B descriptor over patch A at ``points_a``. Each loss is symmetric in A and
B.

``reduction`` is ``"mean"`` (over the N pairs), ``"sum"`` or ``"none"`` (a per-pair :math:`(N,)` tensor),
as in kornia's losses.
"""

from __future__ import annotations

import math
from typing import Any, Optional

import torch

from .._checks import check_odd_positive, check_positive
from ._common import (
    TEMPERATURE,
    WINDOW,
    LossModule,
    TermsOutput,
    attach,
    check_pair,
    check_reduction,
    check_window,
    cross_similarity,
    distance,
    locate,
    reduce,
)

__all__ = [
    "DenseDescriptorLoss",
    "HeatmapLoss",
    "LocalPeakyLoss",
    "ReprojectionLoss",
    "SupervisedLoss",
    "dense_descriptor_loss",
    "heatmap_loss",
    "local_peaky_loss",
    "reprojection_loss",
    "supervised_loss",
]


# ------------------------------------------------------------------------------------- per-map terms
def _reprojection(sim: torch.Tensor, target: torch.Tensor, window: Optional[int], temperature: float) -> torch.Tensor:
    return distance(locate(sim, window, temperature), target)


def _peaky(sim: torch.Tensor, target: torch.Tensor, window: int, temperature: float) -> torch.Tensor:
    n, h, w = sim.shape
    r = window // 2
    t = target.detach()
    cx = t[:, 0].round().clamp(0, w - 1).long()  # the window is centred on the pixel of the true point
    cy = t[:, 1].round().clamp(0, h - 1).long()
    d = torch.arange(-r, r + 1, device=sim.device)
    ix, iy = torch.broadcast_tensors(cx[:, None, None] + d[None, None, :], cy[:, None, None] + d[None, :, None])
    ix, iy = ix.reshape(n, window * window), iy.reshape(n, window * window)
    inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    values = torch.gather(sim.reshape(n, h * w), 1, iy.clamp(0, h - 1) * w + ix.clamp(0, w - 1))
    # Eq. 5: softmax((s - s_max) / t); softmax is shift-invariant, so subtracting s_max only keeps it stable.
    weights = torch.softmax((values / temperature).masked_fill(~inside, float("-inf")), dim=1)
    dist = torch.sqrt((ix.to(sim.dtype) - t[:, 0:1]) ** 2 + (iy.to(sim.dtype) - t[:, 1:2]) ** 2)  # Eq. 4
    return (weights * dist).sum(dim=1) / float(window * window)  # Eq. 6


def _gaussian(target: torch.Tensor, h: int, w: int, sigma: float, normalized: bool, like: torch.Tensor) -> torch.Tensor:
    t = target.detach()
    xs = torch.arange(w, device=like.device, dtype=like.dtype).view(1, 1, w)
    ys = torch.arange(h, device=like.device, dtype=like.dtype).view(1, h, 1)
    g = torch.exp(-((xs - t[:, 0, None, None]) ** 2 + (ys - t[:, 1, None, None]) ** 2) / (2.0 * sigma * sigma))
    return g / (2.0 * math.pi * sigma * sigma) if normalized else g


def _heatmap(sim: torch.Tensor, target: torch.Tensor, sigma: float, normalized: bool) -> torch.Tensor:
    _, h, w = sim.shape
    return ((sim - _gaussian(target, h, w, sigma, normalized, sim)) ** 2).mean(dim=(1, 2))


def _nll(sim: torch.Tensor, target: torch.Tensor, temperature: float) -> torch.Tensor:
    """``-ln`` of the softmax probability map (Eq. 11) sampled bilinearly at the true point (Eq. 12)."""
    n, h, w = sim.shape
    logp = torch.log_softmax(((sim - 1.0) / temperature).reshape(n, h * w), dim=1)
    t = target.detach()
    tx = t[:, 0].clamp(0, w - 1)
    ty = t[:, 1].clamp(0, h - 1)
    x0, y0 = tx.floor(), ty.floor()
    wx, wy = tx - x0, ty - y0
    x0l, y0l = x0.long(), y0.long()
    x1l, y1l = (x0l + 1).clamp(max=w - 1), (y0l + 1).clamp(max=h - 1)
    idx = torch.stack([y0l * w + x0l, y0l * w + x1l, y1l * w + x0l, y1l * w + x1l], dim=1)
    wts = torch.stack([(1 - wx) * (1 - wy), wx * (1 - wy), (1 - wx) * wy, wx * wy], dim=1)
    # log of the bilinear mixture of probabilities, computed in log space (no underflow at low temperature)
    return -torch.logsumexp(torch.log(wts) + torch.gather(logp, 1, idx), dim=1)


def check_supervised_args(
    alpha: float,
    beta: float,
    gamma: float,
    delta: float,
    window: Optional[int],
    temperature: float,
    peaky_window: int,
    peaky_temperature: float,
    sigma: float,
    desc_temperature: float,
    reduction: str = "mean",
    **_: Any,
) -> None:
    """Check the settings of :func:`supervised_loss` (shared with the module and :class:`SELCLoss`)."""
    for value, name in ((alpha, "alpha"), (beta, "beta"), (gamma, "gamma"), (delta, "delta")):
        check_positive(value, name, allow_zero=True)
    check_window(window)
    check_odd_positive(peaky_window, "peaky_window")
    for value, name in (
        (temperature, "temperature"),
        (peaky_temperature, "peaky_temperature"),
        (sigma, "sigma"),
        (desc_temperature, "desc_temperature"),
    ):
        check_positive(value, name)
    check_reduction(reduction)


def _check_reprojection(window: Optional[int], temperature: float, reduction: str, **_: Any) -> None:
    check_window(window)
    check_positive(temperature, "temperature")
    check_reduction(reduction)


def _check_peaky(window: int, temperature: float, reduction: str, **_: Any) -> None:
    check_odd_positive(window, "window")
    _check_reprojection(window, temperature, reduction)


def _check_heatmap(sigma: float, reduction: str, **_: Any) -> None:
    check_positive(sigma, "sigma")
    check_reduction(reduction)


def _check_descriptor(temperature: float, reduction: str, **_: Any) -> None:
    check_positive(temperature, "temperature")
    check_reduction(reduction)


# ------------------------------------------------------------------------------------- public losses
def reprojection_loss(
    dense_a: torch.Tensor,
    dense_b: torch.Tensor,
    points_a: torch.Tensor,
    points_b: torch.Tensor,
    window: Optional[int] = WINDOW,
    temperature: float = TEMPERATURE,
    reduction: str = "mean",
) -> torch.Tensor:
    r"""Symmetric reprojection loss (Eq. 2-3).

    .. math::

        \operatorname{dist}(\tilde p_A, \tilde p_B) = \| {}^{H_B}\tilde p_A - \tilde p_B \|, \qquad
        \mathcal{L}_{rp} = \frac{1}{N} \sum_i \operatorname{dist}(\tilde p_A^{(i)}, \tilde p_B^{(i)})
        + \operatorname{dist}(\tilde p_B^{(i)}, \tilde p_A^{(i)})

    The paper's match :math:`{}^{H_B}\tilde p_A` is the arg-max of the similarity map, which has no
    gradient; here it is :func:`~kornia_selc.soft_argmax_refine` (soft-argmax in a ``window`` around the
    arg-max at ``temperature``), the same read-out the tracker uses, so the loss trains the sub-pixel
    position the tracker returns. A match whose arg-max is outside the window around the truth only gets
    a gradient inside its own window; the heat map and descriptor losses shape the global peak.

    Args:
        dense_a: dense maps of the patches in image A :math:`(N,D,P,P)`.
        dense_b: dense maps of the patches in image B :math:`(N,D,P',P')`.
        points_a: true positions in the A patches :math:`(N,2)`, (x, y) patch pixels.
        points_b: true positions in the B patches :math:`(N,2)`.
        window: soft-argmax window (odd), ``None`` for the whole map; default 5 as the tracker.
        temperature: soft-argmax temperature; default 0.02 as the tracker.
        reduction: ``"mean"``, ``"sum"`` or ``"none"``.

    Returns:
        the loss in patch pixels; :math:`(N,)` with ``reduction="none"``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(4, 8, 16, 16), dim=1).requires_grad_()
        >>> pts = torch.full((4, 2), 8.0)
        >>> loss = reprojection_loss(dense, dense, pts, pts + torch.tensor([1.0, 0.0]))
        >>> loss.backward()
        >>> round(loss.item(), 2)  # 1 px off in both directions
        2.0
    """
    dense_a, dense_b, points_a, points_b = check_pair(dense_a, dense_b, points_a, points_b)
    _check_reprojection(window, temperature, reduction)
    sim_b, sim_a = cross_similarity(dense_a, dense_b, points_a, points_b)
    loss = _reprojection(sim_b, points_b, window, temperature) + _reprojection(sim_a, points_a, window, temperature)
    return reduce(attach(loss, dense_a, dense_b), reduction)


def local_peaky_loss(
    dense_a: torch.Tensor,
    dense_b: torch.Tensor,
    points_a: torch.Tensor,
    points_b: torch.Tensor,
    window: int = WINDOW,
    temperature: float = TEMPERATURE,
    reduction: str = "mean",
) -> torch.Tensor:
    r"""Local peaky loss (Eq. 4-7): the similarity mass near the true point must sit on it.

    In the ``window x window`` neighbourhood of the true point (centred on its nearest pixel, moved inside
    the map at the border) each pixel's distance to the point weighs its softmax-normalised similarity:

    .. math::

        d(i', j') = \| \tilde p - [i', j'] \|, \qquad
        s'(i', j') = \operatorname{softmax}\left(\frac{s(i', j') - s_{\max}}{t_{det}}\right), \qquad
        \mathcal{L}_{lpk\,A} = \frac{1}{N^2} \sum_{i', j'} d(i', j')\, s'(i', j'),

    and :math:`\mathcal{L}_{lpk} = \mathcal{L}_{lpk\,A} + \mathcal{L}_{lpk\,B}`. The sum is the expected
    distance (pixels) of the softmax weights, so the defaults (window 5, :math:`t_{det} = 0.02`) penalise
    exactly the weights that :func:`~kornia_selc.soft_argmax_refine` averages at inference.

    Args:
        dense_a: dense maps of the A patches :math:`(N,D,P,P)`.
        dense_b: dense maps of the B patches :math:`(N,D,P',P')`.
        points_a: true positions in the A patches :math:`(N,2)`.
        points_b: true positions in the B patches :math:`(N,2)`.
        window: side ``N`` of the neighbourhood (odd, default 5).
        temperature: :math:`t_{det}` (default 0.02).
        reduction: ``"mean"``, ``"sum"`` or ``"none"``.

    Returns:
        the loss; :math:`(N,)` with ``reduction="none"``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 8, 16, 16), dim=1).requires_grad_()
        >>> pts = torch.tensor([[5.0, 6.0], [9.0, 9.0]])
        >>> loss = local_peaky_loss(dense, dense, pts, pts)
        >>> loss.backward()
        >>> loss.item() < 0.01
        True
    """
    dense_a, dense_b, points_a, points_b = check_pair(dense_a, dense_b, points_a, points_b)
    _check_peaky(window, temperature, reduction)
    sim_b, sim_a = cross_similarity(dense_a, dense_b, points_a, points_b)
    loss = _peaky(sim_b, points_b, window, temperature) + _peaky(sim_a, points_a, window, temperature)
    return reduce(attach(loss, dense_a, dense_b), reduction)


def heatmap_loss(
    dense_a: torch.Tensor,
    dense_b: torch.Tensor,
    points_a: torch.Tensor,
    points_b: torch.Tensor,
    sigma: float = 1.0,
    normalized: bool = False,
    reduction: str = "mean",
) -> torch.Tensor:
    r"""Heat map loss (Eq. 8-10): the whole similarity map must match a Gaussian at the true point.

    .. math::

        G(x, y) = \frac{1}{2 \pi \sigma^2} \exp\left(-\frac{(x - x_B)^2 + (y - y_B)^2}{2 \sigma^2}\right),
        \qquad \mathcal{L}_{hm\,B} = \| C - G \|_{mse}, \qquad
        \mathcal{L}_{hm} = \mathcal{L}_{hm\,B} + \mathcal{L}_{hm\,A}

    With ``normalized=False`` (default) the :math:`1/(2\pi\sigma^2)` factor is left out, so the target peaks
    at 1 like a cosine similarity map does; with the factor (``normalized=True``, the paper's form) the
    target peak is 0.16 for :math:`\sigma = 1`, and the loss would pull the correct match's similarity down
    to 0.16, below the similarities of unrelated pixels of a typical map, fighting the other losses.

    Args:
        dense_a: dense maps of the A patches :math:`(N,D,P,P)`.
        dense_b: dense maps of the B patches :math:`(N,D,P',P')`.
        points_a: true positions in the A patches :math:`(N,2)`.
        points_b: true positions in the B patches :math:`(N,2)`.
        sigma: standard deviation of the Gaussian in pixels (default 1).
        normalized: keep the :math:`1/(2\pi\sigma^2)` factor of Eq. 8.
        reduction: ``"mean"``, ``"sum"`` or ``"none"``.

    Returns:
        the loss (mean squared error per map, summed over both directions); :math:`(N,)` with
        ``reduction="none"``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 8, 16, 16), dim=1).requires_grad_()
        >>> pts = torch.tensor([[5.0, 6.0], [9.5, 9.0]])
        >>> loss = heatmap_loss(dense, dense, pts, pts)
        >>> loss.backward()
        >>> loss.shape
        torch.Size([])
    """
    dense_a, dense_b, points_a, points_b = check_pair(dense_a, dense_b, points_a, points_b)
    _check_heatmap(sigma, reduction)
    sim_b, sim_a = cross_similarity(dense_a, dense_b, points_a, points_b)
    loss = _heatmap(sim_b, points_b, sigma, normalized) + _heatmap(sim_a, points_a, sigma, normalized)
    return reduce(attach(loss, dense_a, dense_b), reduction)


def dense_descriptor_loss(
    dense_a: torch.Tensor,
    dense_b: torch.Tensor,
    points_a: torch.Tensor,
    points_b: torch.Tensor,
    temperature: float = TEMPERATURE,
    reduction: str = "mean",
) -> torch.Tensor:
    r"""Dense descriptor loss (Eq. 11-13), the negative log of the matching probability at the truth.

    .. math::

        P = \operatorname{softmax}\left(\frac{C - 1}{t}\right), \qquad
        {}^{H_B}p_A = \operatorname{bisampling}(P, \tilde p_B), \qquad
        \mathcal{L}_{desc} = \frac{1}{2}\left(-\ln {}^{H_B}p_A - \ln {}^{H_A}p_B\right)

    The softmax runs over the whole map, so every pixel competes with the true one (NRE-style). The
    bilinear sample of :math:`P` is taken in log space (``logsumexp`` of the log-probabilities of the four
    neighbours plus the log of their weights), so the loss stays finite at low temperatures. The default
    temperature 0.02 matches the soft-argmax of the tracker, so the probability trained here is the weight
    the tracker's read-out gives the true pixel.

    Args:
        dense_a: dense maps of the A patches :math:`(N,D,P,P)`.
        dense_b: dense maps of the B patches :math:`(N,D,P',P')`.
        points_a: true positions in the A patches :math:`(N,2)` (clamped into the map).
        points_b: true positions in the B patches :math:`(N,2)`.
        temperature: softmax temperature :math:`t` (default 0.02).
        reduction: ``"mean"``, ``"sum"`` or ``"none"``.

    Returns:
        the loss in nats; :math:`(N,)` with ``reduction="none"``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(3, 16, 12, 12), dim=1).requires_grad_()
        >>> pts = torch.tensor([[2.0, 3.0], [6.0, 6.0], [10.0, 1.0]])
        >>> loss = dense_descriptor_loss(dense, dense, pts, pts)
        >>> loss.backward()
        >>> loss.item() < 0.1
        True
    """
    dense_a, dense_b, points_a, points_b = check_pair(dense_a, dense_b, points_a, points_b)
    _check_descriptor(temperature, reduction)
    sim_b, sim_a = cross_similarity(dense_a, dense_b, points_a, points_b)
    loss = 0.5 * (_nll(sim_b, points_b, temperature) + _nll(sim_a, points_a, temperature))
    return reduce(attach(loss, dense_a, dense_b), reduction)


def supervised_loss(
    dense_a: torch.Tensor,
    dense_b: torch.Tensor,
    points_a: torch.Tensor,
    points_b: torch.Tensor,
    alpha: float = 1.0,
    beta: float = 0.5,
    gamma: float = 1.0,
    delta: float = 0.5,
    window: Optional[int] = WINDOW,
    temperature: float = TEMPERATURE,
    peaky_window: int = WINDOW,
    peaky_temperature: float = TEMPERATURE,
    sigma: float = 1.0,
    normalized: bool = False,
    desc_temperature: float = TEMPERATURE,
    reduction: str = "mean",
    return_terms: bool = False,
) -> TermsOutput:
    r"""Supervised loss (Eq. 14), with the paper's weights as defaults.

    .. math::

        \mathcal{L}_{sup} = \alpha \mathcal{L}_{rp} + \beta \mathcal{L}_{lpk} + \gamma \mathcal{L}_{hm}
        + \delta \mathcal{L}_{desc}, \qquad \alpha = 1,\ \beta = 0.5,\ \gamma = 1,\ \delta = 0.5

    The two similarity maps are computed once and shared by the four terms: :func:`reprojection_loss`
    (``window``, ``temperature``), :func:`local_peaky_loss` (``peaky_window``, ``peaky_temperature``),
    :func:`heatmap_loss` (``sigma``, ``normalized``) and :func:`dense_descriptor_loss`
    (``desc_temperature``). A weight of 0 skips its term.

    Args:
        dense_a: dense maps of the A patches :math:`(N,D,P,P)`.
        dense_b: dense maps of the B patches :math:`(N,D,P',P')`.
        points_a: true positions in the A patches :math:`(N,2)`.
        points_b: true positions in the B patches :math:`(N,2)`.
        alpha: weight of :math:`\mathcal{L}_{rp}`.
        beta: weight of :math:`\mathcal{L}_{lpk}`.
        gamma: weight of :math:`\mathcal{L}_{hm}`.
        delta: weight of :math:`\mathcal{L}_{desc}`.
        window: soft-argmax window of the reprojection term.
        temperature: soft-argmax temperature of the reprojection term.
        peaky_window: neighbourhood of the peaky term.
        peaky_temperature: :math:`t_{det}` of the peaky term.
        sigma: Gaussian of the heat map term.
        normalized: keep the :math:`1/(2\pi\sigma^2)` factor of the heat map target.
        desc_temperature: softmax temperature of the descriptor term.
        reduction: ``"mean"``, ``"sum"`` or ``"none"``.
        return_terms: also return the unweighted terms, each reduced like the total.

    Returns:
        the loss (:math:`(N,)` with ``reduction="none"``), and with ``return_terms`` a dict with ``rp``,
        ``lpk``, ``hm``, ``desc``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(4, 8, 16, 16), dim=1).requires_grad_()
        >>> pts = torch.rand(4, 2) * 15
        >>> loss, terms = supervised_loss(dense, dense, pts, pts, return_terms=True)
        >>> loss.backward()
        >>> sorted(terms)
        ['desc', 'hm', 'lpk', 'rp']
    """
    dense_a, dense_b, points_a, points_b = check_pair(dense_a, dense_b, points_a, points_b)
    check_supervised_args(
        alpha,
        beta,
        gamma,
        delta,
        window,
        temperature,
        peaky_window,
        peaky_temperature,
        sigma,
        desc_temperature,
        reduction,
    )
    sim_b, sim_a = cross_similarity(dense_a, dense_b, points_a, points_b)
    zero = sim_b.new_zeros(sim_b.shape[0])
    terms = {
        "rp": _reprojection(sim_b, points_b, window, temperature) + _reprojection(sim_a, points_a, window, temperature)
        if alpha
        else zero,
        "lpk": _peaky(sim_b, points_b, peaky_window, peaky_temperature)
        + _peaky(sim_a, points_a, peaky_window, peaky_temperature)
        if beta
        else zero,
        "hm": _heatmap(sim_b, points_b, sigma, normalized) + _heatmap(sim_a, points_a, sigma, normalized)
        if gamma
        else zero,
        "desc": 0.5 * (_nll(sim_b, points_b, desc_temperature) + _nll(sim_a, points_a, desc_temperature))
        if delta
        else zero,
    }
    terms = {k: attach(v, dense_a, dense_b) for k, v in terms.items()}
    total = alpha * terms["rp"] + beta * terms["lpk"] + gamma * terms["hm"] + delta * terms["desc"]
    loss = reduce(total, reduction)
    if return_terms:
        return loss, {k: reduce(v, reduction) for k, v in terms.items()}
    return loss


# ------------------------------------------------------------------------------------------- modules
class _PairLoss(LossModule):
    """Module of a loss on the dense maps of patch pairs and the true positions inside them."""

    def forward(
        self, dense_a: torch.Tensor, dense_b: torch.Tensor, points_a: torch.Tensor, points_b: torch.Tensor
    ) -> Any:
        """The loss of a batch of pairs: ``dense_a (N,D,P,P)``, ``dense_b (N,D,P',P')``, ``points_a`` and
        ``points_b`` ``(N,2)`` (patch pixels), as for the function."""
        return type(self).function(dense_a, dense_b, points_a, points_b, **self.settings)


class ReprojectionLoss(_PairLoss, function=reprojection_loss, check=_check_reprojection):
    r"""Module form of :func:`reprojection_loss` (Eq. 2-3); the settings are the function's keywords.

    Args:
        **settings: ``window`` (default 5), ``temperature`` (0.02), ``reduction`` (``"mean"``).

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 8, 16, 16), dim=1)
        >>> ReprojectionLoss()(dense, dense, torch.full((2, 2), 7.0), torch.full((2, 2), 7.0)) < 1e-3
        tensor(True)
    """


class LocalPeakyLoss(_PairLoss, function=local_peaky_loss, check=_check_peaky):
    r"""Module form of :func:`local_peaky_loss` (Eq. 4-7); the settings are the function's keywords.

    Args:
        **settings: ``window`` (odd, default 5), ``temperature`` (:math:`t_{det}`, 0.02), ``reduction``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 8, 16, 16), dim=1)
        >>> LocalPeakyLoss(reduction="none")(dense, dense, torch.rand(2, 2) * 15, torch.rand(2, 2) * 15).shape
        torch.Size([2])
    """


class HeatmapLoss(_PairLoss, function=heatmap_loss, check=_check_heatmap):
    r"""Module form of :func:`heatmap_loss` (Eq. 8-10); the settings are the function's keywords.

    Args:
        **settings: ``sigma`` (pixels, default 1), ``normalized`` (keep the :math:`1/(2\pi\sigma^2)`
            factor, default off), ``reduction``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 8, 16, 16), dim=1)
        >>> HeatmapLoss(sigma=1.5)(dense, dense, torch.rand(2, 2) * 15, torch.rand(2, 2) * 15).shape
        torch.Size([])
    """


class DenseDescriptorLoss(_PairLoss, function=dense_descriptor_loss, check=_check_descriptor):
    r"""Module form of :func:`dense_descriptor_loss` (Eq. 11-13); the settings are the function's keywords.

    Args:
        **settings: ``temperature`` (default 0.02), ``reduction``.

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 8, 16, 16), dim=1)
        >>> pts = torch.rand(2, 2) * 15
        >>> DenseDescriptorLoss(temperature=0.1)(dense, dense, pts, pts).shape
        torch.Size([])
    """


class SupervisedLoss(_PairLoss, function=supervised_loss, check=check_supervised_args):
    r"""Module form of :func:`supervised_loss` (Eq. 14); the settings are the function's keywords.

    Args:
        **settings: any keyword argument of :func:`supervised_loss` (the weights ``alpha`` ... ``delta``,
            the settings of each term, ``reduction``, ``return_terms``).

    Example:
        >>> dense = torch.nn.functional.normalize(torch.randn(2, 8, 16, 16), dim=1)
        >>> criterion = SupervisedLoss(gamma=2.0)
        >>> criterion(dense, dense, torch.rand(2, 2) * 15, torch.rand(2, 2) * 15).shape
        torch.Size([])
    """
