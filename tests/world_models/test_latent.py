"""The latent world model F (eq. 2): shapes, block-causality, text, training, save/load."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from mowm.config import LatentWMConfig
from mowm.world_models.latent import LatentWorldModel, latent_l1, load_latent_wm, save_latent_wm

pytestmark = pytest.mark.usefixtures("one_thread")

N_S, D, DT, T, N_C = 4, 16, 12, 3, 5


def model(seed: int = 0, random_head: bool = True, **kw) -> LatentWorldModel:
    torch.manual_seed(seed)
    cfg = LatentWMConfig(**{"width": 32, "depth": 2, "heads": 4, "dropout": 0.0, **kw})
    m = LatentWorldModel(cfg, N_S, D, DT, T, N_C)
    if random_head:  # the zero-initialised head would hide every dependence
        torch.nn.init.normal_(m.head.weight, std=0.2)
    return m.eval()


def inputs(b: int = 3, k: int = T, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    states = torch.randn(b, k, N_S, D, generator=g)
    text = torch.randn(b, N_C, DT, generator=g)
    mask = torch.ones(b, N_C, dtype=torch.bool)
    mask[0, 3:] = False
    return states, text, mask


@pytest.mark.parametrize("b", [1, 4])
def test_shapes(b: int) -> None:
    m = model()
    s, c, mask = inputs(b)
    assert m(s, c, mask).shape == (b, T, N_S, D)
    assert m(s[:, :1], c, mask).shape == (b, 1, N_S, D)
    assert m.predict(s[:, 0], c, mask).shape == (b, T, N_S, D)
    assert m.predict(s[:, 0], c, mask, steps=2).shape == (b, 2, N_S, D)
    assert m(s, c[:, :2], None).shape == (b, T, N_S, D)  # fewer text tokens, no mask
    with pytest.raises(ValueError, match="frames"):
        m(torch.randn(b, T + 1, N_S, D), c, mask)
    with pytest.raises(ValueError, match="steps"):
        m.predict(s[:, 0], c, mask, steps=T + 1)
    with pytest.raises(ValueError, match="states"):
        m(torch.randn(b, T, N_S + 1, D), c, mask)


def test_untrained_model_copies_the_last_frame() -> None:
    m = model(random_head=False)
    s, c, mask = inputs()
    assert torch.equal(m(s, c, mask), s)
    assert torch.allclose(m.predict(s[:, 0], c, mask), s[:, :1].expand(-1, T, -1, -1))


def test_block_causal() -> None:
    m = model()
    s, c, mask = inputs()
    out = m(s, c, mask)
    for k in range(T - 1):
        s2 = s.clone()
        s2[:, k + 1:] += torch.randn_like(s2[:, k + 1:])
        out2 = m(s2, c, mask)
        assert torch.allclose(out[:, :k + 1], out2[:, :k + 1], atol=1e-6)
        assert not torch.allclose(out[:, k + 1], out2[:, k + 1], atol=1e-4)


def test_text_conditions_and_padding_is_ignored() -> None:
    m = model()
    s, c, mask = inputs()
    out = m(s, c, mask)
    assert not torch.allclose(out, m(s, c + 1.0, mask), atol=1e-4)
    c2 = c.clone()
    c2[0, 3:] = 100.0  # padded tokens of clip 0
    assert torch.allclose(out, m(s, c2, mask), atol=1e-6)


def test_predict_equals_feeding_back_forward() -> None:
    m = model()
    s, c, mask = inputs()
    with torch.no_grad():
        seq, outs = s[:, :1], []
        for _ in range(T):
            nxt = m(seq, c, mask)[:, -1]
            outs.append(nxt)
            seq = torch.cat([seq, nxt[:, None]], 1)
        assert torch.allclose(m.predict(s[:, 0], c, mask), torch.stack(outs, 1), atol=1e-5)


def motion_clips(n: int, seed: int):
    """s_k = base + k * v(c) + wobble: the text names the velocity, so copy-last can be beaten."""
    velocity = torch.randn(2, N_S, D, generator=torch.Generator().manual_seed(99)) * 0.5
    g = torch.Generator().manual_seed(seed)
    which = torch.randint(0, 2, (n,), generator=g)
    base = torch.randn(n, 1, N_S, D, generator=g)
    k = torch.arange(T + 1).view(1, -1, 1, 1).float()
    states = base + k * velocity[which][:, None] + 0.05 * torch.randn(n, T + 1, N_S, D,
                                                                      generator=g)
    text = torch.randn(2, N_C, DT, generator=torch.Generator().manual_seed(7))[which]
    return states, text, torch.ones(n, N_C, dtype=torch.bool)


def test_training_reduces_eq2_and_beats_copy_last() -> None:
    m = model(random_head=False).train()
    s, c, mask = motion_clips(64, 0)
    opt = torch.optim.AdamW(m.parameters(), lr=3e-3)
    first = float(m.loss(s, c, mask).detach())
    for _ in range(60):
        loss = m.loss(s, c, mask)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 0.5 * first
    vs, vc, vm = motion_clips(32, 1)
    m.eval()
    with torch.no_grad():
        rollout = float(latent_l1(m.predict(vs[:, 0], vc, vm), vs[:, 1:]))
    copy = float(latent_l1(vs[:, :1].expand(-1, T, -1, -1), vs[:, 1:]))
    assert rollout < 0.5 * copy


def test_save_load_round_trip(tmp_path: Path) -> None:
    m = model(dropout=0.1)
    m.set_token_stats(torch.arange(D).float(), torch.full((D,), 2.0))
    save_latent_wm(m, tmp_path, extra={"encoder_hash": "abc"})
    back = load_latent_wm(tmp_path)
    s, c, mask = inputs()
    assert back.extra == {"encoder_hash": "abc"} and not back.training
    assert back.cfg.dropout == 0.1 and back.config_dict() == m.config_dict()
    assert torch.equal(back.token_mean, m.token_mean)
    assert torch.allclose(back.predict(s[:, 0], c, mask), m.predict(s[:, 0], c, mask))
    with pytest.raises(FileNotFoundError, match="train-latent-wm"):
        load_latent_wm(tmp_path / "nothing")
