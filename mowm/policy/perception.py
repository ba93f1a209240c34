"""A frame front-end that places the objects, for any image variant (``policy.perception``).

The world models' features and the ``none`` CNN are pooled to the 4 x 4 token grid; a CALVIN
block is ~3 x 2 pixels of a 64 px frame, and no linear probe of those inputs places the blocks
(block xy R^2 <= 0.09 on new layouts of the seen scenes, experiments/feature_probe.py). This
module adds to Phi_final [B, T', N_s, D] tokens of the current frame [B, 3, H, W] that can:

* ``keypoints: K``: K spatial-softmax keypoint tokens (:mod:`mowm.policy.keypoints`);
* ``aux_objects: w``: an auxiliary training loss, ``w x MSE``, in which a linear read-out of the
  keypoints predicts the frame's fixture states and block positions (:data:`AUX_COLUMNS` of
  ``scene_obs``, standardised): privileged targets CALVIN's data has, used in training only
  (the policy still sees the frame alone);
* ``perceived_objects``: that read-out's estimate of the scene also goes through the ``state``
  variant's object tokens (:class:`~mowm.policy.scene_objects.SceneObjects`): a perceived
  state in the structure that made the privileged one learn.

The tokens are those of the current frame, the same at every step t of Phi_final. With
``placement: every_step`` (the default, sessions 20-21's form) they are appended to each step's
N_s tokens, so a world-model variant's head reads its T' future steps and where the objects are
now; with ``placement: once`` the head reads them once besides Phi_final
(:class:`~mowm.policy.head.HeadCondition`'s ``extra``, their own position embeddings): the same
information at a T'-th of the head's extra context (for ``none``, T' = 1, the transformer
head's context is the same size either way). ``keypoint_strides: [2, 2]`` puts the keypoint
maps at a quarter of the frame's side. Off (``keypoints: 0``, the dataclass's default, or
``policy.perception: {}``, the default profile's) the policy has no such module and is the
paper's; ``workflow/params/perception.yaml`` turns on its cheap form (16 keypoints, strides
2 / 2, ``once``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import nn

from mowm.policy.fusion import SCENE_OBS_DIM
from mowm.policy.keypoints import KeypointTokens
from mowm.policy.normalize import Normalizer
from mowm.policy.scene_objects import SceneObjects

#: scene_obs columns the auxiliary loss reads: the six fixture states, each block's x, y
AUX_COLUMNS = (0, 1, 2, 3, 4, 5, 6, 7, 12, 13, 18, 19)
#: where the head reads the front-end's tokens (PerceptionSettings.placement)
PLACEMENTS = ("every_step", "once")


@dataclass(frozen=True)
class PerceptionSettings:
    """``policy.perception``."""

    keypoints: int = 0  # > 0: this many spatial-softmax keypoint tokens of the frame
    keypoint_channels: tuple[int, ...] = (32, 32)  # their CNN (mowm.policy.keypoints)
    keypoint_strides: tuple[int, ...] | None = None  # each conv's stride, one per width;
    # None: 2, then 1 (the maps at half the frame's side); (2, 2): at a quarter
    aux_objects: float = 0.0  # > 0: the weight of an auxiliary loss in training, the
    # keypoints -> the frame's objects (AUX_COLUMNS of scene_obs, standardised)
    perceived_objects: bool = False  # also the `state` variant's object tokens of the
    # read-out's estimate of scene_obs (mowm.policy.scene_objects; needs aux_objects)
    placement: str = "every_step"  # every_step (appended to each of Phi_final's T' steps) |
    # once (read once by the head besides Phi_final: HeadCondition.extra)

    def __post_init__(self) -> None:
        if self.keypoints < 0:
            raise ValueError(f"keypoints: {self.keypoints} is negative")
        if not self.keypoint_channels or min(self.keypoint_channels) < 1:
            raise ValueError(f"keypoint_channels: {list(self.keypoint_channels)} needs one or "
                             "more widths of at least 1")
        if self.keypoint_strides is not None and (
                len(self.keypoint_strides) != len(self.keypoint_channels)
                or min(self.keypoint_strides) < 1):
            raise ValueError(f"keypoint_strides: {list(self.keypoint_strides)} needs one stride "
                             f"of at least 1 per keypoint_channels width "
                             f"({len(self.keypoint_channels)})")
        if self.aux_objects < 0 or (self.aux_objects > 0 and not self.keypoints):
            raise ValueError(f"aux_objects: {self.aux_objects} must be >= 0, and > 0 only "
                             "with keypoints")
        if self.perceived_objects and self.aux_objects <= 0:
            raise ValueError("perceived_objects: needs aux_objects > 0 (its read-out)")
        if self.placement not in PLACEMENTS:
            raise ValueError(f"placement: {self.placement!r} is not one of {list(PLACEMENTS)}")

    @property
    def active(self) -> bool:
        """Whether the policy has the front-end at all."""
        return self.keypoints > 0

    def to_dict(self) -> dict[str, Any]:
        """As saved in ``model_config.json`` (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def perception_settings(raw: dict[str, Any]) -> PerceptionSettings:
    """:class:`PerceptionSettings` of the ``policy.perception`` mapping (a bad key or value is
    one :class:`~mowm.config_sections.ParamsError` naming it)."""
    from mowm.config import build_settings

    return build_settings(PerceptionSettings, raw, "policy.perception.")


class Perception(nn.Module):
    """The current frame [B, 3, H, W] in [0, 1] -> [B, out_tokens, D]: the keypoints' tokens,
    then (with ``perceived_objects``) the perceived objects'."""

    def __init__(self, settings: PerceptionSettings, *, dim: int, d_text: int, heads: int,
                 ffn_mult: float, dropout: float, robot_dims: Any, image_size: int) -> None:
        super().__init__()
        if not settings.active:
            raise ValueError("policy.perception: keypoints is 0 (no front-end to build)")
        self.settings, self.image_size = settings, image_size
        k = settings.keypoints
        self.keypoints = KeypointTokens(k, settings.keypoint_channels, dim,
                                        strides=settings.keypoint_strides)
        self.out_tokens = k
        if settings.aux_objects > 0:
            self.aux_head = nn.Linear(2 * k, len(AUX_COLUMNS))
            self.aux_norm = Normalizer(len(AUX_COLUMNS), "meanstd")
        self._keypoints: torch.Tensor | None = None  # the last training forward's, for aux
        self.objects: SceneObjects | None = None
        if settings.perceived_objects:
            # the estimate's other columns (block z, angles) are the training clips' means
            self.register_buffer("scene_mean", torch.zeros(SCENE_OBS_DIM))
            self.objects = SceneObjects(dim, d_text, heads, ffn_mult, dropout, robot_dims)
            self.out_tokens += SceneObjects.tokens

    def needs(self) -> tuple[str, ...]:
        """The policy-batch keys it reads."""
        return ("frame", "robot_obs", "text_pooled") if self.objects is not None else ("frame",)

    def aux_inputs(self) -> tuple[str, ...]:
        """Batch keys only :meth:`aux_loss` reads, in training."""
        return ("scene_obs",) if self.settings.aux_objects > 0 else ()

    def fit_statistics(self, scene_obs: torch.Tensor | None,
                       robot_obs: torch.Tensor | None) -> None:
        """With ``aux_objects``: the standardiser of its targets (the training clips'
        scene_obs); with ``perceived_objects`` also the object tokens' statistics."""
        if self.settings.aux_objects <= 0:
            return
        if scene_obs is None:
            raise ValueError("policy.perception.aux_objects needs the training clips' "
                             "scene_obs")
        self.aux_norm.fit(scene_obs[:, list(AUX_COLUMNS)])
        if self.objects is not None:
            if robot_obs is None:
                raise ValueError("policy.perception.perceived_objects needs the training "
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
            raise ValueError("policy.perception.aux_objects: call forward on a training batch "
                             "with scene_obs first")
        target = self.aux_norm.normalize(scene_obs[:, list(AUX_COLUMNS)].float())
        pred = self.aux_head(self._keypoints.flatten(1).float())
        return self.settings.aux_objects * torch.nn.functional.mse_loss(pred.float(), target)

    def forward(self, frame: torch.Tensor, robot_obs: torch.Tensor | None = None,
                text_pooled: torch.Tensor | None = None) -> torch.Tensor:
        """[B, 3, H, W] in [0, 1] (+ robot_obs, text_pooled with perceived_objects) ->
        [B, out_tokens, D]."""
        if frame.ndim != 4 or frame.shape[1] != 3 or \
                tuple(frame.shape[-2:]) != (self.image_size, self.image_size):
            raise ValueError(f"policy.perception: frame has shape {tuple(frame.shape)}, "
                             f"expected [B, 3, {self.image_size}, {self.image_size}]")
        tokens, xy = self.keypoints(frame * 2.0 - 1.0)
        self._keypoints = xy if self.training else None
        if self.objects is None:
            return tokens
        if robot_obs is None or text_pooled is None:
            raise ValueError("policy.perception.perceived_objects needs robot_obs and "
                             "text_pooled")
        obj = self.objects(self.perceived_scene(xy), robot_obs, text_pooled)[:, 0]
        return torch.cat([tokens, obj.to(tokens.dtype)], dim=1)


def with_perception(tokens: torch.Tensor, extra: torch.Tensor) -> torch.Tensor:
    """Phi_final [B, T', N_s, D] and the frame's tokens [B, N_p, D] -> [B, T', N_s + N_p, D]
    (the same frame tokens at every step)."""
    b, t, _, d = tokens.shape
    return torch.cat([tokens, extra.to(tokens.dtype)[:, None].expand(b, t, -1, d)], dim=2)


__all__ = ["AUX_COLUMNS", "PLACEMENTS", "Perception", "PerceptionSettings", "perception_settings",
           "with_perception"]
