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


def test_cache_tokens_stage_encodes_every_clip_frame(tmp_path, tiny_clips, monkeypatch) -> None:
    """``mowm cache-tokens`` with a (random) local V-JEPA 2 dir: both splits, aligned rows."""
    from transformers import VJEPA2Model

    from mowm.cli import main
    from mowm.config import EncoderConfig, load_params
    from mowm.data.clips import ClipDataset
    from mowm.encoders.vjepa import build_config, encode_frames, encoder_hash, load_encoder
    from tests.conftest import ROOT

    torch.manual_seed(0)
    cfg = build_config(EncoderConfig(hidden_size=32, num_hidden_layers=1, num_attention_heads=2,
                                     pred_hidden_size=16, pred_num_hidden_layers=1,
                                     pred_num_attention_heads=2), 32)
    enc_dir = tmp_path / "encoder"
    VJEPA2Model(cfg).save_pretrained(enc_dir)
    overlay = tmp_path / "o.yaml"
    overlay.write_text(f"base: {{profile: smoke}}\nclips: {{root: {tiny_clips}}}\n"
                       f"encoder: {{pretrained: {enc_dir}}}\n"
                       f"tokens: {{root: {tmp_path / 'tokens'}, grid: 2, batch_size: 7}}\n")
    argv = ["cache-tokens", "--no-progress", "--params", str(ROOT / "params.yaml"),
            "--params", str(ROOT / "workflow/params/smoke.yaml"), "--params", str(overlay)]
    assert main(argv) == 0
    params = load_params(ROOT / "params.yaml", ROOT / "workflow/params/smoke.yaml", overlay)
    model, digest = load_encoder(enc_dir), encoder_hash(enc_dir)
    for split in ("training", "validation"):
        ds = ClipDataset(tiny_clips / "smoke" / split)
        cache = TokenCache(tmp_path / "tokens" / "smoke" / split, encoder_hash=digest,
                           frames=len(ds.frames))
        assert cache.tokens.shape == (len(ds.frames), 4, 32) and cache.grid == 2
        rows = ds[3]["frame_rows"].numpy()
        with torch.no_grad():
            want = encode_frames(model, ds[3]["frames"], params.tokens.grid)
        np.testing.assert_allclose(cache.tokens[rows].astype(np.float32), want.numpy(),
                                   atol=2e-2, rtol=1e-2)
    assert not any(p.name.startswith(".") for p in (tmp_path / "tokens").iterdir())
