"""The privileged scene as object tokens (``scene_tokens: objects`` of the ``state`` diagnostic,
``policy.fusion.state``): one token per block and per fixture instead of one MLP over ``scene_obs``.

Each object k of :data:`OBJECTS` becomes the feature vector [one-hot(k), pose, pose - TCP,
state]: the three blocks their pose (xyz + Euler angles) and their position relative to the TCP
(``robot_obs[:3]``) (with ``scene_yaw`` also their yaw relative to the TCP's, see
:func:`object_features`), the six fixtures their joint or light state (``scene_obs[0:6]``; their
position is the scene's layout, which ``scene_obs`` does not hold: with ``scene_layout`` it
comes in as ``fixtures``). The features are standardised (statistics of the training clips
over all tokens), embedded by one shared MLP, modulated by the instruction (FiLM:
``h * (1 + scale(text)) + shift(text)``, so the token of the named block can differ from the
others), and refined together with a robot token by
:data:`LAYERS` self-attention blocks; the output is the robot token and the object tokens,
[B, 1, 1 + K, D].

Why: a regressor from the flat state fits the actions of unseen episodes (new block layouts)
with R^2 0.65, one on object tokens with text FiLM 0.74 (experiments/state_probe.py,
experiments/results/policy_recipe.md, session 11): the weights shared across blocks generalise
across layouts.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from mowm.policy.blocks import EncoderBlock
from mowm.policy.normalize import Normalizer

BLOCKS = (("block_red", 6), ("block_blue", 12), ("block_pink", 18))  # scene_obs pose start
FIXTURES = (("slider", 0), ("drawer", 1), ("button", 2), ("switch", 3), ("lightbulb", 4),
            ("led", 5))  # scene_obs index of the state
OBJECTS = tuple(name for name, _ in BLOCKS + FIXTURES)
FEATURES = len(OBJECTS) + 6 + 3 + 1  # one-hot, pose, pose - TCP, state
YAW_FEATURES = 2  # with ``yaw``: sin, cos of 2 (block yaw - TCP yaw)
LAYERS = 2
TCP_YAW, BLOCK_YAW = 5, 5  # robot_obs / a block's pose: the Euler z angle


def object_features(scene_obs: torch.Tensor, robot_obs: torch.Tensor,
                    yaw: bool = False, fixtures: torch.Tensor | None = None) -> torch.Tensor:
    """[B, 24], [B, 15] -> [B, K, FEATURES (+ YAW_FEATURES)] (see the module docstring).

    With ``yaw`` each block token also gets sin and cos of 2 (block yaw - TCP yaw): the
    gripper's alignment with the block's sides (a parallel grasp repeats every pi), free of the
    wrap of both Euler angles at +-pi, which the expert's grasp yaws cross (mowm.sim.skills:
    YAW_CENTER = 3 pi / 4, +- pi / 2). With ``fixtures`` [B, 6, 3] (``scene_layout``) each
    fixture token gets its position and its position relative to the TCP in the blocks' pose
    slots (Euler angles 0)."""
    b, k = scene_obs.shape[0], len(OBJECTS)
    feats = scene_obs.new_zeros(b, k, FEATURES + (YAW_FEATURES if yaw else 0))
    feats[:, :, :k] = torch.eye(k, dtype=scene_obs.dtype, device=scene_obs.device)
    for i, (_, start) in enumerate(BLOCKS):
        pose = scene_obs[:, start:start + 6]
        feats[:, i, k:k + 6] = pose
        feats[:, i, k + 6:k + 9] = pose[:, :3] - robot_obs[:, :3]
        if yaw:
            d = 2 * (pose[:, BLOCK_YAW] - robot_obs[:, TCP_YAW])
            feats[:, i, FEATURES] = torch.sin(d)
            feats[:, i, FEATURES + 1] = torch.cos(d)
    for j, (_, idx) in enumerate(FIXTURES):
        feats[:, len(BLOCKS) + j, FEATURES - 1] = scene_obs[:, idx]
        if fixtures is not None:
            pos = fixtures[:, j].to(feats.dtype)
            feats[:, len(BLOCKS) + j, k:k + 3] = pos
            feats[:, len(BLOCKS) + j, k + 6:k + 9] = pos - robot_obs[:, :3]
    return feats


def frame_fixtures(clips: Any) -> np.ndarray:
    """[rows, 6, 3] float32: the fixture positions (:func:`mowm.sim.scenes.fixture_positions`)
    of every frame row of a :class:`~mowm.data.clips.ClipDataset`, from the sim layout of the
    row's scene (the clips index's ``frame_scene``, a ``calvin_scene_<X>`` name) and its
    ``scene_obs``. A row of no known scene is an error naming the clips directory."""
    from mowm.sim.scenes import SCENES, fixture_positions, scene_of

    index, meta = clips.index, clips.meta
    if "frame_scene" not in index:
        raise ValueError(f"{clips.path}: the clips index has no frame_scene (made before "
                         "policy.fusion.state.scene_layout existed): rerun `mowm preprocess`")
    names = [scene_of(n) for n in meta.get("scenes", [])]
    rows = index["frame_scene"]
    bad = sorted({int(r) for r in np.unique(rows)
                  if r < 0 or names[int(r)] not in SCENES})
    if bad:
        raise ValueError(f"{clips.path}: frames outside the sim's scenes {sorted(SCENES)} "
                         f"(scene_info {[meta['scenes'][b] if b >= 0 else None for b in bad]}): "
                         "policy.fusion.state.scene_layout needs the scene of every frame")
    out = np.zeros((len(rows), len(FIXTURES), 3), np.float32)
    scene_obs = index["scene_obs"]
    for i, r in enumerate(rows):
        out[i] = fixture_positions(SCENES[names[int(r)]], scene_obs[i])
    return out


class SceneObjects(nn.Module):
    """Object tokens of the scene, text-modulated, with a robot token: [B, 1, 1 + K, D]."""

    tokens = 1 + len(OBJECTS)

    def __init__(self, dim: int, d_text: int, heads: int, ffn_mult: float, dropout: float,
                 robot: tuple[int, ...], yaw: bool = False, layout: bool = False) -> None:
        super().__init__()
        self.robot_dims = list(robot)  # the robot_obs dims of the robot token
        self.yaw, self.layout = yaw, layout
        robot_dim, width = len(robot), FEATURES + (YAW_FEATURES if yaw else 0)
        self.norm = Normalizer(width, "meanstd")
        self.robot_norm = Normalizer(robot_dim, "meanstd")
        self.embed = nn.Sequential(nn.Linear(width, dim), nn.SiLU(), nn.Linear(dim, dim))
        self.film = nn.Sequential(nn.LayerNorm(d_text), nn.Linear(d_text, 2 * dim))
        self.robot = nn.Sequential(nn.Linear(robot_dim, dim), nn.SiLU(), nn.Linear(dim, dim))
        self.blocks = nn.ModuleList(EncoderBlock(dim, heads, int(ffn_mult * dim), dropout)
                                    for _ in range(LAYERS))
        self.out_norm = nn.LayerNorm(dim)

    def fit(self, scene_obs: torch.Tensor, robot_obs: torch.Tensor,
            fixtures: torch.Tensor | None = None) -> None:
        """The standardisers' statistics from the training clips' states."""
        self.norm.fit(object_features(scene_obs, robot_obs, self.yaw,
                                      fixtures if self.layout else None).flatten(0, 1))
        self.robot_norm.fit(robot_obs[:, self.robot_dims])

    def forward(self, scene_obs: torch.Tensor, robot_obs: torch.Tensor, text: torch.Tensor,
                noise: float = 0.0, fixtures: torch.Tensor | None = None) -> torch.Tensor:
        if self.layout and fixtures is None:
            raise ValueError("policy.fusion.state.scene_layout: the batch needs 'fixtures'")
        x = self.norm.normalize(object_features(scene_obs, robot_obs, self.yaw,
                                                fixtures if self.layout else None))
        r = self.robot_norm.normalize(robot_obs[:, self.robot_dims])
        if noise > 0:  # policy.state_noise (training only; the caller decides)
            x = x + torch.randn_like(x) * noise
            r = r + torch.randn_like(r) * noise
        scale, shift = self.film(text).unsqueeze(1).chunk(2, dim=-1)
        h = self.embed(x)
        h = h * (1 + scale.to(h.dtype)) + shift.to(h.dtype)
        h = torch.cat([self.robot(r)[:, None].to(h.dtype), h], dim=1)
        for block in self.blocks:
            h = block(h)
        return self.out_norm(h).unsqueeze(1)


__all__ = ["FEATURES", "OBJECTS", "YAW_FEATURES", "SceneObjects", "frame_fixtures",
           "object_features"]
