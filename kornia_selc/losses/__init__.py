r"""Losses of SELC (paper Sec. III-C and III-D): functions and :class:`torch.nn.Module` wrappers.

Supervised terms (Eq. 2-14) train from pseudo ground-truth pairs; consistency terms (Eq. 15-18) need no
ground truth. :class:`SELCLoss` combines them for one batch of samples from :mod:`kornia_selc.supervision`.
The losses of :mod:`~kornia_selc.losses.matchers` train kornia's matchers (LoFTR-style dicts, LightGlue's
``log_assignment``) from the same label-free targets.
"""

from __future__ import annotations

from .consistency import (
    MultiConsistencyLoss,
    MultiHeatmapConsistencyLoss,
    SelfSupervisedLoss,
    SingleConsistencyLoss,
    multi_consistency_loss,
    multi_heatmap_consistency_loss,
    self_supervised_loss,
    single_consistency_loss,
)
from .matchers import (
    AssignmentNLLLoss,
    ChainConsistencyLoss,
    MatchReprojectionLoss,
    TrackConsistencyLoss,
    assignment_nll_loss,
    chain_consistency_loss,
    match_reprojection_loss,
    track_consistency_loss,
)
from .objective import SELCLoss
from .supervised import (
    DenseDescriptorLoss,
    HeatmapLoss,
    LocalPeakyLoss,
    ReprojectionLoss,
    SupervisedLoss,
    dense_descriptor_loss,
    heatmap_loss,
    local_peaky_loss,
    reprojection_loss,
    supervised_loss,
)

__all__ = [
    "AssignmentNLLLoss",
    "ChainConsistencyLoss",
    "DenseDescriptorLoss",
    "HeatmapLoss",
    "LocalPeakyLoss",
    "MatchReprojectionLoss",
    "MultiConsistencyLoss",
    "MultiHeatmapConsistencyLoss",
    "ReprojectionLoss",
    "SELCLoss",
    "SelfSupervisedLoss",
    "SingleConsistencyLoss",
    "SupervisedLoss",
    "TrackConsistencyLoss",
    "assignment_nll_loss",
    "chain_consistency_loss",
    "dense_descriptor_loss",
    "heatmap_loss",
    "local_peaky_loss",
    "match_reprojection_loss",
    "multi_consistency_loss",
    "multi_heatmap_consistency_loss",
    "reprojection_loss",
    "self_supervised_loss",
    "single_consistency_loss",
    "supervised_loss",
    "track_consistency_loss",
]
