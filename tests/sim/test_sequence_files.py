"""Tests of the evaluation chains' JSON file (save, load, refusal of malformed files)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mowm.sim.sequence_files import load_sequences, save_sequences
from mowm.sim.sequences import sample_sequences

BASE = {"led": 0, "lightbulb": 0, "slider": "right", "drawer": "closed", "red_block": "table",
        "blue_block": "table", "pink_block": "slider_left", "grasped": 0}


def test_json_round_trip(tmp_path: Path) -> None:
    seqs = sample_sequences(50, seed=1)
    path = tmp_path / "sub" / "seqs.json"
    save_sequences(path, seqs)
    assert load_sequences(path) == seqs
    assert [p.name for p in path.parent.iterdir()] == ["seqs.json"]  # no temp file left


@pytest.mark.parametrize("content", [
    "not json {",
    json.dumps([1, 2]),
    json.dumps({"sequences": [{"tasks": ["open_drawer"]}]}),
    json.dumps({"sequences": [{"initial_state": BASE, "tasks": ["open_drawer", "fly"]}]}),
    json.dumps({"sequences": [{"initial_state": {**BASE, "led": 7}, "tasks": ["open_drawer"]}]}),
    json.dumps({"sequences": [{"initial_state": {"led": 0}, "tasks": ["open_drawer"]}]}),
    json.dumps({"sequences": [{"initial_state": BASE, "tasks": ["close_drawer"]}]}),
])
def test_malformed_file_refused(tmp_path: Path, content: str) -> None:
    path = tmp_path / "broken_sequences.json"
    path.write_text(content)
    with pytest.raises(ValueError, match="broken_sequences.json"):
        load_sequences(path)


def test_unknown_task_message_names_it(tmp_path: Path) -> None:
    path = tmp_path / "s.json"
    save_sequences(path, [(BASE, ("open_drawer",))])
    data = json.loads(path.read_text())
    data["sequences"][0]["tasks"] = ["open_drawer", "fly_away"]
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"s\.json.*fly_away"):
        load_sequences(path)
