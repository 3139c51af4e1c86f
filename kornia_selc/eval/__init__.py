"""Evaluation: HPatches-protocol matching accuracy, long-term drift and efficiency (paper Sec. VI-C, VI-D).

- :func:`evaluate_hpatches`: "FAST + X" MMA and recall at 1..10 px per split (Table I), on the real HPatches
  folder or the synthetic stand-in of :func:`kornia_selc.data.write_hpatches`.
- :func:`evaluate_drift`: per-frame error and surviving tracks over long synthetic low-quality sequences.
- :func:`benchmark_efficiency`: parameters, GFLOPs, CPU ms and FPS per resolution (Table II).
- :mod:`~kornia_selc.eval.metrics` (MMA, recall), :mod:`~kornia_selc.eval.methods` (the compared methods) and
  :mod:`~kornia_selc.eval.report` (markdown, JSON, plots).
"""

from __future__ import annotations

from .drift import DRIFT_METHODS, evaluate_drift, track_lk, track_selc
from .efficiency import (
    EFFICIENCY_METHODS,
    PAPER_PATCH_SIZES,
    RESOLUTIONS,
    benchmark_efficiency,
    count_flops,
    count_parameters,
    cpu_name,
    make_benchmark_pair,
)
from .hpatches import DEFAULT_METHODS, SPLIT_NAMES, describe_descriptor, evaluate_hpatches
from .methods import (
    KORNIA_FEATURES,
    METHOD_NAMES,
    FastConfig,
    KorniaDescriptorMethod,
    LKMethod,
    OpenCVDescriptorMethod,
    SELCMethod,
    build_methods,
    find_kornia_weights,
    load_kornia_feature,
)
from .metrics import DEFAULT_THRESHOLDS, MatchingAccuracy, matching_accuracy, points_in_image
from .report import (
    drift_table,
    efficiency_table,
    hpatches_table,
    plot_drift,
    plot_hpatches,
    rst_table,
    save_json,
    save_text,
)

__all__ = [
    "DEFAULT_METHODS",
    "DEFAULT_THRESHOLDS",
    "DRIFT_METHODS",
    "EFFICIENCY_METHODS",
    "KORNIA_FEATURES",
    "METHOD_NAMES",
    "PAPER_PATCH_SIZES",
    "RESOLUTIONS",
    "SPLIT_NAMES",
    "FastConfig",
    "KorniaDescriptorMethod",
    "LKMethod",
    "MatchingAccuracy",
    "OpenCVDescriptorMethod",
    "SELCMethod",
    "benchmark_efficiency",
    "build_methods",
    "count_flops",
    "count_parameters",
    "cpu_name",
    "describe_descriptor",
    "drift_table",
    "efficiency_table",
    "evaluate_drift",
    "evaluate_hpatches",
    "find_kornia_weights",
    "hpatches_table",
    "load_kornia_feature",
    "make_benchmark_pair",
    "matching_accuracy",
    "plot_drift",
    "plot_hpatches",
    "points_in_image",
    "rst_table",
    "save_json",
    "save_text",
    "track_lk",
    "track_selc",
]
