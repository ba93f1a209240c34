"""Optimisation settings of a training stage: :class:`TrainConfig`, AdamW, the schedules.

The schedules (paper section 4.1: AdamW with a cosine learning-rate schedule and annealed
weight decay) are pure functions of the optimiser step, so a resumed run needs nothing but the
step to continue them exactly.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import nn


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """Optimisation settings of one training stage (built from its params section)."""

    steps: int
    batch_size: int = 16
    lr: float = 1e-4
    final_lr: float = 0.0
    warmup: int = 0
    weight_decay: float = 0.05
    final_weight_decay: float | None = None
    betas: tuple[float, float] = (0.9, 0.999)
    grad_clip: float = 1.0  # max gradient norm; <= 0 disables clipping
    seed: int = 0
    precision: str = "fp32"  # fp32 | bf16 (autocast, fp32 master weights): mowm.train.precision
    checkpoint_every: int = 500
    keep_checkpoints: int = 2
    log_every: int = 10
    num_workers: int = 0
    ema: float = 0.0  # decay of the EMA weights evaluated and saved (mowm.train.ema); 0: none

    #: fields that may change between a killed run and its resume: they do not change the
    #: trained weights (pretrain_encoder's probe_* keys only score the result, and
    #: policy.instruction_snap only changes rollouts)
    RESUME_FREE: ClassVar[tuple[str, ...]] = ("checkpoint_every", "keep_checkpoints",
                                              "log_every", "num_workers", "threads",
                                              "probe_frames", "probe_ridge",
                                              "probe_random_seeds", "instruction_snap")

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "checkpoint_every", "log_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not 0 <= self.warmup <= self.steps:
            raise ValueError(f"TrainConfig.warmup {self.warmup} must be in 0..steps")
        if self.precision not in ("fp32", "bf16"):
            raise ValueError(f"TrainConfig.precision {self.precision!r} is not fp32|bf16")
        if not 0.0 <= self.ema < 1.0:
            raise ValueError(f"TrainConfig.ema {self.ema} must be in [0, 1)")
        if self.lr <= 0 or self.final_lr < 0 or self.weight_decay < 0:
            raise ValueError("TrainConfig: lr must be > 0, final_lr and weight_decay >= 0")

    @classmethod
    def from_section(cls, section: Any, **overrides: Any) -> TrainConfig:
        """The fields of ``section`` (a stage's params dataclass) named like ours, then
        ``overrides`` (e.g. ``seed=params.base.seed``)."""
        names = {f.name for f in dataclasses.fields(cls)}
        values = {n: getattr(section, n) for n in names if hasattr(section, n)}
        values.update(overrides)
        if "betas" in values:
            values["betas"] = tuple(values["betas"])
        return cls(**values)

    @classmethod
    def for_stage(cls, section: Any, base: Any, **overrides: Any) -> TrainConfig:
        """:meth:`from_section` with the run's seed (``base.seed``) and the stage's precision
        (the section's ``precision``, else ``base.precision``), then ``overrides``."""
        from mowm.train.precision import stage_precision

        return cls.from_section(section, **{"seed": base.seed,
                                            "precision": stage_precision(base, section),
                                            **overrides})


def cosine_lr(step: int, *, lr: float, total: int, warmup: int = 0, final_lr: float = 0.0) -> float:
    """Learning rate of optimiser step ``step`` (0-based): linear warmup, then cosine decay.

    ``lr * (step + 1) / warmup`` for ``step < warmup``; afterwards
    ``final_lr + (lr - final_lr) * (1 + cos(pi * p)) / 2`` with
    ``p = (step - warmup) / (total - warmup)`` clipped to [0, 1].
    """
    if step < warmup:
        return lr * (step + 1) / warmup
    if total <= warmup:
        return lr
    p = min(1.0, (step - warmup) / (total - warmup))
    return final_lr + (lr - final_lr) * 0.5 * (1.0 + math.cos(math.pi * p))


def cosine_weight_decay(step: int, *, start: float, end: float | None, total: int) -> float:
    """Weight decay annealed from ``start`` to ``end`` along a cosine (constant if ``end`` is
    None), as V-JEPA 2's trainer does; the paper anneals 0.04 to 0.04."""
    if end is None or total <= 0:
        return start
    p = min(1.0, step / total)
    return end + (start - end) * 0.5 * (1.0 + math.cos(math.pi * p))


def build_optimizer(model: nn.Module, cfg: TrainConfig) -> torch.optim.AdamW:
    """AdamW; weight decay on parameters with >= 2 dims only (not biases, norms, embeddings
    of one dim). Frozen parameters are left out."""
    decay = [p for p in model.parameters() if p.requires_grad and p.ndim >= 2]
    other = [p for p in model.parameters() if p.requires_grad and p.ndim < 2]
    groups = [{"params": decay, "weight_decay": cfg.weight_decay, "apply_wd": True},
              {"params": other, "weight_decay": 0.0, "apply_wd": False}]
    groups = [g for g in groups if g["params"]]
    if not groups:
        raise ValueError("the model has no trainable parameters")
    return torch.optim.AdamW(groups, lr=cfg.lr, betas=cfg.betas)


def apply_schedule(optimizer: torch.optim.Optimizer, step: int, cfg: TrainConfig) -> tuple[
        float, float]:
    """Set lr and weight decay of optimiser step ``step``; returns both."""
    lr = cosine_lr(step, lr=cfg.lr, total=cfg.steps, warmup=cfg.warmup, final_lr=cfg.final_lr)
    wd = cosine_weight_decay(step, start=cfg.weight_decay, end=cfg.final_weight_decay,
                             total=cfg.steps)
    for g in optimizer.param_groups:
        g["lr"] = lr
        if g.get("apply_wd"):
            g["weight_decay"] = wd
    return lr, wd


__all__ = ["TrainConfig", "apply_schedule", "build_optimizer", "cosine_lr", "cosine_weight_decay"]
