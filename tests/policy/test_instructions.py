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
