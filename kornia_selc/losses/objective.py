r"""The training objective of one batch: Eq. 14 (stage 1) or Eq. 14 + Eq. 18 (stage 2), from sample dicts."""

from __future__ import annotations

from typing import Any, Callable, Mapping, Optional

import torch
from torch import nn

from .._checks import check_tensor
from ..errors import ShapeError, ValueRangeError
from ..frames import to_channels
from ..patches import image_to_patch
from ._common import bind_settings, check_finite
from .consistency import check_self_supervised_args, self_supervised_loss
from .supervised import check_supervised_args, supervised_loss

__all__ = ["SELCLoss"]

PAIR_KEYS = ("patches_a", "patches_b", "centers_a", "centers_b", "points_a", "points_b")
SEQUENCE_KEYS = ("patches", "centers", "points")


def _check_keys(samples: object, keys: tuple[str, ...], name: str) -> Mapping[str, torch.Tensor]:
    if not isinstance(samples, Mapping):
        raise ShapeError(f"{name} must be a dict with keys {keys}, got {type(samples).__name__}")
    missing = [k for k in keys if k not in samples]
    if missing:
        raise ShapeError(f"{name} is missing {missing}; expected the keys {keys}")
    for k in keys:
        check_tensor(samples[k], f"{name}[{k!r}]")
        if k.startswith(("points", "centers")):
            check_finite(samples[k], f"{name}[{k!r}]")
    return samples


def _patches(x: torch.Tensor, name: str) -> torch.Tensor:
    if x.dim() != 5 or x.shape[-1] != x.shape[-2]:
        raise ShapeError(f"{name} must have shape (N,M,C,P,P), got {tuple(x.shape)}")
    return x


class SELCLoss(nn.Module):
    r"""SELC's training objective for one batch of samples from :mod:`kornia_selc.supervision`.

    Stage 1 is the supervised loss (Eq. 14) over every shifted patch pair of ``pairs`` (each of the
    :math:`M_1` copies ``(patches_a[:, i], patches_b[:, i])`` is one pair with known positions); stage 2
    adds the self-supervised loss (Eq. 18): the single consistency term over the :math:`M_1` copies of
    ``pairs`` and the multi-frame terms over the clips of ``sequences``:

    .. math::

        \mathcal{L} = \underbrace{\alpha \mathcal{L}_{rp} + \beta \mathcal{L}_{lpk} + \gamma \mathcal{L}_{hm}
        + \delta \mathcal{L}_{desc}}_{\text{Eq. 14}}
        + [\text{stage 2}]\ \underbrace{\epsilon \mathcal{L}_{srp} + \zeta \mathcal{L}_{mrp}
        + \eta \mathcal{L}_{mhm}}_{\text{Eq. 18}}

    All patches go through ``descriptor`` in one call when they share their size (one set of batch-norm
    statistics per batch). RGB patches are converted to gray for a one-channel descriptor.

    The settings are keyword arguments, those of :func:`supervised_loss` and :func:`self_supervised_loss`
    (``window`` and ``temperature`` serve both); each one's default is the function's.

    Args:
        stage: 1 (Eq. 14) or 2 (Eq. 14 + 18).
        alpha: weight of :math:`\mathcal{L}_{rp}` (paper: 1).
        beta: weight of :math:`\mathcal{L}_{lpk}` (0.5).
        gamma: weight of :math:`\mathcal{L}_{hm}` (1).
        delta: weight of :math:`\mathcal{L}_{desc}` (0.5).
        epsilon: weight of :math:`\mathcal{L}_{srp}` (1).
        zeta: weight of :math:`\mathcal{L}_{mrp}` (5).
        eta: weight of :math:`\mathcal{L}_{mhm}` (5).
        window: soft-argmax window of every position estimate (default 5, as the tracker).
        temperature: soft-argmax temperature (default 0.02, as the tracker).
        peaky_window: neighbourhood of :math:`\mathcal{L}_{lpk}`.
        peaky_temperature: :math:`t_{det}` of :math:`\mathcal{L}_{lpk}`.
        sigma: Gaussian of :math:`\mathcal{L}_{hm}` in pixels.
        normalized: keep the :math:`1/(2\pi\sigma^2)` factor of the heat map target.
        desc_temperature: softmax temperature of :math:`\mathcal{L}_{desc}`.
        dist_th: mis-track threshold of the consistency terms, image pixels.
        mse_th: MSE threshold of :math:`\mathcal{L}_{mhm}` (``None``: none).

    Returns:
        from ``forward(descriptor, pairs, sequences=None)``: a dict with ``loss`` (the total, with
        gradient) and, detached for logging, ``sup`` and its terms ``rp``, ``lpk``, ``hm``, ``desc``; in
        stage 2 also ``self``, ``srp``, ``mrp``, ``mhm`` and the shares of pairs the thresholds kept,
        ``srp_kept``, ``mrp_kept``, ``mhm_kept``.

    Example:
        >>> from kornia_selc.supervision import make_pair_samples, make_sequence_samples
        >>> frames = torch.rand(3, 1, 64, 64)
        >>> pts = torch.tensor([[30.0, 30.0], [20.0, 40.0]])
        >>> pairs = make_pair_samples(frames[0], frames[1], pts, pts, patch_size=16, max_offset=3.0)
        >>> clips = make_sequence_samples(frames, pts.expand(3, 2, 2), torch.ones(3, 2, dtype=torch.bool),
        ...                               patch_size=16, max_offset=3.0)
        >>> out = SELCLoss(stage=2)(SELCDescriptor(), pairs, clips)
        >>> out["loss"].backward()
        >>> sorted(out)[:6]
        ['desc', 'hm', 'loss', 'lpk', 'mhm', 'mhm_kept']
    """

    def __init__(self, stage: int = 1, **settings: Any) -> None:
        super().__init__()
        if isinstance(stage, bool) or not isinstance(stage, int) or stage not in (1, 2):
            raise ValueRangeError(f"stage must be 1 (Eq. 14) or 2 (Eq. 14 + 18), got {stage!r}")
        outputs = ("reduction", "return_terms")
        sup_names = set(bind_settings(supervised_loss, {}, outputs))
        self_names = set(bind_settings(self_supervised_loss, {}, (*outputs, "scale")))
        unknown = sorted(set(settings) - sup_names - self_names)
        if unknown:
            raise TypeError(f"SELCLoss has no setting {', '.join(unknown)}")
        self.stage = stage
        # window and temperature (the soft-argmax read-out) are shared by both objectives
        self.supervised = bind_settings(supervised_loss, {k: v for k, v in settings.items() if k in sup_names}, outputs)
        self.self_supervised = bind_settings(
            self_supervised_loss, {k: v for k, v in settings.items() if k in self_names}, (*outputs, "scale")
        )
        check_supervised_args(**self.supervised)
        check_self_supervised_args(**self.self_supervised, scale=1.0)

    @staticmethod
    def _describe(descriptor: Callable[[torch.Tensor], torch.Tensor], stacks: list[torch.Tensor]) -> list[torch.Tensor]:
        """Dense maps of ``(N,M,C,P,P)`` stacks, in one descriptor call when they share ``(C,P,P)``."""
        channels = getattr(descriptor, "in_channels", None)
        flat = [to_channels(s.flatten(0, 1), channels, "patches") for s in stacks]
        if len({f.shape[1:] for f in flat}) == 1:
            dense = descriptor(torch.cat(flat, dim=0)).split([f.shape[0] for f in flat], dim=0)
        else:
            dense = tuple(descriptor(f) for f in flat)
        return [d.reshape(*s.shape[:2], *d.shape[1:]) for d, s in zip(dense, stacks)]

    def forward(
        self,
        descriptor: Callable[[torch.Tensor], torch.Tensor],
        pairs: Mapping[str, torch.Tensor],
        sequences: Optional[Mapping[str, torch.Tensor]] = None,
    ) -> dict[str, torch.Tensor]:
        pairs = _check_keys(pairs, PAIR_KEYS, "pairs")
        patches_a = _patches(pairs["patches_a"], "pairs['patches_a']")
        patches_b = _patches(pairs["patches_b"], "pairs['patches_b']")
        stacks = [patches_a, patches_b]
        if self.stage == 2:
            if sequences is None:
                raise ValueRangeError("stage 2 needs the clip samples: pass sequences=make_sequence_samples(...)")
            sequences = _check_keys(sequences, SEQUENCE_KEYS, "sequences")
            stacks.append(_patches(sequences["patches"], "sequences['patches']"))
        dense = self._describe(descriptor, stacks)
        dense_a, dense_b = dense[0], dense[1]
        pa = image_to_patch(pairs["points_a"][:, None], pairs["centers_a"], patches_a.shape[-1])
        pb = image_to_patch(pairs["points_b"][:, None], pairs["centers_b"], patches_b.shape[-1])
        sup, terms = supervised_loss(
            dense_a.flatten(0, 1), dense_b.flatten(0, 1), pa.flatten(0, 1), pb.flatten(0, 1), **self.supervised,
            return_terms=True,
        )  # fmt: skip
        out = {"loss": sup, "sup": sup.detach(), **{k: v.detach() for k, v in terms.items()}}
        if self.stage == 2 and sequences is not None:
            p_seq = sequences["patches"].shape[-1]
            first = image_to_patch(sequences["points"][:, 0], sequences["centers"][:, 0], p_seq)
            self_loss, self_terms = self_supervised_loss(
                dense_a, dense_b, pa, pb, pairs["centers_a"], pairs["centers_b"], dense[2], first,
                **self.self_supervised, return_terms=True,
            )  # fmt: skip
            out["loss"] = sup + self_loss
            out["self"] = self_loss.detach()
            out.update({k: v.detach() for k, v in self_terms.items()})
        return out

    def extra_repr(self) -> str:
        weights = {k: v for k, v in {**self.supervised, **self.self_supervised}.items() if k in _WEIGHTS}
        return f"stage={self.stage}, " + ", ".join(f"{k}={v}" for k, v in weights.items())


_WEIGHTS = ("alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta")
