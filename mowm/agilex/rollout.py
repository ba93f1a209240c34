"""``mowm eval-agilex``: closed-loop success of a trained policy on the dual-arm table.

For every seed of ``agilex.eval_seeds`` and task of ``agilex.tasks`` the table is set up
``agilex.eval_episodes`` times from scenes no training or validation episode used (the rng
``[seed, 2, task, episode]``; generation uses split tags 0 and 1), and the policy
(:class:`~mowm.policy.planner.MoWMPlanner`, the same planner the CALVIN rollouts run: the top
camera through the frozen world models, a sampled 30-step chunk of joint targets, its first
``policy.execute_steps`` executed, the sampler seeded by the seed) drives both arms for up to
``agilex.ep_len`` control steps. The oracle of :mod:`.tasks` judges the state after every
executed chunk (and after the scene came to rest at the end); an episode succeeds the first
time it says so.

``<out>/results.jsonl`` gets one line per episode as it finishes (a killed run resumes: the
episodes already there are kept when the header, model and settings equal the current run's; a
second evaluation of the same folder fails at once, naming the pid that holds its lock);
``<out>/results.json`` has the success rate per task and per seed and over all (the mean over
seeds and its std). The default ``<out>`` is ``results/<profile>/eval_agilex/mowm_<variant>``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mowm.config import Params
from mowm.io import hold_lock
from mowm.paths import POLICY_PREFIX, agilex_eval_dir

EVAL_TAG = 2  # the rng tag of evaluation scenes (generation: 0 training, 1 validation)
RESULTS = "results.jsonl"
SUMMARY = "results.json"


def _obs(obs: dict[str, np.ndarray]) -> dict[str, Any]:
    """The dual-arm observation as the planner reads a CALVIN one: the cameras under the
    clips' frame keys (``rgb_static`` the top camera), the joints as ``robot_obs``."""
    from mowm.data.agilex import FRAME_CAMERAS

    return {"rgb_obs": {key: obs[cam] for key, cam in FRAME_CAMERAS.items() if cam in obs},
            "robot_obs": obs["qpos"]}


def run_episode(env: Any, planner: Any, task: Any, rng: np.random.Generator,
                ep_len: int, execute: int) -> dict[str, Any]:
    """One closed-loop episode; ``{"success", "steps"}``."""
    env.clear()
    task.setup(env, rng)
    planner.reset()
    obs = env.observe()
    for step in range(1, ep_len + 1):
        obs = env.step(planner.step(_obs(obs), task.instruction))
        if step % execute == 0 and task.success(env):
            return {"success": True, "steps": step}
    for _ in range(10):
        env.step(env.target)
    return {"success": bool(task.success(env)), "steps": ep_len}


def success_summary(records: list[dict[str, Any]], tasks: tuple[str, ...],
              seeds: tuple[int, ...]) -> dict[str, Any]:
    """Success per task, per seed, and the mean over seeds with its std (ddof 1)."""
    def rate(rs: list[dict[str, Any]]) -> float | None:
        return sum(r["success"] for r in rs) / len(rs) if rs else None

    per_seed = [rate([r for r in records if r["seed"] == s]) for s in seeds]
    done = [v for v in per_seed if v is not None]
    return {"episodes": len(records), "success": rate(records),
            "per_task": {t: rate([r for r in records if r["task"] == t]) for t in tasks},
            "seeds": [{"seed": s, "success": v} for s, v in zip(seeds, per_seed, strict=True)],
            "success_seed_std": statistics.stdev(done) if len(done) > 1 else 0.0}


def evaluate_agilex(params: Params, variant: str, out: str | Path | None = None,
                    progress: bool = True) -> dict[str, Any]:
    """Run (or resume) the evaluation of ``mowm_<variant>``, holding the folder's lock;
    returns the summary."""
    from mowm.paths import policy_dir
    from mowm.policy import load_policy
    from mowm.policy.features import model_hash
    from mowm.policy.planner import settings_tag

    cfg = params.agilex
    out = Path(out) if out is not None else agilex_eval_dir(params, variant)
    where = policy_dir(params, variant)
    header = {"kind": "header", "policy": f"{POLICY_PREFIX}{variant}",
              "model": model_hash(where) + settings_tag(load_policy(where, "cpu"), params),
              "settings": {"tasks": list(cfg.tasks), "seeds": list(cfg.eval_seeds),
                           "episodes": cfg.eval_episodes, "ep_len": cfg.ep_len,
                           "execute": params.policy.execute_steps,
                           "image_size": cfg.image_size}}
    path = out / RESULTS
    out.mkdir(parents=True, exist_ok=True)
    lock = hold_lock(out / f".{RESULTS}.lock", f"{path}: another evaluation is writing it")
    try:
        return _evaluate(params, variant, cfg, out, path, header, progress)
    finally:
        lock.close()


def _evaluate(params: Params, variant: str, cfg: Any, out: Path, path: Path,
              header: dict[str, Any], progress: bool) -> dict[str, Any]:
    from mowm.agilex.env import DualArmConfig, DualArmEnv
    from mowm.agilex.tasks import make_task
    from mowm.policy.planner import MoWMPlanner

    records: list[dict[str, Any]] = []
    if path.is_file():
        lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
        if not lines or lines[0] != header:
            raise ValueError(f"{path}: written by another model or settings; move it away "
                             "(nothing is overwritten)")
        records = lines[1:]
    else:
        path.write_text(json.dumps(header) + "\n")
    have = {(r["seed"], r["task"], r["episode"]) for r in records}
    env = DualArmEnv(DualArmConfig(image_size=cfg.image_size, robot_visual=cfg.robot_visual,
                                   control_hz=cfg.control_hz))
    t0 = time.time()
    try:
        for seed in cfg.eval_seeds:
            sp = dataclasses.replace(params, eval=dataclasses.replace(params.eval,
                                                                      sequences_seed=seed))
            planner = MoWMPlanner(env, sp, variant)
            for t, name in enumerate(cfg.tasks):
                for i in range(cfg.eval_episodes):
                    if (seed, name, i) in have:
                        continue
                    rng = np.random.default_rng([seed, EVAL_TAG, t, i])
                    rec = {"seed": seed, "task": name, "episode": i,
                           **run_episode(env, planner, make_task(name), rng, cfg.ep_len,
                                         params.policy.execute_steps)}
                    with path.open("a") as f:
                        f.write(json.dumps(rec) + "\n")
                    records.append(rec)
                    if progress:
                        print(f"eval-agilex {variant}: seed {seed} {name} {i}: "
                              f"{'success' if rec['success'] else 'failure'} "
                              f"({rec['steps']} steps)", file=sys.stderr)
    finally:
        env.close()
    from mowm.provenance import machine

    summary = {"policy": header["policy"], "model": header["model"], **header["settings"],
               **success_summary(records, cfg.tasks, cfg.eval_seeds),
               "seconds": round(time.time() - t0, 1), "machine": machine()}
    tmp = out / f".{SUMMARY}.tmp"
    tmp.write_text(json.dumps(summary, indent=1) + "\n")
    tmp.replace(out / SUMMARY)
    return summary


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``eval-agilex`` subcommand."""
    from mowm.cli import add_stage_parser

    p = add_stage_parser(subparsers, "eval-agilex",
                         "closed-loop success of a policy on the dual-arm table", run)
    p.add_argument("--variant", required=True, help="a trained fusion variant")
    p.add_argument("--out", default=None, help="results dir (default: results/<profile>/"
                                               "eval_agilex/mowm_<variant>)")


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry: evaluate, print the success rates; 0 on success."""
    s = evaluate_agilex(params, args.variant, args.out, progress=not args.no_progress)
    tasks = ", ".join(f"{t} {v:.2f}" for t, v in s["per_task"].items() if v is not None)
    print(f"eval-agilex {args.variant}: success {s['success']:.3f} +- "
          f"{s['success_seed_std']:.3f} over seeds {s['seeds'] and [x['seed'] for x in s['seeds']]}"
          f" ({s['episodes']} episodes; {tasks}) in {s['seconds']} s")
    return 0


__all__ = ["evaluate_agilex", "register", "run", "run_episode", "success_summary"]
