"""One play episode: the scripted expert chains random feasible tasks, every step recorded.

A :class:`Job` (split, scene, episode index) is seeded with
``np.random.default_rng([seed, scene_id, ep])`` (a validation job appends a split tag, so a
scene used by both splits never gives identical episodes), hence its content depends neither
on the number of workers nor on the order in which jobs run.

An episode starts from a random valid initial state of CALVIN's symbolic model, then repeats
``tasks_per_episode`` times: read the symbolic state back from the physics, draw a task among
the feasible and well-posed ones, run its expert plan for at most ``max_task_steps`` steps and
stop as soon as the oracle reports the task done. Frame ``i`` is the observation at step ``i``
with the action taken from it (``rel_actions``: the relative action, ``actions``: the absolute
action it resolved to). With ``action_noise`` > 0 (DART, Laskey et al. 2017) the arm part of
every executed task action is the expert's plus Gaussian noise of that std: ``rel_actions``
keeps the expert's action (the label, from the state the noise led to; the closed-loop plans
correct it), ``actions`` what the executed one resolved to. A task solved by the action of
frame ``i`` ends at frame ``i + 1`` (the first frame whose observation shows it done); the
episode closes with one frame holding the final observation and a "hold still" action, so every
end frame exists.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mowm.data.calvin import CalvinWriter
from mowm.provenance import sources_digest
from mowm.sim.env import EnvConfig, PlayTableEnv
from mowm.sim.expert import Expert
from mowm.sim.language import eval_annotation, train_annotation
from mowm.sim.observation import rendered
from mowm.sim.sequences import feasible_tasks, next_states, valid_initial_states
from mowm.sim.states import scene_obs_for_state, symbolic_state
from mowm.sim.tasks import Tasks

SCENE_IDS: dict[str, int] = {"A": 0, "B": 1, "C": 2, "D": 3}
SPLIT_TAGS: dict[str, tuple[int, ...]] = {"training": (), "validation": (1,)}
PUSH_DISTANCE = 0.135  # how far the expert pushes a block (mowm.sim.expert.Expert.push)
PUSH_X_LIMIT = 0.40    # |x| of a push goal beyond this: the block would end at the desk's edge

Sink = Callable[[int, dict[str, np.ndarray]], None]


@dataclass(frozen=True, order=True)
class Job:
    """One recorded episode: ``split`` / ``scene`` / episode index ``ep``."""

    split: str
    scene: str
    ep: int

    @property
    def name(self) -> str:
        """Folder name of the job in the staging directory."""
        return f"{self.split}_{self.scene}_{self.ep}"

    def seed_seq(self, seed: int) -> list[int]:
        """Entropy of the job's generator: ``[seed, scene_id, ep]`` (+ split tag)."""
        return [int(seed), SCENE_IDS[self.scene], int(self.ep), *SPLIT_TAGS[self.split]]


@dataclass(frozen=True)
class EpisodeConfig:
    """Everything that determines an episode's content (its fingerprint for resuming)."""

    seed: int = 0
    tasks_per_episode: int = 16
    max_task_steps: int = 360
    image_size: int = 64
    gripper_camera: bool = False
    gripper_image_size: int = 64
    robot_visual: str = "collision"
    action_noise: float = 0.0  # DART: std of the noise on the executed arm action (not the label)
    oracle: str = "calvin"  # sim.oracle: which subtasks count as solved (mowm.sim.tasks)

    def fingerprint(self) -> dict[str, Any]:
        """A JSON-able dict; a staged job is reused only when its fingerprint matches (the
        options and the source of the simulator, the expert and this module)."""
        return {**asdict(self), "code": CODE_VERSION}

    def env_config(self, render: bool = True) -> EnvConfig:
        """The env options of the recorded episodes."""
        return EnvConfig(image_size=self.image_size, gripper_camera=self.gripper_camera,
                         gripper_image_size=self.gripper_image_size,
                         robot_visual=self.robot_visual, render=render)


CODE_VERSION = sources_digest(["sim/*.py", Path(__file__).resolve()])
"""The sources' digest when this process imported them (part of a job's fingerprint)."""


def _block_name(task: str) -> str | None:
    for colour in ("red", "blue", "pink"):
        if f"_{colour}_block" in task:
            return f"block_{colour}"
    return None


def well_posed(env: PlayTableEnv, task: str) -> bool:
    """Geometric sanity check of a symbolically feasible task (the expert would be ill-posed
    otherwise): no push whose goal would lie near the desk's edge (|x| beyond 0.40 m: a
    block beyond |x| = 0.265 m is not pushed outwards)."""
    if task.startswith("push_") and not task.startswith("push_into"):
        name = _block_name(task)
        x = env.pb.getBasePositionAndOrientation(env.blocks[name])[0][0]
        sign = 1.0 if task.endswith("right") else -1.0
        return abs(x + sign * PUSH_DISTANCE) <= PUSH_X_LIMIT
    return True


def choose_options(env: PlayTableEnv, state: dict[str, Any]) -> list[str]:
    """Feasible, well-posed tasks of ``state``, preferring those that do not lead into a
    symbolic dead end (e.g. lifting a block while the open slider half is taken and the
    drawer is closed)."""
    posed = [t for t in feasible_tasks(state) if well_posed(env, t)]
    alive = [t for t in posed if feasible_tasks(next_states(state, t)[0])]
    return alive or posed


def put_down(env: PlayTableEnv) -> Any:
    """Plan that sets a held block down on a free desk spot (unannotated play), or None."""
    expert = Expert(env)
    name = expert.held_block()
    if name is None:
        return None
    return expert.place_held(expert.free_spot(name), 0.0, None)


def clean_action(action: np.ndarray) -> np.ndarray:
    """The relative action as recorded: clipped to [-1, 1], gripper exactly +1 / -1."""
    a = np.clip(np.asarray(action, dtype=np.float64).reshape(7), -1.0, 1.0)
    a[6] = 1.0 if a[6] > 0 else -1.0
    return a


def frame_arrays(obs: dict, rel: np.ndarray, absolute: np.ndarray) -> dict[str, np.ndarray]:
    """The CALVIN frame of one step."""
    out = {"actions": np.asarray(absolute, dtype=np.float64),
           "rel_actions": np.asarray(rel, dtype=np.float64),
           "robot_obs": np.asarray(obs["robot_obs"], dtype=np.float64),
           "scene_obs": np.asarray(obs["scene_obs"], dtype=np.float64)}
    for key, img in obs["rgb_obs"].items():
        out[key] = np.asarray(img, dtype=np.uint8)
    return out


def run_episode(job: Job, cfg: EpisodeConfig, sink: Sink | None = None,
                render: bool = True, progress: Callable[[int], None] | None = None
                ) -> dict[str, Any]:
    """Play one episode; ``sink(i, frame)`` receives every frame.

    Returns ``{"length": frames, "initial_state": ..., "tasks": [{"task", "start", "end",
    "success", "ann", ...}]}`` (``end``/``ann`` are None for a failed task).
    """
    rng = np.random.default_rng(job.seed_seq(cfg.seed))
    env = PlayTableEnv(job.scene, cfg.env_config(render), seed=int(rng.integers(2**31)))
    oracle = Tasks(oracle=cfg.oracle)
    try:
        states = valid_initial_states()
        initial = states[int(rng.integers(len(states)))]
        obs = rendered(env.reset(scene_obs=scene_obs_for_state(initial, env.layout, rng)))
        frame = 0
        log: list[dict[str, Any]] = []

        def record(rel: np.ndarray, noisy: bool = False) -> dict:
            nonlocal frame, obs
            executed = rel
            if noisy and cfg.action_noise > 0:  # DART: the label stays the expert's action
                executed = rel.copy()
                executed[:6] = np.clip(rel[:6] + rng.normal(0.0, cfg.action_noise, 6), -1, 1)
            new_obs, _, _, info = env.step(executed)
            if sink is not None:
                sink(frame, frame_arrays(obs, rel, env.last_abs_action))
            frame += 1
            obs = rendered(new_obs)
            if progress is not None:
                progress(1)
            return info

        for _ in range(cfg.tasks_per_episode):
            state = symbolic_state(env)
            options = choose_options(env, state)
            if not options:  # a dead end: set a held block down (unannotated), or stop
                recover = put_down(env)
                start = frame
                for action in recover or ():
                    record(clean_action(action))
                    if frame - start >= cfg.max_task_steps:
                        break
                log.append({"task": None, "start": start, "end": None, "success": False,
                            "steps": frame - start, "ann": None, "state": state})
                if recover is None:
                    break
                continue
            task = options[int(rng.integers(len(options)))]
            start, start_info, end = frame, env.get_info(), None
            plan = Expert(env).plan(task)
            for _ in range(cfg.max_task_steps):
                try:
                    action = next(plan)
                except StopIteration:
                    break
                info = record(clean_action(action), noisy=True)
                if oracle.get_task_info_for_set(start_info, info, {task}):
                    end = frame
                    break
            plan.close()
            ann = None
            if end is not None:
                ann = train_annotation(task, rng) if job.split == "training" \
                    else eval_annotation(task)
            log.append({"task": task, "start": start, "end": end, "success": end is not None,
                        "steps": frame - start, "ann": ann})
        hold = np.zeros(7)
        hold[6] = float(env.robot.gripper_action)
        record(hold)  # the last observation, with a "hold still" action
        return {"length": frame, "initial_state": initial, "tasks": log}
    finally:
        env.close()


def record_job(job: Job, cfg: EpisodeConfig, out_dir: Path,
               progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Record ``job`` as job-local CALVIN frames ``episode_%07d.npz`` (0..length-1) in
    ``out_dir``; returns :func:`run_episode`'s record."""
    out_dir.mkdir(parents=True, exist_ok=True)
    writer = CalvinWriter(out_dir)
    return run_episode(job, cfg, lambda i, f: writer.write_frame(i, **f), progress=progress)


def lang_windows(tasks: list[dict[str, Any]], offset: int,
                 ann_window: int) -> list[tuple[int, int, str, str]]:
    """``(start, end, task, ann)`` of the successful tasks, in global frame ids: the window is
    ``[max(task start, end - ann_window + 1), end]``."""
    out = []
    for t in tasks:
        if t.get("success"):
            end = t["end"] + offset
            start = max(t["start"] + offset, end - ann_window + 1)
            out.append((start, end, t["task"], t["ann"]))
    return out


def mean_task_steps(records: list[dict[str, Any]], default: float = 150.0) -> float:
    """Mean frames per attempted task in ``records`` (for progress estimates)."""
    steps = [t.get("steps", 0) for r in records for t in r["tasks"] if t["task"]]
    return float(np.mean(steps)) if steps else default


__all__ = ["EpisodeConfig", "Job", "clean_action", "lang_windows", "record_job",
           "run_episode", "well_posed"]
