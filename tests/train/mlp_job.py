"""A tiny training job for the trainer tests (run as a script, also under torchrun).

``python mlp_job.py OUT --steps N [--ckpt-every K] [--sleep S] [--track URI] [--precision P]
[--diverge]``:
an MLP with
dropout on a fixed random regression set; the loss draws torch, numpy and python random numbers,
so an exact resume needs every RNG state and the data order restored. ``--diverge`` nudges
rank 1's weights outside the optimiser (DDP syncs gradients, not weights), as a rank that fell
out of step would.
"""

from __future__ import annotations

import argparse
import os
import random
import time
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_model
from torch import nn
from torch.utils.data import Dataset

from mowm.train import TrainConfig, Trainer, seed_everything

SAMPLES = 44  # 5 full batches of 8 per epoch, 4 samples left over


class Regression(Dataset):
    """``SAMPLES`` fixed (x [6], y [1]) pairs."""

    def __init__(self) -> None:
        g = torch.Generator().manual_seed(123)
        self.x = torch.randn(SAMPLES, 6, generator=g)
        self.y = self.x.sum(1, keepdim=True).sin()

    def __len__(self) -> int:
        return SAMPLES

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        return self.x[i], self.y[i]


def make_model() -> nn.Module:
    """The MLP (seeded by the caller)."""
    return nn.Sequential(nn.Linear(6, 32), nn.ReLU(), nn.Dropout(0.2), nn.Linear(32, 1))


def make_loss(sleep: float = 0.0, diverge: bool = False):
    """Noisy MSE drawing from torch, numpy and python RNGs; sleeps ``sleep`` s per step;
    ``diverge``: rank 1 nudges its weights every step."""

    def loss_fn(model: nn.Module, batch: tuple[torch.Tensor, torch.Tensor]):
        x, y = batch
        if diverge and os.environ.get("RANK") == "1":
            with torch.no_grad():
                next(model.parameters()).add_(1e-3)
        noise = torch.randn_like(x) * 0.1 + float(np.random.rand()) * 0.01 + random.random() * 0.01
        loss = ((model(x + noise) - y) ** 2).mean()
        if sleep:
            time.sleep(sleep)
        return loss, {"noise": noise.abs().mean()}

    return loss_fn


def config(steps: int, ckpt_every: int, precision: str = "fp32") -> TrainConfig:
    """A schedule with warmup, annealed weight decay and clipping, so all of them matter."""
    return TrainConfig(steps=steps, batch_size=8, lr=1e-2, warmup=3, weight_decay=0.1,
                       final_weight_decay=0.2, grad_clip=0.5, seed=0,
                       checkpoint_every=ckpt_every, log_every=4, precision=precision)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("out", type=Path)
    p.add_argument("--steps", type=int, default=24)
    p.add_argument("--ckpt-every", type=int, default=3)
    p.add_argument("--sleep", type=float, default=0.0)
    p.add_argument("--track", default=None)
    p.add_argument("--precision", default="fp32")
    p.add_argument("--diverge", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(1)
    seed_everything(0)
    model = make_model()
    trainer = Trainer(model, Regression(), make_loss(args.sleep, args.diverge),
                      config(args.steps, args.ckpt_every, args.precision), args.out,
                      stage="test_mlp",
                      track=args.track is not None, tracking_uri=args.track, progress=False)
    result = trainer.fit()
    rank = int(os.environ.get("RANK", "0"))
    if rank != 0:  # every rank's weights, to check that DDP kept them in sync
        save_model(model, str(args.out / f"rank{rank}.safetensors"))
    print(f"rank {rank}: step {result.step} loss {result.loss:.6f}", flush=True)


if __name__ == "__main__":
    main()
