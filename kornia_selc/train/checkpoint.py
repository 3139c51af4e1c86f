"""Atomic training checkpoints: model, optimiser, step and random states, loaded with ``weights_only=True``.

A checkpoint is a dict with a ``format_version`` entry (:data:`CHECKPOINT_FORMAT`; files written before the
entry existed read as version 1). Two runs with the same configuration write byte-identical checkpoints.
"""

from __future__ import annotations

import os
import random
import re
import shutil
from pathlib import Path
from typing import Any, Optional, Union

import torch

from .._io import atomic_torch_save, remove_stale_temps
from ..errors import SELCError, WeightsError

__all__ = [
    "CHECKPOINT_FORMAT",
    "CheckpointWriteError",
    "capture_rng_state",
    "latest_checkpoint",
    "load_checkpoint",
    "remove_run_temps",
    "restore_rng_state",
    "save_checkpoint",
]

#: Format version written into every checkpoint; :func:`load_checkpoint` refuses newer ones.
CHECKPOINT_FORMAT = 1
#: The files a run writes into its folder (``checkpoint_*.pt`` stands for every numbered checkpoint).
RUN_FILES = ("checkpoint_*.pt", "config.toml", "log.csv", "weights.pt", "loss_curve.png")
#: Temporary files that earlier versions of the writers left behind when a run was killed.
_LEGACY_TEMPS = (".checkpoint_*.pt.*.tmp", "config.toml.tmp", "log.csv.tmp", "loss_curve.tmp.png", "weights.pt.tmp")


class CheckpointWriteError(SELCError, OSError):
    """A checkpoint could not be written (a full disk, no permission); the previous checkpoint is intact."""


_PATTERN = re.compile(r"^checkpoint_(\d+)\.pt$")


def capture_rng_state() -> dict[str, Any]:
    """The states of Python's and torch's global generators, in a ``weights_only``-safe form.

    The data pipeline draws from explicit per-sample generators, so numpy's global state is not needed.
    """
    py = random.getstate()
    return {"python": [py[0], list(py[1]), py[2]], "torch": torch.get_rng_state()}


def restore_rng_state(state: dict[str, Any]) -> None:
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    torch.set_rng_state(state["torch"])


def save_checkpoint(path: Union[str, os.PathLike], payload: dict[str, Any]) -> Path:
    """Write ``payload`` with its ``format_version`` to ``path`` atomically, the same bytes for the same payload.

    Raises:
        CheckpointWriteError: the write failed (e.g. the disk is full); no partial file is left and an older
            file at ``path`` is unchanged. The message names the file and the free space.
    """
    path = Path(path)
    try:
        return atomic_torch_save(path, {"format_version": CHECKPOINT_FORMAT, **payload})
    except (OSError, RuntimeError) as exc:  # torch reports a short write as RuntimeError("unexpected pos ...")
        try:
            free = f"{shutil.disk_usage(path.parent).free / 2**20:.1f} MiB free"
        except OSError:
            free = "free space unknown"
        raise CheckpointWriteError(
            f"cannot write the checkpoint {path} ({free} on its disk): {exc}; the previous checkpoint is "
            "intact, free some space and continue with --resume"
        ) from exc


def remove_run_temps(directory: Union[str, os.PathLike]) -> list[Path]:
    """Remove the temporary files that killed runs left in a run folder (call it before a run writes there).

    Returns:
        the removed files.
    """
    directory = Path(directory)
    if not directory.is_dir():
        return []
    removed = [p for name in RUN_FILES for p in remove_stale_temps(directory / name)]
    for pattern in _LEGACY_TEMPS:
        for stale in directory.glob(pattern):
            stale.unlink(missing_ok=True)
            removed.append(stale)
    return sorted(removed)


def load_checkpoint(path: Union[str, os.PathLike], map_location: Union[str, torch.device] = "cpu") -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Raises:
        WeightsError: the file is missing, truncated, not a checkpoint, or of a newer format version than
            :data:`CHECKPOINT_FORMAT`; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"checkpoint not found: {path}")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # truncated zip, pickle error, foreign file: all mean "corrupt"
        raise WeightsError(f"checkpoint {path} is corrupt or unreadable: {exc}") from exc
    if not isinstance(payload, dict) or "model" not in payload or "step" not in payload:
        raise WeightsError(f"checkpoint {path} lacks the 'model' / 'step' entries of a training checkpoint")
    version = payload.get("format_version", 1)
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= CHECKPOINT_FORMAT:
        raise WeightsError(
            f"checkpoint {path} has format version {version!r}; this kornia-selc reads versions 1 to "
            f"{CHECKPOINT_FORMAT}: resume it with the kornia-selc version that wrote it, or a newer one"
        )
    step = payload["step"]
    if isinstance(step, bool) or not isinstance(step, int) or step < 0:
        raise WeightsError(f"checkpoint {path} has step {step!r}; a training step is a whole number >= 0")
    model = payload["model"]
    state = model.get("state_dict", model) if isinstance(model, dict) else {}
    floats = {k: t for k, t in state.items() if isinstance(t, torch.Tensor) and t.is_floating_point()}
    bad = [k for k, t in floats.items() if not bool(t.isfinite().all())]
    if bad:
        raise WeightsError(f"checkpoint {path} holds NaN or infinite weights in {', '.join(bad)}; resume from another")
    return payload


def latest_checkpoint(directory: Union[str, os.PathLike]) -> Optional[Path]:
    """The checkpoint with the highest step in ``directory``, or ``None``."""
    directory = Path(directory)
    if not directory.is_dir():
        return None
    found = [(int(m.group(1)), p) for p in directory.iterdir() if (m := _PATTERN.match(p.name))]
    return max(found)[1] if found else None


def prune_checkpoints(directory: Union[str, os.PathLike], keep: int) -> None:
    """Delete all but the ``keep`` most recent numbered checkpoints."""
    directory = Path(directory)
    found = sorted((int(m.group(1)), p) for p in directory.iterdir() if (m := _PATTERN.match(p.name)))
    for _, p in found[: max(0, len(found) - max(1, keep))]:
        p.unlink(missing_ok=True)
