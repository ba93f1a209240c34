"""``mowm eval-tasks``: single-task success of a policy, every task from fresh valid states.

For every task (the 34, or ``eval_tasks.tasks``), ``eval_tasks.starts`` starts, start ``k`` of
task ``i`` on scene ``scenes[(i * starts + k) % len(scenes)]`` (``eval_tasks.scenes``: with one
start the tasks take the seen scenes in turn, with ``len(scenes)`` starts every task meets every
scene). A start is a random valid initial state of CALVIN's symbolic model among those that need
the fewest set-up tasks (:func:`mowm.sim.report.setup_chain`), placed physically with its own
generator (``default_rng([base.seed, scene, task, k])``, so no training episode started there and
the start does not depend on the worker), the set-up tasks run by the scripted expert (a start
whose set-up fails is redrawn, at most ``MAX_SETUP_TRIES`` times), then the policy gets the
task's evaluation instruction (``eval_tasks.phrase: train``: a training phrase of the task,
a diagnostic without language generalisation) for up to ``eval_tasks.ep_len`` steps, judged by
the oracle (CALVIN's subtask rollout, :func:`mowm.eval.worker.rollout`). It is the finest
signal of what a policy learned: a chain stops at its first failure, a task start does not.

With ``eval_tasks.batch`` > 1 a worker holds that many envs and runs fixed blocks of that many
consecutive starts in lockstep, the planner sampling their chunks as one batch
(:mod:`mowm.eval.lockstep`; the set-ups run one after the other first).
Every finished start is appended to ``<out>/results.jsonl`` (resumable, as ``mowm eval``);
``<out>/results.json`` holds the success rate per task (pooled over the scenes), per scene and
over all starts (``task_success``, the mean of the per-task rates).
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import time
from collections.abc import Generator, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from mowm.config import Params
from mowm.eval.lockstep import Request, blocks, run_lockstep, run_serial
from mowm.eval.results import ResultsLog, atomic_write_json
from mowm.eval.worker import worker_threads
from mowm.sim.language import EVAL_ANNOTATIONS, TRAIN_ANNOTATIONS
from mowm.sim.task_specs import TASK_NAMES

MAX_SETUP_TRIES = 5
SCENE_IDS = {"A": 0, "B": 1, "C": 2, "D": 3}

Job = tuple[int, str, str, int]  # index, scene, task, start k


def task_jobs(scenes: Sequence[str], starts: int,
              tasks: Sequence[str] | None = None) -> list[Job]:
    """Every (index, scene, task, start k), the scenes taken in turn; ordered by scene, so a
    worker mostly keeps its env."""
    names = list(tasks or TASK_NAMES)
    jobs = [(scenes[(i * starts + k) % len(scenes)], t, k) for i, t in enumerate(names)
            for k in range(starts)]
    jobs.sort(key=lambda j: scenes.index(j[0]))
    return [(i, *j) for i, j in enumerate(jobs)]


class TaskRunner:
    """``eval_tasks.batch`` slots, each an env (of the scene its start needs) with the policy on
    it (views of one planner where it offers them), the expert for set-ups; runs one start, or
    a block of starts in lockstep (:mod:`mowm.eval.lockstep`)."""

    def __init__(self, params: Params, policy: str, ep_len: int, seed: int) -> None:
        from mowm.eval.policy import load_policies

        load_policies()
        self.params, self.policy_name, self.ep_len, self.seed = params, policy, ep_len, seed
        self.slots: list[tuple[str, Any, Any] | None] = [None] * params.eval_tasks.batch
        self._planner: Any = None  # the first policy: later envs get views of it
        self._pools: dict[tuple[str, str], list] = {}
        self._cached: set[str] | None = None  # instructions of the text cache

    def _open(self, slot: int, scene: str) -> tuple[Any, Any]:
        """Slot ``slot``'s env and policy on ``scene`` (a new env when it held another)."""
        from mowm.eval.policy import POLICIES, factory_needs_images
        from mowm.eval.worker import make_env

        held = self.slots[slot]
        if held is not None and held[0] == scene:
            return held[1], held[2]
        if held is not None:
            held[1].close()
        factory = POLICIES.get(self.policy_name)
        env = make_env(self.params, scene, factory_needs_images(factory))
        if self._planner is not None and hasattr(self._planner, "view"):
            policy = self._planner.view(env)
        else:
            policy = factory(env, self.params)
            self._planner = self._planner or policy
        self.slots[slot] = (scene, env, policy)
        return env, policy

    def _pool(self, scene: str, task: str) -> list:
        from mowm.sim.report import setup_chain
        from mowm.sim.sequences import valid_initial_states

        key = (scene, task)
        if key not in self._pools:
            chains = [(s, setup_chain(s, task)) for s in valid_initial_states()]
            shortest = min(len(c) for _, c in chains if c is not None)
            self._pools[key] = [(s, c) for s, c in chains if c is not None and len(c) == shortest]
        return self._pools[key]

    def _phrase(self, task: str) -> str:
        """The task's evaluation phrase, or with ``eval_tasks.phrase: train`` its first
        training phrase that the text cache holds (the training data's; the first of all
        without a text cache, e.g. for the expert)."""
        if self.params.eval_tasks.phrase != "train":
            return EVAL_ANNOTATIONS[task]
        if self._cached is None:
            from mowm.encoders.text import load_text_embeddings
            from mowm.paths import text_file

            f = text_file(self.params)
            self._cached = set(load_text_embeddings(f).sentences) if Path(f).is_file() \
                else set()
        return next((s for s in TRAIN_ANNOTATIONS[task] if s in self._cached),
                    TRAIN_ANNOTATIONS[task][0])

    def start_steps(self, env: Any, index: int, scene: str, task: str, k: int
                    ) -> Generator[Request, np.ndarray, dict[str, Any]]:
        """One start of ``task`` on ``scene`` in ``env`` as a coroutine (the set-up runs before
        its first request); returns the record for ``results.jsonl``."""
        from mowm.eval.worker import subtask_steps
        from mowm.sim.expert import Expert
        from mowm.sim.report import run_task
        from mowm.sim.states import scene_obs_for_state
        from mowm.sim.tasks import Tasks

        t0 = time.perf_counter()
        oracle = Tasks(oracle=self.params.sim.oracle)
        pool = self._pool(scene, task)
        rng = np.random.default_rng([self.seed, SCENE_IDS[scene], TASK_NAMES.index(task), k])
        for attempt in range(MAX_SETUP_TRIES):  # noqa: B007 (recorded below)
            state, chain = pool[int(rng.integers(len(pool)))]
            obs = env.reset(scene_obs=scene_obs_for_state(state, env.layout, rng))
            expert = Expert(env)
            if all(run_task(env, expert, oracle, t, self.ep_len)[0] for t in chain):
                break
        else:
            return {"index": index, "scene": scene, "task": task, "start": k, "setup": chain,
                    "tasks": [task], "successes": [], "completed": 0, "steps": [],
                    "setup_failed": True, "seconds": round(time.perf_counter() - t0, 3)}
        obs = env.get_obs()
        phrase = self._phrase(task)
        ok, n, _ = yield from subtask_steps(env, task, obs, self.ep_len, oracle,
                                            instruction=phrase)
        return {"index": index, "scene": scene, "task": task, "start": k, "phrase": phrase,
                "initial_state": dict(state), "setup": list(chain), "setup_tries": attempt + 1,
                "tasks": [task], "successes": [ok], "completed": int(ok), "steps": [n],
                "seconds": round(time.perf_counter() - t0, 3)}

    def run(self, index: int, scene: str, task: str, k: int) -> dict[str, Any]:
        """One start of ``task`` on ``scene``; the record for ``results.jsonl``."""
        env, policy = self._open(0, scene)
        return run_serial(self.start_steps(env, index, scene, task, k), policy)

    def run_block(self, block: Sequence[Job]) -> list[dict[str, Any]]:
        """Up to ``eval_tasks.batch`` starts together, one slot each; their records."""
        if len(block) > len(self.slots):
            raise ValueError(f"a block of {len(block)} starts for {len(self.slots)} slots")
        if len(block) == 1:
            return [self.run(*block[0])]
        opened = [self._open(i, job[1]) for i, job in enumerate(block)]
        return run_lockstep([self.start_steps(env, *job)
                             for (env, _), job in zip(opened, block, strict=True)],
                            [policy for _, policy in opened])

    def close(self) -> None:
        for held in self.slots:
            if held is not None:
                held[1].close()
        self.slots = [None] * len(self.slots)
        self._planner = None


_RUNNER: TaskRunner | None = None


def _init(params: Params, policy: str, ep_len: int, seed: int, threads: int) -> None:
    global _RUNNER
    import torch

    torch.set_num_threads(threads)
    _RUNNER = TaskRunner(params, policy, ep_len, seed)


def _run(block: Sequence[Job]) -> list[dict[str, Any]]:
    assert _RUNNER is not None, "_run called in a process without _init"
    return _RUNNER.run_block(block)


def _records(params: Params, policy: str, ep_len: int, seed: int, todo: Sequence[list[Job]],
             workers: int) -> Iterator[dict[str, Any]]:
    if workers <= 1:
        runner = TaskRunner(params, policy, ep_len, seed)
        try:
            for block in todo:
                yield from runner.run_block(block)
        finally:
            runner.close()
        return
    threads = worker_threads(workers)
    # jobs are ordered by scene, so each worker mostly keeps its envs
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init,
                             initargs=(params, policy, ep_len, seed, threads)) as ex:
        futures = [ex.submit(_run, block) for block in todo]
        for fut in as_completed(futures):
            yield from fut.result()


def summarize_tasks(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success per task (over scenes), per scene, ``task_success`` (mean of the task rates)."""
    done = [r for r in records if r["successes"]]
    per_task: dict[str, dict[str, Any]] = {}
    per_scene: dict[str, dict[str, Any]] = {}
    for r in done:
        for table, key in ((per_task, r["task"]), (per_scene, r["scene"])):
            e = table.setdefault(key, {"starts": 0, "successes": 0})
            e["starts"] += 1
            e["successes"] += int(r["successes"][0])
    for table in (per_task, per_scene):
        for e in table.values():
            e["rate"] = e["successes"] / e["starts"]
    rates = [e["rate"] for e in per_task.values()]
    return {"starts": len(done), "setup_failed": len(records) - len(done),
            "task_success": float(np.mean(rates)) if rates else 0.0,
            "per_task": dict(sorted(per_task.items())),
            "per_scene": dict(sorted(per_scene.items()))}


def evaluate_tasks(params: Params, policy: str, out: str | Path, *,
                   progress: bool = True) -> dict[str, Any]:
    """Run (or resume) every start into ``<out>``; returns the summary it writes."""
    from mowm.eval.policy import POLICIES, factory_identity, load_policies
    from mowm.provenance import machine, sources_digest

    cfg = params.eval_tasks
    out = Path(out)
    load_policies()
    factory = POLICIES.get(policy)
    policy_file = sys.modules[factory.__module__].__file__
    code = sources_digest(["sim/*.py", "eval/*.py", *([policy_file] if policy_file else [])])
    header = {"policy": policy, "scene": ",".join(cfg.scenes),
              "sequences": f"{','.join(cfg.tasks or ('all',))} x {cfg.starts} starts, "
                           f"seed {params.base.seed}"
                           + (", training phrases" if cfg.phrase == "train" else ""),
              "ep_len": cfg.ep_len, "chain_length": 1, "code": code,
              "oracle": params.sim.oracle}
    identity = factory_identity(factory, params)
    if identity is not None:
        header["model"] = identity
    if cfg.batch > 1:  # a start's outcome depends on the block it is batched with
        header["batch"] = cfg.batch
    jobs = task_jobs(cfg.scenes, cfg.starts, cfg.tasks)
    t0 = time.perf_counter()
    with ResultsLog(out / "results.jsonl", header) as log:
        todo = [j for j in jobs if j[0] not in log.chains]
        # fixed blocks of eval_tasks.batch starts; one with a start missing runs whole again
        # (each start meets the batch it would have met), only the missing are appended
        todo_blocks = [b for b in blocks(jobs, cfg.batch)
                       if any(j[0] not in log.chains for j in b)]
        n_workers = min(cfg.workers, max(len(todo_blocks), 1))
        bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), unit="start",
                   desc=f"eval-tasks {policy}", disable=not progress, file=sys.stderr)
        try:
            for rec in _records(params, policy, cfg.ep_len, params.base.seed, todo_blocks,
                                n_workers):
                if rec["index"] in log.chains:
                    continue  # a finished start of a block that ran again
                log.append(rec)
                bar.update(1)
        finally:
            bar.close()
        records = [log.chains[i] for i in sorted(log.chains)]
    summary = summarize_tasks(records)
    summary.update(policy=policy, scenes=list(cfg.scenes), starts_per_task=cfg.starts,
                   workers=cfg.workers, worker_threads=worker_threads(n_workers),
                   ep_len=cfg.ep_len, seed=params.base.seed, phrase=cfg.phrase,
                   elapsed_s=round(time.perf_counter() - t0, 2), machine=machine())
    atomic_write_json(out / "results.json", summary)
    return summary


def run(args: argparse.Namespace, params: Params) -> int:
    """Entry point of ``mowm eval-tasks``."""
    from mowm.paths import POLICY_PREFIX, eval_tasks_dir

    policy = args.policy or f"{POLICY_PREFIX}{args.variant}"
    out = Path(args.out) if args.out else eval_tasks_dir(params, policy)
    s = evaluate_tasks(params, policy, out, progress=not args.no_progress)
    for task, e in s["per_task"].items():
        print(f"{task:<28} {e['successes']:>3}/{e['starts']:<3} {e['rate']:.2f}")
    print(f"{policy}: task success {s['task_success']:.3f} over {s['starts']} starts on "
          f"{','.join(s['scenes'])} ({s['setup_failed']} set-ups failed) in "
          f"{s['elapsed_s']:.0f}s -> {out / 'results.json'}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``mowm eval-tasks``."""
    from mowm.cli import add_params_arg

    p = subparsers.add_parser("eval-tasks", help="single-task success of a policy",
                              description=__doc__.splitlines()[0])
    add_params_arg(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--variant", help="a trained fusion variant (policy mowm_<variant>)")
    g.add_argument("--policy", help="a registered policy name, e.g. expert")
    p.add_argument("--out", default=None,
                   help="output folder (default: results/eval_tasks/<policy>; "
                        "results/<profile>/eval_tasks/... for other profiles)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
