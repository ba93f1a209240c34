"""``pixel_only``: Phi_final = Phi'_pixel = W_pixel Phi_pixel (eq. 4 alone; Table 2, row 3,
effectively VPP)."""

from __future__ import annotations

import torch

from mowm.policy.fusion import FUSIONS, Fusion


@FUSIONS.register("pixel_only")
class PixelOnlyFusion(Fusion):
    """eq. 4: the projected pixel world model features, no latent world model."""

    needs_pixel = True

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """eq. 4: Phi'_pixel = W_pixel Phi_pixel."""
        return self.w_pixel(inputs["phi_pixel"])
