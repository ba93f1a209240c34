"""Tests of ``mowm bench train``: every trainer's step builds at the profile's sizes, runs in
both precisions, and the figures compare each with the bf16 ceiling of the same run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from mowm.bench.train import profile_split, stage_steps, step_fn
from mowm.cli import main
from mowm.config import load_params

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "workflow" / "params" / "smoke.yaml"


@pytest.mark.parametrize("kind", ["fp32", "bf16"])
def test_every_trainer_step_runs_on_the_smoke_sizes(kind: str) -> None:
    params = load_params(ROOT / "params.yaml", SMOKE)
    steps = stage_steps(params)
    assert {"pretrain_encoder", "train_latent_wm", "train_latent_decoder",
            "train_pixel_wm"} <= set(steps)
    assert {f"train_policy[{v}]" for v in params.policy.variants} <= set(steps)
    for name, build in steps.items():
        st = build()
        before = [p.detach().clone() for p in st.model.parameters() if p.requires_grad]
        step_fn(st, kind)()
        after = [p for p in st.model.parameters() if p.requires_grad]
        assert any(not torch.equal(a, b) for a, b in zip(before, after, strict=True)), name
        assert all(p.dtype == torch.float32 for p in after), name  # fp32 master weights


def test_profile_split_adds_up() -> None:
    params = load_params(ROOT / "params.yaml", SMOKE)
    st = stage_steps(params)["train_latent_decoder"]()
    split = profile_split(step_fn(st, "fp32"), 1)
    assert split["wall"] > 0
    assert split["small"] + split["large"] + split["framework"] == pytest.approx(
        split["wall"], rel=0.05) or split["small"] + split["large"] > split["wall"]


def test_bench_train_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "train.json"
    assert main(["bench", "train", "--params", str(ROOT / "params.yaml"), "--params",
                 str(SMOKE), "--quick", "--stages", "train_latent_decoder", "--json",
                 str(out)]) == 0
    figs = {(f["section"], f["name"]): f for f in json.loads(out.read_text())["figures"]}
    for kind in ("fp32", "bf16"):
        assert figs[("train_latent_decoder", f"{kind} s/step")]["value"] > 0
        assert figs[("train_latent_decoder", f"{kind} achieved / bf16 ceiling")]["unit"] == "%"
    assert ("train_latent_decoder", "bf16 speed-up over fp32") in figs
    assert any(s == "ceiling" for s, _ in figs)
    assert main(["bench", "train", "--params", str(ROOT / "params.yaml"), "--stages",
                 "train_nothing"]) == 1  # an unknown stage: one error naming it
