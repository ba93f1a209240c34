"""Does the policy lead into states the expert cannot recover from, or does it just not act?

For each task and start of ``mowm eval-tasks`` (the same valid states, the same setup chains,
scenes A, B, C), the trained policy runs for ``t`` steps with the task's training phrase, then
the scripted expert takes over for the rest of the episode (``--ep-len`` in all); the oracle
judges from the start of the episode. ``t = 0`` is the expert alone, ``t = ep_len`` the policy
alone. Success that stays high for late takeovers means the policy's states are recoverable:
labelling them with the expert (DAgger) would teach exactly what the policy lacks.

Run in an arm directory of experiments/policy_recipe.py:

    cd <arm dir> && python experiments/expert_takeover.py --variant state --takeover 0 64 160 \\
        --starts 1 --out experiments/results/expert_takeover.jsonl
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dagger_round import setup_start  # noqa: E402 (the same setup of a start)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variant", default="state")
    p.add_argument("--params", nargs="*", default=["params.yaml", "overlay.yaml"])
    p.add_argument("--scenes", nargs="*", default=["A", "B", "C"])
    p.add_argument("--tasks", nargs="*")
    p.add_argument("--starts", type=int, default=1)
    p.add_argument("--takeover", nargs="+", type=int, default=[0, 64, 160])
    p.add_argument("--ep-len", type=int, default=360)
    p.add_argument("--tag", default="")
    p.add_argument("--out")
    args = p.parse_args()
    import torch

    from mowm.config import load_params
    from mowm.eval.tasks import TaskRunner
    from mowm.sim.expert import Expert
    from mowm.sim.task_specs import TASK_NAMES
    from mowm.sim.tasks import Tasks

    torch.set_num_threads(1)
    params = load_params(*args.params)
    params = dataclasses.replace(params, eval_tasks=dataclasses.replace(params.eval_tasks,
                                                                        phrase="train"))
    runner = TaskRunner(params, f"mowm_{args.variant}", args.ep_len, params.base.seed)
    oracle = Tasks()
    tasks = args.tasks or list(TASK_NAMES)
    counts = {t: [0, 0] for t in args.takeover + [args.ep_len]}
    for scene in args.scenes:
        for task in tasks:
            for k in range(args.starts):
                runner._open(scene)
                env, planner = runner.env, runner.policy
                pool = runner._pool(task)
                phrase = runner._phrase(task)
                for t_switch in [*args.takeover, args.ep_len]:
                    rng = np.random.default_rng([params.base.seed, ord(scene),
                                                 TASK_NAMES.index(task), k])
                    if not setup_start(env, pool, rng, args.ep_len):  # the same start each time
                        continue
                    t0 = time.perf_counter()
                    obs, start = env.get_obs(), env.get_info()
                    planner.reset()
                    ok, n, by = False, 0, None
                    while n < t_switch and not ok:
                        obs, _, _, info = env.step(planner.step(obs, phrase))
                        n += 1
                        ok = bool(oracle.get_task_info_for_set(start, info, {task}))
                    by = "policy" if ok else None
                    plan = Expert(env).plan(task)
                    while not ok and n < args.ep_len:
                        try:
                            _, _, _, info = env.step(next(plan))
                        except StopIteration:
                            break
                        n += 1
                        if oracle.get_task_info_for_set(start, info, {task}):
                            ok, by = True, "expert"
                    counts[t_switch][0] += int(ok)
                    counts[t_switch][1] += 1
                    row = {"tag": args.tag, "scene": scene, "task": task, "start": k,
                           "takeover": t_switch, "success": ok, "by": by, "steps": n,
                           "seconds": round(time.perf_counter() - t0, 2)}
                    print(json.dumps(row), flush=True)
                    if args.out:
                        with open(args.out, "a") as f:
                            f.write(json.dumps(row) + "\n")
    for t, (s, n) in counts.items():
        label = "policy alone" if t == args.ep_len else f"expert after {t} policy steps"
        print(f"{label}: {s}/{n}")
    runner.close()


if __name__ == "__main__":
    main()
