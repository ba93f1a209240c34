"""``train_latent_wm`` under ``torchrun --nproc_per_node 2`` on CPU (gloo) against one process
at the same global batch.

F's loss (eq. 2, teacher forcing) draws no random numbers once dropout is 0, and the two ranks'
batches of a step are the halves of the one process's batch (``DistributedSampler`` interleaves
one permutation), so DDP's averaged gradient is the one process's up to float rounding: the
weights must agree to 1e-4 after every step. Rank 0 alone writes the model, its metrics and the
MLflow run (tagged with the world size).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from safetensors.torch import load_file

sys.path.insert(0, str(Path(__file__).parent))
from wm_synthetic import make_data, smoke_params  # noqa: E402

from mowm.config import ROOT, load_params  # noqa: E402
from mowm.paths import model_dir  # noqa: E402

JOB = Path(__file__).parent / "latent_job.py"
GLOBAL_BATCH, STEPS = 8, 6
TIMEOUT = 600


def run_job(work: Path, procs: int) -> subprocess.CompletedProcess[str]:
    """The stage in ``work`` on ``procs`` processes, each at ``GLOBAL_BATCH / procs``."""
    work.mkdir()
    overlay = work / "overlay.yaml"
    overlay.write_text(yaml.safe_dump({
        "tracking": {"uri": f"sqlite:///{work / 'mlflow.db'}", "experiment": "test"},
        "latent_wm": {"dropout": 0.0, "precision": "fp32", "steps": STEPS,
                      "batch_size": GLOBAL_BATCH // procs, "eval_every": 3}}))
    files = [str(ROOT / "params.yaml"), str(ROOT / "workflow" / "params" / "smoke.yaml"),
             str(overlay)]
    cwd = Path.cwd()
    os.chdir(work)
    try:
        make_data(smoke_params(f"sqlite:///{work / 'mlflow.db'}"), n_train=32, n_val=8)
    finally:
        os.chdir(cwd)
    launcher = [sys.executable] if procs == 1 else [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node",
        str(procs)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([*launcher, str(JOB), str(work), *files], cwd=work, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT)
    if proc.returncode != 0 and "gloo" in proc.stderr.lower() and "connect" in proc.stderr:
        pytest.skip(f"gloo cannot connect here: {proc.stderr[-300:]}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_two_processes_train_the_latent_wm_as_one_at_the_same_global_batch(
        tmp_path: Path) -> None:
    from mlflow import MlflowClient

    one, two = tmp_path / "one", tmp_path / "two"
    run_job(one, 1)
    out = run_job(two, 2)
    assert "rank 1:" in out.stdout and "rank 0:" in out.stdout
    params = load_params(ROOT / "params.yaml", ROOT / "workflow" / "params" / "smoke.yaml",
                         two / "overlay.yaml")
    rel = model_dir(params.latent_wm, params)
    a, b = load_file(one / rel / "model.safetensors"), load_file(two / rel / "model.safetensors")
    assert a.keys() == b.keys()
    start = None
    for k in a:
        diff = float((a[k] - b[k]).abs().max())
        assert diff <= 1e-4 + 1e-4 * float(a[k].abs().max()), (k, diff)
        start = diff if start is None else max(start, diff)
    m1 = json.loads((one / rel / "metrics.json").read_text())
    m2 = json.loads((two / rel / "metrics.json").read_text())
    assert m1["step"] == m2["step"] == STEPS
    assert m2["rollout_l1"] == pytest.approx(m1["rollout_l1"], rel=1e-4)
    # rank 0 alone wrote: one model directory, no other rank's temp dir left beside it
    assert sorted(p.name for p in (two / rel).parent.iterdir()) == [rel.name]
    client = MlflowClient(f"sqlite:///{two / 'mlflow.db'}")
    (run,) = client.search_runs([client.get_experiment_by_name("test").experiment_id])
    assert run.data.tags["mowm.world_size"] == "2" and run.info.status == "FINISHED"
    print(f"max weight difference one vs two processes: {start:.2e}")
