"""Tests of the run fingerprint: what changes it, and what a resume may change freely."""

from __future__ import annotations

import dataclasses

import torch
from torch import nn
from torch.utils.data import TensorDataset

from mowm.train.fingerprint import jsonable_config, run_fingerprint
from mowm.train.optim import TrainConfig

DATA = TensorDataset(torch.arange(12, dtype=torch.float32).view(6, 2))


def _fp(cfg: TrainConfig, params=None, model=None, data=DATA) -> str:
    return run_fingerprint(cfg, params or {"width": 4}, model or nn.Linear(2, 4), data)


def test_same_run_same_fingerprint() -> None:
    cfg = TrainConfig(steps=10)
    assert _fp(cfg) == _fp(TrainConfig(steps=10))
    assert len(_fp(cfg)) == 16


def test_resume_free_keys_do_not_change_it() -> None:
    cfg = TrainConfig(steps=10)
    free = dataclasses.replace(cfg, checkpoint_every=3, log_every=2, num_workers=1)
    assert _fp(cfg) == _fp(free)
    assert _fp(cfg, {"width": 4, "threads": 1}) == _fp(cfg, {"width": 4, "threads": 2})


def test_settings_params_shapes_and_data_change_it() -> None:
    cfg = TrainConfig(steps=10)
    base = _fp(cfg)
    assert _fp(dataclasses.replace(cfg, lr=2e-4)) != base
    assert _fp(cfg, {"width": 5}) != base
    assert _fp(cfg, model=nn.Linear(2, 5)) != base
    assert _fp(cfg, data=TensorDataset(torch.ones(6, 2))) != base


def test_jsonable_config_is_plain_json() -> None:
    doc = jsonable_config(TrainConfig(steps=3))
    assert doc["steps"] == 3 and doc["betas"] == [0.9, 0.999]


def test_instruction_snap_is_a_rollout_setting() -> None:
    cfg = TrainConfig(steps=10)
    assert _fp(cfg, {"policy": {"lr": 1.0, "instruction_snap": True}}) == _fp(
        cfg, {"policy": {"lr": 1.0, "instruction_snap": False}})
