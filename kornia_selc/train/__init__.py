"""Label-free training of SELC descriptors (paper Sec. VI-B): configuration, samples, loop, checkpoints."""

from .checkpoint import CheckpointWriteError, latest_checkpoint, load_checkpoint, save_checkpoint
from .config import RECIPES, ConfigError, TrainConfig, load_config, save_config
from .resume import ResumeError
from .trainer import TrainResult, train

__all__ = [
    "RECIPES",
    "CheckpointWriteError",
    "ConfigError",
    "ResumeError",
    "TrainConfig",
    "TrainResult",
    "latest_checkpoint",
    "load_checkpoint",
    "load_config",
    "save_checkpoint",
    "save_config",
    "train",
]
