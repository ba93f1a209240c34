"""Tests of ``mowm bench gpu`` on the CPU: the timing path of every model of the paper's run,
on models of the smoke profile's sizes (the paper's sizes are built by the meta-device test,
tests/test_paper_models.py; they need a GPU to run)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from mowm.bench import gpu
from mowm.config import load_params
from mowm.paper_models import PaperModels

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "workflow" / "params" / "smoke.yaml"


@pytest.fixture(scope="module")
def small():
    """The smoke params and models of the smoke sizes in :class:`PaperModels`' places."""
    from transformers import CLIPTextConfig, CLIPTextModel, VJEPA2Model

    from mowm.encoders.vjepa import build_config
    from mowm.world_models.latent import LatentWorldModel
    from mowm.world_models.pixel import PixelWorldModel

    params = load_params(ROOT / "params.yaml", SMOKE)
    c, t = params.clips, params.text
    torch.manual_seed(0)
    encoder = VJEPA2Model(build_config(params.encoder, c.image_size))
    text = CLIPTextModel(CLIPTextConfig(hidden_size=32, intermediate_size=64,
                                        num_hidden_layers=1, num_attention_heads=2,
                                        vocab_size=128, max_position_embeddings=t.max_tokens,
                                        bos_token_id=0, eos_token_id=1, pad_token_id=1))
    pixel = PixelWorldModel.build(params.pixel_wm, text_dim=32, T=c.T, image_size=c.image_size,
                                  grid=params.tokens.grid)
    latent = LatentWorldModel(params.latent_wm, params.tokens.grid ** 2,
                              encoder.config.hidden_size, 32, c.T, t.max_tokens)
    return params, PaperModels(encoder, text, pixel, latent)


def test_every_model_gets_a_step_time_and_its_peak_memory(small) -> None:
    params, models = small
    figures = gpu.time_jobs(params, models, torch.device("cpu"), gpu.MODELS, steps=1)
    by = {(f.section, f.name): f for f in figures}
    trained = ["pixel_wm", "latent_wm", *(f"policy_{v}" for v in params.policy.variants)]
    for name in trained:
        f = by[(name, "s per bf16 train step")]
        assert f.value > 0 and f.detail["batch"] > 0 and f.detail["parameters"] > 0
        assert by[(name, "peak memory")].value > 0
    for name in ("text", "encoder", "vae"):
        assert by[(name, "s per bf16 inference")].value > 0


def test_a_model_that_does_not_fit_is_reported_and_the_next_one_runs(
        small, monkeypatch: pytest.MonkeyPatch) -> None:
    params, models = small
    real = gpu.jobs

    def jobs(*a, **kw):
        out = real(*a, **kw)

        def oom():
            raise torch.OutOfMemoryError("CUDA out of memory (simulated)")

        return [(out[0][0], oom), *out[1:]]

    monkeypatch.setattr(gpu, "jobs", jobs)
    figures = gpu.time_jobs(params, models, torch.device("cpu"), ("text", "latent_wm"), steps=1)
    assert figures[0].section == "text" and figures[0].name == "out of memory"
    assert math.isnan(figures[0].value)
    assert any(f.section == "latent_wm" and f.value > 0 for f in figures)
