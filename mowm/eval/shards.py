"""Evaluation shards: one evaluation split over processes or cluster jobs, merged exactly.

``mowm eval --shard K/N`` (and ``mowm rollout-policy --shard K/N``) runs the blocks
``K, K+N, K+2N, ...`` of the evaluation's fixed lockstep blocks (:func:`mowm.eval.lockstep.blocks`,
so each chain meets the batch it meets in one process) into ``<out>/shards/K-of-N/results.jsonl``
with the evaluation's own header, and a ``results.json`` of its chains. The same command
without ``--shard`` then merges: it takes every shard's chains whose header equals its own into
``<out>/results.jsonl`` (a shard with another header is refused, naming its file; one still
being written is refused, naming the holder), runs whatever no shard finished, and writes the
``results.json`` one process writes. A chain's outcome depends only on its block and its seed,
never on the process that ran it, so the merged chains equal the one-process run's
(tests/eval/test_shards.py).
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TypeVar

from mowm.eval.results import HEADER_KEYS, ResultsLog, ResultsMismatch, read_jsonl
from mowm.io import hold_lock

SHARDS_DIR = "shards"
T = TypeVar("T")


def parse_shard(text: str) -> tuple[int, int]:
    """``"K/N"`` -> ``(K, N)`` with ``0 <= K < N``; ValueError naming the text otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", text)
    if m is None or not int(m[1]) < int(m[2]):
        raise ValueError(f"--shard {text!r}: expected K/N with 0 <= K < N (e.g. 0/4)")
    return int(m[1]), int(m[2])


def add_shard_arg(p: argparse.ArgumentParser, what: str) -> None:
    """The ``--shard K/N`` option of an evaluation command; ``what``: the blocks it splits."""
    p.add_argument("--shard", default=None, metavar="K/N",
                   help=f"run only shard K of N (0-based) of {what}; the same command without "
                        "--shard merges the shards (mowm.eval.shards)")


def shard_dir(out: str | Path, shard: tuple[int, int]) -> Path:
    """``<out>/shards/K-of-N``: where shard ``(K, N)`` of the evaluation in ``out`` writes."""
    return Path(out) / SHARDS_DIR / f"{shard[0]}-of-{shard[1]}"


def take_shard(items: Sequence[T], shard: tuple[int, int] | None) -> list[T]:
    """Shard ``(K, N)``'s part of ``items`` (every ``N``-th from ``K``); all of them for None."""
    return list(items) if shard is None else list(items[shard[0]::shard[1]])


def _shard_logs(out: Path) -> Iterator[Path]:
    yield from sorted((out / SHARDS_DIR).glob("*-of-*/results.jsonl"))


def merge_shards(log: ResultsLog, out: str | Path) -> int:
    """Append the chains of every shard of ``out`` that ``log`` lacks; returns how many.

    Raises:
        ResultsMismatch: a shard's header differs from ``log``'s (another run's shard).
        LockHeld: a shard is still being written.
    """
    added = 0
    for path in _shard_logs(Path(out)):
        lock = hold_lock(path.parent / f".{path.name}.lock",
                         f"{path}: this shard is still running; merge when it has finished")
        try:
            records, _ = read_jsonl(path)
        finally:
            lock.close()
        if not records:
            continue
        head = records[0]
        diff = [k for k in HEADER_KEYS if head.get(k) != log.header[k]]
        if head.get("kind") != "header" or diff:
            raise ResultsMismatch(f"{path} is a shard of another run (differs in "
                                  f"{', '.join(diff) or 'its header line'}); move it away")
        for rec in records[1:]:
            if rec.get("kind") == "chain" and int(rec["index"]) not in log.chains:
                log.append({k: v for k, v in rec.items() if k != "kind"})
                added += 1
    return added


__all__ = ["SHARDS_DIR", "add_shard_arg", "merge_shards", "parse_shard", "shard_dir", "take_shard"]
