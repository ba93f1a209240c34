"""Tests of mowm.sim.states: physical states for symbolic ones, read back from the physics."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from mowm.sim.env import EnvConfig, PlayTableEnv
from mowm.sim.scenes import SCENES
from mowm.sim.sequences import valid_initial_states
from mowm.sim.states import scene_obs_for_state, symbolic_state

KEYS = ("led", "lightbulb", "slider", "drawer", "red_block", "blue_block", "pink_block")


@pytest.fixture(scope="module", params=sorted(SCENES))
def env(request: pytest.FixtureRequest) -> Iterator[PlayTableEnv]:
    e = PlayTableEnv(request.param, EnvConfig(render=False))
    yield e
    e.close()


def _mismatches(env: PlayTableEnv, states: list[dict], seed: int) -> list[tuple]:
    rng = np.random.default_rng(seed)
    bad = []
    for state in states:
        env.reset(scene_obs=scene_obs_for_state(state, env.layout, rng))
        got = symbolic_state(env)
        diff = {k: (state[k], got[k]) for k in KEYS if got[k] != state[k]}
        if diff or got["grasped"] != 0:
            bad.append((state, diff))
    return bad


def test_every_valid_initial_state_reads_back(env: PlayTableEnv) -> None:
    states = valid_initial_states()
    assert len(states) > 100
    bad = _mismatches(env, states, seed=0)
    assert not bad, f"scene {env.layout.name}: {len(bad)} states differ, e.g. {bad[:3]}"


def test_blocks_in_the_drawer_read_back(env: PlayTableEnv) -> None:
    base = {"led": 1, "lightbulb": 1, "slider": "left", "grasped": 0,
            "red_block": "table", "blue_block": "table", "pink_block": "table"}
    states = [{**base, "drawer": d, f"{c}_block": "drawer"}
              for d in ("open", "closed") for c in ("red", "blue", "pink")]
    bad = _mismatches(env, states, seed=1)
    assert not bad, f"scene {env.layout.name}: {bad[:3]}"


def test_scene_obs_encodes_the_state() -> None:
    lay = SCENES["A"]
    rng = np.random.default_rng(0)
    state = {"led": 1, "lightbulb": 0, "slider": "left", "drawer": "open", "grasped": 0,
             "red_block": "slider_left", "blue_block": "table", "pink_block": "drawer"}
    s = scene_obs_for_state(state, lay, rng)
    assert s.shape == (24,)
    assert s[0] > lay.slider_range / 2 and s[1] > 0.1
    assert s[3] == 0.0 and s[4] == 0.0 and s[5] == 1.0
    assert s[8] == pytest.approx(lay.plank_z + 0.045 / 2)  # red on the shelf floor
    assert s[20] < 0  # pink below the desk top, in the drawer
    with pytest.raises(ValueError, match="cannot start"):
        scene_obs_for_state({**state, "red_block": "grasped"}, lay, rng)


def test_same_seed_same_scene_obs() -> None:
    state = valid_initial_states()[0]
    lay = SCENES["B"]
    a = scene_obs_for_state(state, lay, np.random.default_rng(7))
    b = scene_obs_for_state(state, lay, np.random.default_rng(7))
    c = scene_obs_for_state(state, lay, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
