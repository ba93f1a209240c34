"""``mowm train-policy`` under ``torchrun --nproc_per_node 2`` on CPU (gloo) against one process
at the same global batch, on the tiny frozen world models of the ``stage2`` fixture.

The diffusion loss (eq. 7) draws its noise and timesteps from each rank's own generator, so the
two runs see the same clips in every step but other noise: their weights cannot agree bit for
bit. What must hold: the job runs the real CLI end to end, every rank ends with the same
weights (the trainer checks it), rank 0 alone writes the model and its MLflow run, and the
two-process policy is as good as the one-process one: its validation action error is within
the spread that another training seed of one process gives.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mowm.config import Params
from tests.conftest import ROOT

VARIANT, GLOBAL_BATCH, STEPS = "concat", 8, 40
TIMEOUT = 900


def train(stage2: Params, work: Path, procs: int, seed: int = 0) -> dict[str, float]:
    """``mowm train-policy --variant concat`` in ``work`` on ``procs`` processes; its metrics."""
    work.mkdir()
    overlay = work / "overlay.yaml"
    p = stage2
    overlay.write_text(yaml.safe_dump({
        "base": {"profile": "smoke", "seed": seed},
        "clips": {"root": p.clips.root}, "text": {"root": p.text.root},
        "encoder": {"pretrained": p.encoder.pretrained},
        "latent_wm": {"out": p.latent_wm.out}, "pixel_wm": {"out": p.pixel_wm.out},
        "features": {"root": p.features.root},
        "tracking": {"uri": f"sqlite:///{work / 'mlflow.db'}", "experiment": "test"},
        "policy": {"out": str(work / "policy"), "variants": [VARIANT], "steps": STEPS,
                   "batch_size": GLOBAL_BATCH // procs, "eval_every": STEPS,
                   "checkpoint_every": STEPS, "eval_clips": 16}}))
    launcher = [sys.executable] if procs == 1 else [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node",
        str(procs)]
    cmd = [*launcher, "-m", "mowm.cli", "train-policy", "--variant", VARIANT, "--no-progress",
           "--params", str(ROOT / "params.yaml"), "--params",
           str(ROOT / "workflow" / "params" / "smoke.yaml"), "--params", str(overlay)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT)
    if proc.returncode != 0 and "gloo" in proc.stderr.lower() and "connect" in proc.stderr:
        pytest.skip(f"gloo cannot connect here: {proc.stderr[-300:]}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = work / "policy" / "smoke" / VARIANT
    assert sorted(q.name for q in out.parent.iterdir()) == [VARIANT]  # no rank's temp dir
    return json.loads((out / "metrics.json").read_text())


def test_two_processes_train_the_policy_as_well_as_one(stage2: Params, tmp_path: Path) -> None:
    from mowm.paths import features_dir
    from mowm.policy.features import cache_features

    if not (features_dir(stage2, "training") / "meta.json").is_file():
        cache_features(stage2, progress=False)
    one = train(stage2, tmp_path / "one", 1)
    other_seed = train(stage2, tmp_path / "seed1", 1, seed=1)
    two = train(stage2, tmp_path / "two", 2)
    assert one["step"] == two["step"] == STEPS
    spread = abs(other_seed["action_mse"] - one["action_mse"])
    assert abs(two["action_mse"] - one["action_mse"]) <= 2 * spread, (one, other_seed, two)
