"""Single-task success of policy arms, per task family, and the difference of two arms.

Reads ``mowm eval-tasks`` results (``results.json``: per-task starts and successes), grouped into
arms of one or more seeds (``--arm label=file[,file...]``), and prints a Markdown table: per arm
the successes of each task family (lifts are ``lift_table`` + ``lift_slider`` + ``lift_drawer``)
over all its seeds, the total and the rate per seed. With ``--diff A B`` also the difference of
the two arms' pooled rates, its binomial standard error and a 95 % bootstrap interval that
resamples the 34 tasks (each task's starts kept together: the tasks, not the starts, are what
varies between CALVIN's task families):

    python experiments/task_compare.py \\
        --arm control=s20/none-..._cmd_task-s0_tasks.json,s20/none-..._cmd_task-s1_tasks.json \\
        --arm perceived=s20/none-..._obj_cmd_task-s0_tasks.json,... --diff perceived control
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from mowm.sim.task_specs import task_family  # noqa: E402

#: the table's columns: a family label and the task families it sums
COLUMNS = (("pushes", ("push",)), ("lifts", ("lift_table", "lift_slider", "lift_drawer")),
           ("rotations", ("rotate",)), ("slider", ("slider",)), ("drawer", ("drawer",)),
           ("lights", ("lights",)), ("place / stack / unstack / into drawer",
                                     ("place", "stack", "unstack", "push_into_drawer")))


def load_arm(files: list[Path]) -> dict[str, np.ndarray]:
    """Task -> [successes, starts] summed over the arm's seeds (result files)."""
    out: dict[str, np.ndarray] = {}
    for f in files:
        per_task = json.loads(f.read_text())["per_task"]
        for task, r in per_task.items():
            out.setdefault(task, np.zeros(2, np.int64))
            out[task] += (r["successes"], r["starts"])
    return out


def family_counts(arm: dict[str, np.ndarray]) -> list[tuple[int, int]]:
    """(successes, starts) per :data:`COLUMNS` entry."""
    counts = []
    for _, fams in COLUMNS:
        rows = [v for t, v in arm.items() if task_family(t) in fams]
        counts.append(tuple(int(x) for x in np.sum(rows, axis=0)) if rows else (0, 0))
    return counts


def diff(a: dict[str, np.ndarray], b: dict[str, np.ndarray], draws: int = 10000,
         seed: int = 0) -> tuple[float, float, tuple[float, float]]:
    """Pooled rate of ``a`` minus ``b``, its binomial SE, and a 95 % bootstrap over tasks."""
    tasks = sorted(set(a) & set(b))
    sa = np.array([a[t] for t in tasks], np.float64)
    sb = np.array([b[t] for t in tasks], np.float64)
    pa, pb = sa[:, 0].sum() / sa[:, 1].sum(), sb[:, 0].sum() / sb[:, 1].sum()
    se = math.sqrt(pa * (1 - pa) / sa[:, 1].sum() + pb * (1 - pb) / sb[:, 1].sum())
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(tasks), size=(draws, len(tasks)))
    da = sa[idx].sum(1)
    db = sb[idx].sum(1)
    boot = da[:, 0] / da[:, 1] - db[:, 0] / db[:, 1]
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return pa - pb, se, (float(lo), float(hi))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arm", action="append", required=True, help="label=file[,file...]")
    p.add_argument("--diff", nargs=2, action="append", default=[], metavar=("A", "B"))
    args = p.parse_args()
    arms, seeds = {}, {}
    for spec in args.arm:
        label, _, files = spec.partition("=")
        paths = [Path(f) for f in files.split(",") if f]
        if not paths:
            raise SystemExit(f"--arm {spec!r}: expected label=file[,file...]")
        arms[label] = load_arm(paths)
        seeds[label] = [json.loads(f.read_text())["task_success"] for f in paths]
    head = " | ".join(c for c, _ in COLUMNS)
    print(f"| arm | seeds | {head} | total | rate per seed |")
    print("|---|---|" + "---|" * len(COLUMNS) + "---|---|")
    for label, arm in arms.items():
        cells = " | ".join(f"{s} / {n}" for s, n in family_counts(arm))
        tot = np.sum(list(arm.values()), axis=0)
        rates = " / ".join(f"{r:.3f}" for r in seeds[label])
        print(f"| {label} | {len(seeds[label])} | {cells} | {tot[0]} / {tot[1]} | {rates} |")
    for a, b in args.diff:
        for name in (a, b):
            if name not in arms:
                raise SystemExit(f"--diff: no arm {name!r} (arms: {', '.join(arms)})")
        d, se, (lo, hi) = diff(arms[a], arms[b])
        print(f"\n{a} - {b}: {d:+.3f} (binomial SE {se:.3f}; 95 % bootstrap over tasks "
              f"[{lo:+.3f}, {hi:+.3f}])")


if __name__ == "__main__":
    main()
