"""``adaptive``: the paper's future work (section 5), a fusion whose mix of latent and pixel
features adapts to the task. Ours alone.

With eq. 4's projections Phi'_pixel, Phi'_latent and the instruction's pooled embedding
projected to D, ``e = W_text l``, a gate per token is computed from the instruction and the
token's features,

    g = sigmoid(MLP(LN(Concat(Phi'_pixel, Phi'_latent, e))))    [B, T, N_s, 1]
    Phi_final = g * Phi'_latent + (1 - g) * Phi'_pixel

so ``g`` is the share of the latent world model in each token (0.5 at initialisation, where
every input gets gradients). :meth:`AdaptiveFusion.gate` returns it for diagnostics (e.g. the
mean latent share per task).
"""

from __future__ import annotations

import torch
from torch import nn

from mowm.policy.fusion import FUSIONS, Fusion, projection


@FUSIONS.register("adaptive")
class AdaptiveFusion(Fusion):
    """Instruction- and feature-gated per-token mix of Phi'_latent and Phi'_pixel."""

    needs_pixel = True
    needs_latent = True
    needs_text = True

    def build(self) -> None:
        d = self.dim
        self.w_text = projection(self.d_text, d)
        self.gate_mlp = nn.Sequential(nn.LayerNorm(3 * d), nn.Linear(3 * d, d), nn.GELU(),
                                      nn.Linear(d, 1))

    def _gate(self, pixel: torch.Tensor, latent: torch.Tensor,
              text_pooled: torch.Tensor) -> torch.Tensor:
        e = self.w_text(text_pooled)[:, None, None, :].expand_as(pixel)
        return torch.sigmoid(self.gate_mlp(torch.cat([pixel, latent, e], dim=-1)))

    def gate(self, *, phi_pixel: torch.Tensor, phi_latent: torch.Tensor,
             text_pooled: torch.Tensor) -> torch.Tensor:
        """The latent share ``g`` [B, T, N_s, 1] of each token."""
        self._check({"phi_pixel": phi_pixel, "phi_latent": phi_latent,
                     "text_pooled": text_pooled, "frame": None})
        return self._gate(self.w_pixel(phi_pixel), self.w_latent(phi_latent), text_pooled)

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """Phi_final = g * Phi'_latent + (1 - g) * Phi'_pixel (module docstring)."""
        pixel = self.w_pixel(inputs["phi_pixel"])
        latent = self.w_latent(inputs["phi_latent"])
        g = self._gate(pixel, latent, inputs["text_pooled"])
        return pixel + g * (latent - pixel)
