"""``kornia-selc bench``: the paper's efficiency table (Table II) on this machine's CPU.

Parameters, GFLOPs, CPU ms and FPS at 480p, 720p, 1080p and 2K for SELC (single patch and pyramid, end to end
and network alone), OpenCV LK and kornia's XFeat (randomly initialised: cost only). Writes ``bench.md`` and
``bench.json`` into ``--out`` and prints the table with the CPU and thread counts. ``--quick`` runs a tiny
configuration (480p, 32 keypoints, one timed run) that checks the pipeline in seconds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .eval import add_descriptor_arguments, apply_threads, load_descriptor

__all__ = ["register", "run"]


def _csv(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def register(subparsers: Any) -> None:
    """Add the ``bench`` sub-command."""
    from ..eval.efficiency import EFFICIENCY_METHODS, RESOLUTIONS

    parser = subparsers.add_parser(
        "bench",
        help="efficiency: params, GFLOPs, CPU ms and FPS per resolution (Table II)",
        description="Efficiency in the form of the paper's Table II, on this CPU: SELC single patch and "
        "pyramid (end to end and network alone), OpenCV LK, XFeat (random init, cost only).",
    )
    parser.add_argument(
        "--quick", action="store_true", help="tiny run: 480p, 32 keypoints, one timed run (seconds)"
    )
    parser.add_argument(
        "--resolutions",
        type=_csv,
        default=None,
        help=f"comma-separated from {','.join(RESOLUTIONS)} (default: all)",
    )
    parser.add_argument(
        "--methods",
        type=_csv,
        default=list(EFFICIENCY_METHODS),
        help=f"comma-separated from {','.join(EFFICIENCY_METHODS)} (default: all)",
    )
    parser.add_argument("--keypoints", type=int, default=None, help="keypoints per frame (default 500)")
    parser.add_argument("--repetitions", type=int, default=None, help="most timed runs per entry (default 5)")
    parser.add_argument(
        "--time-budget",
        type=float,
        default=10.0,
        help="seconds after which an entry stops repeating (default 10)",
    )
    parser.add_argument("--out", type=Path, default=Path("outputs/bench"), help="output folder")
    parser.add_argument("--quiet", action="store_true", help="no progress messages")
    add_descriptor_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and write ``bench.md`` and ``bench.json``."""
    from ..eval.efficiency import RESOLUTIONS, benchmark_efficiency
    from ..eval.report import efficiency_table, save_json, save_text

    apply_threads(args)
    descriptor, source = (None, None)
    if any(m.startswith("selc") for m in args.methods):
        descriptor, source = load_descriptor(args)
    resolutions = args.resolutions or (["480p"] if args.quick else list(RESOLUTIONS))
    keypoints = args.keypoints or (32 if args.quick else 500)
    repetitions = args.repetitions or (1 if args.quick else 5)

    def progress(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    results = benchmark_efficiency(
        descriptor,
        resolutions=resolutions,
        methods=args.methods,
        num_keypoints=keypoints,
        repetitions=repetitions,
        time_budget=args.time_budget,
        descriptor_source=source,
        progress=None if args.quiet else progress,
    )
    machine = results["machine"]
    head = (
        f"CPU: {machine['cpu']} ({machine['logical_cores']} logical cores), torch threads "
        f"{machine['torch_threads']}, OpenCV threads {machine['opencv_threads']}, load average "
        f"{', '.join(f'{v:.2f}' for v in machine['load_average']) or 'n/a'}; "
        f"{keypoints} keypoints per frame; descriptor: {results['descriptor']}"
    )
    table = efficiency_table(results)
    out = Path(args.out)
    save_text(f"{head}\n\n{table}\n", out / "bench.md")
    save_json(results, out / "bench.json")
    print(head)
    print(table)
    print(f"wrote {out / 'bench.md'}, {out / 'bench.json'}")
    return 0
