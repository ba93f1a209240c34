"""Tests of instruction snapping (policy.instruction_snap)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mowm.encoders.text import TextEmbeddings
from mowm.policy.instructions import InstructionSnap, training_instructions


def _text(sentences: list[str], pooled: list[list[float]]) -> TextEmbeddings:
    n = len(sentences)
    return TextEmbeddings(sentences=tuple(sentences), tokens=np.zeros((n, 2, 3), np.float32),
                          mask=np.ones((n, 2), bool), pooled=np.asarray(pooled, np.float32),
                          encoder="test")


def test_unseen_phrase_goes_to_the_nearest_training_phrase() -> None:
    text = _text(["open the drawer", "push the button", "pull the drawer open", "press it"],
                 [[1, 0, 0], [0, 1, 0], [0.9, 0.1, 0.2], [0.1, 0.95, 0]])
    snap = InstructionSnap(text, ["open the drawer", "push the button"])
    assert snap("open the drawer") == "open the drawer"  # a training phrase stays
    assert snap("pull the drawer open") == "open the drawer"
    assert snap("press it") == "push the button"
    with pytest.raises(KeyError):
        snap("never embedded")


def test_training_instructions_from_the_clips(tmp_path: Path) -> None:
    (tmp_path / "meta.json").write_text(json.dumps({"lang": {"ann": ["b", "a", "b"]}}))
    assert training_instructions(tmp_path) == ["b", "a"]
    with pytest.raises(ValueError, match="meta.json"):
        training_instructions(tmp_path / "absent")


def test_task_conditions_pool_a_tasks_phrases_and_snap_unseen_ones() -> None:
    from mowm.policy.instructions import TaskConditions

    text = _text(["open the drawer", "pull the drawer open", "push the button", "yank it out"],
                 [[1, 0, 0], [0.6, 0.8, 0], [0, 0, 1], [0.7, 0.75, 0.1]])
    tc = TaskConditions(text, {"open_drawer": ["open the drawer", "pull the drawer open"],
                               "press": ["push the button"]})
    mean = np.asarray([1.6, 0.8, 0]) / np.linalg.norm([1.6, 0.8, 0])
    np.testing.assert_allclose(tc.table[tc.rows(["open_drawer"])[0]], mean, rtol=1e-6)
    np.testing.assert_allclose(tc("pull the drawer open"), tc("open the drawer"))
    assert tc.task("yank it out") == "open_drawer"  # unseen: the nearest phrase's task
    np.testing.assert_allclose(tc("push the button"), [0, 0, 1])
    with pytest.raises(ValueError, match="close_drawer"):
        tc.rows(["close_drawer"])
    # given the instructions, a task without training phrases takes the nearest one's task
    np.testing.assert_array_equal(tc.rows(["close_drawer", "press"], ["yank it out", "x"]),
                                  tc.rows(["open_drawer", "press"]))
    with pytest.raises(ValueError, match="two tasks"):
        TaskConditions(text, {"a": ["push the button"], "b": ["push the button"]})


def test_task_phrases_group_the_training_clips(tmp_path: Path) -> None:
    from mowm.policy.instructions import task_phrases

    (tmp_path / "meta.json").write_text(json.dumps(
        {"lang": {"ann": ["b", "a", "b", "c"], "task": ["t", "t", "t", "u"]}}))
    assert task_phrases(tmp_path) == {"t": ["b", "a"], "u": ["c"]}
    (tmp_path / "meta.json").write_text(json.dumps({"lang": {"ann": ["b"], "task": []}}))
    with pytest.raises(ValueError, match="differ in length"):
        task_phrases(tmp_path)
