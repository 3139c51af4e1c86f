"""The multi-frame tracker: :class:`SELCTracker`, its config, track table, acceptance parts and re-detection.

- :mod:`~kornia_selc.tracker.config`: :class:`TrackerConfig` (every setting, presets) and its nested
  :class:`AcceptanceConfig` (the acceptance parts' settings), :class:`LKPassConfig` (the Lucas-Kanade pass).
- :mod:`~kornia_selc.tracker.output`: :class:`TrackerOutput`, :class:`TrackStatus`, :class:`LossReason`.
- :mod:`~kornia_selc.tracker.table`: :class:`TrackTable`, the per-track state.
- :mod:`~kornia_selc.tracker.acceptance`: the acceptance parts (:class:`~.acceptance.JumpCheck`,
  :class:`~.acceptance.AnchorCheck`, :class:`~.acceptance.LocalMotionCheck`, :class:`~.acceptance.RansacCheck`).
- :mod:`~kornia_selc.tracker.redetect`: :class:`Redetector` (adaptive FAST or Shi-Tomasi refill),
  :func:`default_min_distance`.
- :mod:`~kornia_selc.tracker.tracker`: :class:`SELCTracker`.
"""

from __future__ import annotations

from ..pyramid import auto_window_size as default_window_size
from .acceptance import FrameMatches, default_acceptance
from .config import AcceptanceConfig, LKPassConfig, TrackerConfig
from .output import LossReason, TrackerOutput, TrackStatus
from .redetect import Redetector, default_min_distance
from .table import TrackTable
from .tracker import SELCTracker

__all__ = [
    "AcceptanceConfig",
    "LKPassConfig",
    "FrameMatches",
    "LossReason",
    "Redetector",
    "SELCTracker",
    "TrackStatus",
    "TrackTable",
    "TrackerConfig",
    "TrackerOutput",
    "default_acceptance",
    "default_min_distance",
    "default_window_size",
]
