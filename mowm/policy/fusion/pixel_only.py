"""``pixel_only``: Phi_final = Phi'_pixel = W_pixel Phi_pixel (eq. 4 alone; Table 2, row 3,
effectively VPP)."""

from __future__ import annotations

import torch

from mowm.config import PolicyConfig
from mowm.policy.fusion import FUSIONS, Fusion, projection


@FUSIONS.register("pixel_only")
class PixelOnlyFusion(Fusion):
    """eq. 4: the projected pixel world model features, no latent world model."""

    needs_pixel = True

    def __init__(self, cfg: PolicyConfig, *, c_low: int, c_latent: int, d_text: int,
                 n_tokens: int, image_size: int) -> None:
        super().__init__(cfg, c_low=c_low, c_latent=c_latent, d_text=d_text, n_tokens=n_tokens,
                         image_size=image_size)
        self.w_pixel = projection(c_low, cfg.dim)

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """eq. 4: Phi'_pixel = W_pixel Phi_pixel."""
        return self.w_pixel(inputs["phi_pixel"])
