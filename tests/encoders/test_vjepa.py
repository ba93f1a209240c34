"""Tests for mowm.encoders.vjepa: config, local loading, still encoding and pooling, hashing."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch
from transformers import VJEPA2Config, VJEPA2Model

sys.path.insert(0, str(Path(__file__).parent))
from tiny_encoder import tiny_encoder_config  # noqa: E402

from mowm.encoders.vjepa import (
    build_config,
    encode_frames,
    encoder_hash,
    load_encoder,
    native_grid,
    normalize,
    pool_grid,
)

TINY = tiny_encoder_config(1)


@pytest.fixture(scope="module")
def model() -> VJEPA2Model:
    torch.manual_seed(0)
    return VJEPA2Model(build_config(TINY, 32)).eval()


def test_build_config_one_tubelet_per_still() -> None:
    cfg = build_config(TINY, 32)
    assert isinstance(cfg, VJEPA2Config)
    assert (cfg.crop_size, cfg.patch_size, cfg.frames_per_clip, cfg.tubelet_size) == (32, 8, 2, 2)
    assert (cfg.hidden_size, cfg.num_hidden_layers, cfg.pred_hidden_size) == (32, 1, 16)
    assert native_grid(cfg) == 4
    with pytest.raises(ValueError, match="does not divide"):
        build_config(TINY, 36)


def test_encode_frames_shapes_and_pooling(model: VJEPA2Model) -> None:
    frames = torch.rand(3, 3, 32, 32)
    with torch.no_grad():
        native = encode_frames(model, frames, None)
        assert native.shape == (3, 16, 32) and native_grid(model) == 4
        assert torch.equal(encode_frames(model, frames, 4), native)
        two = encode_frames(model, frames, 2)
        one = encode_frames(model, frames, 1)
    assert two.shape == (3, 4, 32) and one.shape == (3, 1, 32)
    grid = native.reshape(3, 4, 4, 32)
    want = grid.reshape(3, 2, 2, 2, 2, 32).mean(dim=(2, 4)).reshape(3, 4, 32)  # 2x2 blocks
    torch.testing.assert_close(two, want)
    torch.testing.assert_close(one[:, 0], native.mean(1))


def test_encode_frames_is_vjepa_still_encoding(model: VJEPA2Model) -> None:
    """ImageNet normalisation, the still repeated to a tubelet, no masks, no predictor."""
    frames = torch.rand(2, 3, 32, 32)
    mean = torch.tensor([0.485, 0.456, 0.406])[:, None, None]
    std = torch.tensor([0.229, 0.224, 0.225])[:, None, None]
    torch.testing.assert_close(normalize(frames), (frames - mean) / std)
    video = ((frames - mean) / std).unsqueeze(1).repeat(1, 2, 1, 1, 1)
    with torch.no_grad():
        want = model(pixel_values_videos=video, skip_predictor=True).last_hidden_state
        torch.testing.assert_close(encode_frames(model, frames, None), want)
        resized = encode_frames(model, torch.rand(2, 3, 48, 48), 2)  # resized to the crop
    assert resized.shape == (2, 4, 32)


def test_pool_grid_errors() -> None:
    with pytest.raises(ValueError, match="square"):
        pool_grid(torch.zeros(1, 15, 4), 2)
    with pytest.raises(ValueError, match="larger"):
        pool_grid(torch.zeros(1, 16, 4), 8)


def test_load_encoder_local_frozen_and_hash(tmp_path: Path, model: VJEPA2Model) -> None:
    d = tmp_path / "enc"
    model.save_pretrained(d)
    loaded = load_encoder(d)
    assert not loaded.training and not any(p.requires_grad for p in loaded.parameters())
    frames = torch.rand(2, 3, 32, 32)
    with torch.no_grad():
        torch.testing.assert_close(encode_frames(loaded, frames, 2),
                                   encode_frames(model, frames, 2))
    h = encoder_hash(d)
    assert len(h) == 64 and h == encoder_hash(d)
    other = tmp_path / "other"
    with torch.no_grad():
        model.encoder.layernorm.bias.add_(1.0)
    model.save_pretrained(other)
    with torch.no_grad():
        model.encoder.layernorm.bias.sub_(1.0)
    assert encoder_hash(other) != h


def test_missing_encoder_names_the_path(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "nope")):
        load_encoder(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="config.json"):
        load_encoder(tmp_path / "empty")
    with pytest.raises(FileNotFoundError, match="config.json"):
        encoder_hash(tmp_path / "empty")
