"""Rollout-time settings of a trained policy: executed steps per chunk, sampler and its steps.

A trained arm of experiments/policy_recipe.py (``--arm-dir``: its working directory with
``models/policy/<profile>/<variant>/``) is evaluated with ``mowm eval-tasks`` under each
setting of :data:`SETTINGS`, in ``<work>/<setting>/``: a copy of the arm's policy whose
``model_config.json`` names the sampler and its steps, and an overlay with
``policy.execute_steps``. The weights are the arm's; only how the chunks are sampled and
executed changes. One JSON row per setting goes to ``--out``.

    python experiments/policy_sampling.py --arm-dir experiments/work/policy_recipe/state-X-s0 \\
        --variant state --settings exec8_ddim10 exec4_ddim10 --task-starts 3 \\
        --out experiments/results/policy_sampling.jsonl
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from policy_curve import mowm as run_stage  # noqa: E402 (the same runner and log)

ROOT = Path(__file__).resolve().parents[1]
# name -> (execute_steps, sampler, diffusion_steps_sample)
SETTINGS: dict[str, tuple[int, str, int]] = {
    "exec8_ddim10": (8, "ddim", 10),  # the default
    "exec4_ddim10": (4, "ddim", 10),
    "exec16_ddim10": (16, "ddim", 10),
    "exec8_ddim25": (8, "ddim", 25),
    "exec8_ddpm100": (8, "ddpm", 100),
    "exec2_ddim10": (2, "ddim", 10),
}


def prepare(arm: Path, d: Path, variant: str, setting: str, task_starts: int) -> None:
    execute, sampler, steps = SETTINGS[setting]
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    (d / "data").symlink_to((arm / "data").resolve())
    (d / "params.yaml").symlink_to(ROOT / "params.yaml")
    models = d / "models"
    models.mkdir()
    for m in (arm / "models").iterdir():
        if m.name != "policy":
            (models / m.name).symlink_to(m.resolve())
    overlay = (arm / "overlay.yaml").read_text().splitlines()
    profile = "default"
    src = arm / "models" / "policy" / profile / variant
    dst = models / "policy" / profile / variant
    shutil.copytree(src, dst)
    cfg = json.loads((dst / "model_config.json").read_text())
    cfg.update(sampler=sampler, diffusion_steps_sample=steps)
    (dst / "model_config.json").write_text(json.dumps(cfg, indent=1))
    lines = [ln for ln in overlay if not ln.startswith(("policy:", "eval_tasks:"))]
    lines.append(f"policy: {{execute_steps: {execute}, threads: 1}}")
    lines.append(f"eval_tasks: {{workers: 1, starts: {task_starts}}}")
    (d / "overlay.yaml").write_text("\n".join(lines) + "\n")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arm-dir", type=Path, required=True)
    p.add_argument("--variant", default="state")
    p.add_argument("--settings", nargs="*", default=list(SETTINGS))
    p.add_argument("--task-starts", type=int, default=3)
    p.add_argument("--work", type=Path, default=Path("experiments/work/policy_sampling"))
    p.add_argument("--out", type=Path, default=Path("experiments/results/policy_sampling.jsonl"))
    args = p.parse_args()
    unknown = sorted(set(args.settings) - set(SETTINGS))
    if unknown:
        p.error(f"unknown settings {unknown}; known: {list(SETTINGS)}")
    arm = args.arm_dir.resolve()
    for s in args.settings:
        d = args.work.resolve() / f"{arm.name}-{s}"
        prepare(arm, d, args.variant, s, args.task_starts)
        out = d / "tasks"
        _, secs = run_stage(d, "eval-tasks", "--variant", args.variant, "--out", str(out),
                            "--no-progress")
        t = json.loads((out / "results.json").read_text())
        row = {"arm": arm.name, "variant": args.variant, "setting": s,
               "execute_steps": SETTINGS[s][0], "sampler": SETTINGS[s][1],
               "sample_steps": SETTINGS[s][2], "task_success": t["task_success"],
               "starts": t["starts"], "seconds": round(secs, 1)}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
