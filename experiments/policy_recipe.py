"""Policy recipe arms: fit, closed loop from training starts, single-task success, seen chains.

Each arm is a policy overlay (e.g. batch size, lr, head) trained with the stage's own command
(``mowm train-policy``) on a DAG working directory's clips (``--run-dir``: data/clips, data/text,
and data/features + models/ for the world-model variants), in ``<work>/<arm>/``. Then, per arm:

* ``fit``: the action error of DDIM samples on 256 random training clips and 256 validation
  (scene D) clips, and R^2 = 1 - MSE / Var of the demonstrated actions (dims 0-5); with
  ``--heldout-run`` also on 256 clips of other episodes of the seen scenes (``fit_heldout``);
* ``starts``: experiments/diagnose_policy.py: training subtasks from their recorded start states
  with the training and the evaluation instruction (``--starts`` windows);
* ``tasks``: ``mowm eval-tasks`` (the default params: every task, seen scenes in turn);
* ``tasks_train``: the same starts with each task's first training phrase
  (``eval_tasks.phrase: train``): task success without language generalisation;
* ``tasks_snap``: the same starts with the evaluation phrases, each replaced by its nearest
  training instruction (``policy.instruction_snap``, no retraining);
* ``chains``: ``mowm rollout-policy --split seen`` (seen chains, ``--seeds`` x ``--chains``).

One JSON row per arm goes to ``--out``; ``--summary`` prints the table. Arms are named in
:data:`ARMS` (experiments/recipe_arms.py); run some with ``--arms``:

    python experiments/policy_recipe.py --run-dir /path/to/run --variant state \\
        --arms b32_lr3e-4 b256_lr1e-3 --out experiments/results/policy_recipe.jsonl
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from policy_curve import link_upstream  # noqa: E402 (the same layout of a work folder)
from policy_curve import mowm as run_stage  # noqa: E402 (the same runner and log)
from recipe_arms import ARMS  # noqa: E402 (the arms, by name)

from mowm.policy.perception import PerceptionSettings  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIT_CLIPS = 256
#: the `state` variant's own settings: an arm names them flat, the overlay puts them under
#: policy.fusion.state,
#: and the `none` variant's (its frame encoder) under policy.fusion.none
VARIANT_KEYS = {"state": ("scene_tokens", "scene_relative", "scene_text", "scene_yaw",
                          "scene_layout"),
                "none": ("frame_channels",)}
#: the frame front-end's settings (any image variant): under policy.perception
PERCEPTION_KEYS = tuple(f.name for f in dataclasses.fields(PerceptionSettings))


#: what an arm that does not name them reads: the paper's inputs, as when the arms were run
#: (the default profile reads the commanded pose, the task condition and object tokens since
#: session 22; an arm pins these so that its row stays reproducible)
ARM_BASE = {"commanded_pose": False, "text": "phrase", "scene_tokens": "mlp"}


def arm_policy(arm: str) -> dict[str, Any]:
    """The policy overlay of ``arm`` (:data:`ARMS`' flat keys over :data:`ARM_BASE`, a
    variant's settings and the perception's nested)."""
    policy = {**ARM_BASE, **yaml.safe_load("{" + ARMS[arm] + "}")}
    for variant, keys in VARIANT_KEYS.items():
        own = {k: policy.pop(k) for k in keys if k in policy}
        if own:
            policy.setdefault("fusion", {})[variant] = own
    seen = {k: policy.pop(k) for k in PERCEPTION_KEYS if k in policy}
    # the whole form, so that the profile's front-end (on since session 24) adds nothing an
    # arm does not name: {} (off) or every key, the unnamed at PerceptionSettings' defaults
    policy["perception"] = {**PerceptionSettings().to_dict(), **seen} if seen else {}
    return policy


def mowm(d: Path, *args: str, overlays: tuple[str, ...] = ()) -> float:
    """A stage command in ``d`` (experiments/policy_curve.py's runner); its seconds."""
    return run_stage(d, *args, overlays=overlays)[1]


def prepare(run_dir: Path, d: Path, arm: str, seed: int, seeds: int, chains: int,
            task_starts: int, task_scenes: list[str] | None = None) -> None:
    d.mkdir(parents=True, exist_ok=True)
    if not (d / "data").exists():
        link_upstream(run_dir, d)
    policy = arm_policy(arm)
    steps = policy["steps"]
    policy.update(threads=1, eval_every=steps, checkpoint_every=steps)
    (d / "overlay.yaml").write_text(
        f"base: {{seed: {seed}, threads: 1}}\n"
        f"policy: {yaml.safe_dump(policy, default_flow_style=True, sort_keys=False).strip()}\n"
        f"rollout: {{seeds: {list(range(seeds))}, num_sequences: {chains}, videos: 0}}\n"
        "eval: {workers: 1, videos: 0}\n"
        f"eval_tasks: {{workers: 1, starts: {task_starts}"
        + (f", scenes: {task_scenes}" if task_scenes else "") + "}\n"
        "tracking: {uri: sqlite:///mlflow.db}\n")


def fit(d: Path, variant: str) -> dict[str, float]:
    """Sample error and R^2 on training and validation clips (in ``d``)."""
    code = f"""
import json, numpy as np, torch
from mowm.config import load_params
from mowm.encoders.text import load_text_embeddings
from mowm.paths import clips_split, text_file
from mowm.policy import load_policy
from mowm.policy.data import PolicyClips
from mowm.paths import features_dir
from mowm.policy.train import action_error
torch.set_num_threads(1)
params = load_params("params.yaml", "overlay.yaml")
m = load_policy("models/policy/" + params.base.profile + "/{variant}", "cpu")
text = load_text_embeddings(text_file(params))
from mowm.policy.instructions import TaskConditions
tc = TaskConditions(text, m.extra["task_phrases"]) if "task_phrases" in m.extra else None
out = {{}}
for split in ("training", "validation"):
    ds = PolicyClips(clips_split(params, split), features_dir(params, split), text, m.needs(),
                     tasks=tc)
    ii = np.random.default_rng(0).choice(len(ds), min({FIT_CLIPS}, len(ds)), replace=False)
    b = ds.__getitems__(sorted(int(i) for i in ii))
    r = action_error(m, b, params.policy.execute_steps)
    var = float(b["actions"][..., :6].var(0).mean())
    out[split] = {{"action_mse": r["action_mse"], "r2": 1 - r["action_mse"] / var,
                   "gripper_acc": r["gripper_acc"]}}
print(json.dumps(out))
"""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, "-c", code], cwd=d, env=env, capture_output=True,
                       text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def starts(d: Path, variant: str, n: int) -> dict[str, float]:
    out = d / "starts.jsonl"
    out.unlink(missing_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, str(ROOT / "experiments" / "diagnose_policy.py"), "--dir",
                    str(d), "--variant", variant, "--params", "params.yaml", "overlay.yaml",
                    "--n", str(n), "--modes", "policy/train", "policy/eval", "--out",
                    str(out)], env=env, capture_output=True, text=True, check=True)
    rows = [json.loads(x) for x in out.read_text().splitlines()]
    return {m: sum(r["success"] for r in rows if r["mode"] == m) /
            max(1, sum(r["mode"] == m for r in rows)) for m in ("policy/train", "policy/eval")}


def run_arm(args: argparse.Namespace, arm: str, seed: int) -> dict[str, Any]:
    d = args.work.resolve() / f"{args.variant}-{arm}-s{seed}"
    prepare(args.run_dir.resolve(), d, arm, seed, args.seeds, args.chains, args.task_starts,
            args.task_scenes)
    row: dict[str, Any] = {"variant": args.variant, "arm": arm, "policy": ARMS[arm],
                           "seed": seed, "run_dir": str(args.run_dir)}
    row["train_s"] = round(mowm(d, "train-policy", "--variant", args.variant, "--no-progress"),
                           1)
    row["fit"] = fit(d, args.variant)
    if args.heldout_run is not None:  # R^2 on other episodes of the seen scenes
        h = d / "heldout"
        if not h.exists():
            h.mkdir()
            (h / "data").symlink_to(args.heldout_run.resolve() / "data")
            for f in ("models", "params.yaml", "overlay.yaml"):
                (h / f).symlink_to(d / f)
        row["fit_heldout"] = fit(h, args.variant)["training"]
    if "starts" in args.measure:
        row["starts"] = starts(d, args.variant, args.starts)
    if "tasks" in args.measure:
        out = d / "tasks"
        row["tasks_s"] = round(mowm(d, "eval-tasks", "--variant", args.variant, "--out",
                                    str(out), "--no-progress"), 1)
        t = json.loads((out / "results.json").read_text())
        row["task_success"], row["task_starts"] = t["task_success"], t["starts"]
    # the same starts with the tasks' training phrases, and with the evaluation phrases
    # snapped to training ones: (measure, overlay file, its text, row key)
    for measure, name, text, key in (
            ("tasks_train", "phrase_train.yaml", "eval_tasks: {phrase: train}\n",
             "task_success_train_phrase"),
            ("tasks_snap", "snap.yaml", "policy: {instruction_snap: true}\n",
             "task_success_snap")):
        if measure in args.measure:
            (d / name).write_text(text)
            out = d / measure
            row[f"{measure}_s"] = round(mowm(d, "eval-tasks", "--variant", args.variant,
                                             "--out", str(out), "--no-progress",
                                             overlays=(name,)), 1)
            row[key] = json.loads((out / "results.json").read_text())["task_success"]
    if "chains" in args.measure:
        out = d / "seen"
        row["chains_s"] = round(mowm(d, "rollout-policy", "--variant", args.variant, "--split",
                                     "seen", "--out", str(out), "--no-progress"), 1)
        r = json.loads((out / "results.json").read_text())
        row["seen"] = {k: r[k] for k in ("sr1", "sr2", "sr3", "avg_len", "num_sequences")}
    return row


def _f3(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def summary(path: Path) -> str:
    rows = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    out = ["| variant | arm | data | train R^2 | held-out R^2 | val R^2 | "
           "starts (train / eval instr.) | "
           "task success (train phrase) | seen sr1 / avg len (chains) | train s |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        st = r.get("starts")
        seen = r.get("seen")
        out.append(
            f"| {r['variant']} | {r['arm']} | {Path(r['run_dir']).name} | "
            f"{_f3(r.get('fit', {}).get('training', {}).get('r2'))} | "
            f"{_f3(r.get('fit_heldout', {}).get('r2'))} | "
            f"{_f3(r.get('fit', {}).get('validation', {}).get('r2'))} | "
            + (f"{st['policy/train']:.2f} / {st['policy/eval']:.2f}" if st else "-") + " | "
            + (f"{r['task_success']:.3f} ({r['task_starts']})" if "task_success" in r
               else "-")
            + (f" ({r['task_success_train_phrase']:.3f})" if "task_success_train_phrase" in r
               else "") + " | "
            + (f"{seen['sr1']:.2f} / {seen['avg_len']:.2f} ({seen['num_sequences']})"
               if seen else "-") + f" | {r['train_s']:.0f} |")
    return "\n".join(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run-dir", type=Path)
    p.add_argument("--variant", default="state")
    p.add_argument("--arms", nargs="*", default=list(ARMS))
    p.add_argument("--seed-list", nargs="*", type=int, default=[0])
    p.add_argument("--measure", nargs="*", default=["starts", "tasks", "chains"])
    p.add_argument("--starts", type=int, default=40, help="training windows for `starts`")
    p.add_argument("--task-starts", type=int, default=1, help="starts per task of `tasks`")
    p.add_argument("--task-scenes", nargs="*", help="scenes of `tasks` (default eval_tasks')")
    p.add_argument("--seeds", type=int, default=1, help="rollout seeds of `chains`")
    p.add_argument("--chains", type=int, default=24, help="chains per rollout seed")
    p.add_argument("--work", type=Path, default=Path("experiments/work/policy_recipe"))
    p.add_argument("--out", type=Path, default=Path("experiments/results/policy_recipe.jsonl"))
    p.add_argument("--summary", type=Path)
    p.add_argument("--heldout-run", type=Path,
                   help="a run dir whose data are other episodes of the seen scenes (e.g. "
                        "another base.seed): their R^2 as fit_heldout")
    args = p.parse_args()
    if args.summary:
        print(summary(args.summary))
        return
    if args.run_dir is None or not (args.run_dir / "data" / "clips").is_dir():
        p.error("--run-dir must be a DAG's working directory (data/clips, data/text)")
    unknown = sorted(set(args.arms) - set(ARMS))
    if unknown:
        p.error(f"unknown arms {unknown}; known: {list(ARMS)}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for seed in args.seed_list:
        for arm in args.arms:
            row = run_arm(args, arm, seed)
            with args.out.open("a") as f:
                f.write(json.dumps(row) + "\n")
            print(json.dumps(row), flush=True)
    print(summary(args.out))


if __name__ == "__main__":
    main()
