"""The denoiser's transformer blocks (eq. 7's eps_theta): pre-norm decoder blocks of
self-attention over the action chunk, cross-attention to the condition tokens and a GELU FFN;
and the encoder block (self-attention + FFN) of the ``state`` variant's object tokens.

The same computation as ``nn.TransformerDecoderLayer(norm_first=True, batch_first=True)``,
written with separate query and key/value projections and
``torch.nn.functional.scaled_dot_product_attention`` on [B, heads, L, d] tensors. torch's
``MultiheadAttention`` packs the key and value projections and works sequence-first, which
costs a transpose, a copy and a zero-fill of a [2, L, B, W] buffer per cross-attention call in
the backward pass: 18 % of a policy training step at the default sizes (``torch.profiler``,
bf16, one thread; ``mowm bench train`` shows the step).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class Attention(nn.Module):
    """Multi-head attention of queries ``x`` [B, Lq, W] over ``memory`` [B, Lk, W] (self-
    attention when ``memory`` is None), with one fused q/k/v projection for self-attention."""

    def __init__(self, width: int, heads: int, dropout: float, cross: bool) -> None:
        super().__init__()
        if width % heads:
            raise ValueError(f"attention width {width} is not divisible by {heads} heads")
        self.heads, self.dropout, self.cross = heads, dropout, cross
        if cross:
            self.q = nn.Linear(width, width)
            self.kv = nn.Linear(width, 2 * width)
        else:
            self.qkv = nn.Linear(width, 3 * width)
        self.out = nn.Linear(width, width)

    def _split(self, t: torch.Tensor, n: int) -> tuple[torch.Tensor, ...]:
        b, length, _ = t.shape
        return t.view(b, length, n, self.heads, -1).permute(2, 0, 3, 1, 4).unbind(0)

    def forward(self, x: torch.Tensor, memory: torch.Tensor | None = None) -> torch.Tensor:
        if self.cross:
            assert memory is not None
            (q,) = self._split(self.q(x), 1)
            k, v = self._split(self.kv(memory), 2)
        else:
            q, k, v = self._split(self.qkv(x), 3)
        a = F.scaled_dot_product_attention(q, k, v,
                                           dropout_p=self.dropout if self.training else 0.0)
        return self.out(a.transpose(1, 2).flatten(2))


class DecoderBlock(nn.Module):
    """``x + SelfAttn(LN x)``, then ``+ CrossAttn(LN x, memory)``, then ``+ FFN(LN x)``."""

    def __init__(self, width: int, heads: int, hidden: int, dropout: float) -> None:
        super().__init__()
        self.norm1, self.norm2, self.norm3 = (nn.LayerNorm(width) for _ in range(3))
        self.self_attn = Attention(width, heads, dropout, cross=False)
        self.cross_attn = Attention(width, heads, dropout, cross=True)
        self.ffn = nn.Sequential(nn.Linear(width, hidden), nn.GELU(), nn.Dropout(dropout),
                                 nn.Linear(hidden, width))
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        x = x + self.drop(self.self_attn(self.norm1(x)))
        x = x + self.drop(self.cross_attn(self.norm2(x), memory))
        return x + self.drop(self.ffn(self.norm3(x)))


class EncoderBlock(nn.Module):
    """``x + SelfAttn(LN x)``, then ``+ FFN(LN x)`` (pre-norm, as
    ``nn.TransformerEncoderLayer(norm_first=True)``)."""

    def __init__(self, width: int, heads: int, hidden: int, dropout: float) -> None:
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(width), nn.LayerNorm(width)
        self.attn = Attention(width, heads, dropout, cross=False)
        self.ffn = nn.Sequential(nn.Linear(width, hidden), nn.GELU(), nn.Dropout(dropout),
                                 nn.Linear(hidden, width))
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.drop(self.attn(self.norm1(x)))
        return x + self.drop(self.ffn(self.norm2(x)))


class Decoder(nn.Module):
    """``depth`` :class:`DecoderBlock` s over the action tokens [B, chunk, W]."""

    def __init__(self, width: int, heads: int, hidden: int, dropout: float, depth: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList(DecoderBlock(width, heads, hidden, dropout)
                                    for _ in range(depth))

    def forward(self, x: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x, memory)
        return x


__all__ = ["Attention", "Decoder", "DecoderBlock", "EncoderBlock"]


def frame_cnn(channels: tuple[int, ...], dim: int, grid: int) -> list[nn.Module]:
    """A frame [B, 3, H, W] -> [B, dim, grid, grid]: one stride-2 3x3 conv + GroupNorm + SiLU
    per width of ``channels``, a 1x1 conv to ``dim``, average pooling to ``grid`` x ``grid``
    (the ``none`` variant's frame encoder and the other cameras' of ``policy.cameras``)."""
    layers: list[nn.Module] = []
    c_in = 3
    for c in channels:
        layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1),
                   nn.GroupNorm(math.gcd(8, c), c), nn.SiLU()]
        c_in = c
    return [*layers, nn.Conv2d(c_in, dim, 1), nn.AdaptiveAvgPool2d(grid)]
