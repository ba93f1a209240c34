"""``latent_only``: Phi_final = Phi'_latent = W_latent Phi_latent (eq. 4 alone; a row the
paper lacks: the latent world model without pixel features)."""

from __future__ import annotations

import torch

from mowm.policy.fusion import FUSIONS, Fusion


@FUSIONS.register("latent_only")
class LatentOnlyFusion(Fusion):
    """eq. 4: the projected latent world model features, no pixel world model."""

    needs_latent = True

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """eq. 4: Phi'_latent = W_latent Phi_latent."""
        return self.w_latent(inputs["phi_latent"])
