"""Training configuration: a flat dataclass, loaded from TOML recipes and overridable from the command line.

Recipes ship inside the package (``kornia_selc/configs/*.toml``, see :data:`RECIPES`); :func:`load_config`
takes a file path or a recipe's name (:func:`recipe_path` states the rule).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import torch

from .._checks import check_choice, check_number, check_odd_positive, check_path
from .._io import atomic_write_text
from ..errors import DTypeError, SELCError, ValueRangeError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.9 / 3.10
    import tomli as tomllib

__all__ = [
    "RECIPES",
    "RECIPE_DIR",
    "ConfigError",
    "RecipeNotFoundError",
    "TrainConfig",
    "add_config_arguments",
    "config_from_args",
    "load_config",
    "recipe_path",
    "save_config",
]

#: Folder of the training recipes shipped in the package.
RECIPE_DIR = Path(__file__).resolve().parent.parent / "configs"
#: Names of the shipped recipes (``--config NAME``).
RECIPES = tuple(sorted(p.stem for p in RECIPE_DIR.glob("*.toml")))


class ConfigError(ValueRangeError):
    """A training configuration is malformed or has a value out of range; the message names the setting."""


class RecipeNotFoundError(SELCError, FileNotFoundError):
    """No TOML file and no shipped recipe has the name given; the message lists the recipes."""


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
    threads: int = 0  # torch intra-op threads per process; 0: OMP_NUM_THREADS, else 1 (kornia_selc._threads)
    # data
    data: str = "synthetic"  # "synthetic", a folder of frames, a video file, or "euroc:PATH" / "kitti:PATH[:SEQ]"
    image_height: int = 240
    image_width: int = 320
    num_sequences: int = 64  # synthetic sequences per epoch of the sampler
    sequence_length: int = 30  # frames of each synthetic sequence
    clip_length: int = 10  # frames per stage-2 group (paper: 10)
    pair_gap_max: int = 3  # stage-1 pairs are frames t and t + k, 1 <= k <= pair_gap_max
    photometric_augment: bool = True  # re-degrade frames after the LK supervision (geometry unchanged)
    codec_augment: float = 0.0  # share of samples whose frames then pass through a real video codec (MPEG-4)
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
        for f in fields(self):
            setattr(self, f.name, _coerce(f.name, getattr(self, f.name)))
        for name, low in _AT_LEAST.items():
            value = getattr(self, name)
            check_number(value, name)
            if value < low:
                raise ConfigError(f"{name} must be >= {low}, got {value}")
        for name in _POSITIVE:
            check_number(getattr(self, name), name)
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)}")
        for name, high in _AT_MOST.items():
            if getattr(self, name) > high:
                raise ConfigError(f"{name} must be <= {high}, got {getattr(self, name)}")
        if self.descriptor_dim % 4 or self.descriptor_dim < 8:
            raise ConfigError(f"descriptor_dim must be a multiple of 4 and at least 8, got {self.descriptor_dim}")
        check_choice(self.in_channels, "in_channels", (1, 3))
        if not self.out_dir.strip():
            raise ConfigError("out_dir must name the run's folder, got an empty name")
        if self.codec_augment > 1.0:
            raise ConfigError(f"codec_augment must be in [0, 1] (a share of the samples), got {self.codec_augment}")
        check_odd_positive(self.refine_window, "refine_window")
        if self.fast_threshold > 255:
            raise ConfigError(f"fast_threshold must be in [0, 255], got {self.fast_threshold}")
        if len(self.channels) != 4 or min(self.channels) < 1:
            raise ConfigError(f"channels must be four whole numbers >= 1, got {self.channels}")
        if self.clip_length < self.min_track_length:
            raise ConfigError(f"clip_length ({self.clip_length}) must be >= min_track_length ({self.min_track_length})")
        if self.data == "synthetic" and self.sequence_length < self.clip_length:
            raise ConfigError(f"sequence_length ({self.sequence_length}) must be >= clip_length ({self.clip_length})")
        try:
            torch.device(self.device)
        except (RuntimeError, ValueError):
            raise ConfigError(f"device {self.device!r} is not a torch device (cpu, cuda, cuda:N, mps)") from None

    @property
    def total_steps(self) -> int:
        return self.stage1_steps + self.stage2_steps

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


_FIELDS = {f.name: f for f in fields(TrainConfig)}
_DEFAULTS = {
    f.name: f.default if f.default_factory is dataclasses.MISSING else f.default_factory() for f in fields(TrainConfig)
}  # type: ignore[misc]

#: Lower bounds (inclusive) of the numeric settings; the ones in ``_POSITIVE`` must be > 0.
_AT_LEAST: dict[str, float] = {
    "seed": 0, "threads": 0, "image_height": 32, "image_width": 32, "num_sequences": 1, "sequence_length": 2,
    "clip_length": 2, "pair_gap_max": 1, "codec_augment": 0, "num_workers": 0, "max_points": 1, "min_distance": 0,
    "fast_threshold": 0, "min_track_length": 2, "patch_size": 8, "num_offsets": 1, "max_offset": 0,
    "num_frames": 2, "descriptor_dim": 1, "weight_decay": 0, "batch_size": 1, "stage1_steps": 0,
    "stage2_steps": 0, "grad_clip": 0, "alpha": 0, "beta": 0, "gamma": 0, "delta": 0, "epsilon": 0, "zeta": 0,
    "eta": 0, "log_every": 1, "checkpoint_every": 1, "keep_checkpoints": 1,
}  # fmt: skip
_POSITIVE = ("fb_threshold", "lr", "temperature", "consistency_threshold")
#: Upper bounds (inclusive): a learning rate above 1 makes Adam's steps larger than the weights themselves.
_AT_MOST: dict[str, float] = {"lr": 1.0, "temperature": 10.0, "grad_clip": 1e6, "max_offset": 1e4}
_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")
_KINDS = {
    bool: "true or false",
    int: "a whole number",
    float: "a number",
    str: "a string",
    list: "a list of whole numbers",
}


def _coerce(name: str, value: Any) -> Any:
    """``value`` (from TOML, a flag or Python) as the type of setting ``name``; strings are parsed.

    Raises:
        DTypeError: a value of the wrong type (e.g. a TOML string for a number).
        ConfigError: a string that does not parse.
    """
    default = _DEFAULTS[name]
    kind = _KINDS[type(default)]
    wrong = DTypeError(f"{name} must be {kind}, got {type(value).__name__} {value!r}")
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in _TRUE + _FALSE:
            return value.strip().lower() in _TRUE
        if isinstance(value, str):
            raise ConfigError(f"{name} must be true or false, got {value!r}")
        raise wrong
    if isinstance(default, (int, float)):
        if isinstance(value, str):
            try:
                value = type(default)(value.strip())
            except ValueError:
                raise ConfigError(f"{name} must be {kind}, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise wrong
        if isinstance(default, int) and isinstance(value, float):
            if not value.is_integer():
                raise ConfigError(f"{name} must be a whole number, got {value!r}")
            return int(value)
        if isinstance(default, float) and not math.isfinite(value):
            raise ConfigError(f"{name} must be a finite number, got {value!r}")
        return type(default)(value)
    if isinstance(default, list):
        if isinstance(value, str):
            value = [v for v in value.replace(",", " ").split() if v]
        if not isinstance(value, (list, tuple)):
            raise wrong
        return [_coerce_item(name, v) for v in value]
    if not isinstance(value, str):
        raise wrong
    return value


def _coerce_item(name: str, value: Any) -> int:
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, str):
        try:
            return int(value)
        except ValueError:
            pass
    raise ConfigError(f"{name} must be a list of whole numbers such as 4,8,16,16, got item {value!r}")


def recipe_path(config: Union[str, os.PathLike]) -> Path:
    """The recipe file that ``--config`` names.

    The rule: an existing file is read as it is. Otherwise a bare name (``tiny``, ``tiny.toml``) or a path
    inside a folder called ``configs`` (``configs/tiny.toml``, as the docs write it) names the recipe of that
    name shipped in ``kornia_selc/configs/``, so the same command works in a clone and from an installed wheel.

    Raises:
        RecipeNotFoundError: no such file and no shipped recipe of that name (the message lists them); a
            ``FileNotFoundError``.

    Example:
        >>> recipe_path("tiny").name, recipe_path("configs/tiny.toml") == recipe_path("tiny")
        ('tiny.toml', True)
    """
    path = check_path(config, "config")
    if path.is_file():
        return path
    name = path.name[: -len(".toml")] if path.name.endswith(".toml") else path.name
    if path.parent.name in ("", "configs") and name in RECIPES:
        return RECIPE_DIR / f"{name}.toml"
    raise RecipeNotFoundError(
        f"config file not found: {path}; give a TOML file or the name of a shipped recipe: {', '.join(RECIPES)}"
    )


def load_config(path: Optional[Union[str, os.PathLike]] = None, **overrides: Any) -> TrainConfig:
    """Read a TOML recipe (flat keys, or grouped in tables whose keys are merged) and apply overrides.

    Args:
        path: a TOML file or the name of a shipped recipe (see :func:`recipe_path`); ``None``: the defaults.
        overrides: settings that replace the recipe's (``None`` values are ignored).

    Raises:
        FileNotFoundError: the recipe does not exist.
        ConfigError: the file is not valid TOML, an unknown key, or a value out of range.
        DTypeError: a value of the wrong type.

    Example:
        >>> cfg = load_config("tiny", lr="5e-4")
        >>> cfg.stage1_steps, cfg.lr
        (10, 0.0005)
    """
    values: dict[str, Any] = {}
    if path is not None:
        path = recipe_path(path)
        try:
            with path.open("rb") as fh:
                raw = tomllib.load(fh)
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"config file {path} is not valid TOML: {exc}") from None
        for key, value in raw.items():
            if isinstance(value, dict):  # [tables] only group keys
                values.update(value)
            else:
                values[key] = value
    values.update({k: v for k, v in overrides.items() if v is not None})
    unknown = sorted(set(values) - set(_FIELDS))
    if unknown:
        raise ConfigError(f"unknown config keys {unknown}; known keys: {sorted(_FIELDS)}")
    return TrainConfig(**values)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return json.dumps(str(value))


def save_config(config: TrainConfig, path: Union[str, os.PathLike], notes: Sequence[str] = ()) -> Path:
    """Write the resolved configuration as TOML (atomically); :func:`load_config` reads it back.

    Args:
        config: the configuration.
        path: the file to write.
        notes: lines written as comments under the header (e.g. what a resume changed).
    """
    if not isinstance(config, TrainConfig):
        raise DTypeError(f"config must be a TrainConfig, got {type(config).__name__}")
    target = check_path(path, "path")
    if isinstance(notes, str):
        notes = (notes,)
    if not isinstance(notes, (tuple, list)) or not all(isinstance(n, str) for n in notes):
        raise DTypeError(f"notes must be a sequence of str, got {notes!r}")
    lines = ["# resolved kornia-selc training configuration", *(f"# {note}" for note in notes)]
    lines += [f"{k} = {_toml_value(v)}" for k, v in config.to_dict().items()]
    return atomic_write_text(target, "\n".join(lines) + "\n")


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--config`` and one ``--<field>`` option per configuration field (dashes or underscores)."""
    if not isinstance(parser, argparse.ArgumentParser):
        raise DTypeError(f"parser must be an argparse.ArgumentParser, got {type(parser).__name__}")
    parser.add_argument(
        "--config",
        default=None,
        help=f"TOML recipe: a file, or the name of a shipped recipe ({', '.join(RECIPES)})",
    )
    group = parser.add_argument_group("configuration overrides (default: the recipe's value)")
    for name, default in _DEFAULTS.items():
        flag = "--" + name.replace("_", "-")
        kind = "true/false" if isinstance(default, bool) else type(default).__name__
        group.add_argument(flag, dest=name, default=None, metavar=kind.upper(), help=f"(default {default!r})")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """Build the configuration from ``--config`` plus the per-field overrides in ``args``."""
    overrides = {name: getattr(args, name, None) for name in _FIELDS}
    return load_config(getattr(args, "config", None), **overrides)
