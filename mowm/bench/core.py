"""The pieces every benchmark shares: the registry, measured figures, timing, the table.

A benchmark is a function ``measure(args, params) -> list[Figure]`` registered under a name
with :func:`benchmark`; ``mowm bench <name>`` runs it, prints :func:`render_table` and, with
``--json``, writes :func:`write_json`. Every figure is a measurement: :func:`measure_rate`
times a callable for a wall-clock budget, ``repeats`` times, and keeps the median and range.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mowm.config import Params, as_dict
from mowm.registry import Registry

Measure = Callable[[argparse.Namespace, Params], list["Figure"]]


@dataclass(frozen=True)
class Benchmark:
    """One ``mowm bench`` sub-subcommand."""

    name: str
    help: str
    measure: Measure
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None


BENCHMARKS: Registry[Benchmark] = Registry("benchmark")


def benchmark(name: str, help: str,
              add_arguments: Callable[[argparse.ArgumentParser], None] | None = None
              ) -> Callable[[Measure], Measure]:
    """Decorator: register ``measure`` as the benchmark ``name``."""

    def deco(fn: Measure) -> Measure:
        BENCHMARKS.register(name)(Benchmark(name, help, fn, add_arguments))
        return fn

    return deco


@dataclass(frozen=True)
class Figure:
    """One measured figure: ``value`` (the median over repeats) in ``unit``, with its range."""

    section: str
    name: str
    value: float
    unit: str
    lo: float | None = None
    hi: float | None = None
    repeats: int = 1
    detail: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Timing:
    """How long :func:`measure_rate` times each figure: ``seconds`` per repeat, ``repeats``."""

    seconds: float
    repeats: int

    @classmethod
    def of(cls, quick: bool, quick_setting: tuple[float, int], full: tuple[float, int]
           ) -> Timing:
        """``quick_setting`` with ``--quick``, else ``full`` (each ``(seconds, repeats)``)."""
        return cls(*(quick_setting if quick else full))


@dataclass(frozen=True)
class Rate:
    """Rates (items per second) of several timed repeats."""

    rates: tuple[float, ...]
    items: int
    seconds: float

    @property
    def median(self) -> float:
        return float(statistics.median(self.rates))

    def figure(self, section: str, name: str, unit: str, **detail: Any) -> Figure:
        """This rate as a :class:`Figure`."""
        return Figure(section, name, self.median, unit, min(self.rates), max(self.rates),
                      len(self.rates), {"items": self.items, "seconds": round(self.seconds, 3),
                                        **detail})


def measure_rate(fn: Callable[[], Any], seconds: float, repeats: int, min_calls: int = 3,
                 warmup: int = 1, per_call: int = 1) -> Rate:
    """Call ``fn`` until ``seconds`` have passed (and at least ``min_calls`` times), ``repeats``
    times after ``warmup`` untimed calls; each call counts ``per_call`` items."""
    for _ in range(warmup):
        fn()
    rates, items, total = [], 0, 0.0
    for _ in range(repeats):
        calls = 0
        t0 = time.perf_counter()
        while True:
            fn()
            calls += 1
            dt = time.perf_counter() - t0
            if dt >= seconds and calls >= min_calls:
                break
        rates.append(calls * per_call / dt)
        items += calls * per_call
        total += dt
    return Rate(tuple(rates), items, total)


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence file descriptor 1 (pybullet's C ``printf`` chatter, ``argv[0]=``), including
    what C's stdio buffer still holds, and child processes started meanwhile."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    libc.fflush(None)
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        sys.stdout.flush()
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    if abs(v) >= 100:
        return f"{v:,.0f}"
    if abs(v) >= 10:
        return f"{v:.1f}"
    return f"{v:.2f}"


def render_table(figures: Sequence[Figure], title: str = "") -> str:
    """A Markdown table: section, figure, median value, unit, min-max over repeats."""
    rows = [("section", "figure", "value", "unit", "range (min-max)", "n")]
    for f in figures:
        rng = "-" if f.lo is None or f.repeats < 2 else f"{_fmt(f.lo)}-{_fmt(f.hi)}"
        rows.append((f.section, f.name, _fmt(f.value), f.unit, rng, str(f.repeats)))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    right = {2, 4, 5}

    def line(r: Sequence[str]) -> str:
        cells = [c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in
                 enumerate(zip(r, widths, strict=True))]
        return "| " + " | ".join(cells) + " |"

    sep = "|" + "|".join(("-" * (w + 1) + ":") if i in right else "-" * (w + 2)
                         for i, w in enumerate(widths)) + "|"
    out = [line(rows[0]), sep, *(line(r) for r in rows[1:])]
    return (f"{title}\n\n" if title else "") + "\n".join(out)


def machine() -> dict[str, Any]:
    """Where the figures were measured."""
    return {"host": platform.node(), "cpus": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform()}


def write_json(path: str | os.PathLike[str], bench: str, figures: Sequence[Figure],
               params: Params, extra: dict[str, Any] | None = None) -> Path:
    """Write the figures, the machine and the parameters to ``path`` (atomically)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    data = {"bench": bench, "machine": machine(), "params": as_dict(params), **(extra or {}),
            "figures": [asdict(f) for f in figures]}
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1, default=str))
    os.replace(tmp, out)
    return out
