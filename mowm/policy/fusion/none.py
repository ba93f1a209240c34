"""``none``: no world model, the current frame only (a Diffusion Policy baseline; a row the
paper lacks).

A small CNN on the current frame [B, 3, H, W] in [0, 1]: one stride-2 3x3 conv + GroupNorm +
SiLU per entry of ``policy.fusion.none.frame_channels`` (this variant's own setting,
:class:`FrameFusion.Settings`), a 1x1 conv to D, average pooling to the h x w
token grid of the world models' features, plus learned position embeddings (the pooled grid
cannot place a ~3 x 2 pixel block: ``policy.perception`` adds tokens that can, to this and every
other image variant, :mod:`mowm.policy.perception`). The output is
**one time step**, [B, 1, N_s, D]: the current frame has no future, and the action head reads
any number of steps (repeating the tokens T times would add no information).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from mowm.policy.blocks import frame_cnn
from mowm.policy.fusion import FUSIONS, Fusion, token_grid


@FUSIONS.register("none")
class FrameFusion(Fusion):
    """Current-frame tokens of a small CNN, [B, 1, N_s, D]."""

    needs_frame = True

    @dataclass(frozen=True)
    class Settings:
        """``policy.fusion.none``."""

        frame_channels: tuple[int, ...] = (32, 64)  # the CNN: one stride-2 conv per entry

        def __post_init__(self) -> None:
            if not self.frame_channels or min(self.frame_channels) < 1:
                raise ValueError(f"frame_channels: {list(self.frame_channels)} needs one or "
                                 "more widths of at least 1")

    def build(self) -> None:
        cfg, n_tokens, image_size = self.cfg, self.n_tokens, self.image_size
        channels = self.settings.frame_channels
        grid = token_grid(n_tokens)
        if image_size // 2 ** len(channels) < grid:
            raise ValueError(f"fusion 'none': image_size {image_size} halved "
                             f"{len(channels)} times is smaller than the {grid} x "
                             f"{grid} token grid (shorten policy.fusion.none.frame_channels)")
        self.cnn = nn.Sequential(*frame_cnn(channels, cfg.dim, grid))
        self.pos = nn.Parameter(torch.randn(n_tokens, cfg.dim) * 0.02)

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """[B, 3, H, W] in [0, 1] -> [B, 1, N_s, D]."""
        x = self.cnn(inputs["frame"] * 2.0 - 1.0)  # [B, D, h, w]
        return (x.flatten(2).transpose(1, 2) + self.pos).unsqueeze(1)
