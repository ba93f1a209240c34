"""The MoWM policy of paper section 3.2: a fusion variant (eq. 4-6) and a diffusion action head
(eq. 7), trained on features of the frozen world models.

:class:`Policy` combines :mod:`mowm.policy.fusion` (one registered variant) with
:class:`~mowm.policy.head.DiffusionHead` and the action / robot-state normalisers of
:mod:`mowm.policy.normalize`. A batch is a mapping with

* ``phi_pixel`` [B, T, N_s, C_low], ``phi_latent`` [B, T, N_s, C_latent], ``frame``
  [B, 3, H, W] in [0, 1] (the clip's current frame): only those the variant needs
  (:meth:`Policy.needs`), others may be absent or ``None``;
* ``scene_obs`` [B, 24] (raw, the privileged scene state): for the ``state`` diagnostic;
* ``rgb_gripper`` / ``rgb_left_wrist`` / ... [B, 3, H, W] in [0, 1]: the other cameras of
  ``policy.cameras`` (:mod:`mowm.policy.cameras`), for every image variant;
* ``text_pooled`` [B, D_text] and ``robot_obs`` [B, 15] (raw): always;
* ``target_obs`` [B, 6] (raw): the controller's commanded TCP pose (xyz, euler), with
  ``policy.commanded_pose`` (on in the default profile; neither eq. 7 nor VPP's CALVIN policy
  reads a robot state, the measured recipe does): the head reads its offset from the measured
  TCP (:func:`~mowm.policy.normalize.commanded_offset`), the state CALVIN's relative actions
  add to;
* ``actions`` [B, chunk, 7] (raw ``rel_actions``): for :meth:`Policy.loss`; the head denoises
  them as they are or, with ``policy.action_space: pose``, as TCP poses
  (:mod:`mowm.policy.action_space`, which also needs ``target_obs``).

The world models' parameters are not part of the policy: features come in as tensors. Saved
as ``model_config.json`` (constructor arguments, ``extra``) + ``model.safetensors`` (weights
and the normalisers' statistics) by :func:`save_policy`; :func:`load_policy` rebuilds it.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from mowm.config import PolicyConfig
from mowm.data.formats import CALVIN_LAYOUT
from mowm.policy.action_space import to_pose, to_relative
from mowm.policy.cameras import CameraTokens
from mowm.policy.fusion import FUSIONS, build_fusion
from mowm.policy.head import DiffusionHead, HeadCondition
from mowm.policy.normalize import (
    ROBOT_ANGLES,
    Normalizer,
    angle_features,
    commanded_offset,
    robot_dims,
    snap_gripper,
)
from mowm.policy.perception import Perception, perception_settings, with_perception
from mowm.saved_model import CONFIG_FILE, MODEL_FILE, SavedModel

FORMAT = "mowm-policy/1"
ARCH_KEYS = ("dim", "fusion_heads", "fusion", "perception", "cameras", "camera_grid", "head",
             "head_width", "head_depth", "head_heads", "head_global", "ffn_mult", "dropout",
             "diffusion_steps_train", "diffusion_steps_sample", "sampler", "beta_schedule",
             "execute_steps", "prediction", "angles", "robot_state", "commanded_pose",
             "action_space")
# keys a model saved before they existed lacks
ARCH_DEFAULTS = {"prediction": "epsilon", "head": "transformer", "head_global": False,
                 "angles": "raw", "robot_state": "full", "commanded_pose": False,
                 "action_space": "relative", "fusion": {}, "perception": {}, "cameras": (),
                 "camera_grid": 2}
# saved before policy.fusion: {top-level key: the variant whose setting it is now}
MOVED_TO_FUSION = {"frame_channels": "none", "scene_tokens": "state",
                   "scene_relative": "state", "scene_text": "state", "scene_yaw": "state",
                   "scene_layout": "state"}
SHAPE_KEYS = ("variant", "c_low", "c_latent", "d_text", "n_tokens", "image_size", "T", "chunk",
              "action_dim", "state_dim")


class Policy(SavedModel):
    """Fusion ``variant`` + diffusion head for features of ``T`` steps x ``n_tokens`` tokens,
    action chunks ``[chunk, action_dim]`` and robot states of ``state_dim``."""

    saved_format = FORMAT
    saved_name = "policy"
    saved_by = "mowm train-policy"

    def __init__(self, cfg: PolicyConfig, variant: str, *, c_low: int, c_latent: int,
                 d_text: int, n_tokens: int, image_size: int, T: int, chunk: int,
                 action_dim: int = 7, state_dim: int = 15) -> None:
        super().__init__()
        if cfg.execute_steps > chunk:
            raise ValueError(f"policy.execute_steps {cfg.execute_steps} exceeds the action "
                             f"chunk ({chunk})")
        self.cfg, self.variant = cfg, variant
        self.c_low, self.c_latent, self.d_text = c_low, c_latent, d_text
        self.n_tokens, self.image_size, self.T, self.chunk = n_tokens, image_size, T, chunk
        self.action_dim, self.state_dim = action_dim, state_dim
        # CALVIN's 7-d actions end in a binary gripper (+-1, snapped when sampling); AgileX's
        # 14 joint targets are continuous, grippers included
        self.binary_gripper = action_dim == CALVIN_LAYOUT.action_dim
        self.pose = cfg.action_space == "pose"  # mowm.policy.action_space
        if self.pose and action_dim != CALVIN_LAYOUT.action_dim:
            raise ValueError(f"policy.action_space: pose is for CALVIN's 7-d relative actions; "
                             f"these {action_dim}-d actions are absolute targets already: use "
                             "relative")
        self.extra: dict[str, Any] = {}  # saved with the config (e.g. world model hashes)
        self.fusion = build_fusion(variant, cfg, c_low=c_low, c_latent=c_latent, d_text=d_text,
                                   n_tokens=n_tokens, image_size=image_size)
        self.angles = ROBOT_ANGLES if cfg.angles == "sincos" else ()
        self.robot_dims = robot_dims(cfg.robot_state, state_dim)
        self.perception_settings = perception_settings(cfg.perception)
        self.perception: Perception | None = None
        n_tokens_out = self.fusion.out_tokens
        f = type(self.fusion)
        if self.perception_settings.active and (f.needs_pixel or f.needs_latent or f.needs_frame):
            # a variant without a camera (the `state` diagnostic) has nothing to perceive: it
            # trains without the front-end, and its saved config says so (perception: {})
            self.perception = Perception(
                self.perception_settings, dim=cfg.dim, d_text=d_text, heads=cfg.fusion_heads,
                ffn_mult=cfg.ffn_mult, dropout=cfg.dropout,
                robot_dims=self.robot_dims, image_size=image_size)
        once = self.perception is not None and self.perception_settings.placement == "once"
        extra_tokens = self.perception.out_tokens if once else 0
        self.cameras: CameraTokens | None = None
        if cfg.cameras and (f.needs_pixel or f.needs_latent or f.needs_frame):
            # like the front-end: the `state` diagnostic reads no camera (saved: cameras [])
            self.cameras = CameraTokens(tuple(cfg.cameras), dim=cfg.dim, grid=cfg.camera_grid,
                                        image_size=image_size)
            extra_tokens += self.cameras.out_tokens
        if self.perception is not None and not once:
            n_tokens_out += self.perception.out_tokens
        state_in = len(self.robot_dims) + len(self.angles) + (6 if cfg.commanded_pose else 0)
        self.head = DiffusionHead(cfg, cond_dim=cfg.dim, n_tokens=n_tokens_out,
                                  steps=T, state_dim=state_in, text_dim=d_text, chunk=chunk,
                                  action_dim=action_dim, extra_tokens=extra_tokens)
        self.action_norm = Normalizer(action_dim, "minmax")
        self.state_norm = Normalizer(state_in, "meanstd")

    def needs(self) -> tuple[str, ...]:
        """Batch keys the policy reads (besides ``actions`` for the loss): the fusion's
        inputs (:meth:`Fusion.needs`, which world models to run) plus the text and state."""
        own = self.fusion.needs()
        target = self.cfg.commanded_pose or self.pose
        seen = self.perception.needs() if self.perception is not None else ()
        seen += self.cameras.needs() if self.cameras is not None else ()
        keys = (*seen, "text_pooled", "robot_obs") + (("target_obs",) if target else ())
        return (*own, *(k for k in keys if k not in own))

    def train_needs(self) -> tuple[str, ...]:
        """:meth:`needs` plus what only the perception's auxiliary loss reads in training
        (``policy.perception.aux_objects``: scene_obs)."""
        own = self.needs()
        aux = self.perception.aux_inputs() if self.perception is not None else ()
        return (*own, *(k for k in aux if k not in own))

    def fit_statistics(self, actions: torch.Tensor, robot_obs: torch.Tensor,
                       scene_obs: torch.Tensor | None = None,
                       target_obs: torch.Tensor | None = None,
                       fixtures: torch.Tensor | None = None) -> None:
        """Normaliser statistics from the training clips (see
        :func:`mowm.policy.normalize.clip_statistics`); ``scene_obs`` for the variants that
        read it (``state``) and for ``policy.perception.aux_objects``, ``target_obs`` with
        ``policy.commanded_pose`` (:func:`~mowm.policy.normalize.clip_targets`), ``fixtures`` with
        ``policy.fusion.state.scene_layout``. ``actions`` [N, chunk, A]: with
        ``policy.action_space: pose`` the statistics are those of the pose chunks (which need
        ``target_obs``)."""
        self.action_norm.fit(self.labels(actions, robot_obs, target_obs))
        self.state_norm.fit(self.state_features(robot_obs, target_obs))
        self.fusion.fit_statistics(scene_obs, robot_obs, fixtures)
        if self.perception is not None:
            self.perception.fit_statistics(scene_obs, robot_obs)

    def labels(self, actions: torch.Tensor, robot_obs: torch.Tensor,
               target_obs: torch.Tensor | None) -> torch.Tensor:
        """The head's targets for relative ``actions`` [B, chunk, A]: themselves, or with
        ``policy.action_space: pose`` the chunk's poses
        (:func:`~mowm.policy.action_space.to_pose`)."""
        if not self.pose:
            return actions
        if target_obs is None:
            raise ValueError("policy.action_space: pose: the batch needs 'target_obs'")
        return to_pose(actions, robot_obs, target_obs)

    def state_features(self, robot_obs: torch.Tensor,
                       target_obs: torch.Tensor | None = None) -> torch.Tensor:
        """``robot_obs`` as the head reads it (before normalising): its ``policy.robot_state``
        dims (:func:`~mowm.policy.normalize.robot_dims`), with ``policy.angles: sincos``
        the TCP's Euler angles as sines and cosines
        (:func:`~mowm.policy.normalize.angle_features`), and with ``policy.commanded_pose``
        the commanded-minus-measured TCP pose (``target_obs``,
        :func:`~mowm.policy.normalize.commanded_offset`) appended."""
        x = robot_obs
        if len(self.robot_dims) != x.shape[-1]:
            x = x[..., list(self.robot_dims)]
        x = angle_features(x, self.angles) if self.angles else x
        if self.cfg.commanded_pose:
            if target_obs is None:
                raise ValueError("policy.commanded_pose: the batch needs 'target_obs'")
            x = torch.cat([x, commanded_offset(robot_obs, target_obs).to(x.dtype)], dim=-1)
        return x

    def condition(self, batch: Mapping[str, Any]) -> HeadCondition:
        """Phi_final of the fusion (eq. 4-6) plus the normalised state and the text."""
        for k in ("text_pooled", "robot_obs"):
            if batch.get(k) is None:
                raise ValueError(f"policy batch needs {k!r}")
        tokens = self.fusion(**{k: batch.get(k) for k in self.fusion.needs()})
        extra = None
        if self.perception is not None:  # the frame's objects (perception.py)
            if batch.get("frame") is None:
                raise ValueError("policy batch needs 'frame' (policy.perception)")
            extra = self.perception(batch["frame"], batch["robot_obs"], batch["text_pooled"])
            if self.perception_settings.placement == "every_step":
                tokens, extra = with_perception(tokens, extra), None
        if self.cameras is not None:  # the other cameras' tokens, read once (cameras.py)
            cams = self.cameras({k: batch.get(k) for k in self.cameras.needs()})
            extra = cams if extra is None else torch.cat([extra, cams.to(extra.dtype)], dim=1)
        text = batch["text_pooled"]
        if self.training and self.cfg.text_noise > 0:  # an augmentation for unseen phrasings
            noise = torch.randn_like(text)
            text = text + noise * (self.cfg.text_noise / text.shape[-1] ** 0.5)
        state = self.state_norm.normalize(self.state_features(batch["robot_obs"],
                                                              batch.get("target_obs")))
        if self.training and self.cfg.state_noise > 0:  # an augmentation for unseen states
            state = state + torch.randn_like(state) * self.cfg.state_noise
        return HeadCondition(tokens=tokens, state=state, text=text,
                             extra=None if extra is None else extra.to(tokens.dtype))

    def loss(self, batch: Mapping[str, Any],
             generator: torch.Generator | None = None) -> torch.Tensor:
        """eq. 7 on the batch's normalised ``actions`` [B, chunk, 7], plus in training the
        perception's auxiliary loss where it has one (``policy.perception.aux_objects``)."""
        if batch.get("actions") is None:
            raise ValueError("policy batch needs 'actions' for the loss")
        cond = self.condition(batch)
        labels = self.labels(batch["actions"], batch["robot_obs"], batch.get("target_obs"))
        loss = self.head.loss(cond, self.action_norm.normalize(labels), generator=generator)
        aux = (self.perception.aux_loss(batch.get("scene_obs"))
               if self.training and self.perception is not None else None)
        return loss if aux is None else loss + aux

    def forward(self, batch: Mapping[str, Any]) -> torch.Tensor:
        """The training loss (:meth:`loss`), so a DDP-wrapped policy syncs its gradients."""
        return self.loss(batch)

    @torch.no_grad()
    def sample(self, batch: Mapping[str, Any],
               generator: torch.Generator | list[torch.Generator] | None = None,
               snap: bool = False, steps: int | None = None) -> torch.Tensor:
        """An action chunk [B, chunk, action_dim] in raw action units (sampler of
        ``policy.sampler``, ``steps`` of it, default the trained ``diffusion_steps_sample``;
        call ``.eval()`` first); ``snap`` maps CALVIN's gripper entry onto
        its exact +-1 (:func:`snap_gripper`; AgileX's continuous joints are left as sampled).
        Sampled poses (``policy.action_space: pose``) come back as relative actions."""
        a = self.action_norm.unnormalize(self.head.sample(self.condition(batch), generator,
                                                          steps))
        if self.pose:
            a = to_relative(a, batch["robot_obs"].to(a.dtype), batch["target_obs"].to(a.dtype))
        return snap_gripper(a) if snap and self.binary_gripper else a

    def config_dict(self) -> dict[str, Any]:
        """Constructor arguments, as saved in ``model_config.json``."""
        arch = {k: getattr(self.cfg, k) for k in ARCH_KEYS}
        own = self.fusion.settings  # only the variant's own settings, as the model built them
        arch["fusion"] = {} if own is None else {
            self.variant: {k: list(v) if isinstance(v, tuple) else v
                           for k, v in dataclasses.asdict(own).items()}}
        arch["perception"] = (self.perception_settings.to_dict()
                              if self.perception is not None else {})
        arch["cameras"] = list(self.cameras.cameras) if self.cameras is not None else []
        return {"format": FORMAT, **arch, **{k: getattr(self, k) for k in SHAPE_KEYS}}

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> Policy:
        """An untrained policy from a ``model_config.json`` mapping (keys a model saved before
        they existed lacks take :data:`ARCH_DEFAULTS`)."""
        arch = {k: config[k] if k in config or k not in ARCH_DEFAULTS else ARCH_DEFAULTS[k]
                for k in ARCH_KEYS}
        if not config.get("fusion"):  # saved before policy.fusion: the variant's own keys
            own = {k: config[k] for k, v in MOVED_TO_FUSION.items()
                   if k in config and v == config["variant"]}
            arch["fusion"] = {config["variant"]: own} if own else {}
        arch["cameras"] = tuple(arch["cameras"])
        shapes = {k: config[k] for k in SHAPE_KEYS}
        return cls(PolicyConfig(**arch), shapes.pop("variant"), **shapes)

    def load_weights(self, path: str | os.PathLike[str], device: str | torch.device) -> None:
        """Load ``<path>/model.safetensors`` (strict), also as saved before
        :mod:`mowm.policy.denoisers` (``head.*`` then, ``head.net.*`` now)."""
        weights = self.weights_file(path)
        state = self.read_weights(path, device)
        if not any(k.startswith("head.net.") for k in state):  # saved before the denoisers
            state = {f"head.net.{k[5:]}" if k.startswith("head.") else k: v
                     for k, v in state.items()}
        try:
            self.load_state_dict(state, strict=True)
        except RuntimeError as e:
            first = str(e).strip().splitlines()[0][:300]
            raise ValueError(f"{weights}: weights do not fit {Path(path) / CONFIG_FILE} (another "
                             f"variant or size: {first})") from None


def save_policy(model: Policy, out_dir: str | os.PathLike[str],
                extra: dict[str, Any] | None = None, *, weights: bool = True) -> Path:
    """Weights (temp file, then rename; unless ``weights`` is False, when the trainer wrote
    them already) and config of ``model`` in ``out_dir``; ``extra`` adds to ``model.extra``."""
    return model.save_pretrained(out_dir, {**model.extra, **(extra or {})}, weights=weights)


def build_policy(config: Mapping[str, Any]) -> Policy:
    """An untrained :class:`Policy` from a ``model_config.json`` mapping."""
    return Policy.from_config(config)


def load_policy(path: str | os.PathLike[str], device: str | torch.device = "cpu") -> Policy:
    """Rebuild a saved policy (eval mode); ``model.extra`` holds the saved ``extra``."""
    return Policy.from_pretrained(path, device)


__all__ = ["ARCH_KEYS", "CONFIG_FILE", "FORMAT", "FUSIONS", "MODEL_FILE", "Policy",
           "build_policy", "load_policy", "save_policy"]
