"""Synthetic clips, token caches and text caches for the world-model tests.

A clip is a bright square moving on a dark 32 px frame in the direction its instruction names,
so the tokens (pooled pixels through a fixed random projection, written with the real
:func:`mowm.encoders.cache.write_split`) carry a motion that the text predicts.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from mowm.config import ROOT, Params, TrackingConfig, load_params
from mowm.data.clips import FORMAT as CLIPS_FORMAT
from mowm.encoders.cache import write_split
from mowm.encoders.text import TextEmbeddings, save_text_embeddings
from mowm.paths import SPLITS, clips_split, text_file, tokens_split

DIRECTIONS = {"push the block left": (0, -1), "push the block right": (0, 1),
              "lift the block up": (-1, 0), "slide the block down": (1, 0)}
TOKEN_DIM = 24
TEXT_DIM = 32
TEXT_TOKENS = 6
HASH = "synthetic-encoder-0123456789"


def smoke_params(mlflow_uri: str) -> Params:
    """The smoke profile (T=2, 32 px, grid 2) tracked to ``mlflow_uri``; paths stay relative
    (the tests chdir into a temp dir)."""
    p = load_params(ROOT / "params.yaml", ROOT / "workflow" / "params" / "smoke.yaml")
    return dataclasses.replace(p, tracking=TrackingConfig(uri=mlflow_uri, experiment="test"))


STAGE_FILES = ["metrics.json", "model.safetensors", "model_config.json", "trainer_state.json"]


def stage_metrics(s: dict[str, Any], out: Path, keys: set[str], steps: int) -> dict[str, Any]:
    """The ``metrics.json`` of the stage run ``s``, after checking that it wrote exactly the
    model files to ``out`` (no temp dirs left beside it), ``keys`` among the metrics and the
    final ``step``."""
    assert s["out"] == out and sorted(p.name for p in out.iterdir()) == STAGE_FILES
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no temp dirs
    metrics = json.loads((out / "metrics.json").read_text())
    assert keys <= set(metrics) and metrics["step"] == steps
    return metrics


def assert_resumes(train: Callable[[], dict[str, Any]], out: Path, s: dict[str, Any],
                   metrics: dict[str, Any]) -> None:
    """A second ``train()`` resumes the finished run ``s`` from its final checkpoint: the same
    weights in ``out``, the same ``metrics``, the same tracking run."""
    before = (out / "model.safetensors").read_bytes()
    again = train()
    assert (out / "model.safetensors").read_bytes() == before
    assert again["metrics"] == metrics and again["run_id"] == s["run_id"]


def write_clips(split_dir: Path, n_clips: int, T: int, size: int, seed: int) -> None:
    """A clips split in the ``mowm-clips/1`` format: frames.npy, index.npz, meta.json."""
    rng = np.random.default_rng(seed)
    anns = list(DIRECTIONS)
    frames = np.zeros((n_clips * (T + 1), size, size, 3), dtype=np.uint8)
    lang = rng.integers(0, len(anns), n_clips)
    side, speed = size // 4, size // 8
    for c in range(n_clips):
        dy, dx = DIRECTIONS[anns[lang[c]]]
        y0, x0 = rng.integers(side, size - 2 * side, 2)
        color = rng.integers(128, 256, 3)
        for t in range(T + 1):
            y = int(np.clip(y0 + dy * speed * t, 0, size - side))
            x = int(np.clip(x0 + dx * speed * t, 0, size - side))
            frames[c * (T + 1) + t, y:y + side, x:x + side] = color
    split_dir.mkdir(parents=True, exist_ok=True)
    np.save(split_dir / "frames.npy", frames)
    rows = np.arange(n_clips * (T + 1)).reshape(n_clips, T + 1)
    np.savez(split_dir / "index.npz", frame_ids=np.arange(len(frames)), clip_frame_rows=rows,
             clip_frame_ids=rows, lang_index=lang, in_window=np.ones(n_clips, dtype=bool))
    meta = {"format": CLIPS_FORMAT, "params": {"T": T, "interval": 4, "chunk_len": 4 * T,
                                               "image_size": size},
            "lang": {"ann": anns, "task": [a.replace(" ", "_") for a in anns]}}
    (split_dir / "meta.json").write_text(json.dumps(meta))


def encoder(grid: int, dim: int = TOKEN_DIM, seed: int = 0):
    """A deterministic stand-in for the frozen encoder: [B,3,H,W] -> [B, grid*grid, dim]."""
    proj = torch.randn(3 * 16, dim, generator=torch.Generator().manual_seed(seed)) / 4

    def encode(x: torch.Tensor) -> torch.Tensor:
        cells = F.pixel_unshuffle(F.adaptive_avg_pool2d(x, 4 * grid), 4)  # [B, 48, g, g]
        return torch.tanh(cells.flatten(2).transpose(1, 2) @ proj)

    return encode


def write_text(path: Path, seed: int = 0) -> TextEmbeddings:
    """Random per-token features of the instructions (distinct per instruction)."""
    rng = np.random.default_rng(seed)
    n = len(DIRECTIONS)
    mask = np.zeros((n, TEXT_TOKENS), dtype=bool)
    for i in range(n):
        mask[i, :3 + i % 3] = True
    tokens = rng.standard_normal((n, TEXT_TOKENS, TEXT_DIM)).astype(np.float32) * mask[..., None]
    emb = TextEmbeddings(tuple(DIRECTIONS), tokens, mask, tokens.mean(1), "synthetic")
    save_text_embeddings(path, emb)
    return emb


def make_data(params: Params, n_train: int = 48, n_val: int = 16,
              encoder_hash: str = HASH) -> None:
    """Clips, token caches and the text cache of ``params`` (relative to the cwd)."""
    T, size, grid = params.clips.T, params.clips.image_size, params.tokens.grid
    assert grid is not None
    for split, n, seed in zip(SPLITS, (n_train, n_val), (1, 2), strict=True):
        write_clips(clips_split(params, split), n, T, size, seed)
        frames = np.load(clips_split(params, split) / "frames.npy")
        write_split(tokens_split(params, split), frames, encoder(grid), grid=grid,
                    encoder_hash=encoder_hash, batch_size=32, info={})
    write_text(text_file(params))
