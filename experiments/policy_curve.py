"""Policy learning curve: CALVIN-protocol success against training steps, seen and unseen scenes.

For each variant and each step count, one arm trains the policy with the stage's own command
(``mowm train-policy``, an overlay setting ``policy.steps`` and the seed) on a finished DAG's
feature cache, world models and clips (``--run-dir``, linked into a fresh working directory
per arm), then evaluates it with ``mowm eval`` on the seen training scenes (``--seen``, chains
from CALVIN's initial-state model, which no training episode started from) and on the unseen
scene (``--unseen``). Rows (variant, steps, seed, scene, sr1..sr5, avg_len, val action MSE,
wall times) are appended to ``--out`` as JSON lines; ``--summary`` prints the table.

    python experiments/policy_curve.py --run-dir /path/to/run --variants state none \\
        --steps 1200 6000 --chains 16 --out experiments/results/policy_curve.jsonl
    python experiments/policy_curve.py --summary experiments/results/policy_curve.jsonl
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("pretrain_encoder", "latent_wm", "latent_decoder", "pixel_wm")


def link_upstream(run_dir: Path, d: Path, data: Path | None = None) -> None:
    """``d``: links to the run's data (or ``data``), its upstream models and the checkout's
    params.yaml, and a ``models/`` folder of its own for the policies it trains."""
    (d / "data").symlink_to(data or run_dir / "data")
    (d / "models").mkdir()
    for m in MODELS:
        if (run_dir / "models" / m).exists():
            (d / "models" / m).symlink_to(run_dir / "models" / m)
    (d / "params.yaml").symlink_to(ROOT / "params.yaml")


def prepare(run_dir: Path, d: Path, variant: str, steps: int, seed: int, extra: str) -> Path:
    d.mkdir(parents=True, exist_ok=False)
    link_upstream(run_dir, d)
    overlay = d / "overlay.yaml"
    warm = min(50, steps)
    overlay.write_text(f"base: {{seed: {seed}, threads: 1}}\n"
                       f"policy: {{steps: {steps}, warmup: {warm}, threads: 1, "
                       f"eval_every: {max(steps // 4, 1)}, checkpoint_every: {steps}"
                       f"{', ' + extra if extra else ''}}}\n"
                       "eval: {workers: 1, videos: 0, ep_len: 270}\n"  # rollout.ep_len
                       "tracking: {uri: sqlite:///mlflow.db}\n")
    return overlay


def mowm(d: Path, *args: str, overlays: tuple[str, ...] = ()) -> tuple[str, float]:
    """``mowm <args>`` in ``d`` with its params.yaml, overlay.yaml and ``overlays`` (in order,
    the last wins); its stdout and seconds."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "mowm.cli", *args, "--params", "params.yaml", "--params",
           "overlay.yaml", *(x for o in overlays for x in ("--params", o))]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=d, env=env, capture_output=True, text=True)
    with (d / "log.txt").open("a") as f:
        f.write(f"$ {' '.join(cmd)}\n{p.stdout}{p.stderr}\n")
    if p.returncode != 0:
        raise RuntimeError(f"{d}: {' '.join(args)} failed:\n{p.stderr[-2000:]}")
    return p.stdout, time.perf_counter() - t0


def run_arm(run_dir: Path, work: Path, variant: str, steps: int, seed: int, scenes: list[str],
            chains: int, extra: str, tag: str) -> list[dict[str, Any]]:
    slug = "".join(ch if ch.isalnum() else "_" for ch in tag)
    d = work / f"{variant}-{slug + '-' if slug else ''}{steps}-s{seed}"
    prepare(run_dir, d, variant, steps, seed, extra)
    _, train_s = mowm(d, "train-policy", "--variant", variant, "--no-progress")
    m = json.loads((d / "models" / "policy" / "default" / variant / "metrics.json").read_text())
    rows = []
    for scene in scenes:
        out = d / "results" / f"{scene}"
        _, eval_s = mowm(d, "eval", "--policy", f"mowm_{variant}", "--scene", scene,
                         "--num-sequences", str(chains), "--out", str(out), "--no-progress")
        r = json.loads((out / "results.json").read_text())
        rows.append({"variant": variant, "tag": tag, "extra": extra, "steps": steps,
                     "seed": seed, "scene": scene, "chains": chains,
                     **{f"sr{i}": r[f"sr{i}"] for i in range(1, 6)},
                     "avg_len": r["avg_len"], "action_mse": m["action_mse"],
                     "action_mse_first": m["action_mse_first"], "gripper_acc": m["gripper_acc"],
                     "train_s": round(train_s, 1), "eval_s": round(eval_s, 1)})
    return rows


def summary(path: Path) -> str:
    rows = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    keys = sorted({(r["variant"], r.get("tag", ""), r["steps"]) for r in rows},
                  key=lambda k: (k[0], k[1], k[2]))
    scenes = sorted({r["scene"] for r in rows})
    head = "| variant | steps | val action MSE | " + " | ".join(
        f"{s}: sr1 / avg len" for s in scenes) + " | train s |"
    out = [head, "|" + "---|" * (4 + len(scenes))]
    for v, tag, steps in keys:
        rs = [r for r in rows if (r["variant"], r.get("tag", ""), r["steps"]) == (v, tag, steps)]
        cells = []
        for s in scenes:
            ss = [r for r in rs if r["scene"] == s]
            if ss:
                cells.append(f"{statistics.mean(r['sr1'] for r in ss):.2f} / "
                             f"{statistics.mean(r['avg_len'] for r in ss):.2f} "
                             f"({sum(r['chains'] for r in ss)} chains)")
            else:
                cells.append("-")
        name = f"{v} ({tag})" if tag else v
        out.append(f"| {name} | {steps} | {statistics.mean(r['action_mse'] for r in rs):.4f} | "
                   + " | ".join(cells)
                   + f" | {statistics.mean(r['train_s'] for r in rs):.0f} |")
    return "\n".join(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run-dir", type=Path)
    p.add_argument("--variants", nargs="*", default=["state", "none"])
    p.add_argument("--steps", nargs="*", type=int, default=[1200])
    p.add_argument("--seeds", nargs="*", type=int, default=[0])
    p.add_argument("--seen", nargs="*", default=["A", "B", "C"])
    p.add_argument("--unseen", nargs="*", default=["D"])
    p.add_argument("--chains", type=int, default=8, help="chains per scene")
    p.add_argument("--extra", default="", help="more policy keys, e.g. 'batch_size: 64'")
    p.add_argument("--tag", default="", help="a name for this setting (with --extra)")
    p.add_argument("--work", type=Path, default=Path("experiments/work/policy_curve"))
    p.add_argument("--out", type=Path, default=Path("experiments/results/policy_curve.jsonl"))
    p.add_argument("--summary", type=Path)
    args = p.parse_args()
    if args.summary:
        print(summary(args.summary))
        return
    if args.run_dir is None or not (args.run_dir / "data" / "clips").is_dir():
        p.error("--run-dir must be a DAG's working directory (data/clips, data/text; "
                "data/features and models/ for the world-model variants)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    jobs = [(v, s, seed) for s in args.steps for v in args.variants for seed in args.seeds]
    scenes = [*args.seen, *args.unseen]
    with ThreadPoolExecutor(max_workers=2) as pool:
        for rows in pool.map(lambda j: run_arm(args.run_dir.resolve(), args.work.resolve(),
                                               *j, scenes, args.chains, args.extra, args.tag),
                             jobs):
            with args.out.open("a") as f:
                for r in rows:
                    f.write(json.dumps(r) + "\n")
            print(json.dumps(rows), flush=True)
    print(summary(args.out))


if __name__ == "__main__":
    main()
