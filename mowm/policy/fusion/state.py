"""``state``: the privileged-state diagnostic (no images, no world model; not in the paper).

The same diffusion head (eq. 7) conditioned on the simulator's own state instead of any
picture: the scene's ``scene_obs`` [B, 24] (doors, drawer, switches, lights, the three
blocks' poses; with ``policy.angles: sincos`` their Euler angles as sines and cosines),
standardised with the training clips' statistics, goes through an MLP to
``N_s`` tokens [B, 1, N_s, D]; the robot state and the instruction reach the head as for every
variant. This variant's own settings are ``policy.fusion.state`` (:class:`StateFusion.Settings`;
the default profile's is ``scene_tokens: objects``, below). Two make the MLP's job easier (both
off by default):

* ``scene_relative``: each block's position minus the TCP's (``robot_obs[:3]``), 9 more
  inputs: the reach to a block is then a function of one input each, not the difference of two;
* ``scene_text``: the instruction's pooled embedding, projected to ``TEXT_IN`` dims, is
  an input of the MLP too, so the tokens can carry the named block's pose (the colour binding)
  instead of leaving the selection to the head's attention.

Neither moved task success beyond the seed spread (experiments/results/policy_recipe.md,
session 10: 0.049 and 0.098 against the default's 0.088 / 0.078). ``scene_tokens: objects``
replaces the MLP by object tokens (:mod:`mowm.policy.scene_objects`: a token per block
and fixture, text-modulated, with a robot token and self-attention; ``1 + K`` tokens instead of
``N_s``); the two options above do not apply to it. It fits new block layouts better (held-out
R^2 0.68-0.73 against 0.43-0.52) and solves more starts with a training phrase, but it
overfits the exact phrases (session 11 in experiments/results/policy_recipe.md; pair it with
``policy.instruction_snap``). With ``scene_layout`` the fixtures' tokens also get their
positions in the scene (``fixtures``, from the sim's layout of the clip's scene), which
``scene_obs`` does not hold: without them the policy cannot know where the drawer or the
button of the current scene is. The diagnostic bounds what
the head, the data and the controller allow: if this row fails, the problem is data or
control, not vision or the world models.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from mowm.policy.fusion import FUSIONS, ROBOT_OBS_DIM, SCENE_OBS_DIM, Fusion
from mowm.policy.normalize import SCENE_ANGLES, Normalizer, angle_features, robot_dims
from mowm.policy.scene_objects import SceneObjects

HIDDEN = 256
TEXT_IN = 32  # scene_text: width of the instruction's projection
BLOCK_POS = ((6, 7, 8), (12, 13, 14), (18, 19, 20))  # scene_obs: red, blue, pink block xyz


@FUSIONS.register("state")
class StateFusion(Fusion):
    """MLP tokens of the normalised ``scene_obs``, [B, 1, N_s, D]."""

    needs_scene = True

    @dataclass(frozen=True)
    class Settings:
        """``policy.fusion.state``."""

        scene_tokens: str = "mlp"  # mlp (one MLP on scene_obs) | objects (a token per block
        # and fixture, text-modulated, with self-attention: mowm.policy.scene_objects)
        scene_relative: bool = False  # mlp: the blocks' positions relative to the TCP as inputs
        scene_text: bool = False  # mlp: the instruction as an input of the scene MLP
        scene_yaw: bool = False  # objects: each block's yaw relative to the TCP's (sin, cos)
        scene_layout: bool = False  # objects: the fixtures' positions in the clip's scene (the
        # sim's layouts, mowm.sim.scenes) as inputs of their tokens

        def __post_init__(self) -> None:
            if self.scene_tokens not in ("mlp", "objects"):
                raise ValueError(f"scene_tokens: {self.scene_tokens!r} is not mlp|objects")
            for key in ("scene_yaw", "scene_layout"):
                if getattr(self, key) and self.scene_tokens != "objects":
                    raise ValueError(f"{key}: needs scene_tokens: objects")
            for key in ("scene_relative", "scene_text"):
                if getattr(self, key) and self.scene_tokens != "mlp":
                    raise ValueError(f"{key}: needs scene_tokens: mlp")

    def build(self) -> None:
        cfg, own, n_tokens, d_text = self.cfg, self.settings, self.n_tokens, self.d_text
        if own.scene_tokens == "objects":
            self.needs_robot = self.needs_text = True
            self.needs_fixtures = own.scene_layout
            self.objects = SceneObjects(cfg.dim, d_text, cfg.fusion_heads, cfg.ffn_mult,
                                        cfg.dropout, robot_dims(cfg.robot_state, ROBOT_OBS_DIM),
                                        yaw=own.scene_yaw, layout=own.scene_layout)
            self.out_tokens = SceneObjects.tokens
            return
        self.objects = None
        self.needs_robot, self.needs_text = own.scene_relative, own.scene_text
        self.angles = SCENE_ANGLES if cfg.angles == "sincos" else ()
        width = SCENE_OBS_DIM + len(self.angles) + (9 if own.scene_relative else 0)
        self.scene_norm = Normalizer(width, "meanstd")
        self.text_in = nn.Sequential(nn.LayerNorm(d_text), nn.Linear(d_text, TEXT_IN)) \
            if own.scene_text else None
        text = TEXT_IN if own.scene_text else 0
        self.mlp = nn.Sequential(nn.Linear(width + text, HIDDEN), nn.SiLU(),
                                 nn.Linear(HIDDEN, n_tokens * cfg.dim))
        self.pos = nn.Parameter(torch.randn(n_tokens, cfg.dim) * 0.02)

    def fit_statistics(self, scene_obs: torch.Tensor | None,
                       robot_obs: torch.Tensor | None = None,
                       fixtures: torch.Tensor | None = None) -> None:
        """The normaliser's statistics from the training clips' ``scene_obs`` [N, 24] (and
        ``robot_obs`` [N, 15] with ``scene_relative``)."""
        if scene_obs is None:
            raise ValueError("fusion 'state' needs the training clips' scene_obs statistics")
        if self.objects is not None:
            if robot_obs is None:
                raise ValueError("fusion 'state' with scene_tokens: objects needs the training "
                                 "clips' robot_obs statistics")
            if self.settings.scene_layout and fixtures is None:
                raise ValueError("fusion 'state' with scene_layout needs the training clips' "
                                 "fixture positions")
            self.objects.fit(scene_obs, robot_obs, fixtures)
            return
        if self.settings.scene_relative and robot_obs is None:
            raise ValueError("fusion 'state' with scene_relative needs the training clips' "
                             "robot_obs statistics")
        self.scene_norm.fit(self._features(scene_obs, robot_obs))

    def _features(self, scene_obs: torch.Tensor,
                  robot_obs: torch.Tensor | None) -> torch.Tensor:
        """With ``policy.angles: sincos`` the blocks' Euler angles as sines and cosines; with
        ``scene_relative`` the blocks' positions relative to the TCP appended."""
        x = angle_features(scene_obs, self.angles) if self.angles else scene_obs
        if self.settings.scene_relative:
            assert robot_obs is not None
            rel = [scene_obs[:, list(d)] - robot_obs[:, :3] for d in BLOCK_POS]
            x = torch.cat([x, *rel], dim=-1)
        return x

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """[B, 24] (+ [B, 15], [B, D_text]) -> [B, 1, N_s, D] ([B, 1, 1 + K, D] with object
        tokens)."""
        if self.objects is not None:
            noise = self.cfg.state_noise if self.training else 0.0
            return self.objects(inputs["scene_obs"], inputs["robot_obs"], inputs["text_pooled"],
                                noise, inputs.get("fixtures"))
        x = self.scene_norm.normalize(self._features(inputs["scene_obs"],
                                                     inputs.get("robot_obs")))
        if self.training and self.cfg.state_noise > 0:  # policy.state_noise, as the robot's
            x = x + torch.randn_like(x) * self.cfg.state_noise
        if self.text_in is not None:
            x = torch.cat([x, self.text_in(inputs["text_pooled"]).to(x.dtype)], dim=-1)
        x = self.mlp(x)
        return (x.view(x.shape[0], self.n_tokens, self.dim) + self.pos).unsqueeze(1)
