"""Tests of ``mowm sim report``: set-up chains and a tiny expert report."""

from __future__ import annotations

from pathlib import Path

from mowm.config import ROOT, load_params
from mowm.sim.report import render_table, setup_chain, sim_report
from mowm.sim.sequences import check_sequence, feasible_tasks, valid_initial_states

BASE = {"led": 0, "lightbulb": 0, "slider": "right", "drawer": "closed", "grasped": 0,
        "red_block": "table", "blue_block": "table", "pink_block": "slider_right"}


def test_feasible_task_needs_no_setup() -> None:
    assert setup_chain(BASE, "open_drawer") == []
    assert setup_chain(BASE, "lift_red_block_table") == []


def test_place_in_slider_needs_a_lift() -> None:
    chain = setup_chain(BASE, "place_in_slider")
    assert chain is not None and len(chain) == 1
    assert chain[0].startswith("lift_") and chain[0].endswith("_block_table")
    assert "place_in_slider" in feasible_tasks(
        {**BASE, chain[0].split("_")[1] + "_block": "grasped", "grasped": 1})


def test_unstack_needs_lift_then_stack() -> None:
    chain = setup_chain(BASE, "unstack_block")
    assert chain is not None and len(chain) == 2
    assert chain[0].startswith("lift_") and chain[1] == "stack_block"
    assert check_sequence(BASE, [*chain, "unstack_block"])


def test_place_in_drawer_needs_open_and_lift() -> None:
    chain = setup_chain(BASE, "place_in_drawer")
    assert chain is not None and sorted(c.split("_")[0] for c in chain) == ["lift", "open"]
    assert check_sequence(BASE, [*chain, "place_in_drawer"])


def test_unreachable_within_depth() -> None:
    assert setup_chain(BASE, "unstack_block", depth=1) is None


def test_every_task_reachable_from_some_initial_state() -> None:
    from mowm.sim.task_specs import TASK_NAMES

    states = valid_initial_states()[::16]
    for task in TASK_NAMES:
        assert any(setup_chain(s, task) is not None for s in states), task


def test_tiny_sim_report() -> None:
    params = load_params(ROOT / "params.yaml")
    tasks = ["open_drawer", "place_in_slider"]
    rows = sim_report(params, scenes=["A"], tasks=tasks, starts=1, workers=1)
    assert [(r["scene"], r["task"]) for r in rows] == [("A", t) for t in tasks]
    for r in rows:
        assert r["starts"] == 1
        assert r["success"] == 1, r  # the expert solves both from the seeded start
        assert 0 < r["mean_steps"] <= params.eval.ep_len
        assert r["setup_failed"] >= 0
    table = render_table(rows)
    assert "| open_drawer | 1/1 (100%) |" in table
    assert "lowest task success: 100.0%" in table


def test_report_rejects_unknown_task(tmp_path: Path) -> None:
    from mowm.cli import main

    rc = main(["sim", "report", "--params", str(ROOT / "params.yaml"), "--tasks", "fly",
               "--out", str(tmp_path / "r.md")])
    assert rc == 1
