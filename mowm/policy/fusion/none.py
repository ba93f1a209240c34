"""``none``: no world model, the current frame only (a Diffusion Policy baseline; a row the
paper lacks).

A small CNN on the current frame [B, 3, H, W] in [0, 1]: one stride-2 3x3 conv + GroupNorm +
SiLU per entry of ``policy.fusion.none.frame_channels`` (this variant's own setting,
:class:`FrameFusion.Settings`), a 1x1 conv to D, average pooling to the h x w
token grid of the world models' features, plus learned position embeddings; with
``keypoints: K`` also K spatial-softmax keypoint tokens (:mod:`mowm.policy.keypoints`), which
place what the pooled grid cannot (a block is ~3 x 2 pixels), and with ``aux_objects: w`` an
auxiliary training loss (w x MSE) in which a linear read-out of the keypoints predicts the
frame's fixture states and block positions (privileged targets CALVIN's data has, used in
training only: the policy still sees the frame alone); with ``perceived_objects`` that
read-out's estimate of the scene also goes through the `state` variant's object tokens
(:class:`~mowm.policy.scene_objects.SceneObjects`): a perceived state in the structure that
made the privileged one learn. The output is
**one time step**, [B, 1, N_s, D]: the current frame has no future, and the action head reads
any number of steps (repeating the tokens T times would add no information).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from mowm.policy.fusion import FUSIONS, ROBOT_OBS_DIM, SCENE_OBS_DIM, Fusion, token_grid
from mowm.policy.keypoints import KeypointTokens
from mowm.policy.normalize import Normalizer, robot_dims
from mowm.policy.scene_objects import SceneObjects

#: scene_obs columns the auxiliary loss reads: the six fixture states, each block's x, y
AUX_COLUMNS = (0, 1, 2, 3, 4, 5, 6, 7, 12, 13, 18, 19)


@FUSIONS.register("none")
class FrameFusion(Fusion):
    """Current-frame tokens of a small CNN, [B, 1, N_s, D]."""

    needs_frame = True

    @dataclass(frozen=True)
    class Settings:
        """``policy.fusion.none``."""

        frame_channels: tuple[int, ...] = (32, 64)  # the CNN: one stride-2 conv per entry
        keypoints: int = 0  # > 0: also this many spatial-softmax keypoint tokens
        keypoint_channels: tuple[int, ...] = (32, 32)  # their CNN (mowm.policy.keypoints)
        aux_objects: float = 0.0  # > 0: the weight of an auxiliary loss in training, the
        # keypoints -> the frame's objects (AUX_COLUMNS of scene_obs, standardised)
        perceived_objects: bool = False  # also the `state` variant's object tokens of the
        # read-out's estimate of scene_obs (mowm.policy.scene_objects; needs aux_objects)

        def __post_init__(self) -> None:
            if not self.frame_channels or min(self.frame_channels) < 1:
                raise ValueError(f"frame_channels: {list(self.frame_channels)} needs one or "
                                 "more widths of at least 1")
            if self.keypoints < 0:
                raise ValueError(f"keypoints: {self.keypoints} is negative")
            if not self.keypoint_channels or min(self.keypoint_channels) < 1:
                raise ValueError(f"keypoint_channels: {list(self.keypoint_channels)} needs "
                                 "one or more widths of at least 1")
            if self.aux_objects < 0 or (self.aux_objects > 0 and not self.keypoints):
                raise ValueError(f"aux_objects: {self.aux_objects} must be >= 0, and > 0 "
                                 "only with keypoints")
            if self.perceived_objects and self.aux_objects <= 0:
                raise ValueError("perceived_objects: needs aux_objects > 0 (its read-out)")

    def build(self) -> None:
        cfg, n_tokens, image_size = self.cfg, self.n_tokens, self.image_size
        channels = self.settings.frame_channels
        grid = token_grid(n_tokens)
        if image_size // 2 ** len(channels) < grid:
            raise ValueError(f"fusion 'none': image_size {image_size} halved "
                             f"{len(channels)} times is smaller than the {grid} x "
                             f"{grid} token grid (shorten policy.fusion.none.frame_channels)")
        layers: list[nn.Module] = []
        c_in = 3
        for c in channels:
            layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1),
                       nn.GroupNorm(math.gcd(8, c), c), nn.SiLU()]
            c_in = c
        layers += [nn.Conv2d(c_in, cfg.dim, 1), nn.AdaptiveAvgPool2d(grid)]
        self.cnn = nn.Sequential(*layers)
        self.pos = nn.Parameter(torch.randn(n_tokens, cfg.dim) * 0.02)
        k = self.settings.keypoints
        self.keypoints = (KeypointTokens(k, self.settings.keypoint_channels, cfg.dim)
                          if k else None)
        self.out_tokens = n_tokens + k
        if self.settings.aux_objects > 0:
            self.aux_head = nn.Linear(2 * k, len(AUX_COLUMNS))
            self.aux_norm = Normalizer(len(AUX_COLUMNS), "meanstd")
        self._keypoints: torch.Tensor | None = None  # the last training forward's, for aux
        self.objects = None
        if self.settings.perceived_objects:
            self.needs_robot = self.needs_text = True
            # the estimate's other columns (block z, angles) are the training clips' means
            self.register_buffer("scene_mean", torch.zeros(SCENE_OBS_DIM))
            self.objects = SceneObjects(cfg.dim, self.d_text, cfg.fusion_heads, cfg.ffn_mult,
                                        cfg.dropout, robot_dims(cfg.robot_state, ROBOT_OBS_DIM))
            self.out_tokens += SceneObjects.tokens

    def aux_inputs(self) -> tuple[str, ...]:
        return ("scene_obs",) if self.settings.aux_objects > 0 else ()

    def fit_statistics(self, scene_obs: torch.Tensor | None,
                       robot_obs: torch.Tensor | None = None,
                       fixtures: torch.Tensor | None = None) -> None:
        """With ``aux_objects``: the standardiser of its targets (training clips' scene_obs)."""
        if self.settings.aux_objects > 0:
            if scene_obs is None:
                raise ValueError("fusion 'none' with aux_objects needs the training clips' "
                                 "scene_obs")
            self.aux_norm.fit(scene_obs[:, list(AUX_COLUMNS)])
        if self.objects is not None:
            if robot_obs is None:
                raise ValueError("fusion 'none' with perceived_objects needs the training "
                                 "clips' robot_obs")
            self.scene_mean.copy_(scene_obs.double().mean(0).to(self.scene_mean.dtype))
            self.objects.fit(scene_obs, robot_obs)

    def perceived_scene(self, keypoints: torch.Tensor) -> torch.Tensor:
        """[B, K, 2] keypoints -> [B, 24]: the read-out's estimate of scene_obs (its
        AUX_COLUMNS; the others the training mean), detached: the auxiliary loss alone trains
        what it says."""
        est = self.aux_norm.unnormalize(self.aux_head(keypoints.flatten(1).float())).detach()
        out = self.scene_mean.expand(est.shape[0], -1).clone()
        out[:, list(AUX_COLUMNS)] = est.to(out.dtype)
        return out

    def aux_loss(self, scene_obs: torch.Tensor | None) -> torch.Tensor | None:
        """``aux_objects`` x MSE of the keypoints' linear read-out against the standardised
        objects of the frame the last training forward saw (None without aux_objects)."""
        if self.settings.aux_objects <= 0:
            return None
        if self._keypoints is None or scene_obs is None:
            raise ValueError("fusion 'none' aux_objects: call forward on a training batch "
                             "with scene_obs first")
        target = self.aux_norm.normalize(scene_obs[:, list(AUX_COLUMNS)].float())
        pred = self.aux_head(self._keypoints.flatten(1).float())
        return self.settings.aux_objects * torch.nn.functional.mse_loss(pred.float(), target)

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """[B, 3, H, W] in [0, 1] (+ robot_obs, text_pooled with perceived_objects) ->
        [B, 1, out_tokens, D]: the grid's N_s tokens, then the keypoints', then the objects'."""
        frame = inputs["frame"] * 2.0 - 1.0
        x = self.cnn(frame).flatten(2).transpose(1, 2) + self.pos  # [B, N_s, D]
        if self.keypoints is not None:
            tokens, xy = self.keypoints(frame)
            self._keypoints = xy if self.training else None
            x = torch.cat([x, tokens.to(x.dtype)], dim=1)
            if self.objects is not None:
                obj = self.objects(self.perceived_scene(xy), inputs["robot_obs"],
                                   inputs["text_pooled"])[:, 0]
                x = torch.cat([x, obj.to(x.dtype)], dim=1)
        return x.unsqueeze(1)
