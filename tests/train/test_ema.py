"""EMA weights in the shared trainer (mowm.train.ema): the average is what eval sees and what
is saved, training itself is unchanged, and a resumed run ends with the same average."""

from __future__ import annotations

import dataclasses
import shutil
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file
from torch import nn

from mowm.train import TrainConfig, Trainer, seed_everything
from mowm.train.checkpoint import MODEL_FILE, list_checkpoints

sys.path.insert(0, str(Path(__file__).parent))
from mlp_job import Regression, config, make_loss, make_model  # noqa: E402

DECAY = 0.8
STEPS = 8


def fit(out: Path, ema: float, eval_fn=None) -> nn.Module:
    seed_everything(0)
    model = make_model()
    cfg = dataclasses.replace(config(STEPS, 3), ema=ema)
    Trainer(model, Regression(), make_loss(), cfg, out, stage="unit", track=False,
            progress=False, eval_fn=eval_fn, eval_every=1).fit()
    return model


def recorder(seen: list[dict[str, torch.Tensor]]):
    def eval_fn(model: nn.Module, step: int) -> dict[str, float]:
        seen.append({k: v.detach().clone() for k, v in model.state_dict().items()})
        return {}

    return eval_fn


def test_ema_is_evaluated_and_saved_and_training_is_unchanged(tmp_path: Path) -> None:
    raw: list[dict[str, torch.Tensor]] = []
    avg: list[dict[str, torch.Tensor]] = []
    fit(tmp_path / "raw", 0.0, recorder(raw))
    model = fit(tmp_path / "ema", DECAY, recorder(avg))
    assert len(raw) == len(avg) == STEPS
    # diffusers' EMAModel: decay min(DECAY, (1 + n) / (10 + n)), n = update - 1 (0: a copy)
    expect = {k: v.clone() for k, v in raw[0].items()}
    for i in range(1, STEPS):
        n = i  # the (i + 1)-th update
        d = min(DECAY, (1 + n) / (10 + n))
        for k in expect:
            expect[k] = expect[k] - (1 - d) * (expect[k] - raw[i][k])
    for k in expect:
        torch.testing.assert_close(avg[-1][k], expect[k])
        assert not torch.equal(avg[-1][k], raw[-1][k])
    saved = load_file(str(tmp_path / "ema" / MODEL_FILE))
    for k, v in saved.items():
        assert torch.equal(v, avg[-1][k]) and torch.equal(model.state_dict()[k], v)


def test_resumed_run_ends_with_the_same_average(tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    fit(ref, DECAY)
    part = tmp_path / "part"
    shutil.copytree(ref, part)
    (part / MODEL_FILE).unlink()
    newest = list_checkpoints(part / "checkpoints")[-1]
    shutil.rmtree(newest)  # as if killed between step 6 and 8
    assert list_checkpoints(part / "checkpoints")[-1].name == "step_00000006"
    fit(part, DECAY)
    a, b = load_file(str(ref / MODEL_FILE)), load_file(str(part / MODEL_FILE))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_bad_decay() -> None:
    with pytest.raises(ValueError, match="ema"):
        TrainConfig(steps=2, ema=1.0)
