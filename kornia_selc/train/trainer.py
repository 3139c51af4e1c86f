"""The training loop: stage 1 (Eq. 14 on pairs) then stage 2 (Eq. 14 + 18 on clips), resumable, DDP-ready.

Distributed training uses ``torch.distributed`` directly: launch with ``torchrun`` (``WORLD_SIZE`` > 1 turns it
on), gloo on CPU and nccl on GPU, the data sharded by a :class:`~torch.utils.data.DistributedSampler`, and only
rank 0 writes checkpoints, logs and plots.
"""

from __future__ import annotations

import logging
import math
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset, DistributedSampler

from .._threads import set_threads
from ..descriptor import SELCDescriptor
from ..errors import WeightsError
from ..losses import SELCLoss
from .checkpoint import (
    capture_rng_state,
    latest_checkpoint,
    load_checkpoint,
    prune_checkpoints,
    remove_run_temps,
    restore_rng_state,
    save_checkpoint,
)
from .config import ConfigError, TrainConfig, save_config
from .log import CSVLogger, plot_loss_curve
from .resume import resume_changes
from .samples import TrainingSamples, collate_samples

__all__ = ["LOG_FIELDS", "TrainResult", "train"]

logger = logging.getLogger(__name__)

#: Columns of ``log.csv``: the learning rate, the total, Eq. 14's terms, Eq. 18's terms and the shares the
#: thresholds kept.
LOG_FIELDS = (
    "step", "stage", "time_s", "steps_per_s", "lr", "loss",
    "loss_sup", "loss_rp", "loss_lpk", "loss_hm", "loss_desc",
    "loss_self", "loss_srp", "loss_mrp", "loss_mhm", "srp_kept", "mrp_kept", "mhm_kept",
)  # fmt: skip


@dataclass
class TrainResult:
    """What a finished run leaves behind.

    Attributes:
        step: the last step.
        out_dir: the run folder.
        weights: ``weights.pt`` (``None`` on ranks other than 0).
        checkpoint: the last checkpoint written by this call (or, for a finished run, the one found).
        last_losses: the loss terms of the last step of this call.
        seconds: wall time of this call.
        resumed_from: the checkpoint a resume continued from.
        changes: ``setting -> (old, new)`` that a resume honoured (see :mod:`kornia_selc.train.resume`).
        already_finished: the resumed run had already reached its last step; nothing was rewritten.
        notes: what happened besides training, one sentence each (resumes, removed temporary files).
    """

    step: int
    out_dir: Path
    weights: Optional[Path]
    checkpoint: Optional[Path]
    last_losses: dict[str, float]
    seconds: float
    resumed_from: Optional[Path] = None
    changes: dict[str, tuple[Any, Any]] = field(default_factory=dict)
    already_finished: bool = False
    notes: list[str] = field(default_factory=list)


class _Keyed(Dataset):
    """Items addressed by ``(index, epoch)`` so each item's randomness is fixed by the seed, index and epoch."""

    def __init__(self, samples: TrainingSamples, indices: list[int], epoch: int) -> None:
        self.samples, self.indices, self.epoch = samples, indices, epoch

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.samples.get(self.indices[i], self.epoch)


def _setup_distributed(config: TrainConfig) -> tuple[int, int, torch.device]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    device = torch.device(config.device)
    if world > 1 and not dist.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        dist.init_process_group(backend=backend)
    rank = dist.get_rank() if dist.is_initialized() else 0
    if device.type == "cuda":
        local = int(os.environ.get("LOCAL_RANK", "0"))
        device = torch.device("cuda", local)
        torch.cuda.set_device(device)
    return rank, world, device


def _batches(samples: TrainingSamples, config: TrainConfig, rank: int, world: int, epoch: int, start: int):
    sampler: DistributedSampler = DistributedSampler(
        samples, num_replicas=world, rank=rank, shuffle=True, seed=config.seed, drop_last=True
    )
    sampler.set_epoch(epoch)
    indices = list(sampler)
    usable = (len(indices) // config.batch_size) * config.batch_size
    keyed = _Keyed(samples, indices[start * config.batch_size : usable], epoch)
    loader = DataLoader(
        keyed,
        batch_size=config.batch_size,
        shuffle=False,
        num_workers=config.num_workers,
        collate_fn=collate_samples,
        persistent_workers=False,
    )
    yield from loader


def _steps_per_epoch(samples: TrainingSamples, config: TrainConfig, world: int) -> int:
    per_rank = len(samples) // world
    steps = per_rank // config.batch_size
    if steps < 1:
        raise ValueError(
            f"the data gives {len(samples)} samples, too few for batch_size={config.batch_size} on {world} process(es)"
        )
    return steps


def train(config: TrainConfig, resume: bool = False) -> TrainResult:
    """Run (or resume) a training run described by ``config``.

    Args:
        config: the resolved configuration; it is saved as ``<out_dir>/config.toml``.
        resume: continue from the latest ``<out_dir>/checkpoint_<step>.pt`` with its optimiser state, step and
            random states; without one, start from scratch. Changed settings are honoured or refused as
            :mod:`kornia_selc.train.resume` says; a run that already reached its last step is left as it is.

    Returns:
        a :class:`TrainResult`; rank 0 has written ``weights.pt`` (loadable by
        :meth:`SELCDescriptor.from_file`), ``log.csv``, ``loss_curve.png`` and the last checkpoint.

    Raises:
        ConfigError: ``out_dir`` is a file.
        ResumeError: the resume changes a setting it cannot honour (the message names it, old and new).
        WeightsError: the checkpoint is corrupt or holds another model shape (the message names the file).
        CheckpointWriteError: a checkpoint could not be written (e.g. a full disk).
    """
    t0 = time.perf_counter()
    out_dir = Path(config.out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"out_dir {out_dir} is a file; give a folder (it is created when missing)")
    rank, world, device = _setup_distributed(config)
    main = rank == 0
    notes: list[str] = []
    if main:
        removed = remove_run_temps(out_dir)
        if removed:
            notes.append(f"removed {len(removed)} temporary file(s) of an interrupted run: {removed[0].name}, ...")
    set_threads(config.threads or None, "threads")  # 0: the default (see kornia_selc._threads)
    torch.manual_seed(config.seed)
    random.seed(config.seed)  # its state goes into the checkpoints: the same run writes the same bytes
    if config.init_from:
        model = SELCDescriptor.from_file(config.init_from).train().to(device)
    else:
        model = SELCDescriptor(config.in_channels, config.descriptor_dim, config.channels).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    step = 0
    history: list[str] = []
    resumed_from: Optional[Path] = None
    changes: dict[str, tuple[Any, Any]] = {}
    if resume and (resumed_from := latest_checkpoint(out_dir)) is not None:
        ckpt = load_checkpoint(resumed_from, map_location=device)
        step = int(ckpt["step"])
        changes = resume_changes(ckpt.get("train_config"), config, step, resumed_from)
        _restore(model, optimizer, ckpt, resumed_from)
        for group in optimizer.param_groups:  # honour lr / weight_decay (the state holds the old values)
            group["lr"], group["weight_decay"] = config.lr, config.weight_decay
        restore_rng_state(ckpt["rng"])
        history = [str(n) for n in ckpt.get("history", [])]
        changed = ", ".join(f"{k} {old!r} -> {new!r}" for k, (old, new) in changes.items())
        history.append(f"resumed at step {step} from {resumed_from.name}" + (f": {changed}" if changed else ""))
        if step >= config.total_steps:
            return _finished(model, step, config, out_dir, main, resumed_from, changes, notes, t0)
        notes.append(history[-1])
    for note in notes:
        logger.info(note)
    if main:
        save_config(config, out_dir / "config.toml", notes=history)
    net: torch.nn.Module = model
    if world > 1:
        net = DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    samples = {1: TrainingSamples(config, stage=1), 2: TrainingSamples(config, stage=2)}
    objectives = {stage: _objective(config, stage) for stage in (1, 2)}
    log = CSVLogger(out_dir / "log.csv", resume_step=step, fields=LOG_FIELDS) if main else None
    progress = None
    if main and config.progress:
        from tqdm.auto import tqdm

        progress = tqdm(total=config.total_steps, initial=step, desc="train", unit="step", dynamic_ncols=True)
    last: dict[str, float] = {}
    ckpt_path: Optional[Path] = None
    model.train()
    first_step = step
    while step < config.total_steps:
        stage = 1 if step < config.stage1_steps else 2
        local = step if stage == 1 else step - config.stage1_steps
        per_epoch = _steps_per_epoch(samples[stage], config, world)
        epoch, start = divmod(local, per_epoch)
        stage_end = config.stage1_steps if stage == 1 else config.total_steps
        for batch in _batches(samples[stage], config, rank, world, epoch, start):
            loss, terms = _step_loss(net, objectives[stage], batch, device)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if config.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
            optimizer.step()
            step += 1
            last = {"loss": float(loss.detach()), **terms}
            if not math.isfinite(last["loss"]):
                raise FloatingPointError(f"loss became {last['loss']} at step {step}; lower lr or check the data")
            if log is not None and (step % config.log_every == 0 or step == stage_end):
                elapsed = time.perf_counter() - t0
                rate = (step - first_step) / max(elapsed, 1e-9)
                row = {"step": step, "stage": stage, "time_s": round(elapsed, 3), "steps_per_s": round(rate, 4)}
                log.log({**row, "lr": optimizer.param_groups[0]["lr"], **last})
            if progress is not None:
                progress.update(1)
                progress.set_postfix(stage=stage, loss=f"{last['loss']:.4f}")
            if step % config.checkpoint_every == 0 or step == config.total_steps:
                ckpt_path = _checkpoint(model, optimizer, step, config, out_dir, main, history)
            if step >= stage_end:
                break
    if progress is not None:
        progress.close()
    weights = None
    if main:  # the plot first: a resume of a finished run writes whichever of the two is missing
        _plot(out_dir)
        weights = _save_weights(model, step, config, out_dir, device)
    if dist.is_initialized():
        dist.barrier()
    return TrainResult(
        step, out_dir, weights, ckpt_path, last, time.perf_counter() - t0, resumed_from, changes, notes=notes
    )


def _restore(model: SELCDescriptor, optimizer: torch.optim.Optimizer, ckpt: dict[str, Any], path: Path) -> None:
    """Load the checkpoint's model and optimiser states; another model shape is a :class:`WeightsError`."""
    saved = ckpt["model"].get("config") if isinstance(ckpt["model"], dict) else None
    if saved is not None and dict(saved) != model.config:
        raise WeightsError(
            f"cannot resume from {path}: it holds SELCDescriptor({_kwargs(saved)}) but this run builds "
            f"SELCDescriptor({_kwargs(model.config)}); use the checkpoint's model settings or another --out-dir"
        )
    try:
        model.load_state_dict(ckpt["model"]["state_dict"])
        optimizer.load_state_dict(ckpt["optimizer"])
    except (KeyError, RuntimeError, ValueError) as exc:
        raise WeightsError(f"cannot resume from {path}: its model or optimiser state does not fit: {exc}") from exc


def _kwargs(config: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in config.items())


def _save_weights(model: SELCDescriptor, step: int, config: TrainConfig, out_dir: Path, device: torch.device) -> Path:
    weights = out_dir / "weights.pt"
    model.eval()
    model.cpu().save(weights, steps=step, seed=config.seed, data=config.data)
    model.to(device)
    return weights


def _plot(out_dir: Path) -> Optional[Path]:
    """Write ``loss_curve.png`` from ``log.csv`` (``None`` when the run logged nothing)."""
    if not (out_dir / "log.csv").exists():
        return None
    return plot_loss_curve(out_dir / "log.csv", out_dir / "loss_curve.png")


def _finished(
    model: SELCDescriptor,
    step: int,
    config: TrainConfig,
    out_dir: Path,
    main: bool,
    checkpoint: Path,
    changes: dict[str, tuple[Any, Any]],
    notes: list[str],
    t0: float,
) -> TrainResult:
    """A resume of a run that already reached its last step: nothing is rewritten (``weights.pt`` and
    ``loss_curve.png`` are written only when missing, from the checkpoint and ``log.csv``)."""
    weights = None
    if main:
        weights = out_dir / "weights.pt"
        if not (out_dir / "loss_curve.png").is_file() and _plot(out_dir) is not None:
            notes.append("wrote the missing loss_curve.png from log.csv")
        if not weights.is_file():
            _save_weights(model, step, config, out_dir, torch.device("cpu"))
            notes.append(f"wrote the missing {weights.name} from {checkpoint.name}")
    notes.append(f"already finished at step {step} of {config.total_steps}: {checkpoint.name} is the last checkpoint")
    for note in notes:
        logger.info(note)
    return TrainResult(
        step, out_dir, weights, checkpoint, {}, time.perf_counter() - t0, checkpoint, changes, True, notes
    )


def _objective(config: TrainConfig, stage: int) -> SELCLoss:
    weights = {name: getattr(config, name) for name in ("alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta")}
    return SELCLoss(
        stage=stage,
        window=config.refine_window,
        temperature=config.temperature,
        dist_th=config.consistency_threshold,
        **weights,
    )


def _to_device(samples: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device) for k, v in samples.items()}


def _step_loss(
    net: torch.nn.Module, objective: SELCLoss, batch: dict[str, Any], device: torch.device
) -> tuple[torch.Tensor, dict[str, float]]:
    pairs = _to_device(batch["pairs"], device)
    sequences = _to_device(batch["sequences"], device) if "sequences" in batch else None
    if pairs["points_a"].shape[0] == 0:
        # nothing to learn from: a zero loss that still touches every parameter keeps DDP ranks in step
        zero = torch.stack([p.sum() for p in net.parameters()]).sum() * 0.0
        return zero, {}
    out = objective(net, pairs, sequences)
    terms = {f"loss_{k}" if not k.endswith("_kept") else k: float(v) for k, v in out.items() if k != "loss"}
    return out["loss"], terms


def _checkpoint(
    model: SELCDescriptor,
    optimizer: torch.optim.Optimizer,
    step: int,
    config: TrainConfig,
    out_dir: Path,
    main: bool,
    history: list[str],
) -> Optional[Path]:
    if not main:
        return None
    payload = {
        "model": {"config": model.config, "state_dict": model.state_dict()},
        "optimizer": optimizer.state_dict(),
        "step": step,
        "rng": capture_rng_state(),
        # without out_dir: the same run in another folder writes the same bytes (a resume may move it anyway)
        "train_config": {k: v for k, v in config.to_dict().items() if k != "out_dir"},
        "history": list(history),
    }
    path = save_checkpoint(out_dir / f"checkpoint_{step:07d}.pt", payload)
    prune_checkpoints(out_dir, config.keep_checkpoints)
    return path
