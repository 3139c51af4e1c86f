"""``kornia-selc bench``: the paper's efficiency table (Table II) on this machine's CPU.

Parameters, GFLOPs, CPU ms and FPS at 480p, 720p, 1080p and 2K for SELC (single patch and pyramid, end to end
and network alone), OpenCV LK and kornia's XFeat (randomly initialised: cost only). Writes ``bench.md`` and
``bench.json`` into ``--out`` (default ``selc_outputs/bench``) and prints the table with the CPU and thread
counts. ``--quick`` runs a tiny configuration (480p, 32 keypoints, one timed run) that checks the pipeline in
seconds.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ._common import (
    add_command,
    add_names_argument,
    add_report_arguments,
    benchmark_kwargs,
    positive_float,
    positive_int,
    selc_descriptor,
    write_report,
)

__all__ = ["register", "run"]

#: The command's line in ``kornia-selc --help`` and its own help text.
SUMMARY = "efficiency: params, GFLOPs, CPU ms and FPS per resolution (Table II)"
DETAILS = (
    "Efficiency in the form of the paper's Table II, on this CPU: SELC single patch and "
    "pyramid (end to end and network alone), OpenCV LK, XFeat (random init, cost only)."
)


def register(subparsers: Any) -> None:
    """Add the ``bench`` sub-command."""
    from ..eval.efficiency import EFFICIENCY_METHODS, RESOLUTIONS

    parser = add_command(subparsers, "bench", None, SUMMARY, DETAILS)
    parser.add_argument("--quick", action="store_true", help="tiny run: 480p, 32 keypoints, one timed run (seconds)")
    add_names_argument(parser, "--resolutions", list(RESOLUTIONS), None)
    add_names_argument(parser, "--methods", EFFICIENCY_METHODS, EFFICIENCY_METHODS)
    parser.add_argument("--keypoints", type=positive_int, default=None, help="keypoints per frame (default 500)")
    parser.add_argument("--repetitions", type=positive_int, default=None, help="most timed runs per entry (default 5)")
    parser.add_argument(
        "--time-budget",
        type=positive_float,
        default=10.0,
        help="seconds after which an entry stops repeating (default 10)",
    )
    add_report_arguments(parser, "bench", run)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and write ``bench.md`` and ``bench.json``."""
    from ..eval.efficiency import RESOLUTIONS, benchmark_efficiency
    from ..eval.report import efficiency_table

    descriptor, source = selc_descriptor(args, "bench")
    resolutions = args.resolutions or (["480p"] if args.quick else list(RESOLUTIONS))
    keypoints = args.keypoints or (32 if args.quick else 500)
    repetitions = args.repetitions or (1 if args.quick else 5)
    kwargs = benchmark_kwargs(args, source, "methods", "time_budget")
    results = benchmark_efficiency(
        descriptor, resolutions=resolutions, num_keypoints=keypoints, repetitions=repetitions, **kwargs
    )
    machine = results["machine"]
    head = (
        f"CPU: {machine['cpu']} ({machine['logical_cores']} logical cores), torch threads "
        f"{machine['torch_threads']}, OpenCV threads {machine['opencv_threads']}, load average "
        f"{', '.join(f'{v:.2f}' for v in machine['load_average']) or 'n/a'}; "
        f"{keypoints} keypoints per frame; descriptor: {results['descriptor']}"
    )
    write_report(Path(args.out), "bench", head, efficiency_table(results), results)
    return 0
