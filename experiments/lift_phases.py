"""Where block lifts fail: reach (xy), descent (z), grasp, lift, phase by phase.

For ``lift_<colour>_block_table`` from ``--trials`` fresh valid states per colour and scene
(the robot at its neutral pose, as ``mowm eval-tasks`` starts), the trained policy runs with
the task's first training phrase (``--phrase train<k>``: the k-th, ``eval``: the evaluation
phrase) for ``--ep-len``
steps; ``--expert`` runs the scripted expert from the same states instead. Per trial: the
closest the TCP came to the named block in xy, the lowest height above it while within 2 cm
in xy, whether the gripper closed there, whether the block was held (both fingers touch it),
and success. Then the phase rates. Run in an arm directory of experiments/policy_recipe.py:

    cd <arm dir> && python experiments/lift_phases.py --variant state --trials 8 \\
        --out <file.jsonl>
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

COLOURS = ("red", "blue", "pink")
SCENE_SLICE = {"red": slice(6, 9), "blue": slice(12, 15), "pink": slice(18, 21)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variant", default="state")
    p.add_argument("--params", nargs="*", default=["params.yaml", "overlay.yaml"])
    p.add_argument("--scenes", nargs="*", default=["A", "B", "C"])
    p.add_argument("--trials", type=int, default=4, help="per colour and scene")
    p.add_argument("--ep-len", type=int, default=270)
    p.add_argument("--phrase", default="train", help="train (the first training phrase), "
                   "train<k> (the k-th), or eval (the held-out evaluation phrase)")
    p.add_argument("--expert", action="store_true")
    p.add_argument("--tag", default="")
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    import torch

    from mowm.config import load_params
    from mowm.eval.worker import make_env
    from mowm.policy.planner import MoWMPlanner, variant_needs_images
    from mowm.sim.expert import Expert
    from mowm.sim.language import EVAL_ANNOTATIONS, TRAIN_ANNOTATIONS
    from mowm.sim.sequences import valid_initial_states
    from mowm.sim.skills import Skills
    from mowm.sim.states import scene_obs_for_state
    from mowm.sim.tasks import Tasks

    torch.set_num_threads(1)
    params = load_params(*args.params)
    oracle = Tasks()
    rows = []
    for scene in args.scenes:
        env = make_env(params, scene, render=not args.expert and variant_needs_images(args.variant))
        planner = None if args.expert else MoWMPlanner(env, params, args.variant)
        rng = np.random.default_rng(0)
        for colour in COLOURS:
            task = f"lift_{colour}_block_table"
            block = f"{colour}_block"
            states = [s for s in valid_initial_states() if s[block] == "table"]
            phrase = (EVAL_ANNOTATIONS[task] if args.phrase == "eval"
                      else TRAIN_ANNOTATIONS[task][int(args.phrase[5:] or 0)])
            for trial in range(args.trials):
                s = states[int(rng.integers(len(states)))]
                obs = env.reset(scene_obs=scene_obs_for_state(s, env.layout, rng))
                plan = Expert(env).plan(task) if args.expert else None
                if planner is not None:
                    planner.reset()
                start, ok = env.get_info(), False
                min_xy, min_h, closed_near, held = 9.0, 9.0, False, False
                lowest, block0 = None, np.array(obs["scene_obs"][SCENE_SLICE[colour]])
                for _ in range(args.ep_len):
                    if plan is not None:
                        try:
                            a = next(plan)
                        except StopIteration:
                            break
                    else:
                        a = planner.step(obs, phrase)
                    obs, _, _, info = env.step(a)
                    tcp = obs["robot_obs"][:3]
                    b = obs["scene_obs"][SCENE_SLICE[colour]]
                    xy = float(np.linalg.norm(tcp[:2] - b[:2]))
                    min_xy = min(min_xy, xy)
                    if lowest is None or tcp[2] < lowest[2]:
                        lowest = tcp.copy()
                    if xy < 0.02:
                        min_h = min(min_h, float(tcp[2] - b[2]))
                        closed_near |= bool(a[6] < 0) and tcp[2] - b[2] < 0.03
                    held |= Skills(env).holding(f"block_{colour}")
                    if oracle.get_task_info_for_set(start, info, {task}):
                        ok = True
                        break
                rows.append({"tag": args.tag, "who": "expert" if args.expert else args.variant,
                             "phrase": args.phrase, "scene": scene, "task": task,
                             "trial": trial, "min_xy": round(min_xy, 4),
                             "min_height_within_2cm": round(min_h, 4),
                             "block_xy": np.round(block0[:2], 4).tolist(),
                             "lowest_tcp": np.round(lowest, 4).tolist(),
                             "closed_near": bool(closed_near), "held": bool(held),
                             "success": bool(ok)})
                print(json.dumps(rows[-1]), flush=True)
        env.close()
    n = len(rows)

    def rate(f) -> str:
        k = sum(1 for r in rows if f(r))
        return f"{k}/{n}"

    print(f"reach xy < 2 cm: {rate(lambda r: r['min_xy'] < 0.02)}; within 2 cm and < 3 cm above"
          f": {rate(lambda r: r['min_height_within_2cm'] < 0.03)}; closed there: "
          f"{rate(lambda r: r['closed_near'])}; held: {rate(lambda r: r['held'])}; success: "
          f"{rate(lambda r: r['success'])}; median min xy "
          f"{np.median([r['min_xy'] for r in rows]) * 100:.1f} cm")
    b = np.array([r["block_xy"] for r in rows])
    t = np.array([r["lowest_tcp"][:2] for r in rows])
    corr = [float(np.corrcoef(b[:, i], t[:, i])[0, 1]) for i in (0, 1)]
    print(f"the TCP's lowest point against the block: corr x {corr[0]:.2f}, y {corr[1]:.2f}; "
          f"median xy error there {np.median(np.linalg.norm(b - t, axis=1)) * 100:.1f} cm")
    if args.out:
        with args.out.open("a") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
