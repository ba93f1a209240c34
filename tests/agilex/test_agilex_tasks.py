"""Tests of the dual-arm tasks, their oracles and the scripted expert (mowm.agilex)."""

from __future__ import annotations

import numpy as np
import pytest

from mowm.agilex.env import GRIPPER_CLOSED, JOINTS, DualArmConfig, DualArmEnv
from mowm.agilex.expert import MAX_STEP, expert_actions, record_episode
from mowm.agilex.tasks import TASKS, make_task


@pytest.fixture(scope="module")
def env() -> DualArmEnv:
    e = DualArmEnv(DualArmConfig(image_size=16))
    yield e
    e.close()


@pytest.mark.parametrize("name", ["fold_cloth", "push_together"])
def test_expert_solves_and_oracle_agrees(env: DualArmEnv, name: str) -> None:
    for seed in (0, 1):
        task = make_task(name)
        ep = record_episode(env, task, np.random.default_rng(seed))
        assert ep["success"], (name, seed)
        steps = len(ep["action"])
        assert ep["qpos"].shape == ep["action"].shape == (steps, JOINTS)
        assert ep["images"]["cam_high"].shape == (steps, 16, 16, 3)
    # set up but not done: the oracle says no
    env.clear()
    task = make_task(name)
    task.setup(env, np.random.default_rng(5))
    assert not task.success(env)


def test_fold_needs_the_far_corners_on_the_near_ones(env: DualArmEnv) -> None:
    env.clear()
    task = make_task("fold_cloth")
    task.setup(env, np.random.default_rng(0))
    segs = task.plan(env)
    # only the left corner: half a fold is no fold
    actions = expert_actions(env, segs)
    for a in actions:
        a = a.copy()
        a[7:] = actions[0][7:]  # the right arm stays home, open
        env.step(a)
    for _ in range(10):
        env.step(env.target)
    assert not task.success(env)


def test_push_fails_when_only_one_block_moves(env: DualArmEnv) -> None:
    env.clear()
    task = make_task("push_together")
    task.setup(env, np.random.default_rng(0))
    actions = expert_actions(env, task.plan(env))
    for a in actions:
        env.step(np.concatenate([a[:7], actions[0][7:]]))
    assert not task.success(env)


def test_expert_moves_smoothly(env: DualArmEnv) -> None:
    env.clear()
    task = make_task("push_together")
    task.setup(env, np.random.default_rng(2))
    actions = np.array(expert_actions(env, task.plan(env)))
    assert np.abs(np.diff(actions[:, :6], axis=0)).max() < 0.2  # rad per step: no IK flips
    grip = actions[:, [6, 13]]
    assert set(np.unique(grip)) <= {0.0, GRIPPER_CLOSED}
    assert MAX_STEP > 0 and TASKS.names() == ["fold_cloth", "push_together"]
