"""Tests of the dual-arm table (mowm.agilex.env, .kinematics, .assets)."""

from __future__ import annotations

import numpy as np
import pytest

from mowm.agilex.assets import xarm_urdf
from mowm.agilex.env import (
    BASES,
    CAMERAS,
    GRIPPER_CLOSED,
    JOINTS,
    DualArmConfig,
    DualArmEnv,
)
from mowm.agilex.kinematics import ArmKinematics


@pytest.fixture(scope="module")
def env() -> DualArmEnv:
    e = DualArmEnv(DualArmConfig(image_size=24))
    yield e
    e.close()


def test_box_visuals_replace_every_mesh() -> None:
    text = open(xarm_urdf("box")).read()
    visuals = text.split("<visual>")[1:]
    assert visuals and all("<mesh" not in v.split("</visual>")[0] for v in visuals)
    assert "<mesh" in open(xarm_urdf("mesh")).read()
    with pytest.raises(ValueError, match="agilex.robot_visual"):
        xarm_urdf("shiny")


def test_observation_is_14_joints_and_three_cameras(env: DualArmEnv) -> None:
    env.clear()
    obs = env.step(env.target)
    assert obs["qpos"].shape == (JOINTS,)
    np.testing.assert_allclose(obs["qpos"], env.target, atol=2e-2)  # it holds its pose
    for cam in CAMERAS:
        assert obs[cam].shape == (24, 24, 3) and obs[cam].dtype == np.uint8
    assert not np.array_equal(obs["cam_left_wrist"], obs["cam_high"])
    with pytest.raises(ValueError, match="14 finite joint targets"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="physics_hz"):
        DualArmEnv(DualArmConfig(control_hz=7))


def test_joint_targets_move_the_arms_independently(env: DualArmEnv) -> None:
    env.clear()
    act = env.target.copy()
    act[0] += 0.3  # left arm's base joint
    act[13] = GRIPPER_CLOSED  # right gripper
    for _ in range(20):
        q = env.step(act)["qpos"]
    assert q[0] == pytest.approx(act[0], abs=0.02)
    assert q[7] == pytest.approx(env.target[7], abs=0.02)  # the right base joint stayed
    assert q[13] > 0.6 and q[6] < 0.1


def test_ik_reaches_the_workspace_and_the_sim_tracks_it(env: DualArmEnv) -> None:
    kin = ArmKinematics(BASES[1])
    goal = np.array([0.45, -0.12, 0.05])
    q = kin.solve(goal)
    assert np.linalg.norm(kin.tcp(q) - goal) < 3e-3
    env.clear()
    act = env.target.copy()
    act[7:13] = q
    for _ in range(30):
        env.step(act)
    assert np.linalg.norm(env.tcp(1)[0] - goal) < 0.01
