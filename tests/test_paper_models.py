"""The paper overlay's models at their real shapes (workflow/params/paper.yaml; issue 18): the
world models and encoders built and run in FakeTensorMode (shapes only: no weights, no memory),
then every variant's policy for real on features of the shapes they produce."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
import torch

from mowm.config import Params, load_params
from mowm.paper_models import build_policy, build_world_models, parameters
from tests.conftest import ROOT

PAPER = ROOT / "workflow" / "params" / "paper.yaml"


@pytest.fixture(scope="module")
def paper() -> tuple[Params, Any, dict[str, Any]]:
    """The paper's params, its models (fake weights) and what one pass of each gives."""
    from torch._subclasses.fake_tensor import FakeTensorMode

    from mowm.encoders.vjepa import encode_frames

    params = load_params(ROOT / "params.yaml", PAPER)
    c, t = params.clips, params.text
    with FakeTensorMode(allow_non_fake_inputs=True), torch.no_grad():
        m = build_world_models(params, init=False)
        ids = torch.zeros(1, t.max_tokens, dtype=torch.long)
        text = m.text(input_ids=ids)
        frame = torch.zeros(1, 3, c.image_size, c.image_size)
        tokens = encode_frames(m.encoder, frame, params.tokens.grid)
        mask = torch.ones(1, t.max_tokens, dtype=torch.bool)
        states = tokens[:, None].expand(1, c.T, *tokens.shape[1:])
        out = {
            "text_tokens": tuple(text.last_hidden_state.shape),
            "text_pooled": tuple(text.pooler_output.shape),
            "tokens": tuple(tokens.shape),
            "latent": tuple(m.latent(states, text.last_hidden_state, mask).shape),
            "pixel": tuple(m.pixel.features(frame, text.last_hidden_state, mask).shape),
            "sizes": {"encoder": parameters(m.encoder), "unet": parameters(m.pixel.unet),
                      "vae": parameters(m.pixel.codec.vae), "latent": parameters(m.latent),
                      "text": parameters(m.text)},
        }
    return params, m, out


def test_paper_models_have_the_checkpoints_sizes(paper) -> None:
    _, _, out = paper
    s = out["sizes"]
    assert 0.95e9 < s["encoder"] < 1.1e9  # V-JEPA 2 ViT-g
    assert 1.45e9 < s["unet"] < 1.6e9 and 0.09e9 < s["vae"] < 0.11e9  # SVD img2vid
    assert 0.35e9 < s["latent"] < 0.45e9  # "24 layers, approximately 400M parameters"
    assert 0.06e9 < s["text"] < 0.07e9  # CLIP ViT-B/32 text


def test_the_dimensions_line_up_end_to_end(paper) -> None:
    params, m, out = paper
    grid, T, n_c = params.tokens.grid, params.clips.T, params.text.max_tokens
    d_text, d_tok = m.text_dim, m.token_dim
    assert out["text_tokens"] == (1, n_c, d_text) and out["text_pooled"] == (1, d_text)
    assert out["tokens"] == (1, grid * grid, d_tok)  # ViT-g's 16 x 16 patches at 256 px
    assert out["latent"] == (1, T, grid * grid, d_tok)  # F forecasts the next frames' tokens
    assert out["pixel"] == (1, T, grid * grid, m.pixel.c_low)  # eq. 3: Phi_pixel


@pytest.mark.parametrize("variant", load_params(ROOT / "params.yaml", PAPER).policy.variants)
def test_every_policy_takes_the_paper_features(paper, variant: str) -> None:
    """Eq. 4-7 at the paper's sizes: the policy (real weights, it is small) trains and samples
    on features of the shapes the world models give."""
    params, m, out = paper
    torch.manual_seed(0)  # two sampling steps: the shapes are those of the paper's ten
    params = dataclasses.replace(params, policy=dataclasses.replace(params.policy,
                                                                    diffusion_steps_sample=2))
    policy = build_policy(params, variant, m)
    b, g = 2, torch.Generator().manual_seed(0)
    c = params.clips
    n = 16
    policy.fit_statistics(torch.randn(n, 7, generator=g) * 0.3, torch.randn(n, 15, generator=g),
                          torch.randn(n, 24, generator=g), torch.randn(n, 6, generator=g))
    feats = {"phi_pixel": torch.randn(b, *out["pixel"][1:], generator=g),
             "phi_latent": torch.randn(b, *out["latent"][1:], generator=g),
             "text_pooled": torch.randn(b, out["text_pooled"][1], generator=g),
             "frame": torch.rand(b, 3, c.image_size, c.image_size, generator=g),
             "scene_obs": torch.randn(b, 24, generator=g),
             "robot_obs": torch.randn(b, 15, generator=g),
             "target_obs": torch.randn(b, 6, generator=g)}
    batch = {k: v for k, v in feats.items() if k in policy.needs()}
    loss = policy({**batch, "actions": torch.rand(b, c.chunk_len, 7, generator=g) - 0.5})
    assert loss.ndim == 0 and torch.isfinite(loss)
    policy.eval()
    chunk = policy.sample(batch, generator=torch.Generator().manual_seed(1), snap=True)
    assert chunk.shape == (b, c.chunk_len, 7) and torch.isfinite(chunk).all()
