"""Label-free training of SELC descriptors (paper Sec. VI-B): configuration, samples, loop, checkpoints."""

from .checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint
from .config import TrainConfig, load_config, save_config
from .trainer import TrainResult, train

__all__ = [
    "TrainConfig",
    "TrainResult",
    "latest_checkpoint",
    "load_checkpoint",
    "load_config",
    "save_checkpoint",
    "save_config",
    "train",
]
