"""Tables (markdown) and survival curves (PNG) of the tracking benchmarks of :mod:`kornia_selc.eval.tracking`.

The functions take a *report*: ``{"conditions": {footage name: {"truth": evaluate_tracking(...),
"round_trip": evaluate_round_trip(...)}}, "labels": {method: label}}``, as ``benchmarks/tracking.py``
writes it; either protocol may be missing from a condition.
"""

from __future__ import annotations

import math
import os
from typing import Any, Callable, Iterator, Optional, Sequence, Union

from .._io import atomic_write

__all__ = ["plot_survival", "reasons_table", "round_trip_table", "truth_table"]

PathLike = Union[str, "os.PathLike[str]"]


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|---|---|" + "---:|" * (len(header) - 2)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def _pct(value: Optional[float]) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{100.0 * value:.1f} %"


def _px(value: Optional[float]) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.2f}"


def _label(report: dict[str, Any], method: str) -> str:
    return str(report.get("labels", {}).get(method, method))


def _row(report: dict[str, Any], footage: str, method: str, res: dict[str, Any], cells: list[str]) -> list[str]:
    """A table row: footage, method, started tracks, ``cells``, ms per frame."""
    tracks = str(res["metrics"]["num_tracks"])
    return [footage, _label(report, method), tracks, *cells, f"{float(res.get('ms_per_frame', math.nan)):.1f}"]


def _results(report: dict[str, Any], protocol: str) -> Iterator[tuple[str, str, dict[str, Any]]]:
    """``(footage, method, result)`` of every run of one protocol (``"truth"`` or ``"round_trip"``)."""
    for footage, condition in report["conditions"].items():
        for method, result in condition.get(protocol, {}).get("methods", {}).items():
            yield footage, method, result


_TRUTH_COLUMNS = (
    "footage|method|tracks|trackable at end|alive at end|recall@1|recall@3|precision@3|median error (px)|"
    "moving objects: tracks, alive, recall@3|lost while visible / hidden|ms/frame"
)
_ROUND_TRIP_COLUMNS = (
    "footage|method|tracks|alive after the round trip|back within 1 px|back within 3 px|"
    "median round-trip error of survivors (px)|ms/frame"
)


def _truth_cells(m: dict[str, Any]) -> list[str]:
    end, fg = m["end"], m.get("foreground")
    moving = "-" if not fg else f"{fg['num_tracks']}, {_pct(fg['alive'])}, {_pct(fg.get('recall@3'))}"
    shares = [_pct(end.get(k)) for k in ("trackable", "alive", "recall@1", "recall@3", "precision@3")]
    return [*shares, _px(end["median_error"]), moving, f"{m['lost_visible']} / {m['lost_hidden']}"]


def _round_trip_cells(m: dict[str, Any]) -> list[str]:
    return [*(_pct(m.get(k)) for k in ("alive", "recall@1", "recall@3")), _px(m["median_error"])]


def _table(report: dict[str, Any], protocol: str, columns: str, cells: Callable[[dict[str, Any]], list[str]]) -> str:
    rows = [_row(report, f, method, res, cells(res["metrics"])) for f, method, res in _results(report, protocol)]
    return _markdown(columns.split("|"), rows)


def truth_table(report: dict[str, Any]) -> str:
    """Truth-based figures at the last frame, per footage and method.

    Example:
        >>> m = {"num_tracks": 10, "lost_visible": 1, "lost_hidden": 2, "end": {"alive": 0.5, "trackable": 0.8,
        ...      "recall@1": 0.4, "recall@3": 0.5, "precision@3": 1.0, "median_error": 0.2}}
        >>> report = {"conditions": {"clean": {"truth": {"methods": {"lk": {"metrics": m, "ms_per_frame": 3.0}}}}}}
        >>> print(truth_table(report).splitlines()[2])
        | clean | lk | 10 | 80.0 % | 50.0 % | 40.0 % | 50.0 % | 100.0 % | 0.20 | - | 1 / 2 | 3.0 |
    """
    return _table(report, "truth", _TRUTH_COLUMNS, _truth_cells)


def round_trip_table(report: dict[str, Any]) -> str:
    """Round-trip figures (``0 .. K .. 0``), per footage and method.

    Example:
        >>> m = {"num_tracks": 4, "alive": 0.5, "recall@1": 0.25, "recall@3": 0.5, "median_error": 0.3}
        >>> report = {"conditions": {"low": {"round_trip": {"methods": {"lk": {"metrics": m, "ms_per_frame": 2}}}}}}
        >>> print(round_trip_table(report).splitlines()[2])
        | low | lk | 4 | 50.0 % | 25.0 % | 50.0 % | 0.30 | 2.0 |
    """
    return _table(report, "round_trip", _ROUND_TRIP_COLUMNS, _round_trip_cells)


def reasons_table(report: dict[str, Any]) -> str:
    """Why the tracks started on the first frame ended (truth-based runs), per footage and method.

    Shares of the started tracks; ``"-"`` where the tracker does not report reasons.

    Example:
        >>> m = {"num_tracks": 4, "reasons": {"BORDER": 1}, "end": {"alive": 0.75}}
        >>> report = {"conditions": {"clean": {"truth": {"methods": {"lk": {"metrics": m}}}}}}
        >>> print(reasons_table(report).splitlines()[2])
        | clean | lk | 75.0 % | 25.0 % |
    """
    names: list[str] = []
    for _, _, res in _results(report, "truth"):
        names += [n for n in res["metrics"]["reasons"] if n not in names]
    rows = []
    for footage, method, res in _results(report, "truth"):
        m = res["metrics"]
        n = max(int(m["num_tracks"]), 1)
        given = m["reasons"]
        cells = [_pct(given[r] / n) if r in given else ("-" if not given else _pct(0.0)) for r in names]
        rows.append([footage, _label(report, method), _pct(m["end"]["alive"]), *cells])
    return _markdown(["footage", "method", "alive at end", *names], rows)


def plot_survival(report: dict[str, Any], path: PathLike, title: Optional[str] = None) -> str:
    """Survival curves: share alive (solid) and recall@3 (dashed) against the frame, per footage; the share
    visible in every frame so far (dotted grey) is the most a tracker can keep. The round trip's survival is
    drawn below. Written atomically as PNG; returns the path."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    conditions = list(report["conditions"].items())
    protocols = [p for p in ("truth", "round_trip") if any(p in c for _, c in conditions)]
    fig, axes = plt.subplots(
        len(protocols), len(conditions), figsize=(4.6 * len(conditions), 3.4 * len(protocols)), squeeze=False
    )
    for col, (footage, condition) in enumerate(conditions):
        for row, protocol in enumerate(protocols):
            ax = axes[row][col]
            methods = condition.get(protocol, {}).get("methods", {})
            for k, (method, res) in enumerate(methods.items()):
                color = f"C{k % 10}"
                if protocol == "truth":
                    per_frame = res["metrics"]["per_frame"]
                    if k == 0:
                        trackable = [100 * v for v in per_frame["trackable"]]
                        ax.plot(trackable, ":", color="0.5", lw=1.2, label="visible so far (upper bound)")
                    ax.plot(
                        [100 * v for v in per_frame["alive"]],
                        "-",
                        color=color,
                        label=f"{_label(report, method)}: alive",
                    )
                    if "recall@3" in per_frame:
                        ax.plot([100 * v for v in per_frame["recall@3"]], "--", color=color, label="recall@3")
                else:
                    ax.plot(
                        [100 * v for v in res["metrics"]["survival"]], "-", color=color, label=_label(report, method)
                    )
            ax.set_ylim(0, 100)
            ax.grid(alpha=0.3)
            ax.set_xlabel("frame" if protocol == "truth" else "clip frame (0 .. K .. 0)")
            ax.set_ylabel("% of the tracks of frame 0")
            ax.set_title(f"{footage}: {'with truth' if protocol == 'truth' else 'round trip'}", fontsize=9)
            ax.legend(fontsize=7, loc="lower left")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=100))
    finally:
        plt.close(fig)
    return str(path)
