"""The shared trainer of every training stage (see :mod:`mowm.train.trainer`)."""

from mowm.train.checkpoint import latest_checkpoint, seed_everything
from mowm.train.trainer import TrainConfig, Trainer, TrainResult

__all__ = ["TrainConfig", "TrainResult", "Trainer", "latest_checkpoint", "seed_everything"]
