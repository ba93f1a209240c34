"""Evaluation results on disk: the resumable ``results.jsonl`` and the ``results.json`` summary.

``results.jsonl`` starts with a header line (``{"kind": "header", ...}``: policy, scene,
sequences file, ep_len, chain_length) followed by one line per finished chain
(``{"kind": "chain", "index", "tasks", "successes", "completed", "steps", "seconds"}``). Each line
is flushed and fsynced, so a killed evaluation loses at most the line being written; on resume
that truncated line is dropped, and a header that differs from the current run is refused.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from mowm.io import hold_lock

HEADER_KEYS = ("policy", "scene", "sequences", "ep_len", "chain_length", "code", "model", "oracle",
               "batch")
"""What makes two evaluations the same run: a results.jsonl resumes only under an equal header
(``model``: the trained policy's identity, so a retrained policy never resumes the old chains;
None for the expert; ``oracle``: ``sim.oracle``, the reading that judged the chains; ``batch``:
``eval.batch`` when above 1, since a chain's outcome depends on the block it is batched
with)."""
FILE_MODE = 0o644  # mkstemp's files are 0600


class ResultsMismatch(ValueError):
    """An existing results.jsonl was written by a run with other settings."""


def atomic_write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write JSON to ``path`` atomically (temporary file in the same folder, fsync, rename)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_jsonl(path: str | os.PathLike[str]) -> tuple[list[dict], bool]:
    """The records of a JSONL file and whether its last line was truncated (and dropped).

    Raises:
        ValueError: if a line other than the last is not a JSON object.
    """
    raw = Path(path).read_bytes()
    lines = raw.split(b"\n")
    records: list[dict] = []
    truncated = False
    for n, line in enumerate(lines):
        if not line.strip():
            continue
        last = n == len(lines) - 1  # no newline after it: possibly cut off mid-write
        try:
            rec = json.loads(line)
            if not isinstance(rec, dict):
                raise ValueError("not an object")
        except ValueError as e:
            if last:
                truncated = True
                continue
            raise ValueError(f"{path}: line {n + 1} is not a JSON object: {e}") from None
        records.append(rec)
    return records, truncated


class ResultsLog:
    """The append-only ``results.jsonl`` of one evaluation, opened for resuming.

    Opening reads the file (dropping a truncated last line and rewriting the file without it),
    checks its header against ``header`` and keeps the finished chain records.
    """

    def __init__(self, path: str | os.PathLike[str], header: Mapping[str, Any]):
        self.path = Path(path)
        self.header = {"kind": "header", **{k: header.get(k) for k in HEADER_KEYS}}
        self.chains: dict[int, dict] = {}
        self._fh: IO[str] | None = None
        self._lock: IO[str] | None = None
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    def _open(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = hold_lock(self.path.parent / f".{self.path.name}.lock",
                               f"{self.path}: another evaluation is writing it")
        records: list[dict] = []
        rewrite = True
        if self.path.is_file():
            records, truncated = read_jsonl(self.path)
            rewrite = truncated
        if records:
            head = records[0]
            if head.get("kind") != "header":
                raise ResultsMismatch(f"{self.path}: first line is not a header; move it away")
            diff = [k for k in HEADER_KEYS if head.get(k) != self.header[k]]
            if diff:
                was = ", ".join(f"{k}={head.get(k)!r}" for k in diff)
                now = ", ".join(f"{k}={self.header[k]!r}" for k in diff)
                raise ResultsMismatch(f"{self.path} belongs to another run ({was}; this run: "
                                      f"{now}); use another --out or delete it")
            for rec in records[1:]:
                if rec.get("kind") == "chain" and int(rec["index"]) not in self.chains:
                    self.chains[int(rec["index"])] = rec
                else:
                    rewrite = True  # duplicate or foreign line: keep the file canonical
        if rewrite or not records:
            self._rewrite()
        self._fh = open(self.path, "a", encoding="utf-8")

    def _rewrite(self) -> None:
        lines = [self.header, *(self.chains[i] for i in sorted(self.chains))]
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp",
                                   dir=self.path.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.writelines(json.dumps(rec) + "\n" for rec in lines)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, self.path)

    def append(self, record: Mapping[str, Any]) -> None:
        """Append one finished chain (flushed and fsynced before returning)."""
        rec = {"kind": "chain", **record}
        index = int(rec["index"])
        if index in self.chains:
            raise ValueError(f"chain {index} is already in {self.path}")
        assert self._fh is not None
        self._fh.write(json.dumps(rec) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.chains[index] = rec

    def close(self) -> None:
        """Close the file and release the lock."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        if self._lock is not None:
            self._lock.close()  # releases the flock
            self._lock = None

    def __enter__(self) -> ResultsLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def summarize(records: Iterable[Mapping[str, Any]], chain_length: int = 5) -> dict[str, Any]:
    """CALVIN's metrics of chain records (``tasks``, ``successes``: outcome per attempted task).

    ``sr<i>`` is the fraction of chains with at least ``i`` subtasks done, ``avg_len`` the mean
    number done; ``per_task`` counts attempts and successes of every task reached.
    """
    recs = list(records)
    done = [sum(1 for _ in _leading_successes(r["successes"])) for r in recs]
    n = len(recs)
    out: dict[str, Any] = {"num_sequences": n}
    for i in range(1, chain_length + 1):
        out[f"sr{i}"] = sum(d >= i for d in done) / n if n else 0.0
    out["avg_len"] = sum(done) / n if n else 0.0
    per_task: dict[str, dict[str, float]] = {}
    for rec in recs:
        for task, ok in zip(rec["tasks"], rec["successes"], strict=False):
            entry = per_task.setdefault(task, {"attempts": 0, "successes": 0, "failures": 0})
            entry["attempts"] += 1
            entry["successes" if ok else "failures"] += 1
    for entry in per_task.values():
        entry["rate"] = entry["successes"] / entry["attempts"]
    out["per_task"] = dict(sorted(per_task.items()))
    return out


def _leading_successes(successes: Sequence[bool]) -> Iterable[bool]:
    for ok in successes:
        if not ok:
            return
        yield ok


def summary_lines(summary: Mapping[str, Any], chain_length: int = 5) -> list[str]:
    """The two closing lines: ``sr1: 0.990 sr2: 0.970 ...`` and ``avg_len: 4.74``."""
    srs = " ".join(f"sr{i}: {summary[f'sr{i}']:.3f}" for i in range(1, chain_length + 1))
    return [srs, f"avg_len: {summary['avg_len']:.2f}"]
