"""What ``--resume`` may change: a resumed run either honours a changed setting or refuses it.

A resume continues the checkpoint's run, so it may only change what does not alter the steps already taken:

* honoured: ``lr`` and ``weight_decay`` (written into the optimiser's parameter groups), ``grad_clip``, the
  step counts (``stage2_steps`` freely as long as the run does not end before the checkpoint;
  ``stage1_steps`` only while the checkpoint is still in stage 1 under both values), and the bookkeeping
  (``log_every``, ``checkpoint_every``, ``keep_checkpoints``, ``progress``, ``threads``, ``num_workers``,
  ``device``, ``out_dir``);
* refused with a :class:`ResumeError` naming the setting, the checkpoint's value and the new one: every other
  setting (the seed, the data, the batch size, the patch sampling, the model's shape, the loss weights,
  ``init_from``), since each changes what the steps so far were trained on or the model they built.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Optional

from .config import ConfigError, TrainConfig

__all__ = ["HONOURED", "ResumeError", "resume_changes"]

#: Settings a resumed run may change (see the module docstring for the step counts' condition).
HONOURED = (
    "lr", "weight_decay", "grad_clip", "stage1_steps", "stage2_steps", "log_every", "checkpoint_every",
    "keep_checkpoints", "progress", "threads", "num_workers", "device", "out_dir",
)  # fmt: skip


class ResumeError(ConfigError):
    """A resume asks for settings that differ from the checkpoint's run in a way it cannot honour.

    Attributes:
        checkpoint: the checkpoint file.
        refused: ``setting -> (checkpoint's value, new value)`` of every refused change.
    """

    def __init__(self, message: str, checkpoint: Path, refused: dict[str, tuple[Any, Any]]) -> None:
        super().__init__(message)
        self.checkpoint = checkpoint
        self.refused = refused


def resume_changes(
    saved: Optional[Mapping[str, Any]], config: TrainConfig, step: int, checkpoint: Path
) -> dict[str, tuple[Any, Any]]:
    """The changes from the checkpoint's configuration ``saved`` to ``config`` that a resume honours.

    Args:
        saved: the ``train_config`` stored in the checkpoint (``None``: an old checkpoint without one, nothing
            is compared).
        config: the configuration of the resumed run.
        step: the checkpoint's step.
        checkpoint: the checkpoint file (for the messages).

    Returns:
        ``setting -> (old, new)`` for the honoured settings whose value changed.

    Raises:
        ResumeError: a refused setting changed, or the new step counts would end the run before the
            checkpoint or change stage 1 after it.

    Example:
        >>> from pathlib import Path
        >>> old = TrainConfig().to_dict()
        >>> resume_changes(old, TrainConfig(lr=1e-3), 10, Path("checkpoint_0000010.pt"))
        {'lr': (0.0002, 0.001)}
    """
    if saved is None:
        return {}
    new = config.to_dict()
    changed = {k: (saved[k], new[k]) for k in new if k in saved and saved[k] != new[k]}
    refused = {k: v for k, v in changed.items() if k not in HONOURED}
    reasons = [f"{k} was {old!r} and is now {value!r}" for k, (old, value) in refused.items()]
    if "stage1_steps" in changed and step > min(changed["stage1_steps"]):
        old, value = changed["stage1_steps"]
        refused["stage1_steps"] = (old, value)
        reasons.append(f"stage1_steps was {old} and is now {value}, but the checkpoint is at step {step}, past it")
    if step > config.total_steps:
        reasons.append(
            f"the run now ends at step {config.total_steps} (stage1_steps + stage2_steps), before the "
            f"checkpoint's step {step}"
        )
        if "stage1_steps" not in refused:
            refused["stage2_steps"] = (saved.get("stage2_steps"), config.stage2_steps)
    if reasons:
        raise ResumeError(
            f"cannot resume from {checkpoint}: {'; '.join(reasons)}. Resume with the run's own settings "
            f"(`kornia-selc train --resume --out-dir {checkpoint.parent}` without --config reads its config.toml; "
            "add only flags for the learning rate, the step counts or the bookkeeping), or start a new run with "
            "another --out-dir",
            checkpoint,
            refused,
        )
    return {k: v for k, v in changed.items() if k != "out_dir"}
