"""Timing of the probes (``probe_compile.py``, ``probe_decoder_blocks.py``): the best ms per
call of each of a set of training steps, and the table of them."""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable


def best_ms(steps: dict[Hashable, Callable[[], None]], rounds: int, reps: int,
            warmup: int = 0) -> dict[Hashable, float]:
    """The best over ``rounds`` rounds of each step's mean ms over ``reps`` calls; in every
    round the steps take turns, each called ``warmup`` times untimed before its ``reps``."""
    best = {k: float("inf") for k in steps}
    for _ in range(rounds):
        for k, f in steps.items():
            for _ in range(warmup):
                f()
            t0 = time.perf_counter()
            for _ in range(reps):
                f()
            best[k] = min(best[k], (time.perf_counter() - t0) / reps * 1e3)
    return best


def print_ms(best: dict[tuple[str, str], float], width: int) -> None:
    """One line per ``(name, precision)``: its ms per step, the names padded to ``width``."""
    for (name, kind), ms in best.items():
        print(f"{name:{width}s} {kind}: {ms:.1f} ms per step")
