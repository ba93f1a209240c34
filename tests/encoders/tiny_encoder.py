"""The tiny V-JEPA 2 sizes of the encoder tests (8 px patches, width 32, 2 heads)."""

from __future__ import annotations

from mowm.config import EncoderConfig


def tiny_encoder_config(layers: int) -> EncoderConfig:
    """A tiny encoder of ``layers`` transformer layers, with a one-layer predictor of width 16."""
    return EncoderConfig(patch_size=8, tubelet_size=2, hidden_size=32, num_hidden_layers=layers,
                         num_attention_heads=2, pred_hidden_size=16, pred_num_hidden_layers=1,
                         pred_num_attention_heads=2)
