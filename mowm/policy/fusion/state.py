"""``state``: the privileged-state diagnostic (no images, no world model; not in the paper).

The same diffusion head (eq. 7) conditioned on the simulator's own state instead of any
picture: the scene's ``scene_obs`` [B, 24] (doors, drawer, switches, lights, the three
blocks' poses; with ``policy.angles: sincos`` their Euler angles as sines and cosines),
standardised with the training clips' statistics, goes through an MLP to
``N_s`` tokens [B, 1, N_s, D]; the robot state and the instruction reach the head as for every
variant. It bounds what the head, the data and the controller allow: if this row fails, the
problem is data or control, not vision or the world models.
"""

from __future__ import annotations

import torch
from torch import nn

from mowm.config import PolicyConfig
from mowm.policy.fusion import FUSIONS, SCENE_OBS_DIM, Fusion
from mowm.policy.normalize import SCENE_ANGLES, Normalizer, angle_features

HIDDEN = 256


@FUSIONS.register("state")
class StateFusion(Fusion):
    """MLP tokens of the normalised ``scene_obs``, [B, 1, N_s, D]."""

    needs_scene = True

    def __init__(self, cfg: PolicyConfig, *, c_low: int, c_latent: int, d_text: int,
                 n_tokens: int, image_size: int) -> None:
        super().__init__(cfg, c_low=c_low, c_latent=c_latent, d_text=d_text, n_tokens=n_tokens,
                         image_size=image_size)
        self.angles = SCENE_ANGLES if cfg.angles == "sincos" else ()
        width = SCENE_OBS_DIM + len(self.angles)
        self.scene_norm = Normalizer(width, "meanstd")
        self.mlp = nn.Sequential(nn.Linear(width, HIDDEN), nn.SiLU(),
                                 nn.Linear(HIDDEN, n_tokens * cfg.dim))
        self.pos = nn.Parameter(torch.randn(n_tokens, cfg.dim) * 0.02)

    def fit_statistics(self, scene_obs: torch.Tensor | None) -> None:
        """The normaliser's statistics from the training clips' ``scene_obs`` [N, 24]."""
        if scene_obs is None:
            raise ValueError("fusion 'state' needs the training clips' scene_obs statistics")
        self.scene_norm.fit(self._features(scene_obs))

    def _features(self, scene_obs: torch.Tensor) -> torch.Tensor:
        """With ``policy.angles: sincos`` the blocks' Euler angles as sines and cosines."""
        return angle_features(scene_obs, self.angles) if self.angles else scene_obs

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """[B, 24] -> [B, 1, N_s, D]."""
        x = self.mlp(self.scene_norm.normalize(self._features(inputs["scene_obs"])))
        return (x.view(x.shape[0], self.n_tokens, self.dim) + self.pos).unsqueeze(1)
