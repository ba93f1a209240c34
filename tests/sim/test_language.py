"""Tests of the CALVIN task annotations."""

from __future__ import annotations

import random

import numpy as np
import pytest

from mowm.sim.language import (
    EVAL_ANNOTATIONS,
    TRAIN_ANNOTATIONS,
    eval_annotation,
    train_annotation,
)
from mowm.sim.task_specs import TASK_NAMES


def test_all_tasks_covered() -> None:
    assert set(TRAIN_ANNOTATIONS) == set(TASK_NAMES) == set(EVAL_ANNOTATIONS)
    for task, phrases in TRAIN_ANNOTATIONS.items():
        assert len(phrases) >= 4, task
        assert len(set(phrases)) == len(phrases), task
        assert all(p and p == p.strip() for p in phrases)


def test_eval_phrases_disjoint_from_train() -> None:
    train = {p.lower() for phrases in TRAIN_ANNOTATIONS.values() for p in phrases}
    evals = [p.lower() for p in EVAL_ANNOTATIONS.values()]
    assert not train & set(evals)
    assert len(set(evals)) == len(evals)


def test_phrases_unambiguous_across_tasks() -> None:
    owner: dict[str, str] = {}
    for task, phrases in TRAIN_ANNOTATIONS.items():
        for p in phrases:
            assert owner.setdefault(p, task) == task, p


def test_helpers() -> None:
    for task in TASK_NAMES:
        assert train_annotation(task, random.Random(0)) in TRAIN_ANNOTATIONS[task]
        assert train_annotation(task, np.random.default_rng(0)) in TRAIN_ANNOTATIONS[task]
        assert eval_annotation(task) == EVAL_ANNOTATIONS[task]
    rng = random.Random(1)
    drawn = {train_annotation("open_drawer", rng) for _ in range(200)}
    assert drawn == set(TRAIN_ANNOTATIONS["open_drawer"])
    with pytest.raises(KeyError):
        train_annotation("fly", random.Random(0))
    with pytest.raises(KeyError):
        eval_annotation("fly")
