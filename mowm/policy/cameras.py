"""Other cameras for the action head (``policy.cameras``): CALVIN's gripper camera, AgileX's
wrist cameras.

The paper's policy (eq. 4-7) reads the static / top-down camera only, through the world models
(and ``none``'s frame CNN). CALVIN policies such as HULC, GR-1 and MDT also read the gripper
camera, and AgileX's rig has a camera on each wrist. With ``policy.cameras`` (keys of the clips'
``clips.cameras``) each of those current frames [B, 3, H, W] goes through its own small CNN
(one stride-2 3x3 conv + GroupNorm + SiLU per width, as ``none``'s, a 1x1 conv to D, average
pooling to ``policy.camera_grid`` x ``camera_grid``), plus learned position embeddings of
its own: [B, n_cameras * grid^2, D] tokens that the head reads once besides Phi_final
(:class:`~mowm.policy.head.HeadCondition`'s ``extra``). The world models still see the static
camera alone: their features are eq. 1-3's. Off (``[]``, the default) the policy is the paper's.
"""

from __future__ import annotations

import torch
from torch import nn

from mowm.policy.blocks import frame_cnn

#: the CNN's widths (stride 2 each: 64 px -> 16 x 16 before pooling)
CHANNELS = (32, 64)


class CameraTokens(nn.Module):
    """The current frames of ``cameras`` [B, 3, H, W] in [0, 1] -> [B, out_tokens, D]."""

    def __init__(self, cameras: tuple[str, ...], *, dim: int, grid: int, image_size: int) -> None:
        super().__init__()
        if not cameras:
            raise ValueError("policy.cameras is empty (no camera to encode)")
        if image_size // 2 ** len(CHANNELS) < grid:
            raise ValueError(f"policy.camera_grid: {grid} exceeds the {image_size} px frame "
                             f"halved {len(CHANNELS)} times")
        self.cameras, self.image_size = tuple(cameras), image_size
        self.cnns = nn.ModuleList(nn.Sequential(*frame_cnn(CHANNELS, dim, grid))
                                  for _ in self.cameras)
        self.pos = nn.Parameter(torch.randn(len(self.cameras), grid * grid, dim) * 0.02)
        self.out_tokens = len(self.cameras) * grid * grid

    def needs(self) -> tuple[str, ...]:
        """The policy-batch keys it reads: the cameras' own (``rgb_gripper``, ...)."""
        return self.cameras

    def forward(self, frames: dict[str, torch.Tensor]) -> torch.Tensor:
        """Each camera's [B, 3, H, W] in [0, 1] -> [B, out_tokens, D] (camera after camera)."""
        out = []
        for i, key in enumerate(self.cameras):
            x = frames.get(key)
            if x is None:
                raise ValueError(f"policy batch needs {key!r} (policy.cameras)")
            if x.ndim != 4 or x.shape[1] != 3 or \
                    tuple(x.shape[-2:]) != (self.image_size, self.image_size):
                raise ValueError(f"policy.cameras: {key} has shape {tuple(x.shape)}, expected "
                                 f"[B, 3, {self.image_size}, {self.image_size}]")
            t = self.cnns[i](x * 2.0 - 1.0).flatten(2).transpose(1, 2)  # [B, grid^2, D]
            out.append(t + self.pos[i])
        return torch.cat(out, dim=1)


__all__ = ["CHANNELS", "CameraTokens"]
