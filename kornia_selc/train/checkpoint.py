"""Atomic training checkpoints: model, optimiser, step and random states, loaded with ``weights_only=True``."""

from __future__ import annotations

import os
import random
import re
from pathlib import Path
from typing import Any, Optional, Union

import torch

from ..errors import WeightsError

__all__ = ["capture_rng_state", "latest_checkpoint", "load_checkpoint", "restore_rng_state", "save_checkpoint"]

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
    """Write ``payload`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(path: Union[str, os.PathLike], map_location: Union[str, torch.device] = "cpu") -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Raises:
        WeightsError: the file is missing, truncated or not a checkpoint; the message names the file.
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
