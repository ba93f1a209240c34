"""Atomic files and directories: what a reader sees is complete or absent.

Every writer here puts its bytes into a temp sibling (``.<name>.tmp-<pid>``) and renames it
into place, so a kill mid-write leaves the old version (or nothing) and a leftover that the
next run with the same pid, or :func:`remove_stale`, clears away.

* :func:`write_json_atomic`: JSON (``indent=1``, sorted keys, trailing newline);
* :func:`save_model_atomic`: a module's weights as safetensors (fsynced before the rename);
* :func:`atomic_dir`: a directory built in a temp sibling and renamed into place;
* :func:`replace_dir` / :func:`remove_stale`: the same by hand, for stages that build the
  temp directory themselves and sweep up what killed runs of other pids left;
* :func:`hold_lock`: an exclusive lock file naming its holder, so a second run on the same
  output fails at once instead of clobbering the first.

torch is imported only by :func:`save_model_atomic`, so the CLI can import this module.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

if TYPE_CHECKING:
    import torch


def temp_sibling(path: Path, kind: str = "tmp") -> Path:
    """``<dir>/.<name>.<kind>-<pid>``: where this process stages ``path``."""
    return path.with_name(f".{path.name}.{kind}-{os.getpid()}")


def fsync(path: Path) -> None:
    """Flush ``path`` (a file or a directory) to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_json_atomic(path: Path, data: Any, *, default: Callable[[Any], Any] | None = None
                      ) -> None:
    """Write JSON to a temp file next to ``path`` and rename it into place; ``default`` as in
    :func:`json.dumps` (e.g. ``str`` for values JSON has no type for)."""
    tmp = temp_sibling(path)
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True, default=default) + "\n")
    os.replace(tmp, path)


def save_model_atomic(model: torch.nn.Module, path: Path) -> None:
    """``model``'s weights as safetensors at ``path`` (temp file, fsync, then rename)."""
    from safetensors.torch import save_model

    tmp = temp_sibling(path)
    save_model(model, str(tmp))
    fsync(tmp)
    os.replace(tmp, path)


@contextlib.contextmanager
def atomic_dir(final_path: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temp dir next to ``final_path``; rename it into place on clean exit.

    Refuses (:class:`~mowm.data.safe_npy.DatasetError`) when ``final_path`` exists and is not
    an empty directory, unless ``overwrite``; on an exception the temp dir is removed and
    ``final_path`` is left untouched.
    """
    from mowm.data.safe_npy import DatasetError

    final = Path(final_path)

    def check() -> bool:
        if not os.path.lexists(final):
            return False
        if not final.is_dir():
            raise DatasetError(final, "exists and is not a directory")
        nonempty = any(final.iterdir())
        if nonempty and not overwrite:
            raise DatasetError(final, "already exists and is not empty (overwrite=False)")
        return nonempty

    check()
    final.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(final)  # what killed runs (dead pids) left beside it
    tmp = final.parent / f".{final.name}.tmp-{os.getpid()}"
    if os.path.lexists(tmp):  # stale leftover of a killed run with our pid
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        yield tmp
        if not check():
            if final.is_dir():
                final.rmdir()
            os.rename(tmp, final)
        else:
            old = final.parent / f".{final.name}.old-{os.getpid()}"
            if os.path.lexists(old):
                shutil.rmtree(old)
            os.rename(final, old)
            try:
                os.rename(tmp, final)
            except BaseException:
                os.rename(old, final)
                raise
            shutil.rmtree(old)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def replace_dir(tmp: Path, final: Path) -> None:
    """Rename ``tmp`` to ``final``, replacing an older ``final`` (moved aside, then removed)."""
    old = final.with_name(f".{final.name}.old-{os.getpid()}")
    if final.exists():
        if old.exists():
            shutil.rmtree(old)
        os.rename(final, old)
    try:
        os.rename(tmp, final)
    except BaseException:
        if old.exists():
            os.rename(old, final)
        raise
    shutil.rmtree(old, ignore_errors=True)


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (one of another user counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale(final: Path) -> None:
    """Remove temp / old siblings of ``final`` left by killed runs (their pid is gone), saying
    so on stderr; a live process's are never touched."""
    import sys

    pattern = re.compile(rf"\.{re.escape(final.name)}\.(?:tmp|old)-(\d+)")
    if not final.parent.is_dir():
        return
    for p in final.parent.iterdir():
        m = pattern.fullmatch(p.name)
        if m and (int(m[1]) == os.getpid() or not pid_alive(int(m[1]))):
            if int(m[1]) != os.getpid():
                print(f"{p}: removed, left by a killed run (pid {m[1]})", file=sys.stderr)
            shutil.rmtree(p, ignore_errors=True)


class LockHeld(ValueError):
    """Another live process holds the lock."""


@contextlib.contextmanager
def taking_turns(path: Path) -> Iterator[None]:
    """Hold a blocking exclusive ``flock`` on ``path`` (created with its parents) for the
    block: processes that each may create the same shared file take turns."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+", encoding="utf-8") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def hold_lock(path: Path, what: str) -> IO[str]:
    """Take an exclusive, non-blocking ``flock`` on ``path`` (created with its parents) and
    write this pid into it; the lock lasts until the returned file is closed or the process
    ends (a killed holder never leaves a stale lock).

    Raises:
        LockHeld: ``"<what> (pid <holder> holds <path>)"`` when another process holds it.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fh = open(path, "a+", encoding="utf-8")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.seek(0)
        holder = fh.read().strip() or "?"
        fh.close()
        raise LockHeld(f"{what} (pid {holder} holds {path})") from None
    fh.seek(0)
    fh.truncate()
    fh.write(f"{os.getpid()}\n")
    fh.flush()
    return fh


__all__ = ["LockHeld", "atomic_dir", "fsync", "hold_lock", "pid_alive", "remove_stale",
           "replace_dir", "save_model_atomic", "taking_turns", "temp_sibling",
           "write_json_atomic"]
