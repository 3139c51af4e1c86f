"""Training configuration: a flat dataclass, loaded from TOML recipes and overridable from the command line."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Optional, Sequence, Union

from ..errors import ValueRangeError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.9 / 3.10
    import tomli as tomllib

__all__ = ["TrainConfig", "add_config_arguments", "config_from_args", "load_config", "save_config"]


@dataclass
class TrainConfig:
    """Every setting of a training run. Field names are the TOML keys and the ``--flag`` names.

    Stage 1 (paper Sec. VI-B 1) trains on frame pairs with the supervised loss (Eq. 14); stage 2 (Sec. VI-B 2)
    on clips of ``clip_length`` consecutive frames with Eq. 14 + Eq. 18. ``stage1_steps`` and ``stage2_steps``
    set how many optimisation steps each stage takes (either may be 0).
    """

    # run
    out_dir: str = "runs/selc"
    seed: int = 0
    device: str = "cpu"
    threads: int = 0  # torch intra-op threads per process; 0 keeps torch's default
    # data
    data: str = "synthetic"  # "synthetic", a folder of frames, a video file, or "euroc:PATH" / "kitti:PATH[:SEQ]"
    image_height: int = 240
    image_width: int = 320
    num_sequences: int = 64  # synthetic sequences per epoch of the sampler
    sequence_length: int = 30  # frames of each synthetic sequence
    clip_length: int = 10  # frames per stage-2 group (paper: 10)
    pair_gap_max: int = 3  # stage-1 pairs are frames t and t + k, 1 <= k <= pair_gap_max
    photometric_augment: bool = True  # re-degrade frames after the LK supervision (geometry unchanged)
    num_workers: int = 0
    # supervision
    max_points: int = 64  # FAST points per sample
    min_distance: int = 12
    fast_threshold: int = 20
    fb_threshold: float = 0.5  # bidirectional LK forward-backward threshold in pixels
    min_track_length: int = 3
    # patches
    patch_size: int = 64
    num_offsets: int = 2  # M1 shifted copies
    max_offset: float = 12.0
    num_frames: int = 4  # M2 frames used by the multi-frame terms
    # model
    in_channels: int = 1
    descriptor_dim: int = 32
    channels: list[int] = field(default_factory=lambda: [4, 8, 16, 16])
    init_from: str = ""  # weights file (SELCDescriptor.save / weights.pt / checkpoint) to start from
    # optimisation
    lr: float = 2e-4
    weight_decay: float = 0.0
    batch_size: int = 2  # samples (pairs or clips) per step, as the paper
    stage1_steps: int = 1000
    stage2_steps: int = 0
    grad_clip: float = 1.0
    # loss weights (paper defaults)
    alpha: float = 1.0
    beta: float = 0.5
    gamma: float = 1.0
    delta: float = 0.5
    epsilon: float = 1.0
    zeta: float = 5.0
    eta: float = 5.0
    temperature: float = 0.02
    refine_window: int = 5
    consistency_threshold: float = 3.0
    # bookkeeping
    log_every: int = 10
    checkpoint_every: int = 100
    keep_checkpoints: int = 2
    progress: bool = True

    def __post_init__(self) -> None:
        for name in ("image_height", "image_width", "patch_size", "batch_size", "clip_length", "max_points"):
            if int(getattr(self, name)) <= 0:
                raise ValueRangeError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.stage1_steps < 0 or self.stage2_steps < 0:
            raise ValueRangeError("stage1_steps and stage2_steps must be >= 0")
        if self.lr <= 0:
            raise ValueRangeError(f"lr must be > 0, got {self.lr}")
        if self.clip_length < self.min_track_length:
            raise ValueRangeError(
                f"clip_length ({self.clip_length}) must be >= min_track_length ({self.min_track_length})"
            )

    @property
    def total_steps(self) -> int:
        return self.stage1_steps + self.stage2_steps

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


_FIELDS = {f.name: f for f in fields(TrainConfig)}


def _coerce(name: str, value: Any) -> Any:
    default = getattr(TrainConfig(), name)
    if isinstance(default, bool):
        if isinstance(value, str):
            if value.lower() in ("1", "true", "yes", "on"):
                return True
            if value.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueRangeError(f"{name} must be true or false, got {value!r}")
        return bool(value)
    if isinstance(default, int):
        return int(value)
    if isinstance(default, float):
        return float(value)
    if isinstance(default, list):
        if isinstance(value, str):
            value = [v for v in value.replace(",", " ").split() if v]
        return [int(v) for v in value]
    return str(value)


def load_config(path: Optional[Union[str, os.PathLike]] = None, **overrides: Any) -> TrainConfig:
    """Read a TOML recipe (flat keys, or grouped in tables whose keys are merged) and apply overrides.

    Raises:
        FileNotFoundError: the recipe does not exist.
        ValueRangeError: an unknown key or a bad value.
    """
    values: dict[str, Any] = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"config file not found: {path}")
        with path.open("rb") as fh:
            raw = tomllib.load(fh)
        for key, value in raw.items():
            if isinstance(value, dict):  # [tables] only group keys
                values.update(value)
            else:
                values[key] = value
    values.update({k: v for k, v in overrides.items() if v is not None})
    unknown = sorted(set(values) - set(_FIELDS))
    if unknown:
        raise ValueRangeError(f"unknown config keys {unknown}; known keys: {sorted(_FIELDS)}")
    return TrainConfig(**{k: _coerce(k, v) for k, v in values.items()})


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return json.dumps(str(value))


def save_config(config: TrainConfig, path: Union[str, os.PathLike]) -> Path:
    """Write the resolved configuration as TOML (atomically); :func:`load_config` reads it back."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ["# resolved kornia-selc training configuration"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in config.to_dict().items()]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--config`` and one ``--<field>`` option per configuration field (dashes or underscores)."""
    parser.add_argument("--config", default=None, help="TOML recipe (see configs/)")
    group = parser.add_argument_group("configuration overrides (default: the recipe's value)")
    for name in _FIELDS:
        default = getattr(TrainConfig(), name)
        flag = "--" + name.replace("_", "-")
        kind = "true/false" if isinstance(default, bool) else type(default).__name__
        group.add_argument(flag, dest=name, default=None, metavar=kind.upper(), help=f"(default {default!r})")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """Build the configuration from ``--config`` plus the per-field overrides in ``args``."""
    overrides = {name: getattr(args, name, None) for name in _FIELDS}
    return load_config(getattr(args, "config", None), **overrides)


def parse_overrides(pairs: Sequence[str]) -> dict[str, str]:
    """Turn ``["lr=1e-3", "seed=2"]`` into a dict (for scripts)."""
    out = {}
    for pair in pairs:
        if "=" not in pair:
            raise ValueRangeError(f"override must look like key=value, got {pair!r}")
        key, value = pair.split("=", 1)
        out[key.strip()] = value.strip()
    return out
