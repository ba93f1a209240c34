"""The action space of the diffusion head (eq. 7): CALVIN's relative actions, or TCP poses.

``policy.action_space: relative`` (the default): the head denoises the chunk of 7-d relative
actions as recorded (``rel_actions``: displacements of the controller's *target* per step, in
units of ``MAX_REL_POS`` / ``MAX_REL_ORN``, and the gripper command).

``policy.action_space: pose`` (position control, as Diffusion Policy, Chi et al. 2023, found
better than velocity control for its head): the head denoises the chunk's commanded TCP poses
relative to the measured TCP of the chunk's first frame, in the same units:

    pose_j = (target_{-1} - tcp) + sum_{i <= j} rel_i      (j = 0 .. chunk-1, dims 0-5)

with ``target_{-1}`` the controller's target before the chunk (``target_obs``) and the gripper
entry unchanged. A pose label does not integrate: an error in one entry moves one target, not
every later one, and it depends on the hidden target only through the first term (7 mm on
average). Sampled poses go back to relative actions with the same identity
(:func:`to_relative`), so the planner, the evaluator and the offline metrics see relative
actions either way; executed in order they command exactly the sampled poses.
"""

from __future__ import annotations

import torch

from mowm.policy.normalize import GRIPPER_DIM, commanded_offset

SPACES = ("relative", "pose")


def to_pose(rel: torch.Tensor, robot_obs: torch.Tensor, target_obs: torch.Tensor) -> torch.Tensor:
    """[B, chunk, 7] relative actions -> the chunk's commanded poses relative to the TCP."""
    offset = commanded_offset(robot_obs, target_obs).to(rel.dtype)  # [B, 6]
    out = rel.clone()
    out[..., :GRIPPER_DIM] = offset[:, None, :] + torch.cumsum(rel[..., :GRIPPER_DIM], dim=1)
    return out


def to_relative(pose: torch.Tensor, robot_obs: torch.Tensor,
                target_obs: torch.Tensor) -> torch.Tensor:
    """The inverse of :func:`to_pose`: [B, chunk, 7] poses -> relative actions."""
    offset = commanded_offset(robot_obs, target_obs).to(pose.dtype)
    out = pose.clone()
    arm = pose[..., :GRIPPER_DIM]
    out[..., :GRIPPER_DIM] = torch.diff(arm, dim=1, prepend=offset[:, None, :])
    return out


__all__ = ["SPACES", "to_pose", "to_relative"]
