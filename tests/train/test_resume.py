"""A training run killed with SIGKILL after its first checkpoint resumes to bit-identical
weights; torchrun DDP on CPU (gloo) keeps the ranks in sync and resumes too, and a rank that
fell out of step fails the job."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from mowm.train.checkpoint import MODEL_FILE, TRAINER_FILE, list_checkpoints

JOB = Path(__file__).with_name("mlp_job.py")
STEPS = 24  # 5 steps per epoch: the kill and the resume fall inside an epoch
TIMEOUT = 240


def env() -> dict[str, str]:
    return {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONHASHSEED": "0"}


def job(out: Path, *extra: str) -> list[str]:
    return [sys.executable, str(JOB), str(out), "--steps", str(STEPS), "--ckpt-every", "3", *extra]


def assert_same_weights(a: Path, b: Path) -> None:
    wa, wb = load_file(str(a)), load_file(str(b))
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_killed_run_resumes_to_identical_weights(tmp_path: Path, precision: str) -> None:
    """Also in bf16 (autocast on the CPU's AMX units, fp32 master weights)."""
    ref, killed = tmp_path / "ref", tmp_path / "killed"
    prec = ("--precision", precision)
    subprocess.run(job(ref, *prec), check=True, env=env(), timeout=TIMEOUT, capture_output=True)
    proc = subprocess.Popen(job(killed, "--sleep", "0.1", *prec), env=env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + TIMEOUT
    while not list_checkpoints(killed / "checkpoints") and proc.poll() is None:
        assert time.monotonic() < deadline, "no checkpoint appeared"
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL, err.decode()
    assert not (killed / MODEL_FILE).exists()
    steps = [int(p.name.split("_")[1]) for p in list_checkpoints(killed / "checkpoints")]
    assert steps and max(steps) < STEPS
    out = subprocess.run(job(killed, *prec), env=env(), timeout=TIMEOUT, capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stderr
    state = json.loads((killed / TRAINER_FILE).read_text())
    assert state["step"] == STEPS and 0 < state["resumed_from_step"] < STEPS
    assert state["resumed_from_step"] % 5 != 0  # resumed mid-epoch
    assert_same_weights(ref / MODEL_FILE, killed / MODEL_FILE)
    assert json.loads((ref / TRAINER_FILE).read_text())["loss"] == state["loss"]


def test_torchrun_ddp_gloo(tmp_path: Path) -> None:
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node",
           "2", *job(out)[1:]]
    for _ in range(2):  # the second run resumes from the final checkpoint and stops at once
        proc = subprocess.run(cmd, env=env(), timeout=TIMEOUT, capture_output=True, text=True)
        if proc.returncode != 0 and "gloo" in proc.stderr.lower() and "connect" in proc.stderr:
            pytest.skip(f"gloo cannot connect here: {proc.stderr[-300:]}")
        assert proc.returncode == 0, proc.stderr[-3000:]
    assert_same_weights(out / MODEL_FILE, out / "rank1.safetensors")
    state = json.loads((out / TRAINER_FILE).read_text())
    assert state["step"] == STEPS and state["resumed_from_step"] == STEPS
    ckpt = json.loads((list_checkpoints(out / "checkpoints")[-1] / TRAINER_FILE).read_text())
    assert ckpt["world_size"] == 2 and len(ckpt["rng"]) == 2


def test_ranks_out_of_step_fail_the_job(tmp_path: Path) -> None:
    """The trainer compares every rank's weights at the end: a job whose rank 1 drifted (its
    weights nudged outside the optimiser) fails, and writes no model."""
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node",
           "2", *job(out, "--diverge")[1:]]
    proc = subprocess.run(cmd, env=env(), timeout=TIMEOUT, capture_output=True, text=True)
    if proc.returncode != 0 and "gloo" in proc.stderr.lower() and "connect" in proc.stderr:
        pytest.skip(f"gloo cannot connect here: {proc.stderr[-300:]}")
    assert proc.returncode != 0
    assert "hold different weights" in proc.stderr, proc.stderr[-3000:]
    assert not (out / MODEL_FILE).exists()
