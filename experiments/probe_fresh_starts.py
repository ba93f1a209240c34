"""Where a policy goes from a fresh start: the TCP's path against the target's position.

For each of ``--tasks``, ``--trials`` fresh valid states of scene ``--scene`` (CALVIN's
initial-state model, the robot at its neutral pose, as ``mowm eval-tasks`` starts), the trained
policy runs with the task's first *training* phrase (so language generalisation is out of the
question) for ``--ep-len`` steps. Printed per trial: success, the TCP position and gripper
command at steps 0, 30, 60, 120 and at the end, and the three blocks' positions. Run in an arm
directory of experiments/policy_recipe.py (or any run with a trained policy):

    cd <arm dir> && python experiments/probe_fresh_starts.py --variant state \\
        > experiments/results/probe_fresh_starts.txt
"""

from __future__ import annotations

import argparse

import numpy as np

NEEDS = {"lift_red_block_table": ("red_block", "table"),
         "push_blue_block_left": ("blue_block", "table"),
         "turn_on_led": ("led", 0), "open_drawer": ("drawer", "closed")}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variant", default="state")
    p.add_argument("--params", nargs="*", default=["params.yaml", "overlay.yaml"])
    p.add_argument("--scene", default="A")
    p.add_argument("--tasks", nargs="*", default=list(NEEDS))
    p.add_argument("--trials", type=int, default=2)
    p.add_argument("--ep-len", type=int, default=270)
    args = p.parse_args()
    import torch

    from mowm.config import load_params
    from mowm.eval.worker import make_env
    from mowm.policy.planner import MoWMPlanner, variant_needs_images
    from mowm.sim.language import TRAIN_ANNOTATIONS
    from mowm.sim.sequences import valid_initial_states
    from mowm.sim.states import scene_obs_for_state
    from mowm.sim.tasks import Tasks

    torch.set_num_threads(1)
    params = load_params(*args.params)
    env = make_env(params, args.scene, render=variant_needs_images(args.variant))
    planner = MoWMPlanner(env, params, args.variant)
    oracle, rng = Tasks(), np.random.default_rng(0)
    for task in args.tasks:
        key, value = NEEDS.get(task, (None, None))
        states = [s for s in valid_initial_states() if key is None or s[key] == value]
        for trial in range(args.trials):
            s = states[int(rng.integers(len(states)))]
            obs = env.reset(scene_obs=scene_obs_for_state(s, env.layout, rng))
            planner.reset()
            start, ok, path = env.get_info(), False, []
            for _ in range(args.ep_len):
                a = planner.step(obs, TRAIN_ANNOTATIONS[task][0])
                obs, _, _, info = env.step(a)
                path.append([*np.round(obs["robot_obs"][:3], 3).tolist(), round(float(a[6]))])
                if oracle.get_task_info_for_set(start, info, {task}):
                    ok = True
                    break
            so = np.round(obs["scene_obs"], 3)
            marks = [path[i] for i in (0, 30, 60, 120) if i < len(path)]
            print(f"{task} trial {trial}: {'success' if ok else 'FAIL'} after {len(path)} steps; "
                  f"tcp xyz+grip at 0/30/60/120: {marks}, end {path[-1]}; red {so[6:9]}, "
                  f"blue {so[12:15]}, pink {so[18:21]}", flush=True)
    env.close()


if __name__ == "__main__":
    main()
