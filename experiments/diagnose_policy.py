"""Where a policy fails: training subtasks replayed from their recorded start states.

For ``--n`` annotated subtasks of the training split (drawn with a fixed seed), the env is reset
to the recorded ``robot_obs`` / ``scene_obs`` of the window's first frame and the subtask is run
for ``--ep-len`` steps, judged by the oracle, by

* ``replay``: the recorded ``rel_actions`` open loop (does the reset reproduce the episode?);
* ``policy/train``: the trained policy with the window's own (training) instruction;
* ``policy/eval``: the trained policy with the held-out evaluation phrase of the task.

Rows go to ``--out`` (JSON lines); the summary per mode and task is printed. Run in a DAG's
working directory (or one made by experiments/policy_curve.py):

    python experiments/diagnose_policy.py --dir <run dir> --variant state --n 60
"""

from __future__ import annotations

import argparse
import json
import os
from collections import defaultdict
from pathlib import Path

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dir", type=Path, required=True)
    p.add_argument("--variant", required=True)
    p.add_argument("--params", nargs="*", default=["params.yaml"])
    p.add_argument("--n", type=int, default=60)
    p.add_argument("--ep-len", type=int, default=270)
    p.add_argument("--modes", nargs="*", default=["replay", "policy/train", "policy/eval"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    args.dir = args.dir.resolve()
    if args.out is not None:
        args.out = args.out.resolve()
    os.chdir(args.dir)
    import torch

    from mowm.config import load_params
    from mowm.data.calvin import open_split
    from mowm.eval.worker import make_env
    from mowm.policy.planner import MoWMPlanner, variant_needs_images
    from mowm.sim.language import EVAL_ANNOTATIONS
    from mowm.sim.tasks import Tasks

    torch.set_num_threads(1)
    params = load_params(*args.params)
    split = open_split(params.data.root, "training")
    lang = split.lang
    windows = np.asarray(lang["info"]["indx"]).reshape(-1, 2)
    rng = np.random.default_rng(args.seed)
    pick = rng.choice(len(windows), size=min(args.n, len(windows)), replace=False)
    env = make_env(params, "A", render=variant_needs_images(args.variant))
    scene_of = {}
    for key, (a, b) in split.scene_info.items():
        scene_of[key[-1]] = (a, b)
    planner, cur = None, "A"
    oracle = Tasks()
    rows = []
    for j in pick:
        s, e = (int(x) for x in windows[j])
        task, ann = lang["language"]["task"][j], lang["language"]["ann"][j]
        scene = next(k for k, (a, b) in scene_of.items() if a <= s <= b)
        if cur != scene:
            env.close()
            env = make_env(params, scene, render=variant_needs_images(args.variant))
            cur, planner = scene, None
        if planner is None and any(m.startswith("policy") for m in args.modes):
            planner = MoWMPlanner(env, params, args.variant)
        f0 = split.frame(s, ["robot_obs", "scene_obs"])
        rec = split.frames(s, e + 1, ["rel_actions"])["rel_actions"] \
            if "replay" in args.modes else None
        for mode in args.modes:
            obs = env.reset(robot_obs=f0["robot_obs"], scene_obs=f0["scene_obs"])
            start = env.get_info()
            if planner is not None:
                planner.reset()
            instruction = ann if mode == "policy/train" else EVAL_ANNOTATIONS[task]
            ok, steps = False, args.ep_len
            for k in range(args.ep_len):
                if mode == "replay":
                    if k >= len(rec):
                        break
                    action = rec[k]
                else:
                    action = planner.step(obs, instruction)
                obs, _, _, info = env.step(action)
                if oracle.get_task_info_for_set(start, info, {task}):
                    ok, steps = True, k + 1
                    break
            row = {"window": int(j), "scene": scene, "task": task, "mode": mode, "success": ok,
                   "steps": steps, "demo_steps": e - s + 1}
            rows.append(row)
            print(json.dumps(row), flush=True)
    env.close()
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("a") as f:
            for r in rows:
                f.write(json.dumps({**r, "variant": args.variant,
                                    "dir": str(args.dir)}) + "\n")
    by: dict[tuple[str, str], list[bool]] = defaultdict(list)
    for r in rows:
        by[(r["mode"], r["task"])].append(r["success"])
        by[(r["mode"], "ALL")].append(r["success"])
    for (mode, task), v in sorted(by.items()):
        print(f"{mode:14s} {task:28s} {sum(v)}/{len(v)}")


if __name__ == "__main__":
    main()
