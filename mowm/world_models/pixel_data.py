"""What the pixel world model G reads: clips with their instruction tokens, and the latent
spaces its UNet works in (:class:`LatentCodec`: SVD's VAE, lossless space-to-depth, resized
pixels)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import Dataset

from mowm.data.clips import LazyFrames, load_index
from mowm.data.safe_npy import DatasetError
from mowm.encoders.text import TextEmbeddings


class PixelClips(LazyFrames, Dataset):
    """The clips of one split; item ``i`` is a dict of ``frames`` float32 [T+1, 3, H, W] in
    [0, 1] (x_0 first), ``text`` float32 [N_c, D_text] and ``text_mask`` bool [N_c] of its
    instruction. ``limit`` keeps ``limit`` clips evenly spaced over the split (every scene
    and episode of it, not just the first)."""

    def __init__(self, clips_dir: str | os.PathLike[str], text: TextEmbeddings, *,
                 limit: int | None = None) -> None:
        self.path = Path(clips_dir)
        index, meta = load_index(self.path)
        rows = np.asarray(index["clip_frame_rows"], dtype=np.int64)
        n = len(rows)
        if n == 0:
            raise DatasetError(self.path, "no clips")
        self.pick = np.arange(n) if limit is None or limit >= n else np.unique(
            np.linspace(0, n - 1, limit).round().astype(np.int64))
        self.rows = rows[self.pick]
        anns: list[str] = meta["lang"]["ann"]
        self.instructions = [anns[int(i)] for i in index["lang_index"][self.pick]]
        self.text_rows = text.rows(self.instructions)
        self.text_tokens = torch.from_numpy(np.asarray(text.tokens, dtype=np.float32))
        self.text_mask = torch.from_numpy(np.asarray(text.mask, dtype=bool))
        self.T, self.image_size = int(rows.shape[1]) - 1, int(meta["params"]["image_size"])

    def __len__(self) -> int:
        return len(self.pick)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        t = int(self.text_rows[i])
        frames = torch.from_numpy(np.ascontiguousarray(self.frames[self.rows[i]]))
        return {"frames": frames.permute(0, 3, 1, 2).float().div_(255.0),
                "text": self.text_tokens[t], "text_mask": self.text_mask[t]}

    def batch(self, n: int | None = None) -> dict[str, torch.Tensor]:
        """The first ``n`` (default all) items stacked."""
        items = [self[i] for i in range(min(len(self), n or len(self)))]
        return {k: torch.stack([it[k] for it in items]) for k in items[0]}


class LatentCodec(nn.Module):
    """Frames in [-1, 1] [N, 3, H, W] <-> latents [N, C, h, w] (unscaled, as SVD's VAE)."""

    kind = "base"
    channels: int
    factor: int
    scaling_factor: float = 1.0

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def decode(self, z: torch.Tensor, num_frames: int) -> torch.Tensor:
        raise NotImplementedError


class SpaceToDepth(LatentCodec):
    """Lossless: ``f x f`` pixel patches become channels (``pixel_unshuffle``)."""

    kind = "s2d"

    def __init__(self, factor: int) -> None:
        super().__init__()
        self.factor, self.channels = factor, 3 * factor * factor

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return F.pixel_unshuffle(x, self.factor)

    def decode(self, z: torch.Tensor, num_frames: int) -> torch.Tensor:
        return F.pixel_shuffle(z, self.factor)


class Resize(LatentCodec):
    """Low-resolution pixels: area down by ``f``, bilinear back up to decode."""

    kind = "pixel"

    def __init__(self, factor: int) -> None:
        super().__init__()
        self.factor, self.channels = factor, 3

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return F.avg_pool2d(x, self.factor) if self.factor > 1 else x

    def decode(self, z: torch.Tensor, num_frames: int) -> torch.Tensor:
        if self.factor == 1:
            return z
        return F.interpolate(z, scale_factor=self.factor, mode="bilinear", align_corners=False)


class SVDVae(LatentCodec):
    """SVD's ``AutoencoderKLTemporalDecoder``, frozen: ``encode`` is the posterior's mode (what
    the SVD pipeline uses for the conditioning frame), ``decode`` the temporal decoder."""

    kind = "vae"

    def __init__(self, vae: nn.Module) -> None:
        super().__init__()
        self.vae = vae.requires_grad_(False)
        self.channels = int(vae.config.latent_channels)
        self.factor = 2 ** (len(vae.config.block_out_channels) - 1)
        self.scaling_factor = float(vae.config.scaling_factor)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return self.vae.encode(x).latent_dist.mode()

    def decode(self, z: torch.Tensor, num_frames: int) -> torch.Tensor:
        return self.vae.decode(z, num_frames=num_frames).sample


__all__ = ["LatentCodec", "PixelClips", "Resize", "SVDVae", "SpaceToDepth"]
