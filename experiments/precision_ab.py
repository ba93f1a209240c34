"""Per-stage A/B of the training precision: fp32 against bf16 at equal steps, several seeds.

Each arm trains ONE stage with the stage's own command (``mowm train-latent-wm`` ...) on the
same upstream artifacts (a finished DAG's ``data/`` and ``models/`` from ``--run-dir``, linked
read-only into a fresh working directory per arm), with an overlay that sets the stage's
``precision``, ``base.seed`` and ``base.threads``. Two arms run at once (one thread each on this
2-core machine), an fp32 and a bf16 arm side by side, so both see the same load. Per arm it
records the wall time, seconds per step and the stage's quality metric; rows are appended to
``--out`` (JSON lines), and ``--summary`` prints the table of means over seeds.

    python experiments/precision_ab.py --run-dir /path/to/finished/run \\
        --stages train_latent_wm train_pixel_wm train_policy:concat train_policy:none \\
        --seeds 0 1 --out experiments/results/precision_ab.jsonl
    python experiments/precision_ab.py --summary experiments/results/precision_ab.jsonl

The stage ``encoder_chain`` asks whether the ENCODER's pre-training precision matters
downstream: per arm it pre-trains the encoder in that precision with that seed, caches the
tokens and trains the latent WM on them (both in the profile's precision, the same seed in the
two arms of a pair), and records the probe and F's rollout gain over copy-last:

    python experiments/precision_ab.py --run-dir <dir with data/clips, data/text> \
        --stages encoder_chain --seeds 0 1 2 --out experiments/results/precision_ab_encoder.jsonl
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

# stage -> (command, params section, model folder under models/, metric keys, upstream models)
STAGES: dict[str, dict[str, Any]] = {
    "pretrain_encoder": {"cmd": ["pretrain-encoder"], "section": "pretrain_encoder",
                         "out": "pretrain_encoder", "upstream": []},
    "train_latent_wm": {"cmd": ["train-latent-wm"], "section": "latent_wm",
                        "out": "latent_wm", "upstream": ["pretrain_encoder"]},
    "train_latent_decoder": {"cmd": ["train-latent-decoder"], "section": "latent_decoder",
                             "out": "latent_decoder",
                             "upstream": ["pretrain_encoder", "latent_wm"]},
    "train_pixel_wm": {"cmd": ["train-pixel-wm"], "section": "pixel_wm", "out": "pixel_wm",
                       "upstream": []},
    "train_policy": {"cmd": ["train-policy", "--variant"], "section": "policy",
                     "out": "policy", "upstream": []},
    # the encoder's precision, judged by what F makes of its tokens (no upstream models)
    "encoder_chain": {"cmd": ["pretrain-encoder"], "section": "pretrain_encoder",
                      "out": "pretrain_encoder", "upstream": [],
                      "then": [["cache-tokens"], ["train-latent-wm"]]},
}
METRICS = {  # the quality metric of each stage (lower is better unless noted)
    "pretrain_encoder": ("probe_r2 (higher)", "loss"),
    "train_latent_wm": ("rollout_l1", "copy_l1", "rollout_gain"),
    "train_latent_decoder": ("val_mse",),
    "train_pixel_wm": ("onestep_mse", "copy_mse", "onestep_gain"),
    "train_policy": ("action_mse", "action_mse_first", "gripper_acc"),
    "encoder_chain": ("probe_r2 (higher)", "rollout_l1", "copy_l1", "rollout_gain"),
}


def arm_dir(work: Path, stage: str, variant: str | None, kind: str, seed: int) -> Path:
    return work / f"{stage}{'-' + variant if variant else ''}-{kind}-s{seed}"


def prepare(run_dir: Path, d: Path, stage: str, kind: str, seed: int) -> Path:
    """A fresh working directory for one arm: upstream linked, own models/ and checkpoints/."""
    spec = STAGES[stage]
    d.mkdir(parents=True, exist_ok=False)
    if spec.get("then"):  # a chain makes its own tokens: only the clips and text are shared
        (d / "data").mkdir()
        for sub in ("clips", "text"):
            (d / "data" / sub).symlink_to((run_dir / "data" / sub).resolve())
    else:
        (d / "data").symlink_to(run_dir / "data")
    (d / "models").mkdir()
    for up in spec["upstream"]:
        (d / "models" / up).symlink_to(run_dir / "models" / up)
    (d / "params.yaml").symlink_to(ROOT / "params.yaml")
    overlay = d / "overlay.yaml"
    overlay.write_text(f"base: {{seed: {seed}, threads: 1}}\n"
                       f"{spec['section']}: {{precision: {kind}"
                       + (", threads: 1" if stage == "train_policy" else "") + "}\n"
                       "tracking: {uri: sqlite:///mlflow.db}\n")
    return overlay


def metrics_of(d: Path, stage: str, variant: str | None) -> dict[str, float]:
    spec = STAGES[stage]
    out = d / "models" / spec["out"] / "default"
    if variant:
        out = out / variant
    state = json.loads((out / "trainer_state.json").read_text())
    m: dict[str, float] = {"steps": state["step"], "loss": state["loss"]}
    if stage in ("pretrain_encoder", "encoder_chain"):
        probe = json.loads((out / "probe.json").read_text())["pretrained"]
        if isinstance(probe, dict):  # per-dimension R^2: one near-constant dimension can sink
            # the mean (R^2 -245 on a block's height), so the median over dimensions is kept
            probe = statistics.median(r for r in probe["r2_per_dim"] if r is not None)
        m["probe_r2 (higher)"] = probe
    if stage == "encoder_chain":  # the latent WM trained on this encoder's tokens
        m.update({k: v for k, v in json.loads(
            (d / "models" / "latent_wm" / "default" / "metrics.json").read_text()).items()
            if isinstance(v, (int, float))})
    elif stage != "pretrain_encoder":
        m.update({k: v for k, v in json.loads((out / "metrics.json").read_text()).items()
                  if isinstance(v, (int, float))})
    return m


def run_arm(run_dir: Path, work: Path, stage: str, variant: str | None, kind: str,
            seed: int) -> dict[str, Any]:
    d = arm_dir(work, stage, variant, kind, seed)
    overlay = prepare(run_dir, d, stage, kind, seed)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    walls = []
    for i, sub in enumerate([[*STAGES[stage]["cmd"], *([variant] if variant else [])],
                             *STAGES[stage].get("then", [])]):
        cmd = [sys.executable, "-m", "mowm.cli", *sub, "--no-progress", "--params", "params.yaml",
               "--params", str(overlay)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=d, env=env, capture_output=True, text=True)
        walls.append(time.perf_counter() - t0)
        (d / f"log{i}.txt").write_text(proc.stdout + proc.stderr)
        if proc.returncode != 0:
            raise RuntimeError(f"{d}: {' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    m = metrics_of(d, stage, variant)
    return {"stage": stage, "variant": variant, "precision": kind, "seed": seed,
            "wall_s": round(walls[0], 1), "s_per_step": walls[0] / max(m["steps"], 1),
            "chain_wall_s": round(sum(walls), 1), **m}


def summary(path: Path) -> str:
    rows = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    groups: dict[tuple[str, str], dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        key = (r["stage"], r["variant"] or "")
        groups.setdefault(key, {}).setdefault(r["precision"], []).append(r)
    out = ["| stage | precision | seeds | wall s (mean) | s/step incl. setup | metrics (mean +- "
           "std over seeds) |", "|---|---|---|---|---|---|"]
    for (stage, variant), arms in groups.items():
        for kind in ("fp32", "bf16"):
            rs = arms.get(kind, [])
            if not rs:
                continue
            cells = []
            for k in (*METRICS[stage], "loss"):
                vals = [r[k] for r in rs if k in r]
                if vals:
                    sd = f" +- {statistics.stdev(vals):.4g}" if len(vals) > 1 else ""
                    cells.append(f"{k} {statistics.mean(vals):.4g}{sd}")
            name = f"{stage}[{variant}]" if variant else stage
            out.append(f"| {name} | {kind} | {', '.join(str(r['seed']) for r in rs)} | "
                       f"{statistics.mean(r['wall_s'] for r in rs):.0f} | "
                       f"{statistics.mean(r['s_per_step'] for r in rs):.3f} | "
                       f"{'; '.join(cells)} |")
    return "\n".join(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run-dir", type=Path, help="a finished DAG's working directory")
    p.add_argument("--stages", nargs="*", default=[], help="stage or train_policy:<variant>")
    p.add_argument("--seeds", nargs="*", type=int, default=[0, 1])
    p.add_argument("--work", type=Path, default=Path("experiments/work/precision_ab"))
    p.add_argument("--out", type=Path, default=Path("experiments/results/precision_ab.jsonl"))
    p.add_argument("--summary", type=Path, help="print the table of a results file and exit")
    args = p.parse_args()
    if args.summary:
        print(summary(args.summary))
        return
    if args.run_dir is None or not (args.run_dir / "data").is_dir():
        p.error("--run-dir must be a finished DAG's working directory (with data/, models/)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    jobs = []
    for s in args.stages:
        stage, _, variant = s.partition(":")
        if stage not in STAGES:
            p.error(f"unknown stage {stage!r}; known: {list(STAGES)}")
        jobs += [(stage, variant or None, kind, seed) for seed in args.seeds
                 for kind in ("fp32", "bf16")]
    with ThreadPoolExecutor(max_workers=2) as pool:  # an fp32 and a bf16 arm side by side
        for row in pool.map(lambda j: run_arm(args.run_dir.resolve(), args.work.resolve(), *j),
                            jobs):
            with args.out.open("a") as f:
                f.write(json.dumps(row) + "\n")
            print(json.dumps(row), flush=True)
    print(summary(args.out))


if __name__ == "__main__":
    main()
