"""``mowm generate-sim-data``: play data of the scripted expert in CALVIN's on-disk format.

``training/`` holds the episodes of ``data.train_scenes``, ``validation/`` those of
``data.val_scenes`` (scene D never gives training data). Each job (split, scene, episode; see
:mod:`mowm.data.play`) records its frames into ``<root>.staging/<split>_<scene>_<ep>/`` and
writes ``DONE.json`` (episode length, tasks, annotations, config fingerprint) when finished.
The dataset is then assembled in a fixed job order, frames hard-linked to global CALVIN ids,
inside :func:`~mowm.data.calvin.atomic_dir`, so ``root`` appears complete or not at all; the
staging folder is removed last. A killed run resumes: finished jobs with a matching
fingerprint are reused, unfinished ones are redone. A complete ``root`` is never touched; an
incomplete one that this command did not write is refused.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import multiprocessing as mp
import os
import shutil
import sys
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from mowm.config import Params
from mowm.data.calvin import (
    SPLITS,
    CalvinWriter,
    DatasetError,
    atomic_dir,
    frame_name,
    is_complete,
)
from mowm.data.play import EpisodeConfig, Job, lang_windows, mean_task_steps, record_job
from mowm.io import remove_stale

DONE_FILE = "DONE.json"
STAGING_MARK = "STAGING.json"
ROOT_MARK = "mowm_generate.json"
HELDOUT_SCENE = "D"
PROGRESS_EVERY = 20  # frames between progress messages of a worker

_QUEUE: Any = None  # the progress queue of a worker process


# ------------------------------------------------------------------------------- planning
def plan_jobs(params: Params) -> list[Job]:
    """All jobs in assembly order: training scenes then validation scenes, episodes ascending."""
    d = params.data
    if HELDOUT_SCENE in d.train_scenes:
        raise ValueError(f"data.train_scenes {list(d.train_scenes)}: scene {HELDOUT_SCENE} is "
                         "held out and never gives training data")
    jobs = [Job("training", s, e) for s in dict.fromkeys(d.train_scenes)
            for e in range(d.episodes_per_scene)]
    jobs += [Job("validation", s, e) for s in dict.fromkeys(d.val_scenes)
             for e in range(d.val_episodes_per_scene)]
    return jobs


def episode_config(params: Params) -> EpisodeConfig:
    """The episode options of ``params`` (seed, tasks per episode, rendering)."""
    s = params.sim
    return EpisodeConfig(seed=params.base.seed, tasks_per_episode=params.data.tasks_per_episode,
                         image_size=s.image_size, gripper_camera=s.gripper_camera,
                         gripper_image_size=s.gripper_image_size, robot_visual=s.robot_visual,
                         action_noise=params.data.action_noise, oracle=s.oracle)


# -------------------------------------------------------------------------------- staging
def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _write_json(path: Path, data: Any) -> None:
    """Write JSON atomically (temp file + ``os.replace``)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1, default=_jsonable))
    os.replace(tmp, path)


def load_done(job_dir: Path, job: Job, cfg: EpisodeConfig) -> dict[str, Any] | None:
    """The record of a finished staged job, or None if it must be (re)done."""
    try:
        rec = json.loads((job_dir / DONE_FILE).read_text())
    except (OSError, ValueError):
        return None
    if rec.get("job") != asdict(job) or rec.get("fingerprint") != cfg.fingerprint():
        return None
    n = rec.get("length")
    if not isinstance(n, int) or n < 1:
        return None
    if not all((job_dir / frame_name(i)).is_file() for i in range(n)):
        return None
    return rec


def _init_worker(queue: Any) -> None:
    global _QUEUE
    _QUEUE = queue


def run_job(index: int, job: Job, cfg: EpisodeConfig, job_dir: str,
            progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Record one job into ``job_dir`` (cleared first) and mark it done; returns its record.

    Progress goes to ``progress(index, frames)`` or, in a worker, to the pool's queue."""
    path = Path(job_dir)
    if path.exists():
        shutil.rmtree(path)
    pending = 0

    def tick(n: int) -> None:
        nonlocal pending
        pending += n
        if pending >= PROGRESS_EVERY:
            flush()

    def flush() -> None:
        nonlocal pending
        if pending:
            if progress is not None:
                progress(index, pending)
            elif _QUEUE is not None:
                _QUEUE.put((index, pending))
            pending = 0

    rec = record_job(job, cfg, path, progress=tick)
    flush()
    rec = {"job": asdict(job), "fingerprint": cfg.fingerprint(), **rec}
    _write_json(path / DONE_FILE, rec)
    return rec


def _open_staging(staging: Path, root: Path) -> Any:
    """Create or check the staging folder; returns its held lock file."""
    if staging.exists():
        if not (staging / STAGING_MARK).is_file():
            raise DatasetError(staging, "exists but is not a staging folder of "
                                        "`mowm generate-sim-data`; move it away")
    else:
        staging.mkdir(parents=True)
        _write_json(staging / STAGING_MARK, {"root": str(root)})
    lock = (staging / ".lock").open("w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        raise DatasetError(staging, "another `mowm generate-sim-data` is using it") from None
    return lock


def _link(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def assemble(root: Path, staging: Path, jobs: list[Job], records: dict[Job, dict[str, Any]],
             ann_window: int, overwrite: bool, meta: dict[str, Any]) -> None:
    """Build the dataset from the staged jobs (global frame ids in job order), atomically."""
    from mowm.encoders.text import EMB_DIM, embed_sentences

    layout = []
    with atomic_dir(root, overwrite=overwrite) as tmp:
        for split in SPLITS:
            idx, eps, scenes, windows = 0, [], {}, []
            with CalvinWriter(tmp / split) as writer:
                for job in (j for j in jobs if j.split == split):
                    rec, src = records[job], staging / job.name
                    n = rec["length"]
                    for i in range(n):
                        _link(src / frame_name(i), writer.path / frame_name(idx + i))
                    eps.append([idx, idx + n - 1])
                    key = f"calvin_scene_{job.scene}"
                    scenes[key] = [scenes.get(key, [idx])[0], idx + n - 1]
                    windows += lang_windows(rec["tasks"], idx, ann_window)
                    layout.append({"job": asdict(job), "start": idx, "length": n,
                                   "tasks": rec["tasks"]})
                    idx += n
                emb = embed_sentences([w[3] for w in windows]).reshape(-1, 1, EMB_DIM)
                lang = {"info": {"episodes": [], "indx": [(s, e) for s, e, _, _ in windows]},
                        "language": {"ann": [w[3] for w in windows],
                                     "task": [w[2] for w in windows], "emb": emb}}
                writer.commit(np.array(eps, dtype=np.int64), scenes, lang)
        _write_json(tmp / ROOT_MARK, {**meta, "jobs": layout})


# ------------------------------------------------------------------------------- running
def _run_jobs(todo: list[tuple[int, Job]], cfg: EpisodeConfig, staging: Path, workers: int,
              records: dict[Job, dict[str, Any]], bar: tqdm, estimate: float) -> None:
    """Run the ``todo`` jobs (in this process if one worker, else a 'spawn' pool)."""
    progress = {i: 0 for i, _ in todo}

    def update(i: int, n: int) -> None:
        if i in progress:  # a late message of a finished job only moves the bar
            progress[i] += n
        bar.update(n)

    def retotal() -> None:
        done = [r["length"] for r in records.values()]
        est = float(np.mean(done)) if done else estimate
        bar.total = int(sum(done) + sum(max(est, p) for p in progress.values()))
        bar.refresh()

    if workers <= 1 or len(todo) <= 1:
        for i, job in todo:
            records[job] = run_job(i, job, cfg, str(staging / job.name), progress=update)
            del progress[i]
            retotal()
        return
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    with ProcessPoolExecutor(min(workers, len(todo)), mp_context=ctx,
                             initializer=_init_worker, initargs=(queue,)) as ex:
        futures = {ex.submit(run_job, i, job, cfg, str(staging / job.name)): (i, job)
                   for i, job in todo}
        pending = set(futures)
        try:
            while pending:
                finished, pending = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
                while not queue.empty():
                    update(*queue.get())
                for f in finished:
                    i, job = futures[f]
                    records[job] = f.result()
                    del progress[i]
                    retotal()
        except BaseException:
            ex.shutdown(wait=True, cancel_futures=True)
            raise
        while not queue.empty():
            queue.get()


def _summary(jobs: list[Job], records: dict[Job, dict[str, Any]]) -> dict[str, Any]:
    frames: Counter[str] = Counter()
    scenes: dict[str, dict[str, int]] = {}
    per_task: dict[str, dict[str, int]] = {}
    for job in jobs:
        rec = records[job]
        frames[job.split] += rec["length"]
        sc = scenes.setdefault(job.scene, {"attempted": 0, "succeeded": 0})
        for t in rec["tasks"]:
            if t["task"] is None:
                continue
            pt = per_task.setdefault(t["task"], {"attempted": 0, "succeeded": 0})
            for d in (sc, pt):
                d["attempted"] += 1
                d["succeeded"] += int(bool(t["success"]))
    return {"frames": {s: frames[s] for s in SPLITS}, "tasks": scenes,
            "per_task": dict(sorted(per_task.items()))}


def generate(params: Params, root: str | os.PathLike[str] | None = None,
             workers: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Generate the play dataset of ``params`` at ``root`` (default ``params.data.root``).

    Returns ``{"root", "skipped", "frames": {split: n}, "tasks": {scene: {"attempted",
    "succeeded"}}, "per_task": {...}, "jobs_run", "jobs_reused", "seconds", "fps"}``.
    """
    root = Path(root if root is not None else params.data.root)
    staging = root.with_name(root.name + ".staging")
    if is_complete(root):
        print(f"generate-sim-data: {root} is already a complete dataset; left untouched")
        if (staging / STAGING_MARK).is_file():
            shutil.rmtree(staging)
        return {"root": str(root), "skipped": True}
    overwrite = False
    if os.path.lexists(root) and (not root.is_dir() or any(root.iterdir())):
        if not (root / ROOT_MARK).is_file():
            raise DatasetError(root, "exists but is not a complete dataset and was not written "
                                     "by `mowm generate-sim-data`; move or remove it, or set "
                                     "another data.root")
        print(f"generate-sim-data: {root} is an incomplete dataset of ours; it will be replaced")
        overwrite = True
    jobs = plan_jobs(params)
    cfg = episode_config(params)
    workers = int(workers if workers is not None else params.data.workers)
    remove_stale(root)  # temp dirs of killed assemblies (dead pids), with a message
    lock = _open_staging(staging, root)
    try:
        records = {j: r for j in jobs if (r := load_done(staging / j.name, j, cfg)) is not None}
        todo = [(i, j) for i, j in enumerate(jobs) if j not in records]
        estimate = cfg.tasks_per_episode * mean_task_steps(list(records.values())) + 1
        t0 = time.time()
        with tqdm(total=int(len(todo) * estimate), unit="frame", disable=not progress,
                  desc=f"generate-sim-data {root.name}", file=sys.stderr) as bar:
            _run_jobs(todo, cfg, staging, workers, records, bar, estimate)
        seconds = time.time() - t0
        new_frames = sum(records[j]["length"] for _, j in todo)
        summary = {"root": str(root), "skipped": False, **_summary(jobs, records),
                   "jobs_run": len(todo), "jobs_reused": len(jobs) - len(todo),
                   "new_frames": new_frames, "seconds": round(seconds, 2),
                   "fps": round(new_frames / seconds, 1) if todo and seconds > 0 else None}
        meta = {"fingerprint": cfg.fingerprint(), "ann_window": params.data.ann_window,
                "summary": summary}
        assemble(root, staging, jobs, records, params.data.ann_window, overwrite, meta)
        shutil.rmtree(staging)
    finally:
        lock.close()
    print(format_summary(summary))
    return summary


def format_summary(s: dict[str, Any]) -> str:
    """The final one-line report of a run."""
    frames = ", ".join(f"{k} {v} frames" for k, v in s["frames"].items())
    tasks = ", ".join(f"{sc} {d['succeeded']}/{d['attempted']}" for sc, d in s["tasks"].items())
    fps = f"{s['fps']} frames/s" if s["fps"] is not None else "no new frames"
    return (f"generate-sim-data: {s['root']}: {frames}; tasks succeeded/attempted {tasks}; "
            f"{fps} ({s['jobs_run']} jobs run, {s['jobs_reused']} reused, {s['seconds']} s)")


# ----------------------------------------------------------------------------------- CLI
def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``generate-sim-data`` subcommand."""
    from mowm.cli import add_generate_parser

    add_generate_parser(subparsers, "generate-sim-data", "expert play data in CALVIN's format",
                        "data", generate)


__all__ = ["assemble", "episode_config", "generate", "load_done", "plan_jobs", "register",
           "run_job"]
