"""The networks eps_theta of eq. 7, by name (``policy.head``): noisy chunk + condition -> target.

Both take the same condition, :class:`~mowm.policy.head.HeadCondition`: Phi_final
[B, T', N_s, D] (eq. 6's output), the normalised robot state [B, S] and the instruction's pooled
embedding [B, D_text]; both embed the diffusion timestep with diffusers' sinusoidal
``Timesteps`` + ``TimestepEmbedding``. ``encode(cond)`` runs once per chunk (the sampler's steps
reuse it) and ``denoise(noisy [B, chunk, A], timesteps [B], memory)`` once per step.

* ``transformer``: a small transformer over the action chunk, one token per action: pre-norm
  decoder blocks (:mod:`mowm.policy.blocks`) of self-attention over the chunk and
  cross-attention to the condition tokens (one state token, one text token, the timestep token
  and Phi_final's T' * N_s tokens with learned time and space position embeddings, then the
  condition's ``extra`` tokens, if any, once with their own). With
  ``head_global`` a summary of the condition (state, text, mean token) is also added to the
  timestep embedding of every action token.
* ``mlp``: Diffusion Policy's global conditioning with an MLP backbone (as the MLP denoisers of
  IDQL and of Diffusion Policy's low-dimensional ablations): every Phi_final token projected to
  ``TOKEN_DIM`` and flattened (time steps past T' zero; then the ``extra`` tokens), with the
  state and text, gives one condition vector; residual MLP blocks over the flattened chunk are
  FiLM-modulated by it and the timestep. On the privileged-state inputs it fits the
  demonstrations ~10x faster per second than the transformer
  (experiments/results/policy_head.md).
"""

from __future__ import annotations

from typing import Any

import torch
from diffusers.models.embeddings import TimestepEmbedding, Timesteps
from torch import nn

from mowm.config import PolicyConfig
from mowm.policy.blocks import Decoder
from mowm.registry import Registry

DENOISERS: Registry[type[nn.Module]] = Registry("policy head")
TOKEN_DIM = 16  # mlp: width of each Phi_final token in the flattened condition


def _check(cond: Any, n_tokens: int, cond_dim: int, steps: int, state_dim: int,
           text_dim: int, extra_tokens: int) -> None:
    tok = cond.tokens
    if tok.ndim != 4 or tok.shape[2] != n_tokens or tok.shape[3] != cond_dim \
            or not 1 <= tok.shape[1] <= steps:
        raise ValueError(f"head: condition tokens {tuple(tok.shape)} are not [B, T' <= "
                         f"{steps}, {n_tokens}, {cond_dim}]")
    if cond.state.shape != (tok.shape[0], state_dim) or \
            cond.text.shape != (tok.shape[0], text_dim):
        raise ValueError(f"head: state {tuple(cond.state.shape)} / text "
                         f"{tuple(cond.text.shape)} are not [B, {state_dim}] / [B, {text_dim}]")
    extra = cond.extra
    if (extra is None) != (extra_tokens == 0) or \
            extra is not None and tuple(extra.shape) != (tok.shape[0], extra_tokens, cond_dim):
        want = [tok.shape[0], extra_tokens, cond_dim] if extra_tokens else None
        raise ValueError(f"head: extra condition tokens "
                         f"{None if extra is None else tuple(extra.shape)} are not {want}")


class _Base(nn.Module):
    def __init__(self, cfg: PolicyConfig, *, cond_dim: int, n_tokens: int, steps: int,
                 state_dim: int, text_dim: int, chunk: int, action_dim: int,
                 extra_tokens: int = 0) -> None:
        super().__init__()
        self.cfg = cfg
        self.cond_dim, self.n_tokens, self.steps = cond_dim, n_tokens, steps
        self.state_dim, self.text_dim = state_dim, text_dim
        self.chunk, self.action_dim = chunk, action_dim
        self.extra_tokens = extra_tokens

    def check(self, cond: Any) -> None:
        _check(cond, self.n_tokens, self.cond_dim, self.steps, self.state_dim, self.text_dim,
               self.extra_tokens)


@DENOISERS.register("transformer")
class TransformerDenoiser(_Base):
    """One token per action; cross-attention to the condition tokens."""

    def __init__(self, cfg: PolicyConfig, **shape: int) -> None:
        super().__init__(cfg, **shape)
        w = cfg.head_width
        self.cond_in = nn.Sequential(nn.LayerNorm(self.cond_dim), nn.Linear(self.cond_dim, w))
        self.cond_time_pos = nn.Parameter(torch.randn(self.steps, w) * 0.02)
        self.cond_space_pos = nn.Parameter(torch.randn(self.n_tokens, w) * 0.02)
        self.state_in = nn.Sequential(nn.Linear(self.state_dim, w), nn.SiLU(), nn.Linear(w, w))
        self.text_in = nn.Sequential(nn.LayerNorm(self.text_dim), nn.Linear(self.text_dim, w))
        self.time_proj = Timesteps(w, flip_sin_to_cos=True, downscale_freq_shift=0)
        self.time_emb = TimestepEmbedding(w, w)
        self.global_in = nn.Sequential(nn.Linear(3 * w, w), nn.SiLU(), nn.Linear(w, w)) \
            if cfg.head_global else None
        self.action_in = nn.Linear(self.action_dim, w)
        self.action_pos = nn.Parameter(torch.randn(self.chunk, w) * 0.02)
        self.blocks = Decoder(w, cfg.head_heads, int(cfg.ffn_mult * w), cfg.dropout,
                              cfg.head_depth)
        self.norm = nn.LayerNorm(w)
        self.out = nn.Linear(w, self.action_dim)
        # created last, so a head without extra tokens initialises as before they existed
        self.extra_pos = nn.Parameter(torch.randn(self.extra_tokens, w) * 0.02) \
            if self.extra_tokens else None

    def encode(self, cond: Any) -> torch.Tensor:
        """The condition tokens without the timestep: [B, 2 + T' * N_s (+ N_e), W]."""
        self.check(cond)
        tok = cond.tokens
        x = self.cond_in(tok) + self.cond_time_pos[:tok.shape[1], None] + self.cond_space_pos
        parts = [self.state_in(cond.state)[:, None], self.text_in(cond.text)[:, None],
                 x.flatten(1, 2)]
        if self.extra_pos is not None:  # the extra tokens once, with their own positions
            parts.append(self.cond_in(cond.extra) + self.extra_pos)
        return torch.cat(parts, dim=1)

    def denoise(self, noisy: torch.Tensor, timesteps: torch.Tensor,
                memory: torch.Tensor) -> torch.Tensor:
        temb = self.time_emb(self.time_proj(timesteps).to(noisy.dtype))  # [B, W]
        if self.global_in is not None:
            summary = torch.cat([memory[:, 0], memory[:, 1], memory[:, 2:].mean(1)], dim=-1)
            temb = temb + self.global_in(summary)
        x = self.action_in(noisy) + self.action_pos + temb[:, None]
        mem = torch.cat([temb[:, None], memory], dim=1)
        return self.out(self.norm(self.blocks(x, mem)))


class FiLMBlock(nn.Module):
    """``h + MLP(LN(h) * (1 + scale) + shift)``, scale and shift from the condition."""

    def __init__(self, width: int, hidden: int, cond: int, dropout: float) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(width, elementwise_affine=False)
        self.film = nn.Linear(cond, 2 * width)
        self.mlp = nn.Sequential(nn.Linear(width, hidden), nn.GELU(), nn.Dropout(dropout),
                                 nn.Linear(hidden, width))
        nn.init.zeros_(self.film.weight)
        nn.init.zeros_(self.film.bias)

    def forward(self, h: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        scale, shift = self.film(c).chunk(2, dim=-1)
        return h + self.mlp(self.norm(h) * (1 + scale) + shift)


@DENOISERS.register("mlp")
class MLPDenoiser(_Base):
    """The flattened chunk through FiLM-conditioned residual MLP blocks."""

    def __init__(self, cfg: PolicyConfig, **shape: int) -> None:
        super().__init__(cfg, **shape)
        w = cfg.head_width
        self.token_in = nn.Sequential(nn.LayerNorm(self.cond_dim),
                                      nn.Linear(self.cond_dim, TOKEN_DIM))
        flat = (self.steps * self.n_tokens + self.extra_tokens) * TOKEN_DIM
        self.cond_in = nn.Sequential(nn.Linear(flat + self.state_dim + self.text_dim, w),
                                     nn.SiLU(), nn.Linear(w, w))
        self.time_proj = Timesteps(w, flip_sin_to_cos=True, downscale_freq_shift=0)
        self.time_emb = TimestepEmbedding(w, w)
        self.action_in = nn.Linear(self.chunk * self.action_dim, w)
        self.blocks = nn.ModuleList(FiLMBlock(w, int(cfg.ffn_mult * w), w, cfg.dropout)
                                    for _ in range(cfg.head_depth))
        self.norm = nn.LayerNorm(w)
        self.out = nn.Linear(w, self.chunk * self.action_dim)

    def encode(self, cond: Any) -> torch.Tensor:
        """The condition vector [B, W]."""
        self.check(cond)
        tok = self.token_in(cond.tokens)  # [B, T', N_s, TOKEN_DIM]
        pad = self.steps - tok.shape[1]
        if pad:
            tok = torch.cat([tok, tok.new_zeros(tok.shape[0], pad, *tok.shape[2:])], dim=1)
        parts = [tok.flatten(1)]
        if self.extra_tokens:  # the extra tokens once
            parts.append(self.token_in(cond.extra).flatten(1))
        return self.cond_in(torch.cat([*parts, cond.state.to(tok.dtype),
                                       cond.text.to(tok.dtype)], dim=-1))

    def denoise(self, noisy: torch.Tensor, timesteps: torch.Tensor,
                memory: torch.Tensor) -> torch.Tensor:
        c = memory + self.time_emb(self.time_proj(timesteps).to(memory.dtype))
        h = self.action_in(noisy.flatten(1))
        for block in self.blocks:
            h = block(h, c)
        return self.out(self.norm(h)).view(noisy.shape)


__all__ = ["DENOISERS", "TOKEN_DIM", "FiLMBlock", "MLPDenoiser", "TransformerDenoiser"]
