"""Tests of CALVIN's symbolic chain model and evaluation-sequence sampling."""

from __future__ import annotations

import numpy as np
import pytest

from mowm.sim.sequences import (
    STATE_VALUES,
    TASK_CATEGORIES,
    TASK_CONDITIONS,
    apply_effect,
    check_condition,
    check_sequence,
    count_chains,
    feasible_tasks,
    sample_chain,
    sample_sequences,
    state_after,
    valid_initial_states,
)
from mowm.sim.task_specs import TASK_NAMES

BASE = {"led": 0, "lightbulb": 0, "slider": "right", "drawer": "closed", "red_block": "table",
        "blue_block": "table", "pink_block": "slider_left", "grasped": 0}


def test_table_covers_all_tasks() -> None:
    assert set(TASK_CONDITIONS) == set(TASK_NAMES) == set(TASK_CATEGORIES)
    assert len(set(TASK_CATEGORIES.values())) == 11
    for branches in TASK_CONDITIONS.values():
        for b in branches:
            assert set(b) == {"condition", "effect"}
            for key in (*b["condition"], *b["effect"]):
                assert key in STATE_VALUES


def test_valid_initial_states() -> None:
    states = valid_initial_states()
    assert len(states) == 192
    assert len({tuple(s.items()) for s in states}) == 192
    for s in states:
        places = [s[b] for b in ("red_block", "blue_block", "pink_block")]
        assert places.count("table") in (1, 2)
        assert places.count("slider_left") <= 1 and places.count("slider_right") <= 1
        assert s["grasped"] == 0 and "drawer" not in places


def test_condition_and_effect() -> None:
    assert check_condition(BASE, {"red_block": "table", "grasped": 0})
    assert not check_condition(BASE, {"red_block": "drawer"})
    assert check_condition(BASE, {"pink_block": ("slider_right", "slider_left")})
    with pytest.raises(TypeError):
        check_condition(BASE, {"led": 0.5})
    nxt = apply_effect(BASE, {"drawer": "open"})
    assert nxt["drawer"] == "open" and BASE["drawer"] == "closed"


def test_feasible_tasks_examples() -> None:
    feas = set(feasible_tasks(BASE))
    assert {"open_drawer", "move_slider_left", "turn_on_led", "lift_red_block_table",
            "lift_pink_block_slider", "rotate_blue_block_left"} <= feas
    assert not feas & {"close_drawer", "move_slider_right", "place_in_drawer", "stack_block",
                       "lift_pink_block_table", "push_into_drawer", "turn_off_led"}
    held = state_after(BASE, ["lift_red_block_table"])[-1]
    assert held["red_block"] == "grasped" and held["grasped"] == 1
    # holding a block only allows placing or stacking (only blue is on the table); the open
    # slider half is taken by pink, so placing there is not feasible
    assert set(feasible_tasks(held)) == {"stack_block"}
    assert set(feasible_tasks(dict(held, pink_block="slider_right"))) == {
        "place_in_slider", "stack_block"}
    two_on_table = dict(held, pink_block="table")
    assert "stack_block" not in feasible_tasks(two_on_table)


def test_slider_semantics_are_physical() -> None:
    start = dict(BASE, pink_block="slider_right")
    placed = state_after(start, ["lift_red_block_table", "place_in_slider"])[-1]
    # with the door on the right the block goes into the open left half ...
    assert placed["red_block"] == "slider_left" and placed["grasped"] == 0
    # ... where it can be lifted again, until the door slides left over it
    assert "lift_red_block_slider" in feasible_tasks(placed)
    moved = state_after(placed, ["move_slider_left"])[-1]
    assert "lift_red_block_slider" not in feasible_tasks(moved)
    assert "lift_pink_block_slider" in feasible_tasks(moved)


def test_push_into_drawer_and_stack_chain() -> None:
    s = dict(BASE, blue_block="slider_right", drawer="open")
    after = state_after(s, ["push_into_drawer", "lift_red_block_drawer", "place_in_drawer"])
    assert after[0] == dict(s, red_block="drawer")
    assert after[1] == dict(s, red_block="grasped", grasped=1)
    assert after[2] == after[0]
    assert "close_drawer" not in feasible_tasks(after[1])  # nothing but place/stack while holding
    stacked = state_after(BASE, ["lift_red_block_table", "stack_block", "unstack_block"])
    assert stacked[1]["red_block"] == "stacked_top" and stacked[1]["blue_block"] == "stacked_bottom"
    assert stacked[2]["red_block"] == stacked[2]["blue_block"] == "table"
    with pytest.raises(ValueError, match="not feasible"):
        state_after(BASE, ["close_drawer"])
    with pytest.raises(ValueError, match="unknown"):
        state_after(BASE, ["dance"])


def test_sampling_deterministic_and_valid() -> None:
    a = sample_sequences(300, seed=3)
    assert a == sample_sequences(300, seed=3)
    assert a != sample_sequences(300, seed=4)
    assert len(a) == 300
    valid = {tuple(s.items()) for s in valid_initial_states()}
    for state, tasks in a:
        assert tuple(state.items()) in valid
        assert len(tasks) == 5
        cats = [TASK_CATEGORIES[t] for t in tasks]
        assert len(set(cats)) == 5
        running = dict(state)
        for t in tasks:  # every condition holds in the running state
            assert t in feasible_tasks(running)
            running = state_after(running, [t])[-1]
        assert check_sequence(state, tasks)
    # the count is spread over all initial states as numpy.array_split does
    assert len({tuple(s.items()) for s, _ in sample_sequences(192, seed=0)}) == 192


def test_sample_chain_uniform_support() -> None:
    rng = np.random.default_rng(0)
    state = valid_initial_states()[0]
    chains = {sample_chain(state, rng, 2) for _ in range(3000)}
    assert len(chains) == count_chains(state, 2)
    assert sample_sequences(5, seed=0, chain_length=3)[0][1].__len__() == 3
    with pytest.raises(ValueError):
        sample_sequences(5, seed=0, chain_length=12)


def test_calvin_exact_mode_valid_and_deterministic() -> None:
    a = sample_sequences(6, seed=0, calvin_exact=True)
    assert a == sample_sequences(6, seed=0, calvin_exact=True)
    assert all(check_sequence(s, t) and len(t) == 5 for s, t in a)
