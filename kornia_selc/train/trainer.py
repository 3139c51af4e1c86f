"""The training loop: stage 1 (Eq. 14 on pairs) then stage 2 (Eq. 14 + 18 on clips), resumable, DDP-ready.

Distributed training uses ``torch.distributed`` directly: launch with ``torchrun`` (``WORLD_SIZE`` > 1 turns it
on), gloo on CPU and nccl on GPU, the data sharded by a :class:`~torch.utils.data.DistributedSampler`, and only
rank 0 writes checkpoints, logs and plots.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset, DistributedSampler

from ..descriptor import SELCDescriptor
from ..losses import SELCLoss
from .checkpoint import (
    capture_rng_state,
    latest_checkpoint,
    load_checkpoint,
    prune_checkpoints,
    restore_rng_state,
    save_checkpoint,
)
from .config import TrainConfig, save_config
from .log import CSVLogger, plot_loss_curve
from .samples import TrainingSamples, collate_samples

__all__ = ["LOG_FIELDS", "TrainResult", "train"]

#: Columns of ``log.csv``: the total, Eq. 14's terms, Eq. 18's terms and the shares the thresholds kept.
LOG_FIELDS = (
    "step", "stage", "time_s", "steps_per_s", "loss",
    "loss_sup", "loss_rp", "loss_lpk", "loss_hm", "loss_desc",
    "loss_self", "loss_srp", "loss_mrp", "loss_mhm", "srp_kept", "mrp_kept", "mhm_kept",
)  # fmt: skip


@dataclass
class TrainResult:
    """What a finished run leaves behind."""

    step: int
    out_dir: Path
    weights: Optional[Path]
    checkpoint: Optional[Path]
    last_losses: dict[str, float]
    seconds: float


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
            random states; without one, start from scratch.

    Returns:
        a :class:`TrainResult`; rank 0 has written ``weights.pt`` (loadable by
        :meth:`SELCDescriptor.from_file`), ``log.csv``, ``loss_curve.png`` and the last checkpoint.
    """
    t0 = time.perf_counter()
    rank, world, device = _setup_distributed(config)
    main = rank == 0
    if config.threads > 0:
        torch.set_num_threads(config.threads)
    out_dir = Path(config.out_dir)
    torch.manual_seed(config.seed)
    if config.init_from:
        model = SELCDescriptor.from_file(config.init_from).train().to(device)
    else:
        model = SELCDescriptor(config.in_channels, config.descriptor_dim, config.channels).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    step = 0
    if resume:
        path = latest_checkpoint(out_dir)
        if path is not None:
            ckpt = load_checkpoint(path, map_location=device)
            model.load_state_dict(ckpt["model"]["state_dict"])
            optimizer.load_state_dict(ckpt["optimizer"])
            step = int(ckpt["step"])
            restore_rng_state(ckpt["rng"])
    if main:
        save_config(config, out_dir / "config.toml")
    net: torch.nn.Module = model
    if world > 1:
        net = DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    samples = {1: TrainingSamples(config, stage=1), 2: TrainingSamples(config, stage=2)}
    objectives = {stage: _objective(config, stage) for stage in (1, 2)}
    logger = CSVLogger(out_dir / "log.csv", resume_step=step, fields=LOG_FIELDS) if main else None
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
            if logger is not None and (step % config.log_every == 0 or step == stage_end):
                elapsed = time.perf_counter() - t0
                rate = (step - first_step) / max(elapsed, 1e-9)
                logger.log(
                    {"step": step, "stage": stage, "time_s": round(elapsed, 3), "steps_per_s": round(rate, 4), **last}
                )
            if progress is not None:
                progress.update(1)
                progress.set_postfix(stage=stage, loss=f"{last['loss']:.4f}")
            if step % config.checkpoint_every == 0 or step == config.total_steps:
                ckpt_path = _checkpoint(model, optimizer, step, config, out_dir, main)
            if step >= stage_end:
                break
    if progress is not None:
        progress.close()
    weights = None
    if main:
        if ckpt_path is None and config.total_steps > 0:
            ckpt_path = _checkpoint(model, optimizer, step, config, out_dir, main)
        weights = out_dir / "weights.pt"
        model.eval()
        model.cpu().save(weights, steps=step, seed=config.seed, data=config.data)
        model.to(device)
        if (out_dir / "log.csv").exists():
            plot_loss_curve(out_dir / "log.csv", out_dir / "loss_curve.png")
    if dist.is_initialized():
        dist.barrier()
    return TrainResult(step, out_dir, weights, ckpt_path, last, time.perf_counter() - t0)


def _objective(config: TrainConfig, stage: int) -> SELCLoss:
    return SELCLoss(
        stage=stage,
        alpha=config.alpha,
        beta=config.beta,
        gamma=config.gamma,
        delta=config.delta,
        epsilon=config.epsilon,
        zeta=config.zeta,
        eta=config.eta,
        window=config.refine_window,
        temperature=config.temperature,
        dist_th=config.consistency_threshold,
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
    model: SELCDescriptor, optimizer: torch.optim.Optimizer, step: int, config: TrainConfig, out_dir: Path, main: bool
) -> Optional[Path]:
    if not main:
        return None
    payload = {
        "model": {"config": model.config, "state_dict": model.state_dict()},
        "optimizer": optimizer.state_dict(),
        "step": step,
        "rng": capture_rng_state(),
        "train_config": config.to_dict(),
    }
    path = save_checkpoint(out_dir / f"checkpoint_{step:07d}.pt", payload)
    prune_checkpoints(out_dir, config.keep_checkpoints)
    return path
