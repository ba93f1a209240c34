"""The latent world model F of paper section 3.1 (eq. 2).

F forecasts the next frame's state tokens in the frozen V-JEPA 2 token space. Its input is the
projected text instruction tokens ``c`` [N_c, D_text] followed by the state tokens of frames
``s_0 .. s_k`` [N_s, D] each; a stack of pre-norm transformer blocks (attention + SwiGLU FFN)
processes them under a *block-causal* mask (text sees text; frame ``k`` sees the text and the
frames ``<= k``), so one pass predicts every ``s_hat_{k+1}`` at once (teacher forcing, eq. 2)
and :meth:`LatentWorldModel.predict` rolls out ``T`` steps autoregressively from ``s_0``.

The output is parameterised as a residual on the last frame,
``s_hat_{k+1} = s_k + std * head(h_k)`` with a zero-initialised head, so an untrained F is the
copy-last-frame baseline and training only has to learn the change. Inputs are normalised
per channel with the training split's statistics (buffers ``token_mean`` / ``token_std``,
saved with the weights); the loss of eq. 2 is taken in the raw token space.

On disk (:func:`save_latent_wm` / :func:`load_latent_wm`): ``model_config.json`` (constructor
arguments plus free ``extra`` such as the encoder hash) and ``model.safetensors``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from mowm.config import LatentWMConfig
from mowm.saved_model import CONFIG_FILE, MODEL_FILE, SavedModel

FORMAT = "mowm-latent-wm/1"
ARCH_KEYS = ("width", "depth", "heads", "ffn_mult", "dropout")


def latent_l1(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """eq. 2: ``L_Latent-WM = E_{k,c,s} || F(c, {s_j}_{j<=k}) - s_{k+1} ||_1`` (mean over
    clips, steps ``k``, tokens and channels)."""
    return (pred - target).abs().mean()


class Block(nn.Module):
    """Pre-norm transformer block: masked multi-head attention, then a SwiGLU FFN."""

    def __init__(self, width: int, heads: int, hidden: int, dropout: float) -> None:
        super().__init__()
        if width % heads:
            raise ValueError(f"latent_wm.width {width} is not divisible by latent_wm.heads "
                             f"{heads}")
        self.heads, self.dropout = heads, dropout
        self.norm1 = nn.LayerNorm(width)
        self.qkv = nn.Linear(width, 3 * width)
        self.proj = nn.Linear(width, width)
        self.norm2 = nn.LayerNorm(width)
        self.w12 = nn.Linear(width, 2 * hidden)  # value and gate of SwiGLU
        self.w3 = nn.Linear(hidden, width)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, mask: torch.Tensor,
                cache: dict[str, torch.Tensor] | None = None) -> torch.Tensor:
        """``x`` [B, n, W]; ``cache`` (rollout) holds the keys and values of earlier tokens,
        which ``x``'s queries also see, and is extended with ``x``'s."""
        b, n, w = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(b, n, 3, self.heads, w // self.heads).permute(
            2, 0, 3, 1, 4)
        if cache is not None:
            if cache:
                k, v = torch.cat([cache["k"], k], dim=2), torch.cat([cache["v"], v], dim=2)
            cache["k"], cache["v"] = k, v
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=mask,
                                           dropout_p=self.dropout if self.training else 0.0)
        x = x + self.drop(self.proj(a.transpose(1, 2).reshape(b, n, w)))
        u, g = self.w12(self.norm2(x)).chunk(2, dim=-1)
        return x + self.drop(self.w3(F.silu(g) * u))


class LatentWorldModel(SavedModel):
    """F of eq. 2 over ``n_tokens`` (N_s) tokens of ``token_dim`` (D) per frame, text tokens of
    ``text_dim`` (at most ``max_text_tokens``), and up to ``T`` input frames."""

    saved_format = FORMAT
    saved_name = "latent world model"
    saved_by = "mowm train-latent-wm"

    def __init__(self, cfg: LatentWMConfig, n_tokens: int, token_dim: int, text_dim: int, T: int,
                 max_text_tokens: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.n_tokens, self.token_dim, self.text_dim = n_tokens, token_dim, text_dim
        self.T, self.max_text_tokens = T, max_text_tokens
        self.extra: dict[str, Any] = {}  # saved with the config (e.g. the encoder hash)
        w = cfg.width
        hidden = max(8, int(cfg.ffn_mult * w))
        self.register_buffer("token_mean", torch.zeros(token_dim))
        self.register_buffer("token_std", torch.ones(token_dim))
        self.state_in = nn.Linear(token_dim, w)
        self.text_in = nn.Linear(text_dim, w)
        self.frame_pos = nn.Parameter(torch.zeros(T, w))
        self.space_pos = nn.Parameter(torch.zeros(n_tokens, w))
        self.text_pos = nn.Parameter(torch.zeros(max_text_tokens, w))
        self.blocks = nn.ModuleList(Block(w, cfg.heads, hidden, cfg.dropout)
                                    for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(w)
        self.head = nn.Linear(w, token_dim)
        self._init_weights()

    def _init_weights(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.trunc_normal_(m.weight, std=0.02)
                nn.init.zeros_(m.bias)
        for p in (self.frame_pos, self.space_pos, self.text_pos):
            nn.init.trunc_normal_(p, std=0.02)
        nn.init.zeros_(self.head.weight)  # an untrained F copies the last frame
        nn.init.zeros_(self.head.bias)

    def set_token_stats(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Per-channel normalisation of the input tokens (training split statistics)."""
        self.token_mean.copy_(mean.to(self.token_mean))
        self.token_std.copy_(std.to(self.token_std).clamp_min(1e-6))

    def config_dict(self) -> dict[str, Any]:
        """Constructor arguments, as saved in ``model_config.json``."""
        return {"format": FORMAT, **{k: getattr(self.cfg, k) for k in ARCH_KEYS},
                "n_tokens": self.n_tokens, "token_dim": self.token_dim,
                "text_dim": self.text_dim, "T": self.T, "max_text_tokens": self.max_text_tokens}

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> LatentWorldModel:
        """An untrained F from a ``model_config.json`` mapping."""
        arch = LatentWMConfig(**{k: config[k] for k in ARCH_KEYS})
        return cls(arch, config["n_tokens"], config["token_dim"], config["text_dim"],
                   config["T"], config["max_text_tokens"])

    def attention_mask(self, frames: int, text_mask: torch.Tensor) -> torch.Tensor:
        """Block-causal boolean mask [B, 1, L, L] (True = may attend) over ``[text, s_0 ..
        s_{frames-1}]``: a query of group g (text 0, frame k -> k+1) sees keys of groups <= g,
        padded text keys are hidden, every query sees itself."""
        n_c = text_mask.shape[1]
        dev = text_mask.device
        group = torch.cat([torch.zeros(n_c, dtype=torch.long, device=dev),
                           torch.arange(1, frames + 1, device=dev).repeat_interleave(
                               self.n_tokens)])
        allowed = group[None, :] <= group[:, None]  # [L, L]
        keys = torch.cat([text_mask.bool(), text_mask.new_ones(
            text_mask.shape[0], frames * self.n_tokens, dtype=torch.bool)], dim=1)  # [B, L]
        eye = torch.eye(len(group), dtype=torch.bool, device=dev)
        return ((allowed[None] & keys[:, None, :]) | eye[None])[:, None]

    def _check(self, states: torch.Tensor, text: torch.Tensor) -> None:
        if states.ndim != 4 or tuple(states.shape[2:]) != (self.n_tokens, self.token_dim):
            raise ValueError(f"states must be [B, K, {self.n_tokens}, {self.token_dim}], got "
                             f"{tuple(states.shape)}")
        if not 1 <= states.shape[1] <= self.T:
            raise ValueError(f"F takes 1..T={self.T} frames, got {states.shape[1]}")
        if text.ndim != 3 or text.shape[-1] != self.text_dim or text.shape[1] > \
                self.max_text_tokens or text.shape[0] != states.shape[0]:
            raise ValueError(f"text must be [B, <= {self.max_text_tokens}, {self.text_dim}], got "
                             f"{tuple(text.shape)}")

    def forward(self, states: torch.Tensor, text: torch.Tensor,
                text_mask: torch.Tensor | None = None) -> torch.Tensor:
        """``F(c, {s_j}_{j<=k})`` for every k: states [B, K, N_s, D], text [B, N_c, D_text],
        text_mask bool [B, N_c] -> predictions [B, K, N_s, D] (position k predicts s_{k+1})."""
        self._check(states, text)
        b, k, n_s, _ = states.shape
        n_c = text.shape[1]
        if text_mask is None:
            text_mask = torch.ones(b, n_c, dtype=torch.bool, device=text.device)
        x = torch.cat([self._embed_text(text), self._embed_states(states, 0).flatten(1, 2)], 1)
        x = self._blocks(x, self.attention_mask(k, text_mask))
        return self._output(states, x[:, n_c:].view(b, k, n_s, -1))

    def _embed_text(self, text: torch.Tensor) -> torch.Tensor:
        return self.text_in(text) + self.text_pos[:text.shape[1]]

    def _embed_states(self, states: torch.Tensor, first_frame: int) -> torch.Tensor:
        """[B, K, N_s, D] -> [B, K, N_s, W]: normalised, projected, frame + spatial positions."""
        z = (states - self.token_mean) / self.token_std
        frames = self.frame_pos[first_frame:first_frame + states.shape[1], None]
        return self.state_in(z) + frames + self.space_pos[None]

    def _blocks(self, x: torch.Tensor, mask: torch.Tensor,
                caches: list[dict[str, torch.Tensor]] | None = None) -> torch.Tensor:
        for i, block in enumerate(self.blocks):
            x = block(x, mask, None if caches is None else caches[i])
        return x

    def _output(self, states: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """Residual parameterisation: ``s_hat_{k+1} = s_k + std * head(norm(h_k))``."""
        return states + self.head(self.norm(h)) * self.token_std

    def loss(self, states: torch.Tensor, text: torch.Tensor,
             text_mask: torch.Tensor | None = None) -> torch.Tensor:
        """eq. 2 with teacher forcing: clip states [B, T+1, N_s, D]; inputs s_0..s_{T-1},
        targets s_1..s_T."""
        return latent_l1(self(states[:, :-1], text, text_mask), states[:, 1:])

    def predict(self, tokens_0: torch.Tensor, text: torch.Tensor,
                text_mask: torch.Tensor | None = None, steps: int | None = None) -> torch.Tensor:
        """Autoregressive rollout from s_0 [B, N_s, D]: ``steps`` (default T) predictions
        [B, steps, N_s, D] = s_hat_1 .. s_hat_steps, each fed back as the next input (the
        features the fusion policy consumes, C_latent = D). The keys and values of earlier
        frames are cached, so each step runs only the new frame's tokens; the result equals
        feeding the growing sequence to :meth:`forward` (block-causality)."""
        steps = self.T if steps is None else steps
        if not 1 <= steps <= self.T:
            raise ValueError(f"predict: steps must be in 1..T={self.T}, got {steps}")
        s = tokens_0[:, None]
        self._check(s, text)
        b, n_c = text.shape[0], text.shape[1]
        if text_mask is None:
            text_mask = torch.ones(b, n_c, dtype=torch.bool, device=text.device)
        caches: list[dict[str, torch.Tensor]] = [{} for _ in self.blocks]
        x = torch.cat([self._embed_text(text), self._embed_states(s, 0).flatten(1, 2)], 1)
        h = self._blocks(x, self.attention_mask(1, text_mask), caches)[:, n_c:]
        out = []
        for i in range(steps):
            s = self._output(s, h.view(b, 1, self.n_tokens, -1))
            out.append(s[:, 0])
            if i + 1 == steps:
                break
            keys = torch.cat([text_mask.bool(), text_mask.new_ones(
                b, (i + 2) * self.n_tokens, dtype=torch.bool)], dim=1)
            h = self._blocks(self._embed_states(s, i + 1).flatten(1, 2), keys[:, None, None],
                             caches)
        return torch.stack(out, dim=1)


def write_model_config(model: LatentWorldModel, out_dir: str | os.PathLike[str],
                       extra: dict[str, Any] | None = None) -> Path:
    """``<out_dir>/model_config.json``: :meth:`LatentWorldModel.config_dict` plus ``extra``."""
    return model.save_config(out_dir, extra)


def save_latent_wm(model: LatentWorldModel, out_dir: str | os.PathLike[str],
                   extra: dict[str, Any] | None = None) -> Path:
    """Weights (temp file, then rename) and config of ``model`` in ``out_dir``."""
    return model.save_pretrained(out_dir, extra)


def read_model_config(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The checked ``model_config.json`` of a latent world model directory."""
    return LatentWorldModel.read_config(path)


def load_latent_wm(path: str | os.PathLike[str], device: str | torch.device = "cpu"
                   ) -> LatentWorldModel:
    """Rebuild a saved F (eval mode); ``model.extra`` holds the saved ``extra``."""
    return LatentWorldModel.from_pretrained(path, device)


__all__ = ["CONFIG_FILE", "FORMAT", "MODEL_FILE", "Block", "LatentWorldModel", "latent_l1",
           "load_latent_wm", "read_model_config", "save_latent_wm", "write_model_config"]
