"""Fixtures of the policy tests. The tiny models run on one thread (faster than two for such
sizes, and immune to the OpenMP slowdown when other processes share the cores)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from mowm.config import Params, PolicyConfig, load_params
from tests.conftest import ROOT
from tests.policy.policy_helpers import tiny_cfg


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture
def cfg() -> PolicyConfig:
    return tiny_cfg()


@pytest.fixture(scope="module")
def stage2(tmp_path_factory: pytest.TempPathFactory, tiny_clips: Path) -> Params:
    """Params of the smoke profile whose text cache, encoder and both world models are tiny
    untrained models saved in a temporary directory."""
    from transformers import VJEPA2Model

    from mowm.encoders.embed import instructions
    from mowm.encoders.text import encode_text, save_text_embeddings
    from mowm.encoders.vjepa import build_config
    from mowm.paths import model_dir, text_file
    from mowm.world_models.latent import LatentWorldModel, save_latent_wm
    from mowm.world_models.pixel import PixelWorldModel, save_pixel_wm

    tmp = tmp_path_factory.mktemp("stage2")
    overlay = tmp / "o.yaml"
    overlay.write_text(
        f"base: {{profile: smoke}}\nclips: {{root: {tiny_clips}}}\n"
        f"text: {{root: {tmp / 'text'}}}\nencoder: {{pretrained: {tmp / 'encoder'}}}\n"
        f"latent_wm: {{out: {tmp / 'latent_wm'}}}\npixel_wm: {{out: {tmp / 'pixel_wm'}}}\n"
        f"features: {{root: {tmp / 'features'}, batch_size: 5}}\n"
        f"policy: {{out: {tmp / 'policy'}, variants: [concat, none]}}\n"
        f"tracking: {{uri: 'sqlite:///{tmp / 'mlflow.db'}'}}\n")
    params = load_params(ROOT / "params.yaml", ROOT / "workflow/params/smoke.yaml", overlay)
    torch.manual_seed(0)
    text = encode_text(instructions(params), params.text)
    save_text_embeddings(text_file(params), text)
    enc = load_params(ROOT / "params.yaml", ROOT / "workflow/params/smoke.yaml").encoder
    cfg = build_config(enc, params.clips.image_size)
    VJEPA2Model(cfg).save_pretrained(tmp / "encoder")
    latent = LatentWorldModel(params.latent_wm, params.tokens.grid ** 2, cfg.hidden_size,
                              text.dim, params.clips.T, text.max_tokens)
    torch.nn.init.normal_(latent.head.weight, std=0.02)  # not the copy-last identity
    save_latent_wm(latent, model_dir(params.latent_wm, params))
    pixel = PixelWorldModel.build(params.pixel_wm, text_dim=text.dim, T=params.clips.T,
                                  image_size=params.clips.image_size, grid=params.tokens.grid)
    save_pixel_wm(pixel, model_dir(params.pixel_wm, params))
    return params
