"""Spatial-softmax keypoints of a frame (Levine et al. 2016; robomimic's and Diffusion Policy's
image readout): a small CNN (half resolution by default), K feature maps, and for each map the
expected image coordinate under its softmax, (x_k, y_k) in [-1, 1]. Each keypoint becomes one token,
``Linear(x_k, y_k) + e_k`` (a learned embedding per map).

Average pooling to the 4 x 4 token grid keeps only which 16 x 16-pixel cell a feature is in; a
CALVIN block is ~3 x 2 pixels of a 64 px frame, and no linear probe of the pooled features, the
encoder's tokens or the world models' features places the blocks (R^2 <= 0.1 on new layouts of
the seen scenes, experiments/feature_probe.py), where a keypoint is a coordinate by
construction.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class SpatialSoftmax(nn.Module):
    """[B, K, H, W] feature maps -> [B, K, 2] expected (x, y) in [-1, 1] (a learned
    temperature)."""

    def __init__(self) -> None:
        super().__init__()
        self.log_temperature = nn.Parameter(torch.zeros(()))

    def forward(self, maps: torch.Tensor) -> torch.Tensor:
        b, k, h, w = maps.shape
        p = torch.softmax(maps.flatten(2).float() / self.log_temperature.exp(), dim=-1)
        ys = torch.linspace(-1.0, 1.0, h, device=maps.device)
        xs = torch.linspace(-1.0, 1.0, w, device=maps.device)
        grid = torch.stack(torch.meshgrid(xs, ys, indexing="xy"), -1).reshape(h * w, 2)
        return p @ grid  # [B, K, 2]


class KeypointTokens(nn.Module):
    """Frame [B, 3, H, W] in [-1, 1] -> K keypoint tokens [B, K, D]: 3x3 convs of widths
    ``channels`` and ``strides`` (default: one stride-2 conv, then stride 1; ``(2, 2)`` puts
    the maps at a quarter of the frame's side, a quarter of the later layers' work), a 1x1 conv
    to K maps and :class:`SpatialSoftmax`."""

    def __init__(self, keypoints: int, channels: tuple[int, ...], dim: int,
                 strides: tuple[int, ...] | None = None) -> None:
        super().__init__()
        strides = strides if strides is not None else (2,) + (1,) * (len(channels) - 1)
        if len(strides) != len(channels):
            raise ValueError(f"keypoint_strides: {list(strides)} needs one stride per width "
                             f"{list(channels)}")
        layers: list[nn.Module] = []
        c_in = 3
        for c, s in zip(channels, strides, strict=True):
            layers += [nn.Conv2d(c_in, c, 3, stride=s, padding=1),
                       nn.GroupNorm(math.gcd(8, c), c), nn.SiLU()]
            c_in = c
        layers.append(nn.Conv2d(c_in, keypoints, 1))
        self.cnn = nn.Sequential(*layers)
        self.softmax = SpatialSoftmax()
        self.coord = nn.Linear(2, dim)
        self.embed = nn.Parameter(torch.randn(keypoints, dim) * 0.02)

    def forward(self, frame: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The tokens [B, K, D] and the keypoints [B, K, 2] they embed."""
        xy = self.softmax(self.cnn(frame))  # [B, K, 2]
        return self.coord(xy.to(self.embed.dtype)) + self.embed, xy
