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

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_model, save_model
from torch import nn

from mowm.config import ParamsError

FORMAT = "mowm-latent-decoder/1"
CONFIG_FILE = "model_config.json"
MODEL_FILE = "model.safetensors"


def decoder_mse(pred: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
    """Section 4.3's reconstruction objective: mean squared error to the frame (in [0, 1])."""
    return (pred - frames).pow(2).mean()


class LatentDecoder(nn.Module):
    """Tokens [B, g*g, D] -> image [B, 3, g * 2**n, g * 2**n] in [0, 1] (n = len(channels))."""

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
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if weights:
        tmp = out / f".{MODEL_FILE}.tmp-{os.getpid()}"
        save_model(model, str(tmp))
        os.replace(tmp, out / MODEL_FILE)
    tmp = out / f".{CONFIG_FILE}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps({**model.config_dict(), "extra": dict(extra or {})}, indent=1,
                              sort_keys=True) + "\n")
    os.replace(tmp, out / CONFIG_FILE)
    return out


def load_latent_decoder(path: str | os.PathLike[str], device: str | torch.device = "cpu"
                        ) -> LatentDecoder:
    """Rebuild a saved decoder (eval mode)."""
    f = Path(path) / CONFIG_FILE
    if not f.is_file():
        raise FileNotFoundError(f"{f}: no latent decoder here (run `mowm train-latent-decoder`)")
    cfg = json.loads(f.read_text())
    if cfg.get("format") != FORMAT:
        raise ValueError(f"{f}: format {cfg.get('format')!r} is not {FORMAT}")
    model = LatentDecoder(cfg["grid"], cfg["token_dim"], cfg["channels"], cfg["image_size"])
    load_model(model, str(Path(path) / MODEL_FILE), strict=True, device=str(device))
    return model.to(device).eval()


__all__ = ["CONFIG_FILE", "FORMAT", "MODEL_FILE", "LatentDecoder", "decoder_mse",
           "load_latent_decoder", "save_latent_decoder"]
