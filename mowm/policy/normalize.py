"""Per-dimension normalisation of actions and robot states with training-set statistics.

The diffusion head (eq. 7) works on actions normalised to about [-1, 1] (``minmax``, as
Diffusion Policy: the sampler clips to that range) and on a standardised robot state
(``meanstd``). A :class:`Normalizer` keeps its statistics in buffers (``offset``, ``scale``,
``fitted``), so they are saved and loaded with the policy's weights.

:func:`clip_statistics` reads them from a split's clips (``index.npz`` only, no frames): every
action of every clip's chunk (``rel_actions``, [-1, 1]) and the current-frame ``robot_obs``.
CALVIN's gripper action is exactly +1 (open) or -1 (close); :func:`snap_gripper` maps sampled
actions back onto those two values (the planner calls it before the env sees an action).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

MODES = ("minmax", "meanstd")
GRIPPER_DIM = 6  # the gripper entry of CALVIN's 7-d relative action
ROBOT_ANGLES = (3, 4, 5)  # robot_obs: the TCP's Euler angles
# robot_obs dims of ``policy.robot_state: tcp``: the TCP's pose, the gripper's width and its last
# command, without the seven arm joints (the same TCP pose has many joint solutions)
ROBOT_TCP = (0, 1, 2, 3, 4, 5, 6, 14)
SCENE_ANGLES = (9, 10, 11, 15, 16, 17, 21, 22, 23)  # scene_obs: the three blocks' Euler angles
ANGLE_MODES = ("raw", "sincos")


def angle_features(x: torch.Tensor, dims: tuple[int, ...]) -> torch.Tensor:
    """``x`` [..., D] -> [..., D + len(dims)]: each angle entry ``dims`` replaced by its sine,
    its cosine appended (``policy.angles: sincos``). CALVIN's Euler angles wrap at +-pi: the
    TCP's roll, pointing down, sits at +-3.14 and flips sign between nearly equal poses
    (99.8 % of the default training frames), so a standardised raw angle is noise."""
    idx = torch.as_tensor(dims, dtype=torch.long, device=x.device)
    a = x.index_select(-1, idx)
    out = x.clone()
    out[..., idx] = torch.sin(a)
    return torch.cat([out, torch.cos(a)], dim=-1)


class Normalizer(nn.Module):
    """``normalize(x) = (x - offset) / scale`` over the last dim (``dim`` entries).

    ``minmax``: offset = (max + min) / 2, scale = (max - min) / 2, so the data's range maps to
    [-1, 1]; ``meanstd``: offset = mean, scale = std. A dimension whose scale is below ``eps``
    (constant in the data) keeps scale 1, so it is shifted only.
    """

    def __init__(self, dim: int, mode: str = "minmax", eps: float = 1e-4) -> None:
        super().__init__()
        if mode not in MODES:
            raise ValueError(f"normalizer mode {mode!r} is not one of {MODES}")
        self.dim, self.mode, self.eps = dim, mode, eps
        self.register_buffer("offset", torch.zeros(dim))
        self.register_buffer("scale", torch.ones(dim))
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))

    @torch.no_grad()
    def fit(self, x: torch.Tensor) -> Normalizer:
        """Set the statistics from samples ``x`` [..., dim] (all leading dims pooled)."""
        x = torch.as_tensor(x).detach().reshape(-1, x.shape[-1]).double()
        if x.shape[-1] != self.dim or len(x) == 0:
            raise ValueError(f"normalizer: need samples [..., {self.dim}], got {tuple(x.shape)}")
        if not torch.isfinite(x).all():
            raise ValueError("normalizer: samples contain NaN or inf")
        if self.mode == "minmax":
            lo, hi = x.min(0).values, x.max(0).values
            offset, scale = (hi + lo) / 2, (hi - lo) / 2
        else:
            offset, scale = x.mean(0), x.std(0, unbiased=False)
        scale = torch.where(scale < self.eps, torch.ones_like(scale), scale)
        self.offset.copy_(offset.float())
        self.scale.copy_(scale.float())
        self.fitted.fill_(True)
        return self

    def _ready(self) -> None:
        if not bool(self.fitted):
            raise RuntimeError("normalizer has no statistics: call fit() (Policy.fit_statistics)"
                               " before training")

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        self._ready()
        return (x - self.offset) / self.scale

    def unnormalize(self, y: torch.Tensor) -> torch.Tensor:
        self._ready()
        return y * self.scale + self.offset

    def extra_repr(self) -> str:
        return f"dim={self.dim}, mode={self.mode}"


def snap_gripper(actions: torch.Tensor, dim: int = GRIPPER_DIM) -> torch.Tensor:
    """A copy of ``actions`` [..., 7] whose gripper entry is exactly +1 (>= 0) or -1 (< 0)."""
    out = actions.clone()
    out[..., dim] = torch.where(actions[..., dim] >= 0, 1.0, -1.0).to(actions.dtype)
    return out


def clip_statistics(dataset: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(actions [N, chunk, 7], robot_obs [N, 15], scene_obs [N, 24])`` of the clips of a
    :class:`~mowm.data.clips.ClipDataset` (its selected clips only; the states of their
    current frames), for :meth:`Normalizer.fit` / ``Policy.fit_statistics``."""
    idx, clips = dataset.index, dataset.clips
    actions = torch.as_tensor(idx["actions"][clips], dtype=torch.float32)
    rows = idx["clip_frame_rows"][clips, 0]
    robot_obs = torch.as_tensor(idx["robot_obs"][rows], dtype=torch.float32)
    scene_obs = torch.as_tensor(idx["scene_obs"][rows], dtype=torch.float32)
    return actions, robot_obs, scene_obs


def clip_targets(dataset: Any) -> torch.Tensor:
    """The commanded TCP poses ``target_obs`` [N, 6] of the current frames of a
    :class:`~mowm.data.clips.ClipDataset`'s selected clips (``policy.commanded_pose``)."""
    if "target_obs" not in dataset.index:
        raise ValueError(f"{dataset.path}: the clips index has no target_obs (made before "
                         "policy.commanded_pose existed): rerun `mowm preprocess`")
    rows = dataset.index["clip_frame_rows"][dataset.clips, 0]
    return torch.as_tensor(dataset.index["target_obs"][rows], dtype=torch.float32)


def commanded_offset(robot_obs: torch.Tensor, target_obs: torch.Tensor) -> torch.Tensor:
    """[..., 6]: the controller's commanded TCP pose minus the measured one, in action units
    (position / ``MAX_REL_POS``, wrapped Euler angles / ``MAX_REL_ORN``).

    CALVIN's relative actions are added to the previous *target* pose (``use_target_pose``),
    which leads the measured TCP of ``robot_obs`` by 7 mm on average and 26 mm at the 90th
    percentile on the default data (an action unit is 20 mm): without this offset the label
    depends on a state the policy does not see (experiments/action_target_probe.py)."""
    from mowm.sim.robot import MAX_REL_ORN, MAX_REL_POS

    pos = (target_obs[..., :3] - robot_obs[..., :3]) / MAX_REL_POS
    d = target_obs[..., 3:6] - robot_obs[..., 3:6]
    orn = torch.remainder(d + torch.pi, 2 * torch.pi) - torch.pi
    return torch.cat([pos, orn / MAX_REL_ORN], dim=-1)


def robot_dims(mode: str, dim: int = 15) -> tuple[int, ...]:
    """The ``robot_obs`` dims a policy reads: all ``dim`` (``policy.robot_state: full``) or
    :data:`ROBOT_TCP` (``tcp``)."""
    return tuple(range(dim)) if mode == "full" else ROBOT_TCP


__all__ = ["ANGLE_MODES", "GRIPPER_DIM", "MODES", "ROBOT_ANGLES", "ROBOT_TCP", "SCENE_ANGLES",
           "Normalizer", "angle_features", "clip_statistics", "clip_targets", "commanded_offset",
           "robot_dims", "snap_gripper"]
