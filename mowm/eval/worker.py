"""One evaluation worker: its own env and policy, running whole chains (CALVIN's rollout).

Per subtask: ``policy.reset()``, ``start_info = env.get_info()``, then up to ``ep_len`` steps of
``env.step(policy.step(obs, EVAL_ANNOTATIONS[task]))``; the subtask succeeds as soon as the
oracle reports it between ``start_info`` and the current info, and the chain stops at the first
failure. With ``eval.batch`` > 1 a worker holds that many envs and rolls out a block of chains
in lockstep, the planner sampling their chunks as one batch (:mod:`mowm.eval.lockstep`).
Worker processes call :func:`init_worker` once and :func:`run_block` per block.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Generator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mowm.config import Params
from mowm.eval.chains import initial_scene_obs
from mowm.eval.lockstep import Request, run_lockstep, run_serial
from mowm.eval.policy import POLICIES, Controller, factory_needs_images
from mowm.eval.video import ChainVideo
from mowm.sim.env import EnvConfig, PlayTableEnv
from mowm.sim.language import EVAL_ANNOTATIONS
from mowm.sim.tasks import Tasks


@dataclass(frozen=True)
class WorkerSpec:
    """What a worker needs to build its env and policy (picklable for 'spawn')."""

    params: Params
    policy: str
    policy_module: str  # imported first so the policy is registered in a fresh process
    scene: str
    ep_len: int
    seed: int  # seeds the physical initial states
    videos: int  # chains with index < videos are recorded
    video_size: int
    video_dir: str


def make_env(params: Params, scene: str, render: bool) -> PlayTableEnv:
    """The play table of ``scene`` with the sim options of ``params``."""
    sim = params.sim
    cfg = EnvConfig(image_size=sim.image_size, gripper_camera=sim.gripper_camera,
                    gripper_image_size=sim.gripper_image_size, robot_visual=sim.robot_visual,
                    render=render)
    return PlayTableEnv(scene, cfg, seed=params.base.seed)


def video_path(video_dir: str | Path, index: int) -> Path:
    """``<video_dir>/chain_XXXX.mp4``."""
    return Path(video_dir) / f"chain_{index:04d}.mp4"


def subtask_steps(env: PlayTableEnv, task: str, obs: dict, ep_len: int, oracle: Tasks,
                  video: ChainVideo | None = None, label: str = "",
                  instruction: str | None = None) -> Generator[Request, np.ndarray,
                                                               tuple[bool, int, dict]]:
    """CALVIN's subtask rollout as a coroutine (:mod:`mowm.eval.lockstep`): it yields
    ``(obs, instruction, first)`` for each action and returns ``(success, steps taken, last
    obs)``; the policy gets the task's evaluation phrase unless ``instruction`` names
    another."""
    instruction = instruction or EVAL_ANNOTATIONS[task]
    start_info = env.get_info()
    for step in range(1, ep_len + 1):
        action = yield obs, instruction, step == 1
        obs, _, _, info = env.step(action)
        if video is not None:
            video.capture(env, f"{label}{instruction}")
        if oracle.get_task_info_for_set(start_info, info, {task}):
            return True, step, obs
    return False, ep_len, obs


def rollout(env: PlayTableEnv, policy: Controller, task: str, obs: dict, ep_len: int, oracle: Tasks,
            video: ChainVideo | None = None, label: str = "",
            instruction: str | None = None) -> tuple[bool, int, dict]:
    """CALVIN's subtask rollout (:func:`subtask_steps` driven by ``policy``): ``(success,
    steps taken, last obs)``."""
    return run_serial(subtask_steps(env, task, obs, ep_len, oracle, video, label, instruction),
                      policy)


class ChainRunner:
    """``batch`` envs (``eval.batch``) and a policy on each (views of one planner where it
    offers them) that evaluate chains one after the other, or a block of up to ``batch`` chains
    in lockstep (:mod:`mowm.eval.lockstep`)."""

    def __init__(self, spec: WorkerSpec):
        self.spec = spec
        importlib.import_module(spec.policy_module)
        factory = POLICIES.get(spec.policy)
        render = factory_needs_images(factory)
        batch = spec.params.eval.batch
        self.envs = [make_env(spec.params, spec.scene, render)]
        self.policies = [factory(self.envs[0], spec.params)]
        if getattr(self.policies[0], "needs_images", True) and not render:
            self.envs[0].close()  # the factory said no images but its policy wants them
            render = True
            self.envs = [make_env(spec.params, spec.scene, True)]
            self.policies = [factory(self.envs[0], spec.params)]
        for _ in range(batch - 1):
            env = make_env(spec.params, spec.scene, render)
            self.envs.append(env)
            first = self.policies[0]
            self.policies.append(first.view(env) if hasattr(first, "view")
                                 else factory(env, spec.params))
        self.env, self.policy = self.envs[0], self.policies[0]
        self.oracle = Tasks(oracle=spec.params.sim.oracle)

    def chain_steps(self, env: PlayTableEnv, index: int, state: Mapping[str, Any],
                    tasks: Sequence[str]) -> Generator[Request, np.ndarray, dict[str, Any]]:
        """Chain ``index`` on ``env`` as a coroutine; returns its record for
        ``results.jsonl`` (``seconds``: from the start of the chain's block)."""
        t0 = time.perf_counter()
        spec = self.spec
        scene_obs = initial_scene_obs(state, env.layout, spec.seed, index)
        obs = env.reset(robot_obs=None, scene_obs=scene_obs)
        video = None
        if index < spec.videos:
            video = ChainVideo(video_path(spec.video_dir, index), spec.video_size)
            video.capture(env, f"1/{len(tasks)} {EVAL_ANNOTATIONS[tasks[0]]}")
        successes: list[bool] = []
        steps: list[int] = []
        try:
            for k, task in enumerate(tasks):
                ok, n, obs = yield from subtask_steps(env, task, obs, spec.ep_len, self.oracle,
                                                      video, f"{k + 1}/{len(tasks)} ")
                successes.append(ok)
                steps.append(n)
                if not ok:
                    break
        except BaseException:
            if video is not None:
                video.abort()
            raise
        record: dict[str, Any] = {
            "index": index, "initial_state": dict(state), "tasks": list(tasks),
            "successes": successes, "completed": sum(successes), "steps": steps,
            "seconds": round(time.perf_counter() - t0, 3),
        }
        if video is not None:
            record["video"] = str(video.close())
        return record

    def run(self, index: int, state: Mapping[str, Any], tasks: Sequence[str]) -> dict[str, Any]:
        """Evaluate chain ``index`` alone; returns its record for ``results.jsonl``."""
        return run_serial(self.chain_steps(self.env, index, state, tasks), self.policy)

    def run_block(self, block: Sequence[tuple[int, Mapping[str, Any], Sequence[str]]]
                  ) -> list[dict[str, Any]]:
        """Evaluate up to ``eval.batch`` chains ``(index, state, tasks)`` together (one env
        each, their chunks planned as one batch); their records in order."""
        if len(block) > len(self.envs):
            raise ValueError(f"a block of {len(block)} chains for {len(self.envs)} envs")
        if len(block) == 1:
            return [self.run(*block[0])]
        return run_lockstep([self.chain_steps(env, *item)
                             for env, item in zip(self.envs, block, strict=False)],
                            self.policies[:len(block)])

    def close(self) -> None:
        """Disconnect the envs."""
        for env in self.envs:
            env.close()


_RUNNER: ChainRunner | None = None


def worker_threads(workers: int) -> int:
    """The torch threads of each of ``workers`` evaluation processes: this process's (the CLI
    pins eval.threads) shared among them, at least one each. A serial run (one worker) keeps
    them all. The count decides a result's bits with the CPU (mowm.provenance.machine)."""
    import torch

    n = torch.get_num_threads()
    return n if workers <= 1 else max(1, n // workers)


def init_worker(spec: WorkerSpec, threads: int | None = None) -> None:
    """Process-pool initializer: build this process's env and policy, with ``threads`` torch
    threads (the parent's share: workers that each take all cores oversubscribe them, and
    OpenMP's spinning threads then run many times slower)."""
    global _RUNNER
    if threads is not None:
        import torch

        torch.set_num_threads(threads)
    _RUNNER = ChainRunner(spec)


def run_block(block: Sequence[tuple[int, Mapping[str, Any], Sequence[str]]]
              ) -> list[dict[str, Any]]:
    """Process-pool task: evaluate a block of chains with this process's runner."""
    if _RUNNER is None:
        raise RuntimeError("run_block called in a process without init_worker")
    return _RUNNER.run_block(block)
