"""Training seeds of the AgileX policies: the spread that one training seed per variant hides.

In a finished run of the agilex profile (``snakemake --cores 2 all --configfile
workflow/params/agilex.yaml``), trains the policy of each ``--variants`` entry again with
``base.seed`` = ``--seed`` on the same clips, text, world models and feature cache, and
evaluates it closed loop exactly as ``eval_agilex`` does (the same scenes: their rng does not
read ``base.seed``; the sampler's noise does). The seed works in its own folder ``--work``
whose code, params, data and world models are links to the run's, so nothing of the run is
touched (its policies, checkpoints and results are the seed's own: a shared checkpoint folder
would resume the run's finished training).
``--jobs`` trainings run at once (one torch thread each, ``policy.threads``); the evaluations
then run one at a time on ``base.threads`` (``--eval-threads``: that many instead, so that two
invocations side by side never oversubscribe the cores). One JSON line per variant to
``--out``: the seed, the overlay, the held-out action error (``metrics.json``) and the
closed-loop success (``results.json``).

``--overlay FILE`` adds a params file (e.g. ``workflow/params/agilex_wrist.yaml``: the wrist
cameras for the policy). If it sets ``clips.cameras``, the work folder gets clips of its own,
rebuilt by ``mowm preprocess``, and their ``frames.npy`` and ``index.npz`` must equal the run's
byte for byte (so the run's feature cache and world models still fit them; it stops otherwise).

    python experiments/agilex_train_seeds.py --run . --work ../seed1 --seed 1 \\
        --variants none concat --out experiments/results/agilex_s16/train_seeds.jsonl
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import yaml

SHARED = ("mowm", "params.yaml", "workflow")  # links to the run's (and data/*, its entries)
MODELS = ("latent_decoder", "latent_wm", "pixel_wm", "pretrain_encoder")  # the frozen upstream


def link_run(run: Path, work: Path, own_clips: bool = False) -> None:
    """``work``: links to the run's code, params, data and upstream models; its own
    ``models/policy``, ``checkpoints``, ``results`` (and ``data/clips`` with ``own_clips``)."""
    (work / "models").mkdir(parents=True, exist_ok=True)
    (work / "data").mkdir(exist_ok=True)
    for name in SHARED:
        if not (work / name).exists():
            (work / name).symlink_to(run / name)
    for entry in (run / "data").iterdir():
        if not (work / "data" / entry.name).exists() and not (own_clips and
                                                              entry.name == "clips"):
            (work / "data" / entry.name).symlink_to(entry)
    db = run / "mlflow.db"  # a copy: two trainings creating a fresh one at once race on it
    if db.is_file() and not (work / db.name).exists():
        shutil.copy2(db, work / db.name)
    for name in MODELS:
        if not (run / "models" / name).is_dir():
            raise SystemExit(f"{run / 'models' / name}: missing; run the profile first")
        if not (work / "models" / name).exists():
            (work / "models" / name).symlink_to(run / "models" / name)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", default=".", help="the finished run's folder (a clone)")
    ap.add_argument("--work", required=True, help="the seed's folder (made; links to --run)")
    ap.add_argument("--params", nargs="+", default=["params.yaml", "workflow/params/agilex.yaml"])
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--variants", nargs="+", required=True)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--overlay", default=None, help="one more params file (after --params)")
    ap.add_argument("--eval-threads", type=int, default=None,
                    help="the evaluations' torch threads (default: base.threads)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    run, work = Path(args.run).resolve(), Path(args.work).resolve()
    out = Path(args.out).resolve()
    sys.path.insert(0, str(run))
    from mowm.config import load_params

    files = [run / p for p in args.params]
    extra = [Path(args.overlay).resolve()] if args.overlay else []
    params = load_params(*files, *extra)
    profile, own_clips = params.base.profile, bool(params.clips.cameras)
    link_run(run, work, own_clips)
    overlay = work / f"seed{args.seed}.yaml"
    base = {"seed": args.seed, **({"threads": args.eval_threads} if args.eval_threads else {})}
    overlay.write_text(yaml.safe_dump({"base": base}))
    flags = [x for p in [*args.params, *map(str, extra), overlay.name] for x in ("--params", p)]
    env = {**os.environ, "PYTHONPATH": str(run)}
    logs = work / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    if own_clips:  # the overlay's cameras: the same clips plus their frame stores
        with (logs / "preprocess.log").open("w") as log:
            subprocess.run(["mowm", "preprocess", "--no-progress", *flags], cwd=work, env=env,
                           stdout=log, stderr=subprocess.STDOUT, check=True)
        for split in ("training", "validation"):
            for name in ("frames.npy", "index.npz"):
                mine = work / params.clips.root / profile / split / name
                theirs = run / params.clips.root / profile / split / name
                if mine.read_bytes() != theirs.read_bytes():
                    raise SystemExit(f"{mine} differs from {theirs}: the run's features do not "
                                     "fit these clips")
    seconds: dict[str, float] = {}
    pending = list(args.variants)
    running: list[tuple[str, subprocess.Popen, float]] = []
    while pending or running:  # --jobs trainings at once
        while pending and len(running) < args.jobs:
            v = pending.pop(0)
            log = (logs / f"train_{v}.log").open("w")
            running.append((v, subprocess.Popen(
                ["mowm", "train-policy", "--variant", v, "--no-progress", *flags], cwd=work,
                env=env, stdout=log, stderr=subprocess.STDOUT), time.time()))
        time.sleep(5)
        for item in list(running):
            v, proc, t0 = item
            if proc.poll() is not None:
                if proc.returncode:
                    raise SystemExit(f"train-policy {v} failed: {logs}/train_{v}.log")
                seconds[f"train_{v}"] = round(time.time() - t0, 1)
                running.remove(item)
    out.parent.mkdir(parents=True, exist_ok=True)
    for v in args.variants:
        t0 = time.time()
        res = work / "results" / profile / "eval_agilex" / f"mowm_{v}"
        with (logs / f"eval_{v}.log").open("w") as log:
            subprocess.run(["mowm", "eval-agilex", "--variant", v, "--no-progress", *flags],
                           cwd=work, env=env, stdout=log, stderr=subprocess.STDOUT, check=True)
        metrics = json.loads((work / "models" / "policy" / profile / v / "metrics.json")
                             .read_text())
        ev = json.loads((res / "results.json").read_text())
        row = {"variant": v, "train_seed": args.seed, "profile": profile,
               "overlay": Path(args.overlay).name if args.overlay else None,
               "cameras": list(params.policy.cameras),
               "action_mse": metrics.get("action_mse"),
               "action_mse_first": metrics.get("action_mse_first"),
               "success": ev["success"], "success_seed_std": ev["success_seed_std"],
               "per_task": ev["per_task"], "per_eval_seed": [s["success"] for s in ev["seeds"]],
               "episodes": ev["episodes"], "train_seconds": seconds[f"train_{v}"],
               "eval_seconds": round(time.time() - t0, 1)}
        with out.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
