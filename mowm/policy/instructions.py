"""Instruction snapping (``policy.instruction_snap``, inference only): an instruction the policy
never trained on is replaced by the training instruction nearest to it, so the policy and the
world models see a phrase they were conditioned on.

Nearest is the cosine of the text encoder's pooled embeddings (the cache of ``mowm embed-text``,
which holds the evaluation's phrases too); the candidates are the annotations of the training
clips (``<clips>/training/meta.json``), nothing of the evaluation's phrases. With MiniLM the
nearest training phrase of 31 of the 34 evaluation phrases belongs to the right task
(experiments/data_language_stats.py); the other three go to a sibling task (close_drawer ->
open_drawer, place_in_drawer -> push_into_drawer, turn_on_lightbulb -> turn_off_lightbulb).

Why: the `state` policy with object tokens solves 0.169 of the single-task starts with a
training phrase of each task and 0.054 with the evaluation phrase, 0.130 with it snapped (means
of four arms; experiments/results/policy_recipe.md, session 11): the text modulation overfits
the exact phrases it saw.

:class:`TaskConditions` (``policy.text: task``) goes one step further: the policy's text
condition is the task's, the normalised mean of the pooled embeddings of the task's distinct
training instructions, so every phrasing of a skill is one condition with all its
demonstrations. A training clip takes its own task's; at rollout an instruction is snapped to
the nearest training instruction and takes that instruction's task's (30 of the 34 evaluation
phrases go to the right task on the default data; the nearest task mean would give 29).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from mowm.encoders.text import TextEmbeddings


def _lang(clips_training: str | os.PathLike[str]) -> tuple[list[str], list[str]]:
    f = Path(clips_training) / "meta.json"
    try:
        lang = json.loads(f.read_text())["lang"]
        anns, tasks = list(lang["ann"]), list(lang.get("task", [None] * len(lang["ann"])))
    except (OSError, KeyError, TypeError, json.JSONDecodeError) as e:
        raise ValueError(f"{f}: no training annotations to snap instructions to ({e})") from None
    if len(anns) != len(tasks):
        raise ValueError(f"{f}: lang.ann and lang.task differ in length")
    return anns, tasks


def training_instructions(clips_training: str | os.PathLike[str]) -> list[str]:
    """The distinct annotations of the training clips, in first-seen order."""
    return list(dict.fromkeys(_lang(clips_training)[0]))


def task_phrases(clips_training: str | os.PathLike[str]) -> dict[str, list[str]]:
    """``{task: its distinct training annotations}`` (tasks and phrases in first-seen order)."""
    out: dict[str, list[str]] = {}
    for ann, task in zip(*_lang(clips_training), strict=True):
        if task is None:
            raise ValueError(f"{Path(clips_training) / 'meta.json'}: no lang.task to group "
                             "instructions by (policy.text: task)")
        phrases = out.setdefault(str(task), [])
        if ann not in phrases:
            phrases.append(ann)
    return out


class InstructionSnap:
    """``snap(instruction) -> the nearest training instruction`` (itself when it is one)."""

    def __init__(self, text: TextEmbeddings, candidates: list[str]) -> None:
        if not candidates:
            raise ValueError("instruction snap: no training instructions")
        self.text, self.candidates = text, list(candidates)
        self._known = set(self.candidates)
        emb = text.pooled[text.rows(self.candidates)].astype(np.float64)
        self._emb = emb / np.linalg.norm(emb, axis=1, keepdims=True)
        self._cache: dict[str, str] = {}

    def __call__(self, instruction: str) -> str:
        if instruction in self._known:
            return instruction
        if instruction not in self._cache:
            q = self.text.pooled[self.text.rows([instruction])[0]].astype(np.float64)
            cos = self._emb @ (q / np.linalg.norm(q))
            self._cache[instruction] = self.candidates[int(np.argmax(cos))]
        return self._cache[instruction]


class TaskConditions:
    """The task text condition (``policy.text: task``): ``pooled(task)`` is the normalised mean
    of the pooled embeddings of the task's training instructions; ``__call__(instruction)``
    that of the task of the nearest training instruction (:class:`InstructionSnap`)."""

    def __init__(self, text: TextEmbeddings, phrases: dict[str, list[str]]) -> None:
        if not phrases or not all(phrases.values()):
            raise ValueError("policy.text task: a task without training instructions")
        self.phrases = {t: list(p) for t, p in phrases.items()}
        self.task_of = {a: t for t, p in self.phrases.items() for a in p}
        if len(self.task_of) != sum(len(p) for p in self.phrases.values()):
            raise ValueError("policy.text task: one instruction annotates two tasks")
        self.tasks = list(self.phrases)
        means = np.stack([text.pooled[text.rows(p)].astype(np.float64).mean(0)
                          for p in self.phrases.values()])
        self.table = (means / np.linalg.norm(means, axis=1, keepdims=True)).astype(np.float32)
        self._row = {t: i for i, t in enumerate(self.tasks)}
        self.snap = InstructionSnap(text, list(self.task_of))

    def rows(self, tasks: list[str], instructions: list[str] | None = None) -> np.ndarray:
        """Rows of :attr:`table` of ``tasks``. A task without training clips is named, or,
        given each one's ``instructions``, takes the task of its instruction's nearest training
        instruction, as a rollout's does (a held-out clip of a task the training split lacks)."""
        missing = sorted({t for t in tasks if t not in self._row})
        if missing and instructions is None:
            raise ValueError(f"policy.text task: no training instructions of {missing}")
        if instructions is not None and len(instructions) != len(tasks):
            raise ValueError("policy.text task: one instruction per task")
        return np.asarray([self._row[t] if t in self._row else self._row[self.task(a)]
                           for t, a in zip(tasks, instructions or tasks, strict=True)],
                          dtype=np.int64)

    def task(self, instruction: str) -> str:
        """The task the nearest training instruction of ``instruction`` annotates."""
        return self.task_of[self.snap(instruction)]

    def __call__(self, instruction: str) -> np.ndarray:
        """[D_text] float32: the condition of ``instruction``'s task."""
        return self.table[self._row[self.task(instruction)]]


__all__ = ["InstructionSnap", "TaskConditions", "task_phrases", "training_instructions"]
