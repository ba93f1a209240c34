"""Tests of the policy registry and the expert policy."""

from __future__ import annotations

import numpy as np
import pytest

import mowm.sim.expert
from mowm.eval.policy import (
    POLICIES,
    Controller,
    ExpertPolicy,
    factory_needs_images,
    instruction_to_task,
)
from mowm.sim.language import EVAL_ANNOTATIONS, TRAIN_ANNOTATIONS
from mowm.sim.task_specs import TASK_NAMES


def test_every_instruction_maps_to_its_task() -> None:
    assert set(EVAL_ANNOTATIONS) == set(TASK_NAMES)
    for task, phrase in EVAL_ANNOTATIONS.items():
        assert instruction_to_task(phrase) == task
        assert instruction_to_task("  " + phrase.upper() + " ") == task
    for task, phrases in TRAIN_ANNOTATIONS.items():
        for phrase in phrases:
            assert instruction_to_task(phrase) == task


def test_unknown_instruction_is_refused() -> None:
    with pytest.raises(KeyError, match="unknown instruction"):
        instruction_to_task("dance the robot dance")


def test_expert_is_registered_without_images() -> None:
    assert "expert" in POLICIES.names()
    factory = POLICIES.get("expert")
    assert factory is ExpertPolicy
    assert factory_needs_images(factory) is False
    assert factory_needs_images(lambda env, params: None) is True


class _Robot:
    gripper_action = -1


class _Env:
    robot = _Robot()


class _FakeExpert:
    """Records the plans started; each plan yields two distinct actions."""

    started: list[str] = []

    def __init__(self, env) -> None:
        self.env = env

    def plan(self, task: str):
        _FakeExpert.started.append(task)
        yield np.full(7, 0.1)
        yield np.full(7, 0.2)
        return True


def test_expert_policy_plans_and_holds(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(mowm.sim.expert, "Expert", _FakeExpert)
    _FakeExpert.started = []
    policy = ExpertPolicy(_Env(), None)
    assert isinstance(policy, Controller)
    open_drawer = EVAL_ANNOTATIONS["open_drawer"]
    assert np.allclose(policy.step({}, open_drawer), 0.1)
    assert np.allclose(policy.step({}, open_drawer), 0.2)
    hold = policy.step({}, open_drawer)  # plan exhausted: hold still, keep the gripper state
    assert np.allclose(hold[:6], 0.0) and hold[6] == -1
    assert _FakeExpert.started == ["open_drawer"]
    # a new instruction starts a new plan
    assert np.allclose(policy.step({}, TRAIN_ANNOTATIONS["turn_on_led"][0]), 0.1)
    assert _FakeExpert.started == ["open_drawer", "turn_on_led"]
    # reset starts a new plan even for the same instruction
    policy.reset()
    assert np.allclose(policy.step({}, TRAIN_ANNOTATIONS["turn_on_led"][0]), 0.1)
    assert _FakeExpert.started == ["open_drawer", "turn_on_led", "turn_on_led"]
    with pytest.raises(KeyError):
        policy.step({}, "not an instruction")


def test_expert_policy_in_the_real_env() -> None:
    from mowm.sim.env import EnvConfig, PlayTableEnv

    env = PlayTableEnv("D", EnvConfig(render=False), seed=0)
    try:
        policy = POLICIES.get("expert")(env, None)
        policy.reset()
        obs = env.reset()
        action = policy.step(obs, EVAL_ANNOTATIONS["turn_on_led"])
        assert action.shape == (7,)
        obs, _, _, _ = env.step(action)
        assert obs["rgb_obs"] == {}
    finally:
        env.close()
