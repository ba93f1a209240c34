"""What Snakemake schedules on the default profile: the trainings first, in policy.variants'
order, and every evaluation on the cores its command pins (eval.threads, eval_tasks.threads),
so that on 2 cores two evaluations run at once or one runs beside a training."""

from __future__ import annotations

import re

from workflow_helpers import ROOT, run_snakemake

from mowm.cli import command_threads
from mowm.config import load_params

EVALUATIONS = {"rollout_policy": "rollout-policy", "rollout_policy_seen": "rollout-policy",
               "eval_tasks": "eval-tasks", "eval_expert": "eval"}


def scheduled_jobs() -> list[dict[str, str]]:
    """Each job of a forced dry run of ``all`` on 2 cores: rule, variant, threads, priority
    (Snakemake prints threads and priority only where they are not 1 and 0)."""
    proc = run_snakemake(["-n", "--forceall", "--cores", "2", "all"], cwd=ROOT)
    assert proc.returncode == 0, proc.stdout
    jobs: list[dict[str, str]] = []
    for line in proc.stdout.splitlines():
        if m := re.fullmatch(r"(?:local)?rule (\w+):", line.strip()):
            jobs.append({"rule": m.group(1), "threads": "1", "priority": "0"})
        elif jobs and (m := re.fullmatch(r"\s+(wildcards|threads|priority): (.*)", line)):
            jobs[-1][m.group(1)] = m.group(2)
    return jobs


def test_trainings_come_first_in_variant_order_and_evaluations_take_their_threads() -> None:
    params = load_params(ROOT / "params.yaml")
    jobs = scheduled_jobs()
    trainings = {j["wildcards"].removeprefix("variant="): int(j["priority"])
                 for j in jobs if j["rule"] == "train_policy"}
    variants = list(params.policy.variants)
    assert sorted(trainings, key=trainings.get, reverse=True) == variants
    evaluations = [j for j in jobs if j["rule"] in EVALUATIONS]
    assert len(evaluations) == 3 * len(variants) + 1
    assert min(trainings.values()) > max(int(j["priority"]) for j in evaluations)
    for j in evaluations:  # what the command pins is what is scheduled: 1 of the 2 cores
        assert int(j["threads"]) == command_threads(EVALUATIONS[j["rule"]], params) == 1, j


TRAININGS = ("pretrain-encoder", "train-latent-wm", "train-latent-decoder", "train-pixel-wm",
             "train-policy")


def test_training_rules_launch_torchrun_when_their_resources_ask_for_gpus() -> None:
    """A training job whose ``gpu`` resource is above 1 runs its stage under torchrun on that
    many processes; at 0 or 1 (the default) plain ``mowm``."""
    proc = run_snakemake(["-n", "-p", "--forceall", "--cores", "2", "all", "--set-resources",
                          "train_policy:gpu=4", "train_latent_wm:gpu=1"], cwd=ROOT)
    assert proc.returncode == 0, proc.stdout
    commands = [line.strip().removeprefix("Shell command: ") for line in proc.stdout.splitlines()
                if any(f" {t} " in line for t in TRAININGS)]
    policy = [c for c in commands if " train-policy " in c]
    others = [c for c in commands if " train-policy " not in c]
    assert policy and all(c.startswith("torchrun --standalone --nproc_per_node 4 -m mowm.cli "
                                       "train-policy ") for c in policy), policy
    assert len(others) == 4 and all(c.startswith("mowm ") for c in others), others
