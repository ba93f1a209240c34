"""``mowm sim report``: success of the scripted expert per task and scene.

For every (scene, task), ``starts`` random valid starts: a random valid initial state (CALVIN's)
among those that need the fewest set-up tasks, then, when the task is not yet feasible there,
the shortest chain of other tasks that makes it feasible (found by breadth-first search over
CALVIN's symbolic model and run by the expert:
e.g. lift then place for ``place_in_slider``), then the task itself for up to ``ep_len`` steps,
judged by the oracle. A start whose set-up fails is replaced by a new one and counted apart.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from mowm.config import Params
from mowm.paths import sim_report_file
from mowm.sim.sequences import feasible_tasks, next_states, valid_initial_states
from mowm.sim.task_specs import TASK_NAMES
from mowm.sim.tasks import Tasks

MAX_SETUP_TRIES = 5


def setup_chain(state: Mapping[str, Any], target: str, depth: int = 3) -> list[str] | None:
    """Shortest task list after which ``target`` is feasible from ``state`` (BFS)."""
    queue: deque[tuple[dict, list[str]]] = deque([(dict(state), [])])
    seen = {tuple(sorted(state.items()))}
    while queue:
        s, path = queue.popleft()
        if target in feasible_tasks(s):
            return path
        if len(path) >= depth:
            continue
        for t in feasible_tasks(s):
            if t == target:
                continue
            for n in next_states(s, t):
                key = tuple(sorted(n.items()))
                if key not in seen:
                    seen.add(key)
                    queue.append((n, [*path, t]))
    return None


def run_task(env, expert, oracle: Tasks, task: str, ep_len: int) -> tuple[bool, int]:
    """Run the expert on ``task`` until the oracle reports it (CALVIN's subtask rollout)."""
    start = env.get_info()
    plan = expert.plan(task)
    for k in range(ep_len):
        try:
            action = next(plan)
        except StopIteration:
            return False, k
        _, _, _, info = env.step(action)
        if oracle.get_task_info_for_set(start, info, {task}):
            return True, k + 1
    return False, ep_len


def _job(args: tuple[Params, str, str, int]) -> dict[str, Any]:
    params, scene, task, starts = args
    from mowm.eval.worker import make_env
    from mowm.sim.expert import Expert
    from mowm.sim.states import scene_obs_for_state

    env = make_env(params, scene, render=False)
    oracle = Tasks(oracle=params.sim.oracle)
    names = list(TASK_NAMES)
    rng = np.random.default_rng([params.base.seed, ord(scene), names.index(task)])
    chains = [(s, setup_chain(s, task)) for s in valid_initial_states()]
    shortest = min(len(c) for _, c in chains if c is not None)
    pool = [(s, c) for s, c in chains if c is not None and len(c) == shortest]
    done, ok, setup_failed, steps = 0, 0, 0, []
    while done < starts and setup_failed < MAX_SETUP_TRIES * starts:
        state, chain = pool[int(rng.integers(len(pool)))]
        env.reset(scene_obs=scene_obs_for_state(state, env.layout, rng))
        expert = Expert(env)
        if not all(run_task(env, expert, oracle, t, params.eval.ep_len)[0] for t in chain):
            setup_failed += 1
            continue
        success, k = run_task(env, expert, oracle, task, params.eval.ep_len)
        done += 1
        ok += int(success)
        steps.append(k)
    env.close()
    return {"scene": scene, "task": task, "starts": done, "success": ok,
            "setup_failed": setup_failed, "mean_steps": float(np.mean(steps)) if steps else 0.0}


def sim_report(params: Params, scenes: Sequence[str] | None = None,
               tasks: Sequence[str] | None = None, starts: int | None = None,
               workers: int | None = None) -> list[dict[str, Any]]:
    """Expert success for every (scene, task); parallel over worker processes."""
    scenes = list(scenes or params.sim_report.scenes)
    tasks = list(tasks or TASK_NAMES)
    starts = starts or params.sim_report.starts
    jobs = [(params, s, t, starts) for s in scenes for t in tasks]
    workers = workers or params.eval.workers
    rows: list[dict[str, Any]] = []
    bar = tqdm(total=len(jobs), desc="sim report", unit="task")
    if workers <= 1:
        for j in jobs:
            rows.append(_job(j))
            bar.update()
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            for row in pool.imap_unordered(_job, jobs):
                rows.append(row)
                bar.update()
    bar.close()
    order = {(s, t): i for i, (_, s, t, _) in enumerate(jobs)}
    return sorted(rows, key=lambda r: order[(r["scene"], r["task"])])


def render_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Markdown table: one row per task, one column per scene (successes / starts)."""
    scenes = sorted({r["scene"] for r in rows})
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    cell = {(r["scene"], r["task"]): r for r in rows}
    lines = ["| task | " + " | ".join(scenes) + " |", "|---|" + "---|" * len(scenes)]
    worst = 1.0
    for t in tasks:
        cells = []
        for s in scenes:
            r = cell.get((s, t))
            if r is None or r["starts"] == 0:
                cells.append("-")
                continue
            rate = r["success"] / r["starts"]
            worst = min(worst, rate)
            cells.append(f"{r['success']}/{r['starts']} ({rate:.0%})")
        lines.append(f"| {t} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"lowest task success: {worst:.1%}")
    return "\n".join(lines)


def run(args: argparse.Namespace, params: Params) -> int:
    t0 = time.time()
    scenes = args.scenes.split(",") if args.scenes else None
    tasks = args.tasks.split(",") if args.tasks else None
    unknown = sorted(set(tasks or []) - set(TASK_NAMES))
    if unknown:
        raise ValueError(f"--tasks: unknown task(s) {', '.join(unknown)}")
    rows = sim_report(params, scenes, tasks, args.starts, args.workers)
    table = render_table(rows)
    out = Path(args.out) if args.out else sim_report_file(params)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(f"# Expert success per task and scene\n\n{table}\n\n"
                   f"{time.time() - t0:.0f} s, `mowm sim report`\n")
    tmp.replace(out)
    rows_tmp = out.with_suffix(".json.tmp")
    rows_tmp.write_text(json.dumps(rows, indent=1))
    rows_tmp.replace(out.with_suffix(".json"))
    print(table)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    from mowm.cli import add_params_arg

    p = subparsers.add_parser("sim", help="play-table tools: `mowm sim report`")
    sub = p.add_subparsers(dest="sim_command", required=True)
    r = sub.add_parser("report", help="expert success per task and scene")
    add_params_arg(r)
    r.add_argument("--scenes", help="comma-separated (default: params.sim_report.scenes)")
    r.add_argument("--tasks", help="comma-separated task names (default: all 34)")
    r.add_argument("--starts", type=int, help="starts per task and scene")
    r.add_argument("--workers", type=int)
    r.add_argument("--out", help="table path; its rows go beside it as .json (default: "
                                 "results/[<profile>/]sim_report.md)")
    r.set_defaults(func=run)
