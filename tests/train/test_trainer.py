"""Unit tests of the shared trainer: schedules, optimiser groups, checkpoints, eval, errors."""

from __future__ import annotations

import json
import math
import os
import random
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from torch import nn

from mowm.io import LockHeld, hold_lock
from mowm.train import TrainConfig, Trainer, seed_everything
from mowm.train.checkpoint import (
    HOLD_ENV,
    MODEL_FILE,
    TRAINER_FILE,
    latest_checkpoint,
    list_checkpoints,
    load_checkpoint,
    rng_state,
    save_checkpoint,
)
from mowm.train.optim import build_optimizer, cosine_lr, cosine_weight_decay

sys.path.insert(0, str(Path(__file__).parent))
from mlp_job import Regression, config, make_loss, make_model  # noqa: E402


def fit(out: Path, steps: int = 8, ckpt_every: int = 3, **kw) -> tuple[Trainer, nn.Module]:
    seed_everything(0)
    model = make_model()
    trainer = Trainer(model, Regression(), kw.pop("loss_fn", make_loss()),
                      kw.pop("cfg", config(steps, ckpt_every)), out, stage="unit", track=False,
                      progress=False, **kw)
    trainer.fit()
    return trainer, model


def test_cosine_schedule_with_warmup() -> None:
    lrs = [cosine_lr(s, lr=1.0, total=10, warmup=2, final_lr=0.1) for s in range(10)]
    assert lrs[:2] == [0.5, 1.0] and lrs[2] == 1.0
    assert all(a >= b for a, b in zip(lrs[2:], lrs[3:], strict=False))
    assert cosine_lr(10, lr=1.0, total=10, warmup=2, final_lr=0.1) == pytest.approx(0.1)
    assert cosine_lr(6, lr=1.0, total=10, warmup=2) == pytest.approx(0.5)
    assert cosine_weight_decay(5, start=0.04, end=None, total=10) == 0.04
    assert cosine_weight_decay(0, start=0.04, end=0.4, total=10) == pytest.approx(0.04)
    assert cosine_weight_decay(10, start=0.04, end=0.4, total=10) == pytest.approx(0.4)


def test_optimizer_groups_and_config() -> None:
    model = nn.Sequential(nn.Linear(3, 4), nn.LayerNorm(4), nn.Linear(4, 1))
    model[2].weight.requires_grad_(False)
    opt = build_optimizer(model, TrainConfig(steps=1, weight_decay=0.3))
    decay, other = opt.param_groups
    assert decay["weight_decay"] == 0.3 and [p.shape for p in decay["params"]] == [(4, 3)]
    assert other["weight_decay"] == 0.0 and len(other["params"]) == 4  # biases and norm
    with pytest.raises(ValueError, match="warmup"):
        TrainConfig(steps=2, warmup=3)

    @dataclass(frozen=True)
    class Section:
        steps: int = 5
        lr: float = 3e-4
        betas: list[float] | None = None
        width: int = 64  # not a trainer field

    cfg = TrainConfig.from_section(Section(betas=[0.9, 0.95]), seed=7)
    assert (cfg.steps, cfg.lr, cfg.betas, cfg.seed) == (5, 3e-4, (0.9, 0.95), 7)


def test_checkpoint_round_trip(tmp_path: Path) -> None:
    seed_everything(1)
    model = make_model()
    opt = build_optimizer(model, config(4, 1))
    model(torch.randn(2, 6)).sum().backward()
    opt.step()
    state = rng_state()
    expected = (torch.rand(3), np.random.rand(), random.random())
    path = save_checkpoint(tmp_path, 1, model, opt, [state], {"config": {}, "loss": 0.5})
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / f".step_00000002.tmp-{dead.pid}").mkdir()  # a killed write
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (tmp_path / f".step_00000003.tmp-{live.pid}").mkdir()  # another run writing now
        ckpt = latest_checkpoint(tmp_path)
        assert (tmp_path / f".step_00000003.tmp-{live.pid}").is_dir()  # never its files
    finally:
        live.kill()
        live.wait()
    assert ckpt is not None and ckpt.path == path and ckpt.step == 1
    assert not (tmp_path / f".step_00000002.tmp-{dead.pid}").exists()
    seed_everything(2)
    model2 = make_model()
    opt2 = build_optimizer(model2, config(4, 1))
    assert load_checkpoint(ckpt, model2, opt2, rank=0, world_size=1)
    assert (torch.rand(3).tolist(), np.random.rand(), random.random()) == (
        expected[0].tolist(), expected[1], expected[2])
    for a, b in zip(model.parameters(), model2.parameters(), strict=True):
        assert torch.equal(a, b)
    sa, sb = opt.state_dict(), opt2.state_dict()
    assert sa["param_groups"] == sb["param_groups"]
    for pid, st in sa["state"].items():
        for k, v in st.items():
            assert torch.equal(v, sb["state"][pid][k])
    assert not load_checkpoint(ckpt, model2, opt2, rank=0, world_size=2)  # other world size


def test_fit_writes_model_and_prunes_checkpoints(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    trainer, model = fit(tmp_path, steps=8, ckpt_every=3)
    assert [p.name for p in list_checkpoints(tmp_path / "checkpoints")] == [
        "step_00000006", "step_00000008"]  # keep_checkpoints=2, and always the final step
    weights = load_file(str(tmp_path / MODEL_FILE))
    assert torch.equal(weights["0.weight"], model[0].weight.detach())
    summary = json.loads((tmp_path / TRAINER_FILE).read_text())
    assert summary["step"] == 8 and math.isfinite(summary["loss"])
    # a finished run is not trained again, and resume-free settings keep it so
    assert trainer.fit().step == 8
    fit(tmp_path, steps=8, ckpt_every=4)
    assert not list(tmp_path.glob("checkpoints.superseded-*"))
    # other settings (or model, or data) start over; the old checkpoints are kept aside
    fit(tmp_path, cfg=TrainConfig(steps=8, batch_size=8, lr=1e-3))
    moved = list(tmp_path.glob("checkpoints.superseded-*"))
    assert len(moved) == 1 and [p.name for p in list_checkpoints(moved[0])] == [
        "step_00000006", "step_00000008"]
    assert [p.name for p in list_checkpoints(tmp_path / "checkpoints")] == [
        "step_00000008"]  # the new run's own (its checkpoint_every is the default)
    # and back within the same second: every old run is kept, under its own name
    import mowm.train.trainer as trainer_module

    monkeypatch.setattr(trainer_module.time, "strftime", lambda *_: "20261213T000000")
    fit(tmp_path, steps=8, ckpt_every=3)
    fit(tmp_path, cfg=TrainConfig(steps=8, batch_size=8, lr=1e-3))
    assert len(list(tmp_path.glob("checkpoints.superseded-*"))) == 3


def _weights(out: Path) -> dict[str, torch.Tensor]:
    return load_file(str(out / MODEL_FILE))


def test_resume_skips_checkpoints_that_do_not_load(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture) -> None:
    fit(tmp_path / "ref", steps=8, ckpt_every=3)
    out = tmp_path / "run"
    fit(out, steps=8, ckpt_every=3)  # checkpoints 6 and 8
    newest = out / "checkpoints" / "step_00000008" / MODEL_FILE
    newest.write_bytes(newest.read_bytes()[:100])  # truncated
    capsys.readouterr()
    fit(out, steps=8, ckpt_every=3)
    err = capsys.readouterr().err
    assert "step_00000008: skipped, it does not load" in err and "step_00000006 (step 6" in err
    ref = _weights(tmp_path / "ref")
    assert all(torch.equal(v, ref[k]) for k, v in _weights(out).items())
    # nothing loads (the state files of both are garbage): a fresh start, the same weights
    for p in list_checkpoints(out / "checkpoints"):
        (p / TRAINER_FILE).write_text("{not json")
    fit(out, steps=8, ckpt_every=3)
    assert "no checkpoint loads; starting fresh" in capsys.readouterr().err
    assert all(torch.equal(v, ref[k]) for k, v in _weights(out).items())


def test_second_run_on_the_same_output_fails_at_once(tmp_path: Path) -> None:
    held = hold_lock(tmp_path / ".checkpoints.lock", "another test run")
    try:
        with pytest.raises(LockHeld, match=rf"unit: another run is training into .*pid "
                                           rf"{os.getpid()}"):
            fit(tmp_path)
        assert not (tmp_path / MODEL_FILE).exists()
    finally:
        held.close()
    fit(tmp_path)  # released: it trains
    assert (tmp_path / MODEL_FILE).is_file()


def test_eval_does_not_change_training(tmp_path: Path) -> None:
    calls: list[int] = []

    def eval_fn(model: nn.Module, step: int) -> dict[str, float]:
        assert not model.training and not torch.is_grad_enabled()
        calls.append(step)
        return {"noise": float(torch.randn(()))}  # draws from the training RNG

    fit(tmp_path / "a", steps=7)
    fit(tmp_path / "b", steps=7, eval_fn=eval_fn, eval_every=2)
    assert calls == [2, 4, 6, 7]
    wa = load_file(str(tmp_path / "a" / MODEL_FILE))
    wb = load_file(str(tmp_path / "b" / MODEL_FILE))
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


def test_non_finite_loss_is_an_error(tmp_path: Path) -> None:
    def bad(model: nn.Module, batch: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        return model(batch[0]).sum() * float("nan")

    with pytest.raises(FloatingPointError, match="step 1"):
        fit(tmp_path, loss_fn=bad)
    assert not (tmp_path / MODEL_FILE).exists()


def test_too_small_dataset(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no full batch"):
        fit(tmp_path, cfg=TrainConfig(steps=2, batch_size=64))


def test_hold_after_checkpoint_waits_in_the_named_stage_only(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mowm.train.checkpoint as checkpoint_module

    slept: list[float] = []
    monkeypatch.setattr(checkpoint_module.time, "sleep", slept.append)
    monkeypatch.setenv(HOLD_ENV, "other_stage:5")
    fit(tmp_path / "a", steps=6, ckpt_every=3)
    assert slept == []
    monkeypatch.setenv(HOLD_ENV, "unit:0.5")
    fit(tmp_path / "b", steps=6, ckpt_every=3)
    assert slept == [0.5, 0.5]  # after the checkpoints of steps 3 and 6
    monkeypatch.setenv(HOLD_ENV, "unit:soon")
    with pytest.raises(ValueError, match=HOLD_ENV):
        fit(tmp_path / "c", steps=6, ckpt_every=3)
