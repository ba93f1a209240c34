"""``concat``: the paper's fusion (Table 2, row 1), eq. 4-6.

* eq. 4: Phi'_pixel = W_pixel Phi_pixel, Phi'_latent = W_latent Phi_latent (to width D);
* eq. 5: Phi_fused = LinearProjection(Concat(Phi'_latent, Phi'_pixel));
* eq. 6: Phi_final = W_gate Phi_fused + Phi'_pixel, W_gate a learnable D x D matrix.

W_gate starts at ``0.1 * I``: the model begins close to the pixel features (VPP) with the
fused path open. A zero start would block every gradient to W_latent and eq. 5's projection
at initialisation.
"""

from __future__ import annotations

import torch
from torch import nn

from mowm.policy.fusion import FUSIONS, Fusion

GATE_INIT = 0.1


@FUSIONS.register("concat")
class ConcatFusion(Fusion):
    """eq. 4-6: concat-based fusion with a learnable residual gate."""

    needs_pixel = True
    needs_latent = True

    def build(self) -> None:
        d = self.dim
        self.fuse_proj = nn.Linear(2 * d, d)
        self.w_gate = nn.Linear(d, d, bias=False)
        with torch.no_grad():
            self.w_gate.weight.copy_(GATE_INIT * torch.eye(d))

    def fused(self, pixel: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
        """eq. 5: Phi_fused = LinearProjection(Concat(Phi'_latent, Phi'_pixel))."""
        return self.fuse_proj(torch.cat([latent, pixel], dim=-1))

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """eq. 6: Phi_final = W_gate Phi_fused + Phi'_pixel (with eq. 4's projections)."""
        pixel = self.w_pixel(inputs["phi_pixel"])
        latent = self.w_latent(inputs["phi_latent"])
        return self.w_gate(self.fused(pixel, latent)) + pixel
