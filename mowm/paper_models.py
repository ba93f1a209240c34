"""The paper's models at their real shapes (``workflow/params/paper.yaml``, section 4.1) with
random weights, built from the public checkpoints' architectures: what the meta-device test
runs (inside torch's ``FakeTensorMode``: shapes only, no weights, no memory) and what a GPU
check times.

* the encoder: V-JEPA 2 ViT-g/16 at 256 px (:data:`VITG`, about 1.0B parameters);
* the text encoder: CLIP ViT-B/32's text tower (transformers' ``CLIPTextConfig`` defaults,
  VPP's text encoder; 63M);
* the pixel world model G (eq. 1, 3): SVD img2vid's UNet (diffusers'
  ``UNetSpatioTemporalConditionModel`` defaults are SVD's, 1.5B) and its temporal-decoder VAE
  (:data:`SVD_VAE`, 98M), wrapped as :class:`~mowm.world_models.pixel.PixelWorldModel`;
* the latent world model F (eq. 2) on the encoder's tokens, sized by ``latent_wm``;
* one policy per variant (eq. 4-7) on both streams' features.

A user's own checkpoints replace these architectures through the paths in the overlay; the
point here is that the paper's sizes line up end to end before any GPU time is spent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mowm.config import Params

#: V-JEPA 2 ViT-g/16 at 256 px (facebook/vjepa2-vitg-fpc64-256)
VITG = dict(hidden_size=1408, num_hidden_layers=40, num_attention_heads=22, mlp_ratio=48 / 11,
            patch_size=16, tubelet_size=2, crop_size=256, frames_per_clip=64)
#: SVD img2vid's AutoencoderKLTemporalDecoder (stabilityai/stable-video-diffusion-img2vid)
SVD_VAE = dict(block_out_channels=(128, 256, 512, 512),
               down_block_types=("DownEncoderBlock2D",) * 4, layers_per_block=2,
               latent_channels=4)


@dataclass
class PaperModels:
    """The world models and the encoders of the paper's run (random weights)."""

    encoder: Any  # transformers VJEPA2Model
    text: Any  # transformers CLIPTextModel
    pixel: Any  # mowm.world_models.pixel.PixelWorldModel
    latent: Any  # mowm.world_models.latent.LatentWorldModel

    @property
    def text_dim(self) -> int:
        return int(self.text.config.hidden_size)

    @property
    def token_dim(self) -> int:
        return int(self.encoder.config.hidden_size)


def parameters(module: Any) -> int:
    """The number of parameters of ``module``."""
    return sum(p.numel() for p in module.parameters())


def build_world_models(params: Params, *, init: bool = True) -> PaperModels:
    """The encoders and both world models of ``params`` (the paper overlay) at the paper's
    shapes; call it inside ``FakeTensorMode`` with ``init`` False (no weight initialisation,
    which fake tensors cannot run) to build them without memory."""
    if not init:
        from transformers.initialization import no_init_weights

        with no_init_weights():
            return build_world_models(params)
    from diffusers import AutoencoderKLTemporalDecoder, UNetSpatioTemporalConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel, VJEPA2Config, VJEPA2Model

    from mowm.world_models.latent import LatentWorldModel
    from mowm.world_models.pixel import PixelWorldModel, SVDVae

    if not params.tokens.grid:
        raise ValueError("paper models: tokens.grid must be set (the token grid of F)")
    encoder = VJEPA2Model(VJEPA2Config(**VITG))
    text = CLIPTextModel(CLIPTextConfig())
    pixel = PixelWorldModel(params.pixel_wm, UNetSpatioTemporalConditionModel(),
                            SVDVae(AutoencoderKLTemporalDecoder(**SVD_VAE)),
                            text_dim=text.config.hidden_size, T=params.clips.T,
                            image_size=params.clips.image_size, grid=params.tokens.grid)
    latent = LatentWorldModel(params.latent_wm, params.tokens.grid ** 2,
                              encoder.config.hidden_size, text.config.hidden_size,
                              params.clips.T, params.text.max_tokens)
    return PaperModels(encoder, text, pixel, latent)


def build_policy(params: Params, variant: str, models: PaperModels) -> Any:
    """Variant ``variant``'s policy for the features of ``models`` (eq. 4-7)."""
    from mowm.policy import Policy

    return Policy(params.policy, variant, c_low=models.pixel.c_low, c_latent=models.token_dim,
                  d_text=models.text_dim, n_tokens=params.tokens.grid ** 2,
                  image_size=params.clips.image_size, T=params.clips.T,
                  chunk=params.clips.chunk_len)


__all__ = ["SVD_VAE", "VITG", "PaperModels", "build_policy", "build_world_models",
           "parameters"]
