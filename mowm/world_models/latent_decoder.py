"""The latent decoder of paper section 4.3: frozen V-JEPA 2 tokens back to pixels.

Only for visualisation (what the latent world model's predictions look like): the tokens
[B, N_s, D] of a frame are laid out on their row-major grid [B, D, g, g], pass one upsampling
module per entry of ``latent_decoder.channels`` (``ConvTranspose2d(k=4, s=2, p=1)`` +
``BatchNorm2d`` + ``ReLU``, each doubling the side) and an output ``Conv2d`` to RGB with a
sigmoid, and are trained with the MSE to the frame. The image side is ``g * 2**len(channels)``
and must equal ``clips.image_size``. Inputs are normalised per channel with the training
split's statistics (buffers, saved with the weights).

On disk (:func:`save_latent_decoder` / :func:`load_latent_decoder`): ``model_config.json`` and
``model.safetensors``, as the latent world model.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import nn

from mowm.config import ParamsError
from mowm.saved_model import CONFIG_FILE, MODEL_FILE, SavedModel

FORMAT = "mowm-latent-decoder/1"


def decoder_mse(pred: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
    """Section 4.3's reconstruction objective: mean squared error to the frame (in [0, 1])."""
    return (pred - frames).pow(2).mean()


class LatentDecoder(SavedModel):
    """Tokens [B, g*g, D] -> image [B, 3, g * 2**n, g * 2**n] in [0, 1] (n = len(channels))."""

    saved_format = FORMAT
    saved_name = "latent decoder"
    saved_by = "mowm train-latent-decoder"

    def __init__(self, grid: int, token_dim: int, channels: Sequence[int],
                 image_size: int) -> None:
        super().__init__()
        channels = tuple(int(c) for c in channels)
        if not channels or min(channels) < 1:
            raise ParamsError(f"latent_decoder.channels: need >= 1 positive entries, got "
                              f"{list(channels)}")
        side = grid * 2 ** len(channels)
        if side != image_size:
            raise ParamsError(
                f"latent_decoder.channels: {len(channels)} x2 upsampling modules turn the "
                f"tokens.grid {grid} into {side} px, but clips.image_size is {image_size} (need "
                "tokens.grid * 2**len(latent_decoder.channels) == clips.image_size)")
        self.grid, self.token_dim, self.image_size = grid, token_dim, image_size
        self.channels = channels
        self.extra: dict[str, Any] = {}  # saved with the config (e.g. the encoder hash)
        self.register_buffer("token_mean", torch.zeros(token_dim))
        self.register_buffer("token_std", torch.ones(token_dim))
        ups: list[nn.Module] = []
        c_in = token_dim
        for c in channels:
            ups.append(nn.Sequential(nn.ConvTranspose2d(c_in, c, 4, stride=2, padding=1,
                                                        bias=False),
                                     nn.BatchNorm2d(c), nn.ReLU(inplace=True)))
            c_in = c
        self.up = nn.Sequential(*ups)
        self.out = nn.Conv2d(c_in, 3, 3, padding=1)

    def set_token_stats(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Per-channel normalisation of the input tokens (training split statistics)."""
        self.token_mean.copy_(mean.to(self.token_mean))
        self.token_std.copy_(std.to(self.token_std).clamp_min(1e-6))

    def config_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "grid": self.grid, "token_dim": self.token_dim,
                "channels": list(self.channels), "image_size": self.image_size}

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> LatentDecoder:
        """An untrained decoder from a ``model_config.json`` mapping."""
        return cls(config["grid"], config["token_dim"], config["channels"],
                   config["image_size"])

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        """Tokens [..., N_s, D] -> images [..., 3, S, S] (leading dims kept)."""
        lead = tokens.shape[:-2]
        n, d = tokens.shape[-2:]
        if (n, d) != (self.grid * self.grid, self.token_dim):
            raise ValueError(f"tokens must be [..., {self.grid * self.grid}, {self.token_dim}], "
                             f"got {tuple(tokens.shape)}")
        z = ((tokens.reshape(-1, n, d) - self.token_mean) / self.token_std)
        x = z.transpose(1, 2).reshape(-1, d, self.grid, self.grid)  # row-major token grid
        img = torch.sigmoid(self.out(self.up(x)))
        return img.view(*lead, 3, self.image_size, self.image_size)


def save_latent_decoder(model: LatentDecoder, out_dir: str | os.PathLike[str],
                        extra: dict[str, Any] | None = None, *, weights: bool = True) -> Path:
    """``model_config.json`` (plus ``extra``) and, if ``weights``, ``model.safetensors`` (temp
    files, then rename)."""
    return model.save_pretrained(out_dir, extra, weights=weights)


def load_latent_decoder(path: str | os.PathLike[str], device: str | torch.device = "cpu"
                        ) -> LatentDecoder:
    """Rebuild a saved decoder (eval mode); ``model.extra`` holds the saved ``extra``."""
    return LatentDecoder.from_pretrained(path, device)


__all__ = ["CONFIG_FILE", "FORMAT", "MODEL_FILE", "LatentDecoder", "decoder_mse",
           "load_latent_decoder", "save_latent_decoder"]
