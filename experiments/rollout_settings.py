"""One trained policy, other rollout settings: single-task success against the sampler's DDIM
steps (``policy.diffusion_steps_sample``) and the actions executed per chunk
(``policy.execute_steps``), with the rollout's seconds (the planner is most of a rollout's cost).
Both are params read at rollout (mowm.policy.planner), so the arm's model is used as saved;
experiments/policy_sampling.py, from before that, edits a copy of the model's config (and can
change the sampler itself, DDIM or DDPM).

``--arm-dir`` is an arm directory of experiments/policy_recipe.py (params.yaml, overlay.yaml and
the trained ``models/policy``); each setting runs ``mowm eval-tasks`` there with one more overlay
and appends a row to ``--out``:

    python experiments/rollout_settings.py --arm-dir <arm dir> --variant state \\
        --sample-steps 3 5 10 --execute-steps 8 --out experiments/results/rollout_settings.jsonl
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from policy_curve import mowm  # noqa: E402 (the same runner and log)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arm-dir", type=Path, required=True)
    p.add_argument("--variant", default="state")
    p.add_argument("--sample-steps", nargs="+", type=int, default=[10])
    p.add_argument("--execute-steps", nargs="+", type=int, default=[8])
    p.add_argument("--out", type=Path, default=Path("experiments/results/rollout_settings.jsonl"))
    args = p.parse_args()
    d = args.arm_dir.resolve()
    if not (d / "overlay.yaml").is_file() or not (d / "models" / "policy").is_dir():
        p.error(f"--arm-dir {d}: not a trained arm of experiments/policy_recipe.py")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for steps, execute in itertools.product(args.sample_steps, args.execute_steps):
        name = f"rollout_s{steps}_e{execute}"
        (d / f"{name}.yaml").write_text(
            f"policy: {{diffusion_steps_sample: {steps}, execute_steps: {execute}}}\n")
        out = d / name
        _, seconds = mowm(d, "eval-tasks", "--variant", args.variant, "--out", str(out),
                          "--no-progress", overlays=(f"{name}.yaml",))
        r = json.loads((out / "results.json").read_text())
        row = {"arm_dir": str(d), "variant": args.variant, "diffusion_steps_sample": steps,
               "execute_steps": execute, "task_success": r["task_success"],
               "starts": r["starts"], "seconds": round(seconds, 1)}
        with args.out.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
