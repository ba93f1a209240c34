"""Tests of the play table's CALVIN protocol: shapes, info dict, determinism, reset, actions,
lights and the four scenes."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from mowm.config import ROOT, Params, load_params
from mowm.sim.env import BUTTON_TRIGGER, EnvConfig, PlayTableEnv
from mowm.sim.observation import rendered
from mowm.sim.robot import MAX_REL_ORN, MAX_REL_POS
from mowm.sim.scenes import SCENES


@pytest.fixture(scope="module")
def params() -> Params:
    return load_params(ROOT / "params.yaml")


def make_env(params: Params, scene: str = "A", **kw: object) -> PlayTableEnv:
    s = params.sim
    opts = {"image_size": s.image_size, "gripper_camera": s.gripper_camera,
            "gripper_image_size": s.gripper_image_size, "robot_visual": s.robot_visual, **kw}
    return PlayTableEnv(scene, EnvConfig(**opts), seed=params.base.seed)


@pytest.fixture
def env(params: Params) -> Iterator[PlayTableEnv]:
    e = make_env(params, render=False)
    yield e
    e.close()


def actions(n: int, seed: int = 0) -> list[np.ndarray]:
    """Small random relative actions (the arm stays well above the desk)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        a = rng.uniform(-0.4, 0.4, 7)
        a[3:5] = 0.0
        a[6] = 1.0 if (k // 10) % 2 == 0 else -1.0
        out.append(a)
    return out


# ------------------------------------------------------------------------------ protocol
def test_protocol_and_shapes(params: Params) -> None:
    env = make_env(params, gripper_camera=True, gripper_image_size=48)
    try:
        obs = env.reset()
        assert set(obs) == {"rgb_obs", "robot_obs", "scene_obs"}
        assert obs["robot_obs"].shape == (15,) and obs["scene_obs"].shape == (24,)
        size = params.sim.image_size
        rgb = obs["rgb_obs"]["rgb_static"]
        assert rgb.shape == (size, size, 3) and rgb.dtype == np.uint8
        assert rgb.std() > 5  # a real picture, not a blank frame
        grip = obs["rgb_obs"]["rgb_gripper"]
        assert grip.shape == (48, 48, 3) and grip.dtype == np.uint8
        out = env.step(np.zeros(7))
        assert len(out) == 4
        obs2, reward, done, info = out
        assert reward == 0 and done is False
        assert obs2["rgb_obs"]["rgb_static"].shape == (size, size, 3)
        assert set(info) == {"robot_info", "scene_info"}
        assert set(env.get_info()) == {"robot_info", "scene_info"}
    finally:
        env.close()


def test_no_gripper_image_unless_enabled(params: Params) -> None:
    env = make_env(params, gripper_camera=False)
    try:
        assert set(env.reset()["rgb_obs"]) == {"rgb_static"}
    finally:
        env.close()
    env = make_env(params, render=False)
    try:
        assert env.reset()["rgb_obs"] == {}
    finally:
        env.close()


def test_info_fields_for_the_oracle(env: PlayTableEnv) -> None:
    env.reset()
    info = env.get_info()
    robot = info["robot_info"]
    assert robot["uid"] == env.robot.uid
    assert isinstance(robot["contacts"], tuple)
    scene = info["scene_info"]
    table = scene["fixed_objects"]["table"]
    assert table["uid"] == env.table
    links = table["links"]
    assert links["base_link"] == -1
    for name in ("plank_link", "drawer_link", "slide_link", "button_link", "switch_link"):
        assert links[name] >= 0
    assert len(set(links.values())) == len(links)
    blocks = scene["movable_objects"]
    assert set(blocks) == {"block_red", "block_blue", "block_pink"}
    uids = {b["uid"] for b in blocks.values()}
    assert len(uids) == 3 and env.robot.uid not in uids and env.table not in uids
    for b in blocks.values():
        assert np.asarray(b["current_pos"]).shape == (3,)
        assert np.asarray(b["current_orn"]).shape == (4,)
        assert np.isclose(np.linalg.norm(b["current_orn"]), 1.0)
        assert np.asarray(b["current_lin_vel"]).shape == (3,)
        assert np.asarray(b["current_ang_vel"]).shape == (3,)
        # blocks rest on the desk top after reset: a contact with (table, base_link)
        assert (env.table, -1) in {(c[2], c[4]) for c in b["contacts"]}
    doors = scene["doors"]
    assert set(doors) >= {"base__slide", "base__drawer"}
    assert all(isinstance(d["current_state"], float) for d in doors.values())
    lights = scene["lights"]
    assert lights["lightbulb"]["logical_state"] == 0 and lights["led"]["logical_state"] == 0


# --------------------------------------------------------------------------- determinism
def test_deterministic(params: Params) -> None:
    envs = [make_env(params) for _ in range(2)]
    try:
        runs = []
        for e in envs:
            frames = [rendered(e.reset())]
            for a in actions(40, seed=3):
                frames.append(rendered(e.step(a)[0]))
            runs.append(frames)
        moved = np.abs(runs[0][-1]["robot_obs"][:3] - runs[0][0]["robot_obs"][:3]).max()
        assert moved > 0.01  # the sequence really did something
        for f0, f1 in zip(*runs, strict=True):
            np.testing.assert_array_equal(f0["robot_obs"], f1["robot_obs"])
            np.testing.assert_array_equal(f0["scene_obs"], f1["scene_obs"])
            np.testing.assert_array_equal(f0["rgb_obs"]["rgb_static"],
                                          f1["rgb_obs"]["rgb_static"])
    finally:
        for e in envs:
            e.close()


def test_reset_round_trip(params: Params) -> None:
    src, dst = make_env(params, render=False), make_env(params, "A", render=False)
    try:
        src.reset()
        for a in actions(30, seed=1):
            src.step(a)
        robot_obs = src.get_obs()["robot_obs"]
        scene_obs = src.default_scene_obs()
        scene_obs[:6] = [0.12, 0.1, 0.0, 0.075, 1.0, 1.0]  # slider, drawer, switch on, LED on
        scene_obs[6:12] = [-0.15, 0.33, 0.0225, 0.0, 0.0, 0.7]
        scene_obs[12:18] = [0.05, 0.40, 0.016, 0.0, 0.0, -1.2]
        scene_obs[18:24] = [0.2, 0.35, 0.016, 0.0, 0.0, 0.3]
        dst.step(np.ones(7))  # leave dst in some other state first
        obs = dst.reset(robot_obs=robot_obs, scene_obs=scene_obs)
        np.testing.assert_allclose(obs["robot_obs"][:3], robot_obs[:3], atol=2e-3)
        np.testing.assert_allclose(obs["robot_obs"][7:14], robot_obs[7:14], atol=1e-2)
        assert obs["robot_obs"][14] == robot_obs[14]
        assert abs(obs["robot_obs"][6] - robot_obs[6]) < 5e-3
        got = obs["scene_obs"]
        np.testing.assert_allclose(got[:2], scene_obs[:2], atol=2e-3)
        np.testing.assert_allclose(got[3:6], scene_obs[3:6], atol=2e-3)
        assert dst.lights == {"lightbulb": 1, "led": 1}
        for i in range(3):
            p, e = slice(6 + 6 * i, 9 + 6 * i), slice(9 + 6 * i, 12 + 6 * i)
            np.testing.assert_allclose(got[p], scene_obs[p], atol=3e-3)
            diff = (got[e] - scene_obs[e] + np.pi) % (2 * np.pi) - np.pi
            np.testing.assert_allclose(diff, 0.0, atol=2e-2)
    finally:
        src.close()
        dst.close()


def test_reset_rejects_bad_scene_obs(env: PlayTableEnv) -> None:
    with pytest.raises(ValueError, match="24"):
        env.reset(scene_obs=np.zeros(23))


# ------------------------------------------------------------------------------- actions
def test_relative_action_scaling(env: PlayTableEnv) -> None:
    env.reset()
    pos0, orn0 = env.robot.target_pos.copy(), env.robot.target_orn.copy()
    env.step([1, 0, 0, 0, 0, 0, 1])
    np.testing.assert_allclose(env.robot.target_pos - pos0, [MAX_REL_POS, 0, 0], atol=1e-9)
    assert MAX_REL_POS == pytest.approx(0.02)
    np.testing.assert_allclose(env.last_abs_action[:3], pos0 + [0.02, 0, 0], atol=1e-9)
    env.step([0, 0, 3, 0, 0, 1, 1])  # clipped to [-1, 1]
    np.testing.assert_allclose(env.robot.target_pos - pos0, [0.02, 0, 0.02], atol=1e-9)
    dyaw = (env.robot.target_orn[2] - orn0[2] + np.pi) % (2 * np.pi) - np.pi
    assert dyaw == pytest.approx(MAX_REL_ORN, abs=1e-9) and MAX_REL_ORN == pytest.approx(0.05)
    # the TCP follows: 8 steps of +1 x move it 8 * 2 cm = 16 cm
    env.reset()
    x0 = env.get_obs()["robot_obs"][0]
    for _ in range(8):
        env.step([1, 0, 0, 0, 0, 0, 1])
    for _ in range(25):
        env.step([0, 0, 0, 0, 0, 0, 1])
    assert env.get_obs()["robot_obs"][0] - x0 == pytest.approx(0.16, abs=0.01)


def test_gripper_opens_and_closes(env: PlayTableEnv) -> None:
    env.reset()
    assert env.get_obs()["robot_obs"][6] > 0.07  # neutral: open
    for _ in range(25):
        obs = env.step([0, 0, 0, 0, 0, 0, -1])[0]
    assert obs["robot_obs"][14] == -1 and obs["robot_obs"][6] < 0.01
    for _ in range(25):
        obs = env.step([0, 0, 0, 0, 0, 0, 1])[0]
    assert obs["robot_obs"][14] == 1 and obs["robot_obs"][6] > 0.07


# -------------------------------------------------------------------------------- lights
def _press_button(env: PlayTableEnv) -> None:
    """Push the button down past its trigger with a strong motor, then release it."""
    pb, j = env.pb, env.joints["base__button"]
    pb.setJointMotorControl2(env.table, j, pb.POSITION_CONTROL, targetPosition=0.012, force=50)
    for _ in range(3):
        env.step(np.zeros(7))
    assert env._joint("base__button") > BUTTON_TRIGGER
    pb.setJointMotorControl2(env.table, j, pb.POSITION_CONTROL, targetPosition=0.0, force=50)
    for _ in range(3):
        env.step(np.zeros(7))
    assert env._joint("base__button") < BUTTON_TRIGGER


def _rgba(env: PlayTableEnv, link: str) -> tuple[float, ...]:
    idx = env.links[link]
    return next(tuple(v[7]) for v in env.pb.getVisualShapeData(env.table) if v[1] == idx)


def test_button_toggles_led(env: PlayTableEnv) -> None:
    env.reset()
    off = _rgba(env, "led_link")
    _press_button(env)
    assert env.lights["led"] == 1 and env.scene_obs()[5] == 1.0
    assert env.get_info()["scene_info"]["lights"]["led"]["logical_state"] == 1
    button = env.get_info()["scene_info"]["buttons"]["base__button"]  # as calvin_env names it
    assert set(button) == {"joint_state", "logical_state"} and button["logical_state"] == 1
    assert _rgba(env, "led_link") != off
    assert env.lights["lightbulb"] == 0
    _press_button(env)
    assert env.lights["led"] == 0 and _rgba(env, "led_link") == off


def test_switch_toggles_lightbulb(env: PlayTableEnv) -> None:
    env.reset()
    off = _rgba(env, "light_link")
    pb, j = env.pb, env.joints["base__switch"]
    pb.resetJointState(env.table, j, 0.075)
    for _ in range(3):
        env.step(np.zeros(7))
    assert env.lights["lightbulb"] == 1 and env.scene_obs()[4] == 1.0
    assert env.get_info()["scene_info"]["lights"]["lightbulb"]["logical_state"] == 1
    switch = env.get_info()["scene_info"]["switches"]["base__switch"]
    assert switch["logical_state"] == 1 and switch["joint_state"] == pytest.approx(0.075, abs=2e-3)
    assert _rgba(env, "light_link") != off and env.lights["led"] == 0
    assert env._joint("base__switch") == pytest.approx(0.075, abs=2e-3)  # friction holds it
    pb.resetJointState(env.table, j, 0.0)
    env.step(np.zeros(7))
    assert env.lights["lightbulb"] == 0 and _rgba(env, "light_link") == off


# -------------------------------------------------------------------------------- scenes
def test_four_scenes_differ(params: Params) -> None:
    poses, colours, images = {}, {}, {}
    for name in SCENES:
        env = make_env(params, name)
        try:
            obs = env.reset()
            assert env.layout.name == name
            poses[name] = np.array([env.pb.getLinkState(env.table, env.links[k])[4] for k in
                                    ("slide_link", "drawer_link", "button_link", "switch_link")])
            colours[name] = _rgba(env, "base_link")
            images[name] = obs["rgb_obs"]["rgb_static"].astype(float)
        finally:
            env.close()
    assert set(poses) == {"A", "B", "C", "D"}
    names = sorted(poses)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert np.abs(poses[a] - poses[b]).max() > 0.05, (a, b)
            assert colours[a] != colours[b], (a, b)
            assert np.abs(images[a] - images[b]).mean() > 2.0, (a, b)
