"""``mowm eval``: the CALVIN-protocol evaluator (long-horizon chains of five instructions).

Chains come from the shared sequences file of the setting (:mod:`mowm.eval.chains`); worker
processes ('spawn'), each with its own env and policy, roll them out (:mod:`mowm.eval.worker`;
with ``eval.batch`` > 1 in fixed blocks of that many chains, each block in lockstep with its
chunks planned as one batch);
the parent appends each finished chain to ``<out>/results.jsonl`` so a killed evaluation resumes
where it stopped (:mod:`mowm.eval.results`), then writes the ``<out>/results.json`` summary. The
first ``videos`` chains are recorded to ``<out>/videos/chain_XXXX.mp4``. Stdout ends with::

    sr1: 0.990 sr2: 0.970 sr3: 0.950 sr4: 0.930 sr5: 0.900
    avg_len: 4.74
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from tqdm import tqdm

from mowm.config import Params
from mowm.eval.chains import SEQUENCES_DIR, get_chains
from mowm.eval.lockstep import blocks
from mowm.eval.policy import POLICIES, factory_identity, load_policies
from mowm.eval.results import ResultsLog, atomic_write_json, summarize, summary_lines
from mowm.eval.shards import add_shard_arg, merge_shards, parse_shard, shard_dir
from mowm.eval.worker import ChainRunner, WorkerSpec, init_worker, run_block, worker_threads
from mowm.paths import eval_dir
from mowm.provenance import machine, sources_digest

MP_CONTEXT = "spawn"


Block = list[tuple[int, Any, Any]]  # (index, initial state, tasks) of chains run together


def _run_serial(spec: WorkerSpec, todo: Sequence[Block]) -> Iterator[dict[str, Any]]:
    runner = ChainRunner(spec)
    try:
        for block in todo:
            yield from runner.run_block(block)
    finally:
        runner.close()


def _run_pool(spec: WorkerSpec, todo: Sequence[Block], workers: int
              ) -> Iterator[dict[str, Any]]:
    """Blocks of chains evaluated by ``workers`` processes, their chains yielded as each block
    finishes. After a failure the pending blocks are cancelled, the running ones still
    delivered, then the error re-raised."""
    ctx = multiprocessing.get_context(MP_CONTEXT)
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=init_worker,
                             initargs=(spec, worker_threads(workers)))
    error: BaseException | None = None
    try:
        futures = [ex.submit(run_block, block) for block in todo]
        for fut in as_completed(futures):
            try:
                recs = fut.result()
            except CancelledError:
                continue
            except BaseException as e:  # re-raised once the running blocks are drained
                if error is None:
                    error = e
                    for f in futures:
                        f.cancel()
                continue
            yield from recs
    finally:
        ex.shutdown(wait=error is None, cancel_futures=True)
    if error is not None:
        raise error


def evaluate(params: Params, policy: str = "expert", *, scene: str | None = None,
             num_sequences: int | None = None, workers: int | None = None,
             out: str | Path | None = None, sequences_dir: str | Path = SEQUENCES_DIR,
             indices: Sequence[int] | None = None, progress: bool = True,
             shard: tuple[int, int] | None = None, shard_offset: int = 0) -> dict[str, Any]:
    """Evaluate ``policy`` on the CALVIN chains of ``scene``; returns the summary it writes.

    ``scene``, ``num_sequences`` and ``workers`` default to ``params.eval``; ``out`` to
    :func:`mowm.paths.eval_dir`. ``indices``: only these chains of the sequences file (default all;
    the seen split spreads one file's chains over three scenes). Chains already in
    ``<out>/results.jsonl`` are not run again, nor those that finished shards hold
    (:mod:`mowm.eval.shards`). ``shard`` ``(K, N)``: only the blocks whose number plus
    ``shard_offset`` is ``K`` modulo ``N``, into :func:`mowm.eval.shards.shard_dir`.

    Raises:
        KeyError: unknown policy.
        ValueError: ``<out>/results.jsonl`` belongs to a run with other settings.
    """
    ev = params.eval
    scene = scene or ev.scene
    num = ev.num_sequences if num_sequences is None else num_sequences
    workers = max(1, ev.workers if workers is None else workers)
    out = Path(out) if out is not None else eval_dir(params, policy, scene)
    load_policies()
    factory = POLICIES.get(policy)
    seq_path, chains = get_chains(scene, num, ev.sequences_seed, ev.chain_length, sequences_dir)
    # the simulator, the evaluator and the policy's own module decide a chain's outcome
    policy_file = sys.modules[factory.__module__].__file__
    code = sources_digest(["sim/*.py", "eval/*.py", *([policy_file] if policy_file else [])])
    header = {"policy": policy, "scene": scene, "sequences": str(seq_path),
              "ep_len": ev.ep_len, "chain_length": ev.chain_length, "code": code,
              "oracle": params.sim.oracle}
    identity = factory_identity(factory, params)
    if identity is not None:
        header["model"] = identity
    if ev.batch > 1:  # an outcome depends on the block it shares a batch with
        header["batch"] = ev.batch
    spec = WorkerSpec(params=params, policy=policy, policy_module=factory.__module__,
                      scene=scene, ep_len=ev.ep_len, seed=ev.sequences_seed, videos=ev.videos,
                      video_size=ev.video_size, video_dir=str(out / "videos"))
    t0 = time.perf_counter()
    where = out if shard is None else shard_dir(out, shard)
    with ResultsLog(where / "results.jsonl", header) as log:
        wanted = range(len(chains)) if indices is None else sorted(set(indices))
        if any(not 0 <= i < len(chains) for i in wanted):
            raise ValueError(f"chain indices outside the {len(chains)} chains of {seq_path}")
        # chains run in fixed blocks of eval.batch; a block with a chain missing (a killed
        # run) runs whole again, so each chain meets the batch it would have met, and only
        # the missing chains are appended
        mine = [b for j, b in enumerate(blocks(list(wanted), ev.batch))
                if shard is None or (j + shard_offset) % shard[1] == shard[0]]
        if shard is None:
            merge_shards(log, out)
        wanted = [i for b in mine for i in b]
        todo = [i for i in wanted if i not in log.chains]
        todo_blocks = [[(i, *chains[i]) for i in b] for b in mine
                       if any(i not in log.chains for i in b)]
        bar = tqdm(total=len(wanted), initial=len(wanted) - len(todo), unit="chain",
                   desc=f"eval {policy} {scene}", disable=not progress, file=sys.stderr)
        n_workers = min(workers, len(todo_blocks))
        records = (_run_serial(spec, todo_blocks) if n_workers <= 1
                   else _run_pool(spec, todo_blocks, n_workers))
        try:
            for rec in records:
                if rec["index"] in log.chains:
                    continue  # a finished chain of a block that ran again
                log.append(rec)
                done = log.chains.values()
                bar.update(1)
                bar.set_postfix(avg_len=f"{sum(r['completed'] for r in done) / len(done):.2f}")
        finally:
            bar.close()
        finished = [log.chains[i] for i in sorted(log.chains) if i in wanted]
    summary = summarize(finished, ev.chain_length)
    summary.update(policy=policy, scene=scene, ep_len=ev.ep_len, chain_length=ev.chain_length,
                   sequences=str(seq_path), workers=workers,
                   worker_threads=worker_threads(min(workers, max(len(todo_blocks), 1))),
                   batch=ev.batch,
                   resumed=len(wanted) - len(todo),
                   elapsed_s=round(time.perf_counter() - t0, 2),
                   chain_seconds=round(sum(r.get("seconds", 0.0) for r in finished), 2),
                   machine=machine())
    if shard is not None:
        summary["shard"] = f"{shard[0]}/{shard[1]}"
    atomic_write_json(where / "results.json", summary)
    return summary


def report(summary: dict[str, Any], out: Path) -> list[str]:
    """The stdout of ``mowm eval``: per-task counts, where results went, the two metric lines."""
    lines = [f"{'task':<24} {'ok':>4} {'tried':>5} {'rate':>6}"]
    for task, e in summary["per_task"].items():
        lines.append(f"{task:<24} {e['successes']:>4} {e['attempts']:>5} {e['rate']:>6.2f}")
    lines.append(f"{summary['num_sequences']} chains of {summary['policy']} on scene "
                 f"{summary['scene']} in {summary['elapsed_s']:.1f}s -> {out / 'results.json'}")
    return lines + summary_lines(summary, summary["chain_length"])


def run(args: argparse.Namespace, params: Params) -> int:
    """Entry point of ``mowm eval``."""
    scene = args.scene or params.eval.scene
    out = Path(args.out) if args.out else eval_dir(params, args.policy, scene)
    try:
        shard = parse_shard(args.shard) if args.shard else None
        summary = evaluate(params, args.policy, scene=scene, num_sequences=args.num_sequences,
                           workers=args.workers, out=out, progress=not args.no_progress,
                           shard=shard)
    except BrokenProcessPool as e:
        print(f"mowm: error: an evaluation worker died ({e}); finished chains are saved in "
              f"{out / 'results.jsonl'}, rerun to resume", file=sys.stderr)
        return 1
    print("\n".join(report(summary, out if shard is None else shard_dir(out, shard))))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``mowm eval``."""
    from mowm.cli import add_params_arg

    p = subparsers.add_parser("eval", help="CALVIN-protocol evaluation of a policy",
                              description=__doc__.splitlines()[0])
    add_params_arg(p)
    p.add_argument("--policy", default="expert",
                   help="expert, or mowm_<variant> for a trained policy of policy.variants")
    p.add_argument("--scene", default=None, help="scene A|B|C|D (default: eval.scene)")
    p.add_argument("--num-sequences", type=int, default=None,
                   help="chains to evaluate (default: eval.num_sequences)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: eval.workers)")
    p.add_argument("--out", default=None,
                   help="output folder (default: results/eval/<policy>_<scene>; "
                        "results/<profile>/eval/... for other profiles)")
    add_shard_arg(p, "the blocks of chains, into <out>/shards/K-of-N")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
