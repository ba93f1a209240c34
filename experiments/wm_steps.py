"""World models trained longer: their metrics on scene D, what their features locate, and a
policy on them.

Per arm (``--arms``, :data:`ARMS`: steps of the pixel world model G and the latent world model
F), in ``<work>/<arm>/``: the finished DAG's data (``--run-dir``: calvin_sim, clips, text,
tokens) and its encoder linked, then the stages' own commands ``mowm train-pixel-wm``,
``train-latent-wm`` and ``cache-features`` with an overlay of the arm's steps, then
experiments/feature_probe.py on the new features. One JSON row per arm goes to ``--out``: G's
one-step gain over copy-first-frame, F's rollout gain over copy-last, the probe's R^2 (block
xy, TCP) and the stage seconds. The arm directory is then a ``--run-dir`` for
experiments/policy_recipe.py (a policy on these features).

    python experiments/wm_steps.py --run-dir <run> --arms p2000_l1500 \\
        --out experiments/results/wm_steps.jsonl
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from policy_curve import mowm  # noqa: E402 (the same runner and log)

ROOT = Path(__file__).resolve().parents[1]
DATA = ("calvin_sim", "clips", "text", "tokens")
ARMS = {  # arm -> (pixel_wm.steps, latent_wm.steps); the default profile: 400, 300
    "p400_l300": (400, 300),
    "p2000_l1500": (2000, 1500),
    "p1000_l900": (1000, 900),
}


def prepare(run_dir: Path, d: Path, arm: str, threads: int) -> None:
    pixel, latent = ARMS[arm]
    if not d.exists():
        (d / "data").mkdir(parents=True)
        for x in DATA:
            (d / "data" / x).symlink_to(run_dir / "data" / x)
        (d / "models").mkdir()
        (d / "models" / "pretrain_encoder").symlink_to(run_dir / "models" / "pretrain_encoder")
        (d / "params.yaml").symlink_to(ROOT / "params.yaml")
    (d / "overlay.yaml").write_text(
        f"base: {{threads: {threads}}}\n"
        f"pixel_wm: {{steps: {pixel}, checkpoint_every: {pixel}, eval_every: {pixel}}}\n"
        f"latent_wm: {{steps: {latent}, checkpoint_every: {latent}, eval_every: {latent}}}\n"
        "tracking: {uri: sqlite:///mlflow.db}\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run-dir", type=Path, required=True)
    ap.add_argument("--arms", nargs="+", default=list(ARMS))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("experiments/work/wm_steps"))
    ap.add_argument("--profile", default="default")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    for arm in args.arms:
        d = args.work.resolve() / arm
        prepare(args.run_dir.resolve(), d, arm, args.threads)
        row: dict = {"arm": arm, "pixel_steps": ARMS[arm][0], "latent_steps": ARMS[arm][1],
                     "run_dir": str(args.run_dir)}
        for stage in ("train-pixel-wm", "train-latent-wm", "cache-features"):
            row[f"{stage}_s"] = round(mowm(d, stage, "--no-progress")[1], 1)
        pm = json.loads((d / "models/pixel_wm" / args.profile / "metrics.json").read_text())
        lm = json.loads((d / "models/latent_wm" / args.profile / "metrics.json").read_text())
        row["pixel"] = {k: pm[k] for k in ("onestep_gain", "onestep_mse", "copy_mse")}
        row["latent"] = {k: lm[k] for k in ("rollout_gain", "rollout_l1", "copy_l1")}
        probe = d / "feature_probe.jsonl"
        probe.unlink(missing_ok=True)
        subprocess.run([sys.executable, str(ROOT / "experiments/feature_probe.py"), "--run-dir",
                        str(d), "--profile", args.profile, "--reps", "phi_latent", "phi_pixel",
                        "--out", str(probe)], check=True, capture_output=True)
        row["probe"] = {r["rep"]: {k: r[k] for k in ("red_xy", "blue_xy", "pink_xy",
                                                     "tcp_xyz")}
                        for r in map(json.loads, probe.read_text().splitlines())}
        print(json.dumps(row), flush=True)
        with args.out.open("a") as f:
            f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
