"""The frozen V-JEPA 2 encoder (transformers ``VJEPA2Model``): config, loading, frame encoding.

Two profiles share this module. ``paper``: ``encoder.pretrained`` names a local
``from_pretrained`` directory (ViT-g), loaded frozen. ``default`` / ``smoke``: a small
:class:`~transformers.VJEPA2Config` built by :func:`build_config` (crop size = our image size)
that ``mowm pretrain-encoder`` trains with the JEPA objective (:mod:`mowm.encoders.jepa`) and
saves with ``save_pretrained``; it is loaded the same way afterwards.

Stills are encoded as V-JEPA 2 encodes images: ImageNet mean/std normalisation (as its video
processor), the frame repeated to one tubelet, the encoder run without masks; the ``h x w``
patch tokens are then average-pooled to the token grid of the world models (``tokens.grid``).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import torch
import torch.nn.functional as F
from transformers import VJEPA2Config, VJEPA2Model

from mowm.config import EncoderConfig

IMAGENET_MEAN = (0.485, 0.456, 0.406)  # V-JEPA 2's video processor (image_mean / image_std)
IMAGENET_STD = (0.229, 0.224, 0.225)
CONFIG_FILE = "config.json"
WEIGHT_SUFFIXES = (".safetensors", ".bin", ".safetensors.index.json", ".bin.index.json")


def build_config(enc: EncoderConfig, image_size: int) -> VJEPA2Config:
    """The small V-JEPA 2 of the default profile: one tubelet per still (``frames_per_clip =
    tubelet_size``), ``crop_size = image_size``, sizes from ``params.encoder``."""
    if image_size % enc.patch_size:
        raise ValueError(f"encoder.patch_size {enc.patch_size} does not divide the image size "
                         f"{image_size}")
    return VJEPA2Config(
        patch_size=enc.patch_size, crop_size=image_size, frames_per_clip=enc.tubelet_size,
        tubelet_size=enc.tubelet_size, hidden_size=enc.hidden_size,
        num_hidden_layers=enc.num_hidden_layers, num_attention_heads=enc.num_attention_heads,
        mlp_ratio=enc.mlp_ratio, pred_hidden_size=enc.pred_hidden_size,
        pred_num_hidden_layers=enc.pred_num_hidden_layers,
        pred_num_attention_heads=enc.pred_num_attention_heads, pred_mlp_ratio=enc.mlp_ratio,
        drop_path_rate=0.0)


def load_encoder(path: str | os.PathLike[str]) -> VJEPA2Model:
    """``VJEPA2Model.from_pretrained`` of a local directory (never the hub), eval mode, frozen."""
    p = Path(path)
    if not (p / CONFIG_FILE).is_file():
        what = "has no config.json" if p.is_dir() else "does not exist"
        raise FileNotFoundError(f"{p}: V-JEPA 2 encoder directory {what} (a local "
                                "save_pretrained dir; run `mowm pretrain-encoder` or set "
                                "encoder.pretrained)")
    model = VJEPA2Model.from_pretrained(str(p), local_files_only=True)
    model.eval()
    model.requires_grad_(False)
    return model


def native_grid(model_or_config: VJEPA2Model | VJEPA2Config) -> int:
    """Side of the encoder's patch grid: ``crop_size // patch_size``."""
    cfg = model_or_config.config if isinstance(model_or_config, VJEPA2Model) else model_or_config
    return int(cfg.crop_size) // int(cfg.patch_size)


def normalize(frames: torch.Tensor) -> torch.Tensor:
    """Frames [B, 3, H, W] in [0, 1] -> ImageNet-normalised (V-JEPA 2's processor)."""
    mean = torch.tensor(IMAGENET_MEAN, dtype=frames.dtype, device=frames.device)
    std = torch.tensor(IMAGENET_STD, dtype=frames.dtype, device=frames.device)
    return (frames - mean[:, None, None]) / std[:, None, None]


def to_tubelet(frames: torch.Tensor, config: VJEPA2Config) -> torch.Tensor:
    """Frames [B, 3, H, W] in [0, 1] -> ``pixel_values_videos`` [B, tubelet, 3, S, S]: resized
    to the crop size when they differ, normalised, each still repeated to one tubelet."""
    if frames.ndim != 4 or frames.shape[1] != 3:
        raise ValueError(f"frames must be [B, 3, H, W], got {tuple(frames.shape)}")
    size = int(config.crop_size)
    if tuple(frames.shape[-2:]) != (size, size):
        frames = F.interpolate(frames, size=(size, size), mode="bilinear", align_corners=False,
                               antialias=True)
    x = normalize(frames)
    return x.unsqueeze(1).expand(-1, int(config.tubelet_size), -1, -1, -1)


def pool_grid(tokens: torch.Tensor, grid: int | None) -> torch.Tensor:
    """Patch tokens [B, h*w, D] (row-major grid) -> [B, grid*grid, D] by average pooling
    (``grid`` None or equal to ``h``: unchanged)."""
    b, n, d = tokens.shape
    h = int(round(n ** 0.5))
    if h * h != n:
        raise ValueError(f"{n} tokens are not a square patch grid")
    if grid is None or grid == h:
        return tokens
    if not 1 <= grid <= h:
        raise ValueError(f"token grid {grid} is larger than the patch grid {h}")
    x = tokens.transpose(1, 2).reshape(b, d, h, h)
    return F.adaptive_avg_pool2d(x, grid).flatten(2).transpose(1, 2)


def encode_frames(model: VJEPA2Model, frames: torch.Tensor, grid: int | None) -> torch.Tensor:
    """Tokens of stills: frames float [B, 3, H, W] in [0, 1] -> [B, grid*grid, D] (``grid``
    None: the native ``h*w``). The encoder sees the whole frame (no masks, no predictor).
    Callers wrap it in ``torch.no_grad()``."""
    param = next(model.parameters())
    x = to_tubelet(frames.to(device=param.device, dtype=param.dtype), model.config)
    out = model(pixel_values_videos=x, skip_predictor=True).last_hidden_state
    g = native_grid(model)
    if out.shape[1] != g * g:
        raise ValueError(f"encoder returned {out.shape[1]} tokens for one tubelet, expected "
                         f"{g}x{g}")
    return pool_grid(out, grid)


def _weight_files(p: Path) -> list[Path]:
    return sorted(f for f in p.iterdir() if f.is_file() and f.name.endswith(WEIGHT_SUFFIXES))


def encoder_hash(path: str | os.PathLike[str]) -> str:
    """sha256 (hex) over ``config.json`` and the weight files of an encoder directory, each
    as its name, size and bytes (streamed), in name order: what token caches are keyed by."""
    p = Path(path)
    if not (p / CONFIG_FILE).is_file():
        raise FileNotFoundError(f"{p}: no config.json; not a V-JEPA 2 encoder directory")
    weights = _weight_files(p)
    if not weights:
        raise FileNotFoundError(f"{p}: no weight files (*.safetensors / *.bin)")
    h = hashlib.sha256()
    for f in [p / CONFIG_FILE, *weights]:
        h.update(f"{f.name}\0{f.stat().st_size}\0".encode())
        with f.open("rb") as fh:
            while chunk := fh.read(1 << 20):
                h.update(chunk)
    return h.hexdigest()


__all__ = ["IMAGENET_MEAN", "IMAGENET_STD", "build_config", "encode_frames", "encoder_hash",
           "load_encoder", "native_grid", "normalize", "pool_grid", "to_tubelet"]
