"""Tests of the atomic files and directories and of the output lock (mowm.io)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mowm.io import LockHeld, atomic_dir, hold_lock, remove_stale, write_json_atomic


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_write_json_atomic_leaves_no_temp(tmp_path: Path) -> None:
    f = tmp_path / "a.json"
    write_json_atomic(f, {"b": 1, "a": [1, 2]})
    assert json.loads(f.read_text()) == {"a": [1, 2], "b": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_atomic_dir_is_complete_or_absent(tmp_path: Path) -> None:
    final = tmp_path / "out"
    with pytest.raises(RuntimeError), atomic_dir(final) as tmp:
        (tmp / "half").write_text("x")
        raise RuntimeError("killed")
    assert not final.exists() and list(tmp_path.iterdir()) == []
    with atomic_dir(final) as tmp:
        (tmp / "whole").write_text("x")
    assert [p.name for p in final.iterdir()] == ["whole"]


def test_remove_stale_spares_live_processes(tmp_path: Path) -> None:
    final = tmp_path / "data"
    dead = tmp_path / f".data.tmp-{_dead_pid()}"
    live = tmp_path / f".data.tmp-{os.getppid()}"
    dead.mkdir()
    live.mkdir()
    remove_stale(final)
    assert not dead.exists() and live.is_dir()


def test_lock_names_its_holder_and_is_released(tmp_path: Path) -> None:
    path = tmp_path / "sub" / ".x.lock"
    held = hold_lock(path, "stage: busy")
    assert path.read_text().strip() == str(os.getpid())
    with pytest.raises(LockHeld, match=rf"stage: busy \(pid {os.getpid()} holds .*\.x\.lock\)"):
        hold_lock(path, "stage: busy")
    assert path.read_text().strip() == str(os.getpid())  # a refused try keeps the holder's pid
    held.close()
    hold_lock(path, "stage: busy").close()


def test_lock_of_a_killed_holder_is_free(tmp_path: Path) -> None:
    path = tmp_path / ".x.lock"
    root = str(Path(__file__).resolve().parents[1])
    code = (f"import sys, time; sys.path.insert(0, {root!r}); from pathlib import Path; "
            f"from mowm.io import hold_lock; lock = hold_lock(Path({str(path)!r}), 'x'); "
            "print('held', flush=True); time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(LockHeld, match=f"pid {holder.pid}"):
            hold_lock(path, "x")
    finally:
        holder.kill()
        holder.wait()
    hold_lock(path, "x").close()  # kill -9 released it


def test_atomic_dir_sweeps_what_killed_runs_left(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture) -> None:
    final = tmp_path / "clips"
    dead = tmp_path / f".clips.tmp-{_dead_pid()}"
    (dead / "half").mkdir(parents=True)
    with atomic_dir(final) as tmp:
        (tmp / "whole").write_text("x")
    assert not dead.exists() and [p.name for p in tmp_path.iterdir()] == ["clips"]
    assert f"{dead}: removed, left by a killed run" in capsys.readouterr().err
