"""Training logs: a CSV row per logged step (written by rank 0) and a loss-curve PNG at the end."""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Optional, Sequence, Union

from .._io import atomic_write

__all__ = ["CSVLogger", "plot_loss_curve"]


class CSVLogger:
    """Append rows of scalars to a CSV file; the header comes from the first row's keys.

    Resuming appends to the same file and first drops rows with a step beyond the resumed step, so a run
    that was stopped between a log line and a checkpoint does not log those steps twice.
    """

    def __init__(
        self, path: Union[str, os.PathLike], resume_step: int = 0, fields: Optional[Sequence[str]] = None
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fields: list[str] = list(fields) if fields else []
        if self.path.exists() and resume_step > 0:
            with self.path.open(newline="") as fh:
                rows = list(csv.DictReader(fh))
            kept = [r for r in rows if int(float(r.get("step", 0))) <= resume_step]
            if rows:  # the file's columns first, then any new ones (empty in the old rows)
                self.fields = list(rows[0].keys()) + [f for f in self.fields if f not in rows[0]]
                self._rewrite(kept)
            else:
                self.path.unlink()
        elif self.path.exists():
            self.path.unlink()

    def _rewrite(self, rows: list[dict[str, str]]) -> None:
        def write(tmp: Path) -> None:
            with tmp.open("w", newline="") as fh:
                writer = csv.DictWriter(fh, fieldnames=self.fields, extrasaction="ignore")
                writer.writeheader()
                writer.writerows(rows)

        atomic_write(self.path, write)

    def log(self, row: dict[str, float]) -> None:
        """Append one row (keys beyond the header's are dropped)."""
        if not self.fields:
            self.fields = list(row.keys())
        if not self.path.exists():
            self._rewrite([])
        with self.path.open("a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=self.fields, extrasaction="ignore").writerow(row)


def plot_loss_curve(csv_path: Union[str, os.PathLike], png_path: Union[str, os.PathLike]) -> Path:
    """Plot every ``loss*`` column of a training CSV against ``step`` (log scale) into a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with Path(csv_path).open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    png_path = Path(png_path)
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    if rows:
        steps = [float(r["step"]) for r in rows]
        for key in rows[0]:
            if key.startswith("loss"):
                values = [float(r[key]) if r.get(key) not in (None, "") else float("nan") for r in rows]
                if any(v > 0 for v in values if v == v):
                    ax.plot(steps, values, label=key, linewidth=1.2 if key == "loss" else 0.8)
        ax.set_yscale("log")
        ax.legend(fontsize=7, ncol=2)
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_title("kornia-selc training")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    try:
        return atomic_write(png_path, fig.savefig)
    finally:
        plt.close(fig)
