"""The evaluation chains' file: (initial state, task chain) pairs as JSON, written atomically
and read back with every attribute, value and task name checked against
:mod:`mowm.sim.sequences` (the symbolic model that also samples them)."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mowm.sim.sequences import STATE_VALUES, TASK_CONDITIONS, State, check_sequence


def save_sequences(
    path: str | os.PathLike[str], seqs: Sequence[tuple[Mapping[str, Any], Sequence[str]]]
) -> None:
    """Write sequences as JSON atomically (temporary file in the same folder, then os.replace)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": "mowm.sim.sequences",
        "version": 1,
        "sequences": [{"initial_state": dict(s), "tasks": list(t)} for s, t in seqs],
    }
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(payload, fh, indent=1)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _malformed(where: str, message: str) -> ValueError:
    """The error raised for a malformed sequences file, naming the file."""
    return ValueError(f"{where}: {message}")


def load_sequences(
    path: str | os.PathLike[str], check_feasible: bool = True
) -> list[tuple[State, tuple[str, ...]]]:
    """Read sequences written by :func:`save_sequences`.

    Raises:
        ValueError: naming the file, if it is not valid JSON, lacks the expected
            layout, holds an unknown attribute, value or task name, or (with
            ``check_feasible``) a chain that does not replay from its state.
    """
    where = str(path)
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{where}: cannot read sequences file: {exc}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("sequences"), list):
        raise _malformed(where, "expected a JSON object with a 'sequences' list")
    out: list[tuple[State, tuple[str, ...]]] = []
    for i, entry in enumerate(data["sequences"]):
        if not isinstance(entry, dict) or not isinstance(entry.get("initial_state"), dict):
            raise _malformed(where, f"sequence {i} lacks an 'initial_state' object")
        state, tasks = entry["initial_state"], entry.get("tasks")
        if set(state) != set(STATE_VALUES):
            raise ValueError(f"{where}: sequence {i} has state keys {sorted(state)}, "
                             f"expected {sorted(STATE_VALUES)}")
        for key, value in state.items():
            if isinstance(value, bool) or value not in STATE_VALUES[key]:
                raise ValueError(f"{where}: sequence {i} has invalid value {value!r} for {key!r}")
        if not isinstance(tasks, list) or not all(isinstance(t, str) for t in tasks):
            raise ValueError(f"{where}: sequence {i} needs a 'tasks' list of names")
        unknown = [t for t in tasks if t not in TASK_CONDITIONS]
        if unknown:
            raise ValueError(f"{where}: sequence {i} has unknown task name(s) {unknown}")
        if check_feasible and not check_sequence(state, tasks):
            raise ValueError(f"{where}: sequence {i} {tasks} is not a valid chain from {state}")
        out.append((dict(state), tuple(tasks)))
    return out
