"""How far a batched planning call is from planning each env alone, on a trained arm.

``--arm-dir`` is an arm directory of experiments/policy_recipe.py. Eight envs (scenes A, B, C in
turn, each at its reset state) get one chunk each from one ``plan_many`` call (what
``eval.batch`` 8 does) and from eight single ``plan`` calls; the script prints the largest
action difference per env, in the policy's precision and in fp32 (each item's sampler noise is
its own, so only the batch's rounding differs):

    python experiments/batch_check.py --arm-dir <arm dir> --variant state
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

import numpy as np

TASKS = ("open_drawer", "lift_red_block_table", "push_blue_block_left", "turn_on_led",
         "move_slider_left", "rotate_red_block_right", "close_drawer", "lift_blue_block_slider")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arm-dir", type=Path, required=True)
    p.add_argument("--variant", default="state")
    args = p.parse_args()
    os.chdir(args.arm_dir)
    import torch

    from mowm.config import load_params
    from mowm.eval.policy import POLICIES, load_policies
    from mowm.eval.worker import make_env
    from mowm.policy.planner import variant_needs_images
    from mowm.sim.language import EVAL_ANNOTATIONS

    torch.set_num_threads(1)
    params = load_params("params.yaml", "overlay.yaml")
    load_policies()
    render = variant_needs_images(args.variant)
    envs = [make_env(params, "ABC"[i % 3], render=render) for i in range(len(TASKS))]
    obs = [e.reset() for e in envs]
    phrases = [EVAL_ANNOTATIONS[t] for t in TASKS]
    fp32 = dataclasses.replace(params, policy=dataclasses.replace(params.policy,
                                                                  precision="fp32"))
    for name, prm in (("policy precision", params), ("fp32", fp32)):
        first = POLICIES.get(f"mowm_{args.variant}")(envs[0], prm)
        views = [first] + [first.view(e) for e in envs[1:]]
        both = first.plan_many(views, obs, phrases)
        alone = [v.plan(o, x) for v, o, x in zip(views, obs, phrases, strict=True)]
        diff = [float(np.abs(b - a).max()) for b, a in zip(both, alone, strict=True)]
        print(f"{name}: max |batched - alone| per env {np.round(diff, 6).tolist()}; mean "
              f"|action| {float(np.abs(np.array(alone))[..., :6].mean()):.4f}")
    for e in envs:
        e.close()


if __name__ == "__main__":
    main()
