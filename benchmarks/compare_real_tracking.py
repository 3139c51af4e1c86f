"""Side by side: several runs of ``benchmarks/real_tracking.py`` (other weights, other tracker settings).

Each run is a results JSON of ``real_tracking.py`` (``--weights``, ``--tracker``); the table has one row per
footage and method that the first run holds, and per run the share of the tracks alive at the end and the
share back within 3 px (recall@3; on the ``carphone_distorted`` comparison: within 3 px of LK on the pristine
twin), in percent. A tracker that keeps tracks alive without finding them again raises the first figure, not
the second. Writes ``<name>.md`` and ``<name>_table.rst`` to ``--out``.

    python benchmarks/compare_real_tracking.py \\
        shipped=benchmarks/results/real_tracking_presets_onnxruntime.json \\
        "shipped, 16 px=benchmarks/results/real_tracking_patch16_shipped.json" \\
        --methods selc,selc-lk-first --name real_tracking_patch16
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Optional

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hpatches_synthetic import RESULTS  # noqa: E402

from kornia_selc.eval.report import markdown_table, rst_table, save_text  # noqa: E402


def load_run(path: Path) -> dict[str, Any]:
    """The ``results`` of a ``real_tracking.py`` JSON (footage -> its methods' metrics)."""
    if not Path(path).is_file():
        raise SystemExit(f"no results file {path}")
    data = json.loads(Path(path).read_text())
    if not isinstance(data, dict) or data.get("benchmark") != "real_tracking" or "results" not in data:
        raise SystemExit(f"{path} is not a results file of benchmarks/real_tracking.py")
    return data["results"]


def compare(runs: dict[str, dict[str, Any]], methods: Optional[list[str]] = None) -> list[list[str]]:
    """Rows ``[footage, method, alive / recall@3 of each run]`` ("-" where a run lacks the row)."""
    first = next(iter(runs.values()))
    rows = []
    for footage, entry in first.items():
        for method in entry["methods"]:
            if methods is not None and method not in methods:
                continue
            cells = [footage, method]
            for results in runs.values():
                found = results.get(footage, {}).get("methods", {}).get(method)
                if found is None:
                    cells.append("-")
                    continue
                m = found["metrics"]
                cells.append(f"{100 * m['alive']:.1f} / {100 * m['recall@3']:.1f}")
            rows.append(cells)
    return rows


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", metavar="LABEL=PATH", help="a label and a real_tracking.py JSON")
    parser.add_argument("--methods", default=None, help="methods to keep (default: every one of the first run)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--name", default="real_tracking_compared")
    args = parser.parse_args(argv)
    runs: dict[str, dict[str, Any]] = {}
    for item in args.runs:
        label, sep, path = item.rpartition("=")  # a label may hold "=" (a setting), a path does not
        if not sep or not label:
            raise SystemExit(f"runs are LABEL=PATH, got {item!r}")
        runs[label] = load_run(Path(path))
    methods = None if args.methods is None else [m for m in args.methods.split(",") if m]
    header = ["footage", "method", *(f"{label}: alive / R@3 %" for label in runs)]
    table = markdown_table(header, compare(runs, methods))
    print(table)
    save_text(table + "\n", args.out / f"{args.name}.md")
    save_text(rst_table(table), args.out / f"{args.name}_table.rst")
    print(f"wrote {args.out / args.name}.md and {args.name}_table.rst")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
