"""Reports of the evaluation results: markdown tables in the paper's form, JSON files and plots (PNG).

Every writer is atomic (:mod:`kornia_selc._io`). Plots use matplotlib's ``Agg`` backend, so they work without
a display.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Callable, Optional, Sequence, TypeVar, Union

from .._checks import check_number, check_path
from .._io import atomic_write, atomic_write_text
from ..errors import DTypeError, ValueRangeError

__all__ = [
    "drift_table",
    "efficiency_table",
    "hpatches_table",
    "markdown_table",
    "plot_drift",
    "plot_hpatches",
    "rst_table",
    "save_json",
    "save_text",
]

PathLike = Union[str, "os.PathLike[str]"]

_SPLIT_TITLES = {"i": "Illumination", "v": "Viewpoint", "l": "Low quality", "other": "Other", "all": "All"}


def _check_results(results: object, *keys: str) -> dict[str, Any]:
    """Check the top level of an evaluation's results dict: a dict with ``methods`` (a dict) and ``keys``."""
    if not isinstance(results, dict):
        raise DTypeError(f"results must be the dict an evaluation returns, got {type(results).__name__}")
    missing = [k for k in ("methods", *keys) if k not in results]
    if missing:
        raise ValueRangeError(f"results lacks {', '.join(missing)}; pass the dict an evaluation returns")
    if not isinstance(results["methods"], dict):
        raise DTypeError(f"results['methods'] must be a dict, got {type(results['methods']).__name__}")
    return results


def _check_strings(value: object, name: str) -> list[str]:
    """Check a list or tuple of ``str``."""
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise DTypeError(f"{name} must be a list or tuple of str, got {value!r:.80}")
    return list(value)


def _check_numbers(value: object, name: str, integer: bool = False) -> list[float]:
    """Check a list or tuple of finite numbers (ints with ``integer``)."""
    if isinstance(value, range):
        value = list(value)
    if not isinstance(value, (list, tuple)):
        raise DTypeError(f"{name} must be a list or tuple of numbers, got {type(value).__name__}")
    for k, v in enumerate(value):
        check_number(v, f"{name}[{k}]", integer)
    return list(value)


def _check_title(title: object) -> None:
    if title is not None and not isinstance(title, str):
        raise DTypeError(f"title must be None or a str, got {type(title).__name__}")


_T = TypeVar("_T")


def _read_results(read: Callable[..., _T], *args: Any) -> _T:
    """``read(*args)``; a results dict laid out otherwise than an evaluation returns it raises
    :class:`~kornia_selc.errors.ValueRangeError` instead of the ``KeyError`` / ``TypeError`` deep inside."""
    try:
        return read(*args)
    except (KeyError, TypeError, AttributeError, IndexError) as exc:
        raise ValueRangeError(
            f"results is not laid out as an evaluation returns it ({type(exc).__name__}: {exc})"
        ) from None


def _clean(obj: Any) -> Any:
    """JSON-safe copy: NaN / inf become ``None``, tuples become lists, paths become strings."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


def save_text(text: str, path: PathLike) -> Path:
    """Write ``text`` to ``path`` atomically (parent folders are created); returns the path."""
    if not isinstance(text, str):
        raise DTypeError(f"text must be a str, got {type(text).__name__}")
    return atomic_write_text(check_path(path, "path"), text)


def save_json(obj: Any, path: PathLike) -> Path:
    """Write ``obj`` as indented JSON atomically; NaN and infinities are written as ``null``.

    Example:
        >>> import json, tempfile, os
        >>> path = save_json({"mma": [0.5, float("nan")]}, os.path.join(tempfile.mkdtemp(), "r.json"))
        >>> json.loads(path.read_text())
        {'mma': [0.5, None]}
    """
    target = check_path(path, "path")
    try:
        text = json.dumps(_clean(obj), indent=2, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise DTypeError(f"obj must hold only dicts, lists, str, numbers, bools and None: {exc}") from None
    return save_text(text + "\n", target)


def _pct(value: Optional[float]) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{100.0 * value:.2f}"


def _num(value: Optional[float], digits: int = 2) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f}"


def _index(thresholds: Sequence[float], t: float) -> Optional[int]:
    for i, v in enumerate(thresholds):
        if abs(float(v) - float(t)) < 1e-9:
            return i
    return None


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], align: Optional[Sequence[str]] = None) -> str:
    align = align or ["---"] + ["---:"] * (len(header) - 1)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A markdown table: first column left-aligned, the others right-aligned (:func:`rst_table` converts it).

    Example:
        >>> print(markdown_table(["method", "ms"], [["lk", "2.0"]]))
        | method | ms |
        |---|---:|
        | lk | 2.0 |
    """
    header = _check_strings(header, "header")
    if not isinstance(rows, (list, tuple)):
        raise DTypeError(f"rows must be a list or tuple of rows, got {type(rows).__name__}")
    rows = [_check_strings(row, f"rows[{k}]") for k, row in enumerate(rows)]
    return _table(header, rows)


def hpatches_table(
    results: dict[str, Any],
    mma_thresholds: Sequence[float] = (1, 3, 5),
    recall_threshold: float = 3,
    splits: Optional[Sequence[str]] = None,
) -> str:
    """Markdown table in the form of the paper's Table I: MMA (%) at 1/3/5 px per split, plus recall (%).

    Args:
        results: the dict returned by :func:`~kornia_selc.eval.evaluate_hpatches`.
        mma_thresholds: MMA columns per split.
        recall_threshold: the recall column per split.
        splits: splits to show (default: every evaluated split but ``"all"`` when there are several).

    Example:
        >>> res = {"splits": ["i", "all"], "methods": {"lk": {"label": "FAST + LK", "ms_per_pair": 3.0,
        ...        "splits": {"i": {"thresholds": [1, 3, 5], "mma": [0.5, 0.75, 1.0],
        ...                         "recall": [0.25, 0.5, 0.5], "mean_returned": 10.0,
        ...                         "mean_keypoints": 20.0}}}}}
        >>> print(hpatches_table(res))
        | Method | Illumination MMA@1 | MMA@3 | MMA@5 | R@3 | returned | ms/pair |
        |---|---:|---:|---:|---:|---:|---:|
        | FAST + LK | 50.00 | 75.00 | 100.00 | 50.00 | 10/20 | 3.0 |
    """
    _check_results(results, "splits")
    mma_thresholds = _check_numbers(mma_thresholds, "mma_thresholds")
    check_number(recall_threshold, "recall_threshold")
    if splits is not None:
        splits = _check_strings(splits, "splits")
    return _read_results(_hpatches_table, results, mma_thresholds, recall_threshold, splits)


def _hpatches_table(
    results: dict[str, Any], mma_thresholds: Sequence[float], recall_threshold: float, splits: Optional[Sequence[str]]
) -> str:
    if splits is None:
        splits = [s for s in results["splits"] if s != "all"] or ["all"]
    header = ["Method"]
    for s in splits:
        title = _SPLIT_TITLES.get(s, s)
        cols = [f"MMA@{int(t) if float(t).is_integer() else t}" for t in mma_thresholds]
        cols[0] = f"{title} {cols[0]}"
        header += cols + [f"R@{int(recall_threshold) if float(recall_threshold).is_integer() else recall_threshold}"]
    header += ["returned", "ms/pair"]
    rows = []
    for res in results["methods"].values():
        row = [str(res["label"])]
        for s in splits:
            summary = res["splits"].get(s)
            if summary is None:
                row += ["-"] * (len(mma_thresholds) + 1)
                continue
            ts = summary["thresholds"]
            for t in mma_thresholds:
                i = _index(ts, t)
                row.append(_pct(summary["mma"][i]) if i is not None else "-")
            i = _index(ts, recall_threshold)
            row.append(_pct(summary["recall"][i]) if i is not None else "-")
        overall = res["splits"].get("all") or next(iter(res["splits"].values()), None)
        if overall is None:
            row.append("-")
        else:
            row.append(f"{_num(overall['mean_returned'], 0)}/{_num(overall['mean_keypoints'], 0)}")
        row.append(_num(res.get("ms_per_pair"), 1))
        rows.append(row)
    return _table(header, rows)


def rst_table(markdown: str, title: Optional[str] = None) -> str:
    """Turn a markdown pipe table (as written by the ``*_table`` functions) into an RST ``list-table``.

    ``*`` and ``@`` are escaped: docutils would read ``MMA@3`` as an e-mail address and link it.

    Example:
        >>> print(rst_table("| a | MMA@3 |\\n|---|---:|\\n| x | 1 |"))
        .. list-table::
           :header-rows: 1
        <BLANKLINE>
           * - a
             - MMA\\@3
           * - x
             - 1
        <BLANKLINE>
    """
    if not isinstance(markdown, str):
        raise DTypeError(f"markdown must be a str, got {type(markdown).__name__}")
    _check_title(title)
    rows = []
    for line in markdown.strip().splitlines():
        line = line.strip()
        if not line.startswith("|"):
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if all(set(c) <= set("-: ") and c for c in cells):
            continue  # the alignment row
        rows.append([c.replace("*", "\\*").replace("@", "\\@") if c != "-" else "\\-" for c in cells])
    head = ".. list-table::" + (f" {title}" if title else "")
    out = [head, "   :header-rows: 1", ""]
    for row in rows:
        out.append(f"   * - {row[0] or ' '}")
        out += [f"     - {c or ' '}" for c in row[1:]]
    return "\n".join(out) + "\n"


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _ticker() -> Any:
    import matplotlib.ticker

    return matplotlib.ticker


def _finish_figure(fig: Any, handles_from: Any, path: PathLike, title: Optional[str], ncol: int, plt: Any) -> Path:
    """Put the legend of ``handles_from``'s lines under the panels and the title above them, write the PNG
    atomically and close the figure."""
    try:
        handles, labels = handles_from.get_legend_handles_labels()
        fig.legend(
            handles,
            labels,
            fontsize=8,
            loc="upper center",
            ncol=min(ncol, max(1, len(labels))),
            bbox_to_anchor=(0.5, 0.0),
            frameon=False,
        )
        if title:
            fig.suptitle(title, fontsize=9, y=1.03)
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight"))
    finally:
        plt.close(fig)


def plot_hpatches(results: dict[str, Any], path: PathLike, title: Optional[str] = None) -> Path:
    """MMA (solid) and recall (dashed) against the pixel threshold, one panel per split; written as PNG."""
    _check_results(results, "splits")
    target = check_path(path, "path")
    _check_title(title)
    return _read_results(_plot_hpatches, results, target, title)


def _plot_hpatches(results: dict[str, Any], path: Path, title: Optional[str]) -> Path:
    plt = _pyplot()
    splits = [s for s in results["splits"] if s != "all"] or ["all"]
    if len(splits) > 1:
        splits = [*splits, "all"]
    fig, axes = plt.subplots(1, len(splits), figsize=(4.2 * len(splits), 3.6), squeeze=False, sharey=True)
    for ax, s in zip(axes[0], splits):
        for k, res in enumerate(results["methods"].values()):
            summary = res["splits"].get(s)
            if summary is None:
                continue
            color = f"C{k % 10}"
            mma = [float("nan") if v is None else 100 * v for v in summary["mma"]]
            rec = [float("nan") if v is None else 100 * v for v in summary["recall"]]
            ax.plot(summary["thresholds"], mma, "-o", color=color, ms=3, label=res["label"])
            ax.plot(summary["thresholds"], rec, "--", color=color, lw=1)
        ax.set_title(_SPLIT_TITLES.get(s, s))
        ax.set_xlabel("threshold (px)")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("MMA % (solid), recall % (dashed)")
    return _finish_figure(fig, axes[0][0], path, title, 3, plt)


def drift_table(results: dict[str, Any], frames: Optional[Sequence[int]] = None) -> str:
    """Markdown table of long-term drift: mean error (px), share within 1 px and survival at given frames.

    Example:
        >>> res = {"summary_frames": [10], "methods": {"lk": {"label": "LK", "ms_per_frame": 2.0,
        ...        "summary": {"10": {"mean_error": 0.5, "within_1px": 0.9, "survival": 0.8}}}}}
        >>> print(drift_table(res))
        | Method | err@10 (px) | <1px@10 | alive@10 | ms/frame |
        |---|---:|---:|---:|---:|
        | LK | 0.50 | 90.0% | 80.0% | 2.0 |
    """
    _check_results(results, *(() if frames is not None else ("summary_frames",)))
    chosen = _check_numbers(frames if frames is not None else results["summary_frames"], "frames", integer=True)
    return _read_results(_drift_table, results, [int(f) for f in chosen])


def _drift_table(results: dict[str, Any], frames: list[int]) -> str:
    header = ["Method"]
    for f in frames:
        header += [f"err@{f} (px)", f"<1px@{f}", f"alive@{f}"]
    header.append("ms/frame")
    rows = []
    for res in results["methods"].values():
        row = [str(res["label"])]
        for f in frames:
            s = res["summary"].get(str(f))
            if s is None:
                row += ["-", "-", "-"]
                continue
            within = s["within_1px"]
            survival = s["survival"]
            row += [
                _num(s["mean_error"]),
                "-" if within is None or not math.isfinite(within) else f"{100 * within:.1f}%",
                "-" if survival is None or not math.isfinite(survival) else f"{100 * survival:.1f}%",
            ]
        row.append(_num(res.get("ms_per_frame"), 1))
        rows.append(row)
    return _table(header, rows)


def plot_drift(results: dict[str, Any], path: PathLike, title: Optional[str] = None) -> Path:
    """Mean error of the surviving tracks and the share of surviving tracks against the frame index (PNG); each
    method keeps its colour whichever methods are shown."""
    _check_results(results)
    target = check_path(path, "path")
    _check_title(title)
    return _read_results(_plot_drift, results, target, title)


def _plot_drift(results: dict[str, Any], path: Path, title: Optional[str]) -> Path:
    from .drift import DRIFT_METHODS

    plt = _pyplot()
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 3.6))
    for name, res in results["methods"].items():
        color = f"C{DRIFT_METHODS.index(name) % 10}" if name in DRIFT_METHODS else "0.3"
        err = [float("nan") if v is None else v for v in res["per_frame"]["mean_error"]]
        alive = [float("nan") if v is None else 100 * v for v in res["per_frame"]["survival"]]
        ax0.plot(range(len(err)), err, color=color, lw=1.2, label=res["label"])
        ax1.plot(range(len(alive)), alive, color=color, lw=1.2, label=res["label"])
    ax0.set_xlabel("frame")
    ax0.set_ylabel("mean error of surviving tracks (px)")
    top = max(
        [
            v
            for r in results["methods"].values()
            for v in r["per_frame"]["mean_error"]
            if v is not None and math.isfinite(v)
        ]
        or [1.0]
    )
    ax0.set_yscale("symlog", linthresh=1.0)
    ax0.set_yticks([t for t in (0.0, 0.25, 0.5, 0.75, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0) if t <= 1.5 * top])
    ax0.yaxis.set_major_formatter(_ticker().FormatStrFormatter("%g"))
    ax0.set_ylim(0.0, 1.2 * max(top, 1.0))
    ax0.grid(alpha=0.3)
    ax1.set_xlabel("frame")
    ax1.set_ylabel("surviving tracks (%)")
    ax1.set_ylim(0, 100)
    ax1.grid(alpha=0.3)
    return _finish_figure(fig, ax0, path, title, 2, plt)


def efficiency_table(results: dict[str, Any]) -> str:
    """Markdown table in the form of the paper's Table II: parameters, GFLOPs, CPU ms, FPS per resolution.

    ``ms`` is end to end (patch extraction, network, matching, refinement and checks included); ``net ms`` is
    the network alone. Rows come from :func:`~kornia_selc.eval.benchmark_efficiency`.
    """
    _check_results(results, "resolutions")
    return _read_results(_efficiency_table, results)


def _efficiency_table(results: dict[str, Any]) -> str:
    resolutions = list(results["resolutions"])
    header = ["Model", "Params"]
    for r in resolutions:
        header += [f"{r} GFLOPs", "net ms", "ms", "FPS"]
    rows = []
    for res in results["methods"].values():
        params = res.get("params")
        row = [str(res["label"]), "-" if not params else f"{params / 1e6:.4f}M"]
        for r in resolutions:
            cell = res["per_resolution"].get(r)
            if cell is None:
                row += ["-", "-", "-", "-"]
                continue
            row += [
                _num(cell.get("gflops"), 3),
                _num(cell.get("network_ms"), 1),
                _num(cell.get("ms"), 1),
                _num(cell.get("fps"), 2),
            ]
        rows.append(row)
    return _table(header, rows)
