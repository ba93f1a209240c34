"""EMA weights for the shared trainer (``TrainConfig.ema``): diffusers' ``EMAModel``.

The average is what a stage evaluates and saves (Diffusion Policy and VPP evaluate EMA
weights); training keeps stepping the raw weights. Its shadow parameters and step count travel
in the trainer's checkpoints (:func:`state_tensors` / :func:`load_state_tensors`), so a
killed and resumed run ends with the same averaged weights as an uninterrupted one.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping

import torch
from torch import nn

PREFIX = "ema/"


class WeightAverage:
    """An exponential moving average of ``model``'s parameters (decay ``decay``, with
    diffusers' default warm-up ``min(decay, (1 + n) / (10 + n))``)."""

    def __init__(self, model: nn.Module, decay: float) -> None:
        from diffusers.training_utils import EMAModel

        if not 0.0 < decay < 1.0:
            raise ValueError(f"EMA decay {decay} must be in (0, 1)")
        self.params = [p for p in model.parameters()]
        self.ema = EMAModel(self.params, decay=decay)

    @torch.no_grad()
    def step(self) -> None:
        """Fold the current weights into the average (after an optimiser step)."""
        self.ema.step(self.params)

    @property
    def steps(self) -> int:
        return int(self.ema.optimization_step)

    def state_tensors(self) -> dict[str, torch.Tensor]:
        """The shadow parameters, keyed ``ema/<i>``, for a checkpoint."""
        return {f"{PREFIX}{i}": s.detach().clone().contiguous()
                for i, s in enumerate(self.ema.shadow_params)}

    def load_state_tensors(self, tensors: Mapping[str, torch.Tensor], steps: int) -> None:
        """Restore what :meth:`state_tensors` saved after ``steps`` updates."""
        shadow = self.ema.shadow_params
        missing = [i for i in range(len(shadow)) if f"{PREFIX}{i}" not in tensors]
        if missing:
            raise ValueError(f"checkpoint lacks EMA weights {missing[:3]}... of {len(shadow)}")
        for i, s in enumerate(shadow):
            s.copy_(tensors[f"{PREFIX}{i}"])
        self.ema.optimization_step = steps

    @contextlib.contextmanager
    def applied(self) -> Iterator[None]:
        """The model holds the averaged weights inside the block, its own ones after it."""
        self.ema.store(self.params)
        self.ema.copy_to(self.params)
        try:
            yield
        finally:
            self.ema.restore(self.params)

    def copy_to_model(self) -> None:
        """Leave the averaged weights in the model (the end of training)."""
        self.ema.copy_to(self.params)


__all__ = ["PREFIX", "WeightAverage"]
