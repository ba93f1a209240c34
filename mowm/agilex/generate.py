"""``mowm generate-agilex-data``: expert episodes of the dual-arm table in AgileX's HDF5 layout.

Per split (``training``: ``agilex.episodes_per_task``, ``validation``:
``agilex.val_episodes_per_task``) and task of ``agilex.tasks`` the scripted expert
(:mod:`.expert`) records episodes from scenes drawn from ``[base.seed, split, task, episode,
try]``; an episode whose oracle says it failed is drawn again (up to ``agilex.max_tries``) and
counted, so every written episode is a demonstration, as the paper's 600 are. Files are named
``episode_<n>.hdf5`` (tasks interleaved) with the task text and name as root attributes, and are
exactly what :mod:`mowm.data.agilex` reads (``data.format: agilex``).

Episodes go to ``<root>.staging/`` one file at a time (each written atomically), so a killed run
resumes where it stopped; the finished staging directory is renamed to ``<root>``. A complete
root of the same settings is left untouched; a root that this command did not write is refused.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from dataclasses import asdict
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from mowm.config import AgilexConfig, Params
from mowm.data.safe_npy import DatasetError
from mowm.provenance import sources_digest

SPLITS = ("training", "validation")
SPLIT_TAGS = {"training": 0, "validation": 1}
MARK = ".mowm-agilex.json"  # in a root (and its staging) this command wrote: the fingerprint
_ENV: Any = None


def fingerprint(params: Params) -> dict[str, Any]:
    """What decides the episodes: the settings, the seed and the simulator's source."""
    fp = {"agilex": asdict(params.agilex), "seed": params.base.seed,
          "code": sources_digest(["agilex/*.py", "data/agilex.py"])}
    return json.loads(json.dumps(fp))  # as its JSON file reads back (tuples as lists)


def plan(cfg: AgilexConfig) -> list[tuple[str, int, str, int]]:
    """``(split, file number, task, episode of the task)`` of every episode to write."""
    jobs = []
    counts = {"training": cfg.episodes_per_task, "validation": cfg.val_episodes_per_task}
    for split, n in counts.items():
        for i in range(n):
            jobs += [(split, i * len(cfg.tasks) + t, task, i) for t, task in enumerate(cfg.tasks)]
    return jobs


def _init(cfg: AgilexConfig) -> None:
    global _ENV
    from mowm.agilex.env import DualArmConfig, DualArmEnv

    _ENV = DualArmEnv(DualArmConfig(image_size=cfg.image_size, robot_visual=cfg.robot_visual,
                                    control_hz=cfg.control_hz))


def _episode(args: tuple[Path, AgilexConfig, int, tuple[str, int, str, int]]) -> dict[str, Any]:
    from mowm.agilex.expert import record_episode
    from mowm.agilex.tasks import make_task
    from mowm.data.agilex import write_episode

    staging, cfg, seed, (split, number, task_name, i) = args
    path = staging / split / f"episode_{number}.hdf5"
    if path.is_file():  # written by an earlier, killed run of the same settings
        return {"task": task_name, "split": split, "tries": 0, "steps": 0, "reused": True}
    for k in range(cfg.max_tries):
        task = make_task(task_name)
        rng = np.random.default_rng([seed, SPLIT_TAGS[split], cfg.tasks.index(task_name), i, k])
        ep = record_episode(_ENV, task, rng)
        if ep["success"]:
            write_episode(path, qpos=ep["qpos"], action=ep["action"], images=ep["images"],
                          instruction=task.instruction, task=task.name)
            return {"task": task_name, "split": split, "tries": k + 1,
                    "steps": len(ep["action"]), "reused": False}
    raise RuntimeError(f"generate-agilex-data: the expert failed {task_name} {cfg.max_tries} "
                       f"times in a row ({split} episode {i}); see mowm.agilex.tasks")


def generate(params: Params, root: str | os.PathLike[str] | None = None,
             workers: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Write the episodes of ``params.agilex`` at ``root`` (default ``agilex.root``)."""
    cfg = params.agilex
    root = Path(root if root is not None else cfg.root)
    staging = root.with_name(root.name + ".staging")
    fp = fingerprint(params)
    if (root / MARK).is_file():
        if json.loads((root / MARK).read_text()) == fp:
            print(f"generate-agilex-data: {root} is complete for these settings; left untouched")
            return {"root": str(root), "skipped": True}
        raise DatasetError(root, "was written with other agilex settings or code; move it away "
                                 "or set another agilex.root (nothing is overwritten)")
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise DatasetError(root, "exists and was not written by `mowm generate-agilex-data`; "
                                 "move it away or set another agilex.root")
    if staging.is_dir() and (not (staging / MARK).is_file()
                             or json.loads((staging / MARK).read_text()) != fp):
        print(f"generate-agilex-data: {staging} is of other settings; starting it again",
              file=sys.stderr)
        shutil.rmtree(staging)
    for split in SPLITS:
        (staging / split).mkdir(parents=True, exist_ok=True)
    (staging / MARK).write_text(json.dumps(fp, sort_keys=True) + "\n")
    jobs = plan(cfg)
    workers = max(1, min(int(workers or cfg.workers), len(jobs)))
    t0 = time.time()
    done: list[dict[str, Any]] = []
    args = [(staging, cfg, params.base.seed, j) for j in jobs]
    with get_context("spawn").Pool(workers, initializer=_init, initargs=(cfg,)) as pool:
        for rec in tqdm(pool.imap_unordered(_episode, args), total=len(jobs), unit="episode",
                        disable=not progress, desc="generate-agilex-data", file=sys.stderr):
            done.append(rec)
    seconds = time.time() - t0
    if root.is_dir():
        root.rmdir()  # empty (checked above)
    os.replace(staging, root)
    new = [r for r in done if not r["reused"]]
    per_task = {t: {"episodes": sum(r["task"] == t for r in done),
                    "tries": sum(r["tries"] for r in new if r["task"] == t)} for t in cfg.tasks}
    steps = sum(r["steps"] for r in new)
    summary = {"root": str(root), "skipped": False, "episodes": len(done),
               "reused": len(done) - len(new), "per_task": per_task, "steps": steps,
               "seconds": round(seconds, 1),
               "steps_per_s": round(steps / seconds, 1) if new and seconds > 0 else None}
    tasks = ", ".join(f"{t} {d['episodes']} episodes ({d['tries']} tries)"
                      for t, d in per_task.items())
    print(f"generate-agilex-data: {root}: {tasks}; {steps} steps recorded in {seconds:.0f} s "
          f"({summary['steps_per_s']} steps/s, {summary['reused']} episodes reused)")
    return summary


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``generate-agilex-data`` subcommand."""
    from mowm.cli import add_generate_parser

    add_generate_parser(subparsers, "generate-agilex-data", "expert episodes of the dual-arm "
                        "table (AgileX HDF5 layout)", "agilex", generate)


__all__ = ["fingerprint", "generate", "plan", "register"]
