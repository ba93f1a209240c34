"""Tests of ``mowm eval-tasks``: single-task starts set up by the expert, resumable results."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from mowm.config import ROOT, Params, ParamsError, load_params
from mowm.eval.results import ResultsMismatch, read_jsonl
from mowm.eval.tasks import evaluate_tasks, summarize_tasks, task_jobs


def _params(**kw: object) -> Params:
    p = load_params(ROOT / "params.yaml")
    cfg = dataclasses.replace(p.eval_tasks, **{"scenes": ("A",), "workers": 1, "starts": 1,
                                                "batch": 1,  # one start at a time
                                                "tasks": ("open_drawer", "place_in_slider"),
                                                **kw})
    return dataclasses.replace(p, eval_tasks=cfg)


def test_jobs_take_the_scenes_in_turn() -> None:
    tasks = ("open_drawer", "turn_on_led", "close_drawer")
    jobs = task_jobs(("A", "B"), 2, tasks)
    assert [j[0] for j in jobs] == list(range(6))
    assert {(s, t) for _, s, t, _ in jobs} == {(s, t) for s in "AB" for t in tasks}
    one = task_jobs(("A", "B", "C"), 1, tasks)  # one start: task i on scene i % 3
    assert sorted((t, s) for _, s, t, _ in one) == sorted(zip(tasks, "ABC", strict=True))
    assert [s for _, s, _, _ in one] == ["A", "B", "C"]  # by scene


def test_expert_solves_set_up_starts_and_a_rerun_resumes(tmp_path: Path) -> None:
    p = _params()
    out = tmp_path / "tasks"
    s = evaluate_tasks(p, "expert", out, progress=False)
    assert s["starts"] == 2 and s["task_success"] == 1.0 and s["per_scene"]["A"]["rate"] == 1.0
    recs = [r for r in read_jsonl(out / "results.jsonl")[0] if r["kind"] == "chain"]
    by_task = {r["task"]: r for r in recs}
    assert by_task["place_in_slider"]["setup"]  # a block had to be lifted first, by the expert
    assert by_task["open_drawer"]["steps"][0] <= p.eval_tasks.ep_len
    assert json.loads((out / "results.json").read_text()) == s
    again = evaluate_tasks(p, "expert", out, progress=False)
    assert again["per_task"] == s["per_task"]
    with pytest.raises(ResultsMismatch):  # other settings never mix into the same file
        evaluate_tasks(_params(ep_len=100), "expert", out, progress=False)


def test_summary_pools_scenes_per_task_and_skips_failed_setups() -> None:
    recs = [{"scene": "A", "task": "t1", "successes": [True]},
            {"scene": "B", "task": "t1", "successes": [False]},
            {"scene": "A", "task": "t2", "successes": [True]},
            {"scene": "B", "task": "t2", "successes": []}]  # its set-up failed
    s = summarize_tasks(recs)
    assert s["starts"] == 3 and s["setup_failed"] == 1
    assert s["per_task"]["t1"]["rate"] == 0.5 and s["task_success"] == 0.75
    assert s["per_scene"]["B"] == {"starts": 1, "successes": 0, "rate": 0.0}


def test_training_phrase_diagnostic(tmp_path: Path) -> None:
    """eval_tasks.phrase: train gives the policy the task's first training phrase, recorded per
    start; its results never mix with the evaluation phrase's."""
    from mowm.sim.language import EVAL_ANNOTATIONS, TRAIN_ANNOTATIONS

    out = tmp_path / "tasks"
    s = evaluate_tasks(_params(tasks=("open_drawer",), phrase="train"), "expert", out,
                       progress=False)
    assert s["phrase"] == "train" and s["task_success"] == 1.0
    rec = [r for r in read_jsonl(out / "results.jsonl")[0] if r["kind"] == "chain"][0]
    assert rec["phrase"] in TRAIN_ANNOTATIONS["open_drawer"]
    assert rec["phrase"] != EVAL_ANNOTATIONS["open_drawer"]
    with pytest.raises(ResultsMismatch):
        evaluate_tasks(_params(tasks=("open_drawer",)), "expert", out, progress=False)
    with pytest.raises(ParamsError, match="eval_tasks.phrase"):
        _params(phrase="both")


def test_unknown_task_is_one_clear_error() -> None:
    with pytest.raises(ParamsError, match="eval_tasks.tasks: unknown task"):
        _params(tasks=("fly_away",))


def test_lockstep_blocks_across_scenes_give_the_experts_starts(tmp_path: Path) -> None:
    """eval_tasks.batch 3 over two scenes: a block's slots open the env each start needs, and
    the expert's starts (nothing batched) are those of the one-at-a-time run."""
    kw = {"scenes": ("A", "B"), "tasks": ("open_drawer", "turn_on_led", "move_slider_left")}
    one = evaluate_tasks(_params(**kw), "expert", tmp_path / "one", progress=False)
    three = evaluate_tasks(_params(batch=3, **kw), "expert", tmp_path / "three",
                           progress=False)

    def starts(name: str) -> dict:
        recs = read_jsonl(tmp_path / name / "results.jsonl")[0]
        return {r["index"]: (r["scene"], r["task"], r["successes"], r["steps"])
                for r in recs if r["kind"] == "chain"}

    assert starts("one") == starts("three") and len(starts("one")) == 3
    assert {s for s, *_ in starts("three").values()} == {"A", "B"}
    assert one["per_task"] == three["per_task"]
    assert read_jsonl(tmp_path / "three" / "results.jsonl")[0][0]["batch"] == 3
    with pytest.raises(ParamsError, match="eval_tasks.batch: 0"):
        _params(batch=0)
