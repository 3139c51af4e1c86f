"""The verdict on a match: the reason code of the first check it fails, one function for every matcher.

:func:`match_verdict` is the acceptance of one match on its own evidence (texture, peak similarity, mutual
check, peak inside the trusted area, inside the image). :func:`~kornia_selc.local_match` keeps the matches
whose verdict is ``NONE``; :class:`~kornia_selc.SELCTracker` reports the verdict of a failed match as the
:class:`LossReason` of its ``MISSING`` or ``LOST`` row, and its acceptance parts
(:mod:`kornia_selc.tracker.acceptance`) add the reasons that look beyond one match.
"""

from __future__ import annotations

import enum
from typing import Optional

import torch

from .config import MatchConfig

__all__ = ["LossReason", "match_verdict"]


class LossReason(enum.IntEnum):
    """Why a track ended (:attr:`TrackerOutput.reason` of its ``LOST`` row) or went missing (its ``MISSING``
    row); ``NONE`` for the ``TRACKED`` and ``NEW`` rows.

    The first failing check names the reason, in the order of :meth:`SELCTracker.update
    <kornia_selc.SELCTracker.update>`.
    """

    #: the row is alive.
    NONE = 0
    #: the target patch (or the track's own patch) has no texture: a black, saturated or flat frame.
    TEXTURELESS = 1
    #: the peak similarity stayed below ``min_confidence`` on every search level tried.
    LOW_CONFIDENCE = 2
    #: the match did not come back to the track when matched back (``mutual_threshold``).
    MUTUAL_CHECK = 3
    #: the peak lay on the border of the search patch on every level tried: out of reach.
    OUT_OF_REACH = 4
    #: the match moved farther from the track than the motion prediction allows (``max_jump``).
    JUMP = 5
    #: the anchor (the track's first descriptor) is found elsewhere: the track drifted.
    ANCHOR_DRIFT = 6
    #: the motion disagrees with the track's neighbours or with the frame's epipolar geometry.
    GEOMETRY = 7
    #: the track left the image (or came closer than ``border`` pixels to its edge).
    BORDER = 8


def match_verdict(
    config: MatchConfig,
    confidence: torch.Tensor,
    trusted: torch.Tensor,
    inside: torch.Tensor,
    texture: Optional[torch.Tensor] = None,
    mutual_error: Optional[torch.Tensor] = None,
    consistent: Optional[torch.Tensor] = None,
) -> torch.Tensor:
    """Reason codes of matches (``NONE`` where every check passes; otherwise the first failing check's).

    The checks, in order: ``texture`` at least ``config.min_texture`` (``TEXTURELESS``), ``confidence`` at
    least ``config.min_confidence`` (``LOW_CONFIDENCE``), ``mutual_error`` at most ``config.mutual_threshold``
    and every coarser level ``consistent`` (``MUTUAL_CHECK``), a ``trusted`` peak (``OUT_OF_REACH``), and the
    match ``inside`` the image (``BORDER``). A NaN value fails its check; a check whose input is ``None`` is
    not made.

    Args:
        config: the thresholds.
        confidence: peak similarity :math:`(...)`.
        trusted: the peak lies inside its patch's trusted area :math:`(...)` bool.
        inside: the match (and its source) lie inside the images :math:`(...)` bool.
        texture: the smaller standard deviation of the patches' intensities :math:`(...)`, or ``None``.
        mutual_error: distance in image pixels between the back-match and the source :math:`(...)`, or ``None``.
        consistent: the back-matches of the coarse levels landed near the source :math:`(...)` bool, or ``None``.

    Returns:
        :class:`LossReason` values :math:`(...)` uint8.

    Example:
        >>> cfg = MatchConfig()
        >>> codes = match_verdict(cfg, torch.tensor([0.99, 0.2, 0.99]), torch.tensor([True, True, False]),
        ...                       torch.tensor([True, True, True]))
        >>> [LossReason(int(c)).name for c in codes]
        ['NONE', 'LOW_CONFIDENCE', 'OUT_OF_REACH']
    """
    checks: list[tuple[torch.Tensor, LossReason]] = []
    if texture is not None:
        checks.append((~(texture >= config.min_texture), LossReason.TEXTURELESS))
    checks.append((~(confidence >= config.min_confidence), LossReason.LOW_CONFIDENCE))
    if mutual_error is not None or consistent is not None:
        failed = torch.zeros_like(trusted)
        if mutual_error is not None:
            failed = failed | ~(mutual_error <= config.mutual_threshold)
        if consistent is not None:
            failed = failed | ~consistent
        checks.append((failed, LossReason.MUTUAL_CHECK))
    checks.append((~trusted, LossReason.OUT_OF_REACH))
    checks.append((~inside, LossReason.BORDER))
    reason = torch.zeros(trusted.shape, dtype=torch.uint8, device=trusted.device)
    for failed, code in reversed(checks):  # the first failing check names the reason
        reason.masked_fill_(failed, int(code))
    return reason
