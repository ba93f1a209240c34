"""``latent_only``: Phi_final = Phi'_latent = W_latent Phi_latent (eq. 4 alone; a row the
paper lacks: the latent world model without pixel features)."""

from __future__ import annotations

import torch

from mowm.config import PolicyConfig
from mowm.policy.fusion import FUSIONS, Fusion, projection


@FUSIONS.register("latent_only")
class LatentOnlyFusion(Fusion):
    """eq. 4: the projected latent world model features, no pixel world model."""

    needs_latent = True

    def __init__(self, cfg: PolicyConfig, *, c_low: int, c_latent: int, d_text: int,
                 n_tokens: int, image_size: int) -> None:
        super().__init__(cfg, c_low=c_low, c_latent=c_latent, d_text=d_text, n_tokens=n_tokens,
                         image_size=image_size)
        self.w_latent = projection(c_latent, cfg.dim)

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """eq. 4: Phi'_latent = W_latent Phi_latent."""
        return self.w_latent(inputs["phi_latent"])
