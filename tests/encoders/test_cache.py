"""Tests for mowm.encoders.cache: the fp16 memory-mapped token cache and its staleness checks."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mowm.data.safe_npy import DatasetError
from mowm.encoders.cache import TOKENS_FILE, TokenCache, write_split


def _encode(x: torch.Tensor) -> torch.Tensor:
    """[B,3,H,W] -> [B, 4, 3]: mean colour of the four quadrants (a known, checkable encoder)."""
    b, c, h, w = x.shape
    q = x.reshape(b, c, 2, h // 2, 2, w // 2).mean(dim=(3, 5))  # [B, 3, 2, 2]
    return q.flatten(2).transpose(1, 2)


@pytest.fixture()
def frames() -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, size=(13, 8, 8, 3), dtype=np.uint8)


def test_rows_align_with_frames_and_are_fp16_memmap(tmp_path, frames) -> None:
    n_s = write_split(tmp_path / "training", frames, _encode, grid=2, encoder_hash="abc",
                      batch_size=5, info={"clips": "x"})
    assert n_s == 4
    cache = TokenCache(tmp_path / "training", encoder_hash="abc", frames=len(frames))
    assert isinstance(cache.tokens, np.memmap) and cache.tokens.dtype == np.float16
    assert cache.tokens.shape == (13, 4, 3) and cache.grid == 2 and cache.dim == 3
    want = _encode(torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255).numpy()
    np.testing.assert_allclose(cache.tokens.astype(np.float32), want, atol=1e-3)
    meta = json.loads((tmp_path / "training" / "meta.json").read_text())
    assert meta["encoder_hash"] == "abc" and meta["frames"] == 13 and meta["clips"] == "x"


def test_stale_cache_is_refused(tmp_path, frames) -> None:
    write_split(tmp_path / "s", frames, _encode, grid=2, encoder_hash="old-encoder",
                batch_size=4, info={})
    with pytest.raises(DatasetError, match="stale token cache"):
        TokenCache(tmp_path / "s", encoder_hash="new-encoder")
    with pytest.raises(DatasetError, match="clips changed"):
        TokenCache(tmp_path / "s", encoder_hash="old-encoder", frames=12)


def test_missing_or_broken_cache_names_the_path(tmp_path, frames) -> None:
    with pytest.raises(DatasetError, match="cache-tokens"):
        TokenCache(tmp_path / "nothing")
    write_split(tmp_path / "s", frames, _encode, grid=2, encoder_hash="h", batch_size=4,
                info={})
    np.save(tmp_path / "s" / TOKENS_FILE, np.zeros((13, 4, 3), dtype=np.float32))
    with pytest.raises(DatasetError, match="float16"):
        TokenCache(tmp_path / "s")
