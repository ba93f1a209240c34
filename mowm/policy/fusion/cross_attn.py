"""``cross_attn``: pixel tokens attend to latent tokens (Table 2, row 2).

With eq. 4's projections Phi'_pixel and Phi'_latent, and learned spatial position embeddings
``p`` [N_s, D] added to both (so a query knows where a key sits), at each time step t the
N_s pixel tokens attend to the N_s latent tokens of the same step:

    h = Phi'_pixel + W_o MHA(LN(Phi'_pixel + p), LN(Phi'_latent + p))
    Phi_final = h + FFN(LN(h))

a pre-norm transformer cross-attention block, residual on the pixel features as eq. 6 is.
"""

from __future__ import annotations

import torch
from torch import nn

from mowm.policy.blocks import Attention
from mowm.policy.fusion import FUSIONS, Fusion


@FUSIONS.register("cross_attn")
class CrossAttnFusion(Fusion):
    """Cross-attention fusion: queries from Phi'_pixel, keys and values from Phi'_latent."""

    needs_pixel = True
    needs_latent = True

    def build(self) -> None:
        d, cfg = self.dim, self.cfg
        self.pos = nn.Parameter(torch.randn(self.n_tokens, d) * 0.02)
        self.norm_q, self.norm_kv, self.norm_ffn = nn.LayerNorm(d), nn.LayerNorm(d), \
            nn.LayerNorm(d)
        self.attn = Attention(d, cfg.fusion_heads, cfg.dropout, cross=True)
        hidden = max(8, int(cfg.ffn_mult * d))
        self.ffn = nn.Sequential(nn.Linear(d, hidden), nn.GELU(), nn.Linear(hidden, d),
                                 nn.Dropout(cfg.dropout))

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """Phi_final of the module docstring, per time step."""
        pixel = self.w_pixel(inputs["phi_pixel"])
        latent = self.w_latent(inputs["phi_latent"])
        b, t, n, d = pixel.shape
        q = self.norm_q(pixel + self.pos).reshape(b * t, n, d)
        kv = self.norm_kv(latent + self.pos).reshape(b * t, n, d)
        a = self.attn(q, kv)
        h = pixel + a.reshape(b, t, n, d)
        return h + self.ffn(self.norm_ffn(h))
