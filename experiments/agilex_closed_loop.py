"""Why the dual-arm policies fail closed loop: a ladder from the expert to the policy, with the
sub-goals of each task measured per episode on the evaluation's own scenes.

Rungs (each on the scenes ``mowm eval-agilex`` uses, rng ``[seed, 2, task, episode]``):

* ``expert``: the scripted expert (what the data holds);
* ``noise<s>``: the expert's joint targets plus a random offset per executed chunk, N(0, s) rad
  per arm joint (s = the policy's offline RMS error asks whether that error alone sinks a task);
* ``policy:<variant>``: the trained planner, as ``eval-agilex`` runs it.

Per episode it records the sub-goals: for ``fold_cloth`` the closest fingertip approach to each
far corner, whether each arm grasped the cloth, the highest lift and the final far-to-near
corner distances; for ``push_together`` the closest fingertip approach to each block's outer
side, the blocks' travel towards the middle and their final distance; for both the fingertips'
total travel and the oracle. One JSON line per (rung, seed, task, episode) to ``--out``.

    python experiments/agilex_closed_loop.py --params params.yaml workflow/params/agilex.yaml \
        --rungs expert noise0.017 noise0.05 policy:concat --seeds 0 1 --episodes 4 \
        --out experiments/results/agilex_closed_loop.jsonl
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
from pathlib import Path
from typing import Any

import numpy as np


class ExpertRung:
    """The expert's plan for the current scene, optionally with per-chunk joint offsets."""

    def __init__(self, env: Any, sigma: float, execute: int, rng: np.random.Generator) -> None:
        self.env, self.sigma, self.execute, self.rng = env, sigma, execute, rng
        self.actions: list[np.ndarray] = []
        self.offset = np.zeros(14)

    def start(self, task: Any) -> None:
        from mowm.agilex.expert import expert_actions

        self.actions = expert_actions(self.env, task.plan(self.env))
        self.t = 0

    def act(self) -> np.ndarray:
        if self.t % self.execute == 0 and self.sigma > 0:
            self.offset = np.zeros(14)
            for a in range(2):
                self.offset[7 * a:7 * a + 6] = self.rng.normal(0.0, self.sigma, 6)
        a = self.actions[min(self.t, len(self.actions) - 1)] + self.offset
        self.t += 1
        return a


def sub_goals(env: Any, task: Any, trace: dict[str, Any]) -> dict[str, Any]:
    """The task's sub-goal measures from the episode's trace and the final state."""
    out: dict[str, Any] = {"tip_travel": [round(float(x), 3) for x in trace["travel"]]}
    if task.name == "fold_cloth":
        v, c, start = env.cloth_vertices(), task.state["corners"], task.state["start"]
        out.update(
            far_approach=[round(float(x), 3) for x in trace["approach"]],
            grasped=trace["grasped"], max_lift=round(float(trace["lift"]), 3),
            held_at_end=[bool(env.anchors[a]) for a in range(2)],
            gripper_at_end=[round(float(env.target[7 * a + 6]), 2) for a in range(2)],
            end_lift=round(float(v[:, 2].max()), 3),
            fold_gap=[round(float(np.linalg.norm(v[c[f"far_{s}"], :2] - v[c[f"near_{s}"], :2])),
                            3) for s in ("left", "right")],
            near_slide=[round(float(np.linalg.norm(v[c[f"near_{s}"], :2]
                                                   - start[c[f"near_{s}"], :2])), 3)
                        for s in ("left", "right")])
    else:
        b = task.blocks(env)
        out.update(side_approach=[round(float(x), 3) for x in trace["approach"]],
                   block_dy=[round(float(trace["b0"][i, 1] - b[i, 1]) * s, 3)
                             for i, s in ((0, 1), (1, -1))],
                   block_gap=round(float(np.linalg.norm(b[0] - b[1])), 3))
    return out


def targets(env: Any, task: Any) -> list[np.ndarray]:
    """Per arm the point its fingertip must reach first (far corner / block's outer side)."""
    if task.name == "fold_cloth":
        v, c = env.cloth_vertices(), task.state["corners"]
        return [v[c["far_left"]].copy(), v[c["far_right"]].copy()]
    b = task.blocks(env)
    return [b[0] + (0, 0.042, 0), b[1] - (0, 0.042, 0)]


def episode(env: Any, task: Any, act: Any, ep_len: int, execute: int) -> dict[str, Any]:
    """Run one episode with ``act() -> action``; the oracle after every chunk, as eval-agilex."""
    goal = targets(env, task)
    tips = [env.tcp(a)[0] for a in range(2)]
    trace = {"approach": [np.inf, np.inf], "travel": [0.0, 0.0], "grasped": [False, False],
             "lift": 0.0, "b0": task.blocks(env) if task.name == "push_together" else None}
    success, steps = False, ep_len
    for step in range(1, ep_len + 1):
        env.step(act())
        for a in range(2):
            tip = env.tcp(a)[0]
            trace["travel"][a] += float(np.linalg.norm(tip - tips[a]))
            trace["approach"][a] = min(trace["approach"][a], float(np.linalg.norm(tip - goal[a])))
            tips[a] = tip
            if task.name == "fold_cloth":
                trace["grasped"][a] |= bool(env.anchors[a])
        if task.name == "fold_cloth":
            trace["lift"] = max(trace["lift"], float(env.cloth_vertices()[:, 2].max()))
        if step % execute == 0 and task.success(env):
            success, steps = True, step
            break
    if not success:
        for _ in range(10):
            env.step(env.target)
        success = bool(task.success(env))
    return {"success": success, "steps": steps, **sub_goals(env, task, trace)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", nargs="+", default=["params.yaml"])
    ap.add_argument("--rungs", nargs="+", default=["expert", "noise0.017"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    from mowm.agilex.env import DualArmConfig, DualArmEnv
    from mowm.agilex.rollout import EVAL_TAG
    from mowm.agilex.tasks import make_task
    from mowm.config import load_params

    params = load_params(*args.params)
    cfg, execute = params.agilex, params.policy.execute_steps
    env = DualArmEnv(DualArmConfig(image_size=cfg.image_size, robot_visual=cfg.robot_visual,
                                   control_hz=cfg.control_hz))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for rung in args.rungs:
        rates = []
        for seed in args.seeds:
            planner = None
            if rung.startswith("policy:"):
                from mowm.agilex.rollout import _obs
                from mowm.policy.planner import MoWMPlanner

                sp = dataclasses.replace(params, eval=dataclasses.replace(
                    params.eval, sequences_seed=seed))
                planner = MoWMPlanner(env, sp, rung.split(":", 1)[1])
            for t, name in enumerate(cfg.tasks):
                for i in range(args.episodes):
                    rng = np.random.default_rng([seed, EVAL_TAG, t, i])
                    task = make_task(name)
                    env.clear()
                    task.setup(env, rng)
                    if planner is not None:
                        planner.reset()

                        def policy_act(planner=planner, task=task):  # renders for a new chunk
                            obs = _obs(env.observe()) if not planner.queue else None
                            return planner.step(obs, task.instruction)
                    else:
                        sigma = float(rung[5:]) if rung.startswith("noise") else 0.0
                        er = ExpertRung(env, sigma, execute, np.random.default_rng([seed, 7, t, i]))
                        er.start(task)
                        policy_act = er.act
                    rec = {"rung": rung, "seed": seed, "task": name, "episode": i,
                           **episode(env, task, policy_act, cfg.ep_len, execute)}
                    rates.append(rec["success"])
                    with out.open("a") as f:
                        f.write(json.dumps(rec) + "\n")
                    print(json.dumps(rec), flush=True)
        print(f"{rung}: success {statistics.mean(rates):.2f} over {len(rates)} episodes",
              flush=True)
    env.close()


if __name__ == "__main__":
    main()
