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
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from mowm.encoders.text import TextEmbeddings


def training_instructions(clips_training: str | os.PathLike[str]) -> list[str]:
    """The distinct annotations of the training clips, in first-seen order."""
    f = Path(clips_training) / "meta.json"
    try:
        anns = json.loads(f.read_text())["lang"]["ann"]
    except (OSError, KeyError, TypeError, json.JSONDecodeError) as e:
        raise ValueError(f"{f}: no training annotations to snap instructions to ({e})") from None
    return list(dict.fromkeys(anns))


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


__all__ = ["InstructionSnap", "training_instructions"]
