"""The main job killed (kill -9) in a training stage and in an evaluation stage, then rerun,
ends with the same tables as the uninterrupted smoke run (issue 6's reliability check)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import yaml
from workflow_helpers import (
    ROOT,
    SMOKE,
    SMOKE_TIMEOUT_S,
    SmokeRun,
    assert_same_tables,
    run_snakemake,
    snakemake_env,
)

from mowm.train.checkpoint import HOLD_ENV
from mowm.world_models.train_latent import STAGE as LATENT_STAGE

POLL_S = 0.05


def _has_chain(path: Path) -> bool:
    if not path.is_file():
        return False
    return any(json.loads(line).get("kind") == "chain"
               for line in path.read_text().splitlines()[:-1] if line.strip())


def _run_until(wf: Path, targets: list[str], ready: Callable[[], bool],
               hold: str | None = None) -> None:
    """Start the main job, and kill -9 its whole process group once ``ready()`` holds (asserting
    that the job was still running then). ``hold``: ``<stage>:<seconds>``, that training stage
    waits so long after each checkpoint (:func:`mowm.train.checkpoint.hold_after_checkpoint`),
    so the kill lands before its output however fast the machine is."""
    env = snakemake_env()
    if hold is not None:
        env[HOLD_ENV] = hold
    env["MLFLOW_TRACKING_URI"] = f"sqlite:///{wf.resolve() / 'mlflow.db'}"
    with open(wf / "killed_run.log", "a") as log:
        cmd = [sys.executable, "-m", "snakemake", "--cores", "2", *targets, "--rerun-incomplete",
               "--configfile", SMOKE]
        proc = subprocess.Popen(cmd, cwd=wf, env=env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        deadline = time.monotonic() + SMOKE_TIMEOUT_S
        try:
            while not ready():
                assert proc.poll() is None, f"the job ended before the kill: {proc.returncode}"
                assert time.monotonic() < deadline, "the kill point never came"
                time.sleep(POLL_S)
            assert proc.poll() is None, "the job ended before the kill"
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    # a killed snakemake leaves its lock behind (and its outputs marked incomplete, hence
    # --rerun-incomplete): what a user types before rerunning
    unlock = run_snakemake(["--unlock", "--cores", "2", "--configfile", SMOKE], cwd=wf)
    assert unlock.returncode == 0, unlock.stdout[-2000:]


def test_killed_main_job_ends_with_the_same_tables(smoke_run: SmokeRun,
                                                  workflow_copy: Callable[[], Path]) -> None:
    assert smoke_run.proc.returncode == 0, smoke_run.proc.stdout[-4000:]
    smoke = yaml.safe_load((ROOT / SMOKE).read_text())
    profile = smoke["base"]["profile"]
    reports = f"reports/{profile}"
    targets = [f"{reports}/table1.md", f"{reports}/table2.md"]
    wf = workflow_copy()

    # 1. killed in a training stage, after its first complete checkpoint, before its output
    ckpt = wf / "checkpoints" / LATENT_STAGE / profile
    model = wf / "models" / "latent_wm" / profile
    # (a complete checkpoint: step_* is renamed into place; .step_*.tmp-* is a write under way)
    _run_until(wf, targets, lambda: ckpt.is_dir() and any(ckpt.glob("step_*")),
               hold=f"{LATENT_STAGE}:{SMOKE_TIMEOUT_S}")
    assert not model.exists(), "the training stage had finished before the kill"

    # 2. killed in an evaluation stage, after its first chain
    variant = yaml.safe_load((ROOT / "params.yaml").read_text())["policy"]["variants"][0]
    seed = smoke["rollout"]["seeds"][0]
    chains = (wf / "results" / profile / "eval" / f"mowm_{variant}_D" / f"seed_{seed}" /
              "results.jsonl")
    _run_until(wf, targets, lambda: _has_chain(chains))
    assert model.is_dir(), "the rerun did not finish the killed training stage"

    # 3. the rerun finishes, resumes the training from its checkpoint, and the tables agree
    proc = run_snakemake(["--cores", "2", *targets, "--rerun-incomplete", "--configfile", SMOKE],
                         cwd=wf, timeout=SMOKE_TIMEOUT_S)
    assert proc.returncode == 0, proc.stdout[-6000:]
    log = (wf / "logs" / "train_latent_wm" / f"{profile}.log").read_text()
    assert "resum" in log.lower(), log[-2000:]
    assert_same_tables(wf / reports, smoke_run.wf / reports, ("uninterrupted", "killed and rerun"))
