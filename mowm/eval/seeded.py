"""``mowm rollout-policy``: a trained policy's CALVIN-protocol rollouts over several seeds.

Two splits (``--split``): ``unseen`` is the paper's ABC->D, chains on ``eval.scene``; ``seen``
runs chains on the training scenes ``rollout.seen_scenes`` (the D->D analogue: the scenes are
seen, the initial states and chains are new: no training episode started from them), chain
``i`` of a seed's file on scene ``seen_scenes[i % len(seen_scenes)]``.

For every seed of ``rollout.seeds`` the evaluator (:func:`mowm.eval.rollout.evaluate`) runs
``rollout.num_sequences`` chains drawn with that seed as the sequences seed (so every variant
meets the same chains) and with the planner's sampler noise seeded by it, up to
``rollout.ep_len`` steps per subtask, into ``<out>/seed_<s>/`` (``seen``:
``<out>/seed_<s>/<scene>/``; each its own resumable ``results.jsonl``). ``<out>/results.json``
then pools all chains into CALVIN's metrics (sr1..sr5, avg len, per task) and adds the
per-seed rows and their spread::

    "seeds": [{"seed": 0, "num_sequences": 16, "sr1": ..., "avg_len": ...}, ...],
    "avg_len_seed_std": 0.12,   # std over the seeds' avg len (ddof 1)
    "avg_len_sem": 0.09,        # standard error of the pooled avg len over chains

Videos are recorded for the first ``rollout.videos`` chains of the first seed only.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from mowm.config import Params
from mowm.eval.chains import SEQUENCES_DIR
from mowm.eval.results import atomic_write_json, read_jsonl, summarize, summary_lines


def seed_params(params: Params, seed: int, first: bool) -> Params:
    """``params`` with ``eval`` set up for one rollout seed (chains, ep_len, videos)."""
    ro = params.rollout
    ev = dataclasses.replace(params.eval, sequences_seed=seed, num_sequences=ro.num_sequences,
                             ep_len=ro.ep_len, videos=ro.videos if first else 0)
    return dataclasses.replace(params, eval=ev)


def seed_dir(out: str | Path, seed: int) -> Path:
    """``<out>/seed_<seed>``."""
    return Path(out) / f"seed_{seed}"


SPLITS = ("unseen", "seen")


def split_scenes(params: Params, split: str) -> tuple[str, ...]:
    """The scenes of ``split``: (``eval.scene``,) or ``rollout.seen_scenes``."""
    if split not in SPLITS:
        raise ValueError(f"split {split!r} is not one of {SPLITS}")
    return (params.eval.scene,) if split == "unseen" else tuple(params.rollout.seen_scenes)


def scene_dirs(out: str | Path, seed: int, split: str, scenes: tuple[str, ...]
               ) -> dict[str, Path]:
    """Each scene's evaluation folder of one seed: ``seed_<s>`` (unseen), ``seed_<s>/<scene>``."""
    d = seed_dir(out, seed)
    return {scenes[0]: d} if split == "unseen" else {sc: d / sc for sc in scenes}


def _chains(path: Path) -> list[dict]:
    records, _ = read_jsonl(path)
    return [r for r in records if r.get("kind") == "chain"]


def seed_records(out: str | Path, seed: int, split: str, scenes: tuple[str, ...]) -> list[dict]:
    """The chain records of one seed (every scene of the split), by chain index."""
    recs = [r for d in scene_dirs(out, seed, split, scenes).values()
            for r in _chains(d / "results.jsonl")]
    return sorted(recs, key=lambda r: int(r["index"]))


def pool(params: Params, per_seed: dict[int, dict[str, Any]], out: Path,
         split: str = "unseen") -> dict[str, Any]:
    """The pooled summary of the seeds' ``results.jsonl`` files, with per-seed rows and spread."""
    ev, ro = params.eval, params.rollout
    scenes = split_scenes(params, split)
    records = [r for s in per_seed for r in seed_records(out, s, split, scenes)]
    summary = summarize(records, ev.chain_length)
    done = [r["completed"] for r in records]
    keys = ["num_sequences", *(f"sr{i}" for i in range(1, ev.chain_length + 1)), "avg_len"]
    rows = [{"seed": s, **{k: per_seed[s][k] for k in keys}} for s in per_seed]
    lens = [row["avg_len"] for row in rows]
    first = next(iter(per_seed.values()))
    summary.update(
        policy=first["policy"], scene=",".join(scenes), split=split, ep_len=ro.ep_len,
        chain_length=ev.chain_length, seeds=rows,
        avg_len_seed_std=round(statistics.stdev(lens), 4) if len(lens) > 1 else 0.0,
        avg_len_sem=(round(statistics.stdev(done) / math.sqrt(len(done)), 4)
                     if len(done) > 1 else 0.0),
        elapsed_s=round(sum(p["elapsed_s"] for p in per_seed.values()), 2),
        chain_seconds=round(sum(p["chain_seconds"] for p in per_seed.values()), 2),
        machine=first.get("machine"), worker_threads=first.get("worker_threads"))
    return summary


def evaluate_seeds(params: Params, policy: str, out: str | Path, *, split: str = "unseen",
                   sequences_dir: str | Path = SEQUENCES_DIR, progress: bool = True,
                   shard: tuple[int, int] | None = None) -> dict[str, Any] | None:
    """Evaluate ``policy`` once per seed of ``rollout.seeds`` on ``split``, then write the pooled
    summary to ``<out>/results.json`` and return it. Seeds already finished are resumed.
    ``shard`` ``(K, N)``: only every ``N``-th block (from ``K``) of all the seeds' and scenes'
    blocks, each evaluation's into its own shards folder (:mod:`mowm.eval.shards`); returns
    None and pools nothing (the run without ``shard`` merges them)."""
    from mowm.eval.lockstep import blocks
    from mowm.eval.rollout import evaluate

    out = Path(out)
    scenes = split_scenes(params, split)
    n = params.rollout.num_sequences
    t0 = time.perf_counter()
    per_seed: dict[int, dict[str, Any]] = {}
    offset = 0  # blocks before this evaluation's, over every seed and scene: shards balance
    for i, seed in enumerate(params.rollout.seeds):
        sp = seed_params(params, seed, i == 0)
        parts = []
        for j, (scene, d) in enumerate(scene_dirs(out, seed, split, scenes).items()):
            idx = range(j, n, len(scenes))
            if len(idx):
                parts.append(evaluate(sp, policy, scene=scene, out=d, indices=idx,
                                      sequences_dir=sequences_dir, progress=progress,
                                      shard=shard, shard_offset=offset))
                offset += len(blocks(list(idx), params.eval.batch))
        if shard is not None:
            continue
        recs = seed_records(out, seed, split, scenes)
        per_seed[seed] = {**summarize(recs, params.eval.chain_length), "policy": policy,
                          "scene": ",".join(scenes),
                          "elapsed_s": sum(p["elapsed_s"] for p in parts),
                          "chain_seconds": sum(p["chain_seconds"] for p in parts),
                          "machine": next((p["machine"] for p in parts if p.get("machine")),
                                          None),
                          "worker_threads": next((p["worker_threads"] for p in parts
                                                  if p.get("worker_threads")), None)}
    if shard is not None:
        return None
    summary = pool(params, per_seed, out, split)
    summary["wall_s"] = round(time.perf_counter() - t0, 2)
    atomic_write_json(out / "results.json", summary)
    return summary


def run(args: argparse.Namespace, params: Params) -> int:
    """Entry point of ``mowm rollout-policy``."""
    from mowm.paths import POLICY_PREFIX, eval_dir

    variants = params.policy.variants
    if args.variant not in variants:
        print(f"mowm: error: --variant {args.variant!r} is not in policy.variants {variants}",
              file=sys.stderr)
        return 2
    policy = f"{POLICY_PREFIX}{args.variant}"
    where = params.eval.scene if args.split == "unseen" else "seen"
    out = Path(args.out) if args.out else eval_dir(params, policy, where)
    from mowm.eval.shards import parse_shard

    shard = parse_shard(args.shard) if args.shard else None
    summary = evaluate_seeds(params, policy, out, split=args.split,
                             progress=not args.no_progress, shard=shard)
    if summary is None:
        print(f"shard {args.shard} of {policy} ({args.split}) done in {out}/**/shards/; "
              "the same command without --shard merges the shards")
        return 0
    for row in summary["seeds"]:
        print(f"seed {row['seed']}: {row['num_sequences']} chains, avg_len {row['avg_len']:.2f}")
    print(f"{summary['num_sequences']} chains of {policy} on scene {summary['scene']} "
          f"({len(summary['seeds'])} seeds) in {summary['wall_s']:.1f}s -> "
          f"{out / 'results.json'}; avg_len spread over seeds (std) "
          f"{summary['avg_len_seed_std']:.2f}, standard error {summary['avg_len_sem']:.2f}")
    print("\n".join(summary_lines(summary, summary["chain_length"])))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``mowm rollout-policy``."""
    from mowm.cli import add_params_arg
    from mowm.eval.shards import add_shard_arg

    p = subparsers.add_parser("rollout-policy", help="a policy variant's rollouts over seeds",
                              description=__doc__.splitlines()[0])
    add_params_arg(p)
    p.add_argument("--variant", required=True, help="a fusion variant of policy.variants")
    p.add_argument("--split", choices=SPLITS, default="unseen",
                   help="unseen: eval.scene (ABC->D); seen: rollout.seen_scenes")
    p.add_argument("--out", default=None,
                   help="output folder (default: results/eval/mowm_<variant>_<eval.scene>, "
                        "--split seen: results/eval/mowm_<variant>_seen; results/<profile>/eval/"
                        "... for other profiles)")
    add_shard_arg(p, "all the seeds' and scenes' blocks of chains")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
