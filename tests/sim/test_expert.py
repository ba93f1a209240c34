"""Expert runs judged by the CALVIN oracle: one or two per task family, from fixed physical
states (``scene_obs_for_state`` with a fixed seed), mostly on scene A and one on D."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from mowm.sim.env import EnvConfig, PlayTableEnv
from mowm.sim.expert import Expert
from mowm.sim.report import run_task
from mowm.sim.sequences import feasible_tasks, next_states
from mowm.sim.states import scene_obs_for_state, symbolic_state
from mowm.sim.tasks import Tasks

EP_LEN = 360
BASE = {"led": 0, "lightbulb": 0, "slider": "right", "drawer": "closed", "grasped": 0,
        "red_block": "table", "blue_block": "table", "pink_block": "slider_right"}

# (scene, changes to BASE, set-up tasks, task): the task must be feasible after the set-up
CASES = [
    ("A", {}, [], "lift_red_block_table"),
    ("A", {}, [], "rotate_blue_block_left"),
    ("A", {}, [], "rotate_red_block_right"),
    ("A", {}, [], "push_blue_block_*"),  # towards the desk's centre
    ("A", {}, [], "push_red_block_*"),
    ("A", {}, [], "open_drawer"),
    ("A", {"drawer": "open"}, [], "close_drawer"),
    ("A", {}, [], "move_slider_left"),
    ("A", {"slider": "left", "pink_block": "slider_left"}, [], "move_slider_right"),
    ("A", {}, [], "turn_on_led"),
    ("A", {"led": 1}, [], "turn_off_led"),
    ("A", {}, [], "turn_on_lightbulb"),
    ("A", {"lightbulb": 1}, [], "turn_off_lightbulb"),
    ("A", {"pink_block": "slider_left"}, [], "lift_pink_block_slider"),
    ("A", {"drawer": "open", "pink_block": "drawer"}, [], "lift_pink_block_drawer"),
    ("A", {}, ["lift_red_block_table"], "place_in_slider"),
    ("A", {"drawer": "open"}, ["lift_blue_block_table"], "place_in_drawer"),
    ("A", {}, ["lift_red_block_table"], "stack_block"),
    ("A", {}, ["lift_red_block_table", "stack_block"], "unstack_block"),
    ("A", {"drawer": "open", "blue_block": "slider_left"}, [], "push_into_drawer"),
    ("D", {}, ["lift_blue_block_table"], "place_in_slider"),
    ("D", {}, [], "open_drawer"),
    ("D", {}, [], "turn_on_led"),
]
SEEDS = (0, 1)



@pytest.fixture(scope="module")
def envs() -> Iterator[dict[str, PlayTableEnv]]:
    out = {s: PlayTableEnv(s, EnvConfig(render=False)) for s in ("A", "D")}
    yield out
    for e in out.values():
        e.close()


def _resolve(task: str, env: PlayTableEnv) -> str:
    if not task.endswith("*"):
        return task
    name = "block_" + task.split("_")[1]
    x = env.pb.getBasePositionAndOrientation(env.blocks[name])[0][0]
    return task[:-1] + ("left" if x > 0 else "right")


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("scene,changes,setup,task", CASES,
                         ids=[f"{c[0]}-{'+'.join([*c[2], c[3]])}" for c in CASES])
def test_expert_solves(envs: dict[str, PlayTableEnv], scene: str, changes: dict,
                       setup: list[str], task: str, seed: int) -> None:
    env = envs[scene]
    state = {**BASE, **changes}
    env.reset(scene_obs=scene_obs_for_state(state, env.layout, np.random.default_rng(seed)))
    assert symbolic_state(env) == state
    expert, oracle = Expert(env), Tasks()
    symbolic = dict(state)
    for t in [*setup, _resolve(task, env)]:
        assert t in feasible_tasks(symbolic), f"{t} is not feasible in {symbolic}"
        ok, steps = run_task(env, expert, oracle, t, EP_LEN)
        assert ok, f"scene {scene} seed {seed}: expert failed {t} after {steps} steps ({setup})"
        assert 1 <= steps <= EP_LEN
        symbolic = next_states(symbolic, t)[0]
