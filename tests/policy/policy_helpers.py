"""Tiny sizes and inputs shared by the policy tests (fusion contract, head, policy)."""

from __future__ import annotations

import torch

from mowm.config import PolicyConfig

B, T, N_S, C_LOW, C_LATENT, D_TEXT, IMAGE = 2, 3, 4, 12, 10, 6, 16
CHUNK, ACTION_DIM, STATE_DIM = 8, 7, 15
DIMS = dict(c_low=C_LOW, c_latent=C_LATENT, d_text=D_TEXT, n_tokens=N_S, image_size=IMAGE)


#: the `state` variant's own settings (policy.fusion.state), which tiny_cfg takes as keywords
STATE_KEYS = ("scene_tokens", "scene_relative", "scene_text", "scene_yaw", "scene_layout")


def tiny_cfg(**kw: object) -> PolicyConfig:
    """Tiny sizes; eq. 7's epsilon target (the default profile's is ``sample``) and no
    commanded pose (the default profile reads it; the batches here have no ``target_obs``), no
    frame front-end unless ``perception`` names one (workflow/params/perception.yaml has one).
    Keywords of :data:`STATE_KEYS` go to ``fusion.state``."""
    state = {k: kw.pop(k) for k in STATE_KEYS if k in kw}
    fusion: dict[str, object] = {"none": {"frame_channels": (8, 8)}}
    if state:
        fusion["state"] = state
    base: dict[str, object] = dict(dim=16, fusion_heads=2, head_width=16,
                                   head_depth=1, head_heads=2, diffusion_steps_train=20,
                                   diffusion_steps_sample=4, execute_steps=4,
                                   prediction="epsilon", commanded_pose=False,
                                   fusion=fusion, perception={})
    return PolicyConfig(**{**base, **kw})  # type: ignore[arg-type]


def make_inputs(b: int = B, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {"phi_pixel": torch.randn(b, T, N_S, C_LOW, generator=g) * 3.0,
            "phi_latent": torch.randn(b, T, N_S, C_LATENT, generator=g),
            "text_pooled": torch.randn(b, D_TEXT, generator=g),
            "frame": torch.rand(b, 3, IMAGE, IMAGE, generator=g),
            "scene_obs": torch.randn(b, 24, generator=g),
            "robot_obs": torch.randn(b, STATE_DIM, generator=g),
            "fixtures": torch.rand(b, 6, 3, generator=g) - 0.5}

