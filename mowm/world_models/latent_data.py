"""Clips as the latent world model (eq. 2) and its decoder read them.

A clip's frames are looked up in the split's token cache (:class:`~mowm.encoders.cache.
TokenCache`, rows = the clips' frame store rows) and its instruction in the text cache
(:class:`~mowm.encoders.text.TextEmbeddings`). The cache is checked against the clips (row
count), the params (``tokens.grid``) and, when given, the frozen encoder's hash.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from mowm.data.clips import LazyFrames, load_index
from mowm.data.safe_npy import DatasetError
from mowm.encoders.cache import TokenCache
from mowm.encoders.text import TextEmbeddings

STATS_ROWS = 4096  # frames sampled for the per-channel token statistics


def open_tokens(clips_dir: str | os.PathLike[str], tokens_dir: str | os.PathLike[str], *,
                encoder_hash: str | None = None, grid: int | None = None) -> TokenCache:
    """The token cache of a clips split, checked for rows, grid and (optionally) encoder."""
    index, _ = load_index(clips_dir)
    cache = TokenCache(tokens_dir, encoder_hash, frames=len(index["frame_ids"]))
    if grid is not None and cache.grid != grid:
        raise DatasetError(Path(tokens_dir), f"token grid {cache.grid}, but tokens.grid is "
                                             f"{grid} (rerun `mowm cache-tokens`)")
    return cache


def token_stats(tokens: np.ndarray, rows: int = STATS_ROWS) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-channel mean and std [D] of a token store [F, N_s, D] (``rows`` evenly spaced
    frames), what the models normalise their inputs with."""
    pick = np.unique(np.linspace(0, len(tokens) - 1, min(rows, len(tokens))).astype(np.int64))
    x = torch.from_numpy(np.asarray(tokens[pick], dtype=np.float32)).flatten(0, 1)
    return x.mean(0), x.std(0).clamp_min(1e-6)


class LatentClips(Dataset):
    """The clips of one split; item ``i`` is a dict of ``states`` float32 [T+1, N_s, D]
    (s_0 .. s_T, current frame first), ``text`` float32 [N_c, D_text] and ``text_mask`` bool
    [N_c] of its instruction. ``limit`` keeps the first clips only."""

    def __init__(self, clips_dir: str | os.PathLike[str], tokens_dir: str | os.PathLike[str],
                 text: TextEmbeddings, *, encoder_hash: str | None = None,
                 grid: int | None = None, limit: int | None = None) -> None:
        self.path = Path(clips_dir)
        index, meta = load_index(self.path)
        self.cache = open_tokens(clips_dir, tokens_dir, encoder_hash=encoder_hash, grid=grid)
        self.rows = np.asarray(index["clip_frame_rows"][:limit], dtype=np.int64)
        if len(self.rows) == 0:
            raise DatasetError(self.path, "no clips")
        anns: list[str] = meta["lang"]["ann"]
        self.instructions = [anns[int(i)] for i in index["lang_index"][:limit]]
        self.text_rows = text.rows(self.instructions)
        self.text_tokens = torch.from_numpy(np.asarray(text.tokens, dtype=np.float32))
        self.text_mask = torch.from_numpy(np.asarray(text.mask, dtype=bool))
        self.T = int(self.rows.shape[1]) - 1

    @property
    def n_tokens(self) -> int:
        return int(self.cache.tokens.shape[1])

    @property
    def dim(self) -> int:
        return self.cache.dim

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        t = int(self.text_rows[i])
        states = np.asarray(self.cache.tokens[self.rows[i]], dtype=np.float32)
        return {"states": torch.from_numpy(states), "text": self.text_tokens[t],
                "text_mask": self.text_mask[t]}

    def batch(self, n: int | None = None) -> dict[str, torch.Tensor]:
        """The first ``n`` (default all) items stacked: what the evaluations run on."""
        items = [self[i] for i in range(min(len(self), n or len(self)))]
        return {k: torch.stack([it[k] for it in items]) for k in items[0]}


class TokenFrames(LazyFrames, Dataset):
    """Every frame of a split as ``tokens`` float32 [N_s, D] and ``frame`` float32 [3, H, W]
    in [0, 1]: the (input, target) pairs of the latent decoder."""

    def __init__(self, clips_dir: str | os.PathLike[str], tokens_dir: str | os.PathLike[str], *,
                 encoder_hash: str | None = None, grid: int | None = None) -> None:
        self.path = Path(clips_dir)
        self.cache = open_tokens(clips_dir, tokens_dir, encoder_hash=encoder_hash, grid=grid)

    def __len__(self) -> int:
        return len(self.cache)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {"tokens": torch.from_numpy(np.asarray(self.cache.tokens[i], dtype=np.float32)),
                "frame": frames_to_tensor(self.frames[i:i + 1])[0]}


def frames_to_tensor(frames: np.ndarray) -> torch.Tensor:
    """uint8 [..., H, W, 3] -> float32 [..., 3, H, W] in [0, 1]."""
    x = torch.from_numpy(np.array(frames, dtype=np.float32)).div_(255.0)
    return x.movedim(-1, -3)


__all__ = ["LatentClips", "TokenFrames", "frames_to_tensor", "open_tokens", "token_stats"]
