"""One evaluation worker: its own env and policy, running whole chains (CALVIN's rollout).

Per subtask: ``policy.reset()``, ``start_info = env.get_info()``, then up to ``ep_len`` steps of
``env.step(policy.step(obs, EVAL_ANNOTATIONS[task]))``; the subtask succeeds as soon as the
oracle reports it between ``start_info`` and the current info, and the chain stops at the first
failure. Worker processes call :func:`init_worker` once and :func:`run_chain` per chain.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mowm.config import Params
from mowm.eval.chains import initial_scene_obs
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


def rollout(env: PlayTableEnv, policy: Controller, task: str, obs: dict, ep_len: int, oracle: Tasks,
            video: ChainVideo | None = None, label: str = "",
            instruction: str | None = None) -> tuple[bool, int, dict]:
    """CALVIN's subtask rollout: ``(success, steps taken, last obs)``; the policy gets the
    task's evaluation phrase unless ``instruction`` names another."""
    instruction = instruction or EVAL_ANNOTATIONS[task]
    policy.reset()
    start_info = env.get_info()
    for step in range(1, ep_len + 1):
        action = policy.step(obs, instruction)
        obs, _, _, info = env.step(action)
        if video is not None:
            video.capture(env, f"{label}{instruction}")
        if oracle.get_task_info_for_set(start_info, info, {task}):
            return True, step, obs
    return False, ep_len, obs


class ChainRunner:
    """An env and a policy that evaluate chains one after the other."""

    def __init__(self, spec: WorkerSpec):
        self.spec = spec
        importlib.import_module(spec.policy_module)
        factory = POLICIES.get(spec.policy)
        render = factory_needs_images(factory)
        self.env = make_env(spec.params, spec.scene, render)
        self.policy = factory(self.env, spec.params)
        if getattr(self.policy, "needs_images", True) and not render:
            self.env.close()  # the factory said no images but its policy wants them
            self.env = make_env(spec.params, spec.scene, True)
            self.policy = factory(self.env, spec.params)
        self.oracle = Tasks(oracle=spec.params.sim.oracle)

    def run(self, index: int, state: Mapping[str, Any], tasks: Sequence[str]) -> dict[str, Any]:
        """Evaluate chain ``index``; returns its record for ``results.jsonl``."""
        t0 = time.perf_counter()
        spec = self.spec
        scene_obs = initial_scene_obs(state, self.env.layout, spec.seed, index)
        obs = self.env.reset(robot_obs=None, scene_obs=scene_obs)
        video = None
        if index < spec.videos:
            video = ChainVideo(video_path(spec.video_dir, index), spec.video_size)
            video.capture(self.env, f"1/{len(tasks)} {EVAL_ANNOTATIONS[tasks[0]]}")
        successes: list[bool] = []
        steps: list[int] = []
        try:
            for k, task in enumerate(tasks):
                ok, n, obs = rollout(self.env, self.policy, task, obs, spec.ep_len, self.oracle,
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

    def close(self) -> None:
        """Disconnect the env."""
        self.env.close()


_RUNNER: ChainRunner | None = None


def init_worker(spec: WorkerSpec, threads: int | None = None) -> None:
    """Process-pool initializer: build this process's env and policy, with ``threads`` torch
    threads (the parent's share: workers that each take all cores oversubscribe them, and
    OpenMP's spinning threads then run many times slower)."""
    global _RUNNER
    if threads is not None:
        import torch

        torch.set_num_threads(threads)
    _RUNNER = ChainRunner(spec)


def run_chain(index: int, state: Mapping[str, Any], tasks: Sequence[str]) -> dict[str, Any]:
    """Process-pool task: evaluate one chain with this process's runner."""
    if _RUNNER is None:
        raise RuntimeError("run_chain called in a process without init_worker")
    return _RUNNER.run(index, state, tasks)
