"""CALVIN's gripper camera for the policy (``policy.cameras: [rgb_gripper]``), paired with seeds.

On a finished default run (``--run-dir``: its data/text, data/tokens, data/features and models/),
this script

1. generates the play data again with ``sim.gripper_camera: true`` into ``<work>/data`` (the
   same seed and episodes: the static camera, states and actions must come out the same), and
   preprocesses it with ``clips.cameras: [rgb_gripper]``; the clips' ``frames.npy`` and
   ``index.npz`` must equal the run's byte for byte (so the run's feature cache and world models
   fit them), else it stops;
2. per ``--seeds`` entry trains the ``--variant`` policy twice with the default recipe, ``plain``
   (the static camera, as the run's) and ``gripper`` (plus the gripper camera's tokens,
   :mod:`mowm.policy.cameras`), with the stage's own command, two trainings at once on one
   thread each;
3. evaluates each as the report does: ``mowm eval-tasks`` (single-task success),
   ``mowm rollout-policy --split seen`` and ``mowm rollout-policy`` (scene D), one thread each,
   two at once; the ``gripper`` arm's env renders the gripper camera (``sim.gripper_camera``).

One JSON line per arm and seed to ``--out``; the paired comparisons then come from
experiments/chains_compare.py and experiments/task_compare.py on the folders it names:

    python experiments/gripper_camera.py --run-dir <run> --work <dir> --seeds 0 1 \\
        --out experiments/results/s28/gripper_camera.jsonl
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from policy_curve import ROOT, link_upstream  # noqa: E402 (the same work-folder layout)
from policy_curve import mowm as run_stage  # noqa: E402 (the same runner and log)

CAMERA = "rgb_gripper"
SHARED_DATA = ("text", "tokens", "features")  # the run's, linked
ARMS = {"plain": "", "gripper": f"policy: {{cameras: [{CAMERA}]}}\n"
                                "sim: {gripper_camera: true}\n"}


def prepare_data(run_dir: Path, work: Path) -> None:
    """``<work>/data``: the play data with the gripper camera and its clips (checked equal to
    the run's), the run's text, tokens and features linked."""
    data = work / "data"
    data.mkdir(parents=True, exist_ok=True)
    for name in SHARED_DATA:
        if not (data / name).exists():
            (data / name).symlink_to(run_dir / "data" / name)
    (work / "params.yaml").unlink(missing_ok=True)
    (work / "params.yaml").symlink_to(ROOT / "params.yaml")
    (work / "overlay.yaml").write_text(f"sim: {{gripper_camera: true}}\n"
                                       f"clips: {{cameras: [{CAMERA}]}}\n")
    if not (data / "clips").exists():
        run_stage(work, "generate-sim-data", "--no-progress")
        run_stage(work, "preprocess", "--no-progress")
    for split in ("training", "validation"):
        for name in ("frames.npy", "index.npz"):
            mine = data / "clips" / "default" / split / name
            theirs = run_dir / "data" / "clips" / "default" / split / name
            if mine.read_bytes() != theirs.read_bytes():
                raise SystemExit(f"{mine} differs from {theirs}: the run's features do not fit")


def arm_dir(run_dir: Path, work: Path, arm: str, seed: int) -> Path:
    """``<work>/<arm>-s<seed>``: links to the shared data and the run's upstream models."""
    d = work / f"{arm}-s{seed}"
    if d.exists():
        return d
    d.mkdir()
    link_upstream(run_dir, d, work / "data")
    (d / "overlay.yaml").write_text(
        f"base: {{seed: {seed}, threads: 1}}\npolicy: {{threads: 1}}\n"
        f"clips: {{cameras: [{CAMERA}]}}\ntracking: {{uri: sqlite:///mlflow.db}}\n"
        + ARMS[arm])
    return d


def train(d: Path, variant: str) -> float:
    return run_stage(d, "train-policy", "--variant", variant, "--no-progress")[1]


def evaluate(d: Path, variant: str) -> dict[str, Any]:
    """The report's three evaluations of the arm's policy; their folders and figures."""
    out: dict[str, Any] = {"dir": str(d)}
    tasks = d / "results" / "eval_tasks"
    run_stage(d, "eval-tasks", "--variant", variant, "--no-progress", "--out", str(tasks))
    out["task_success"] = json.loads((tasks / "results.json").read_text())["task_success"]
    for split, name in (("seen", "seen"), ("D", "unseen")):
        folder = d / "results" / f"chains_{name}"
        extra = ("--split", "seen") if split == "seen" else ()
        run_stage(d, "rollout-policy", "--variant", variant, *extra, "--no-progress", "--out",
                  str(folder))
        out[f"avg_len_{name}"] = json.loads((folder / "results.json").read_text())["avg_len"]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run-dir", required=True, help="a finished default run (a clone)")
    ap.add_argument("--work", required=True)
    ap.add_argument("--variant", default="none")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--arms", nargs="+", default=list(ARMS), choices=list(ARMS))
    ap.add_argument("--data-only", action="store_true", help="stop after step 1")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    run_dir, work = Path(args.run_dir).resolve(), Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    prepare_data(run_dir, work)
    if args.data_only:
        return 0
    dirs = {(a, s): arm_dir(run_dir, work, a, s) for s in args.seeds for a in args.arms}
    with ThreadPoolExecutor(2) as pool:  # two one-thread jobs at once on 2 cores
        seconds = dict(zip(dirs, pool.map(lambda d: train(d, args.variant), dirs.values()),
                           strict=True))
        results = dict(zip(dirs, pool.map(lambda d: evaluate(d, args.variant), dirs.values()),
                           strict=True))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("a") as f:
        for (arm, seed), r in results.items():
            row = {"arm": arm, "seed": seed, "variant": args.variant,
                   "train_seconds": round(seconds[arm, seed], 1), **r}
            f.write(json.dumps(row) + "\n")
            print(json.dumps(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
