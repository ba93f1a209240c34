"""Tests for mowm.policy.action_space: pose chunks and relative actions, and the policy on them."""

from __future__ import annotations

import math

import pytest
import torch

from mowm.config import ParamsError, PolicyConfig
from mowm.policy.action_space import to_pose, to_relative
from mowm.sim.robot import MAX_REL_ORN, MAX_REL_POS


def test_pose_adds_the_commanded_offset_and_integrates() -> None:
    rel = torch.zeros(1, 3, 7)
    rel[0, :, 0] = torch.tensor([0.5, 0.5, -0.25])
    rel[0, :, 6] = torch.tensor([1.0, -1.0, -1.0])
    robot = torch.zeros(1, 15)
    target = torch.zeros(1, 6)
    target[0, 0] = 0.2 * MAX_REL_POS  # the target leads the TCP by 0.2 units in x
    pose = to_pose(rel, robot, target)
    assert pose[0, :, 0].tolist() == pytest.approx([0.7, 1.2, 0.95])
    assert pose[0, :, 6].tolist() == [1.0, -1.0, -1.0]  # the gripper command is absolute
    assert pose[0, :, 1:6].abs().max() == 0


def test_round_trip_and_wrapped_angles() -> None:
    g = torch.Generator().manual_seed(0)
    rel = torch.rand(4, 16, 7, generator=g) * 2 - 1
    robot = torch.randn(4, 15, generator=g)
    robot[:, 3] = 3.13  # roll near +pi, the commanded one near -pi: a small wrapped offset
    target = robot[:, :6] + 0.01 * torch.randn(4, 6, generator=g)
    target[:, 3] = -3.13
    pose = to_pose(rel, robot, target)
    assert pose[:, 0, 3].abs().max() < 1.0 + (2 * math.pi - 6.26) / MAX_REL_ORN
    torch.testing.assert_close(to_relative(pose, robot, target), rel, atol=1e-5, rtol=0)


def test_executed_relative_actions_reach_the_sampled_poses() -> None:
    """Adding the recovered relative actions to the target step by step (as the controller
    does) lands on tcp + pose_j at every step j."""
    g = torch.Generator().manual_seed(1)
    pose = torch.randn(1, 8, 7, generator=g)
    robot = torch.randn(1, 15, generator=g)
    target = robot[:, :6].clone()
    target[:, :3] += 0.003
    rel = to_relative(pose, robot, target)
    t = target[0, :3].clone()
    for j in range(8):
        t = t + rel[0, j, :3] * MAX_REL_POS
        torch.testing.assert_close(t, robot[0, :3] + pose[0, j, :3] * MAX_REL_POS)


def test_action_space_values_are_checked() -> None:
    with pytest.raises(ParamsError, match="policy.action_space"):
        PolicyConfig(action_space="velocity")


def _pose_policy(variant: str = "none"):
    from mowm.policy import Policy
    from tests.policy.policy_helpers import CHUNK, DIMS, STATE_DIM, T, tiny_cfg

    torch.manual_seed(0)
    p = Policy(tiny_cfg(action_space="pose"), variant, **DIMS, T=T, chunk=CHUNK)
    g = torch.Generator().manual_seed(3)
    actions = torch.rand(32, CHUNK, 7, generator=g) * 1.2 - 0.6
    actions[..., 6] = torch.where(actions[..., 0] > 0, 1.0, -1.0)
    robot = torch.randn(32, STATE_DIM, generator=g)
    target = robot[:, :6] + 0.005 * torch.randn(32, 6, generator=g)
    p.fit_statistics(actions, robot, torch.randn(32, 24, generator=g), target)
    return p, actions, robot, target


def test_a_pose_policy_learns_poses_and_samples_relative_actions() -> None:
    from tests.policy.policy_helpers import make_inputs

    p, actions, robot, target = _pose_policy()
    assert "target_obs" in p.needs()
    # the action statistics are the pose chunks': their x range grows along the chunk
    pose = to_pose(actions, robot, target)
    assert p.action_norm.scale[0] == pytest.approx(float(pose[..., 0].max() - pose[..., 0].min())
                                                   / 2, rel=1e-5)
    x = make_inputs(4, 0)
    batch = {k: x[k] for k in p.needs() if k in x}
    batch.update(robot_obs=robot[:4], target_obs=target[:4], actions=actions[:4])
    loss = p(batch)
    assert torch.isfinite(loss)
    with pytest.raises(ValueError, match="target_obs"):
        p({**batch, "target_obs": None})
    p.eval()
    rel = p.sample(batch, generator=torch.Generator().manual_seed(0), snap=True)
    assert rel.shape == actions[:4].shape and set(rel[..., 6].unique().tolist()) <= {-1.0, 1.0}
    sampled_pose = to_pose(rel, robot[:4], target[:4])  # inside the poses' normalised range
    lo = p.action_norm.offset - p.action_norm.scale - 1e-3
    hi = p.action_norm.offset + p.action_norm.scale + 1e-3
    assert ((sampled_pose[..., :6] >= lo[:6]) & (sampled_pose[..., :6] <= hi[:6])).all()


def test_pose_is_refused_for_absolute_joint_targets() -> None:
    from mowm.policy import Policy
    from tests.policy.policy_helpers import CHUNK, DIMS, T, tiny_cfg

    with pytest.raises(ValueError, match="absolute targets already"):
        Policy(tiny_cfg(action_space="pose"), "none", **DIMS, T=T, chunk=CHUNK, action_dim=14,
               state_dim=14)


def test_a_saved_pose_policy_loads_as_one(tmp_path) -> None:
    from mowm.policy import load_policy, save_policy

    p, *_ = _pose_policy()
    save_policy(p, tmp_path / "m")
    q = load_policy(tmp_path / "m")
    assert q.cfg.action_space == "pose" and q.pose
