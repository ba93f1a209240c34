"""Tests of the diffusion action head (eq. 7): diffusers' schedulers, shapes, deterministic
sampling, and that it learns a condition -> action mapping."""

from __future__ import annotations

import pytest
import torch
from diffusers import DDIMScheduler, DDPMScheduler

from mowm.config import PolicyConfig
from mowm.policy.head import DiffusionHead, HeadCondition
from tests.policy.policy_helpers import ACTION_DIM, CHUNK, D_TEXT, N_S, STATE_DIM, T, tiny_cfg


def _head(cfg: PolicyConfig, seed: int = 0) -> DiffusionHead:
    torch.manual_seed(seed)
    return DiffusionHead(cfg, cond_dim=cfg.dim, n_tokens=N_S, steps=T, state_dim=STATE_DIM,
                         text_dim=D_TEXT, chunk=CHUNK, action_dim=ACTION_DIM)


def _cond(cfg: PolicyConfig, b: int = 2, steps: int = T, seed: int = 0) -> HeadCondition:
    g = torch.Generator().manual_seed(seed)
    return HeadCondition(tokens=torch.randn(b, steps, N_S, cfg.dim, generator=g),
                         state=torch.randn(b, STATE_DIM, generator=g),
                         text=torch.randn(b, D_TEXT, generator=g))


def test_schedulers_are_diffusers(cfg: PolicyConfig) -> None:
    h = _head(cfg)
    assert type(h.noise_scheduler) is DDPMScheduler and type(h.sampler) is DDIMScheduler
    assert h.noise_scheduler.config.num_train_timesteps == cfg.diffusion_steps_train
    assert h.noise_scheduler.config.prediction_type == "epsilon"
    assert h.sampler.config.num_train_timesteps == cfg.diffusion_steps_train
    assert type(_head(tiny_cfg(sampler="ddpm")).sampler) is DDPMScheduler


@pytest.mark.parametrize("sampler", ["ddim", "ddpm"])
def test_sample_shape_steps_and_range(sampler: str) -> None:
    cfg = tiny_cfg(sampler=sampler)
    h = _head(cfg).eval()
    calls: list[int] = []
    denoise = h.denoise
    h.denoise = lambda *a: (calls.append(1), denoise(*a))[1]  # type: ignore[method-assign]
    a = h.sample(_cond(cfg, b=3), generator=torch.Generator().manual_seed(0))
    assert a.shape == (3, CHUNK, ACTION_DIM) and torch.isfinite(a).all()
    assert len(calls) == cfg.diffusion_steps_sample
    assert a.abs().max() <= 1.0 + 1e-5  # the schedulers clip to the normalised range
    calls.clear()  # another step count than the trained one (a rollout setting)
    assert h.sample(_cond(cfg, b=3), steps=2).shape == (3, CHUNK, ACTION_DIM)
    assert len(calls) == 2
    with pytest.raises(ValueError, match="diffusion_steps_sample: 0 must be in"):
        h.sample(_cond(cfg), steps=0)


def test_sample_deterministic_with_generator(cfg: PolicyConfig) -> None:
    h = _head(cfg).eval()
    c = _cond(cfg)
    a1 = h.sample(c, generator=torch.Generator().manual_seed(7))
    a2 = h.sample(c, generator=torch.Generator().manual_seed(7))
    a3 = h.sample(c, generator=torch.Generator().manual_seed(8))
    assert torch.equal(a1, a2) and not torch.allclose(a1, a3)
    assert torch.equal(a1, _head(cfg).eval().sample(c, torch.Generator().manual_seed(7)))


def test_loss_scalar_and_reproducible(cfg: PolicyConfig) -> None:
    h = _head(cfg)
    c, a = _cond(cfg), torch.rand(2, CHUNK, ACTION_DIM) * 2 - 1
    l1 = h.loss(c, a, generator=torch.Generator().manual_seed(0))
    l2 = h.loss(c, a, generator=torch.Generator().manual_seed(0))
    assert l1.ndim == 0 and torch.isfinite(l1) and torch.equal(l1, l2)
    l1.backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in h.parameters())


def test_single_step_condition(cfg: PolicyConfig) -> None:
    """The ``none`` variant's Phi_final has one time step; more than T steps is an error."""
    h = _head(cfg).eval()
    assert h.sample(_cond(cfg, steps=1)).shape == (2, CHUNK, ACTION_DIM)
    with pytest.raises(ValueError, match="condition tokens"):
        h.sample(_cond(cfg, steps=T + 1))
    with pytest.raises(ValueError, match="actions"):
        h.loss(_cond(cfg), torch.zeros(2, CHUNK + 1, ACTION_DIM))
    bad = HeadCondition(tokens=_cond(cfg).tokens, state=torch.zeros(2, 3),
                        text=torch.zeros(2, D_TEXT))
    with pytest.raises(ValueError, match="state"):
        h.sample(bad)


@pytest.mark.parametrize("arch", [{"head": "transformer"},
                                  {"head": "transformer", "head_global": True},
                                  {"head": "mlp"}], ids=["transformer", "global", "mlp"])
def test_learns_condition_to_action_mapping(arch: dict) -> None:
    """~100 steps on 16 fixed pairs whose action chunk is a function of the condition: the
    loss of eq. 7 (fixed noise and timesteps) falls, and is lower with the right condition
    than with the conditions shuffled (every denoiser of mowm.policy.denoisers)."""
    cfg = tiny_cfg(dim=16, head_width=32, diffusion_steps_train=20, **arch)
    h = _head(cfg)
    g = torch.Generator().manual_seed(0)
    n = 16
    cond = HeadCondition(tokens=torch.randn(n, T, N_S, cfg.dim, generator=g),
                         state=torch.randn(n, STATE_DIM, generator=g),
                         text=torch.randn(n, D_TEXT, generator=g))
    proj = torch.randn(cfg.dim, ACTION_DIM, generator=g)
    ramp = torch.linspace(0.2, 1.0, CHUNK)[None, :, None]
    actions = torch.tanh(cond.tokens.mean((1, 2)) @ proj)[:, None, :] * ramp  # [n, chunk, A]

    def eval_loss(c: HeadCondition) -> float:
        losses = [h.loss(c, actions, generator=torch.Generator().manual_seed(s)).item()
                  for s in range(4)]
        return sum(losses) / len(losses)

    with torch.no_grad():
        before = eval_loss(cond)
    opt = torch.optim.AdamW(h.parameters(), lr=3e-3)
    for _ in range(100):
        loss = h.loss(cond, actions)
        opt.zero_grad()
        loss.backward()
        opt.step()
    perm = torch.roll(torch.arange(n), 1)
    shuffled = HeadCondition(tokens=cond.tokens[perm], state=cond.state, text=cond.text)
    with torch.no_grad():
        after, after_shuffled = eval_loss(cond), eval_loss(shuffled)
    assert after < 0.5 * before, (before, after)
    assert after < after_shuffled, (after, after_shuffled)


@pytest.mark.parametrize("prediction", ["epsilon", "sample"])
def test_prediction_target(prediction: str) -> None:
    """``policy.prediction``: the loss is zero exactly when eps_theta returns its target (the
    noise for ``epsilon``, the clean chunk for ``sample``), and both schedulers know it."""
    cfg = tiny_cfg(prediction=prediction)
    h = _head(cfg)
    assert h.noise_scheduler.config.prediction_type == prediction
    assert h.sampler.config.prediction_type == prediction
    c, a = _cond(cfg), torch.rand(2, CHUNK, ACTION_DIM) * 2 - 1
    noise = torch.randn(a.shape, generator=torch.Generator().manual_seed(0))
    target = a if prediction == "sample" else noise
    h.denoise = lambda *_: target  # type: ignore[method-assign]
    assert h.loss(c, a, generator=torch.Generator().manual_seed(0)).item() == 0.0
    other = noise if prediction == "sample" else a
    h.denoise = lambda *_: other  # type: ignore[method-assign]
    assert h.loss(c, a, generator=torch.Generator().manual_seed(0)).item() > 0.1


def test_sample_prediction_samples_the_predicted_chunk() -> None:
    """With ``sample`` prediction a denoiser that always returns a chunk makes DDIM end on that
    chunk (clipped to [-1, 1]), whatever the starting noise."""
    cfg = tiny_cfg(prediction="sample")
    h = _head(cfg).eval()
    chunk = torch.rand(2, CHUNK, ACTION_DIM) * 1.6 - 0.8
    h.denoise = lambda *_: chunk  # type: ignore[method-assign]
    out = h.sample(_cond(cfg), generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(out, chunk, atol=1e-4, rtol=0)


def test_mlp_head_reads_fewer_time_steps_than_it_was_built_for() -> None:
    """The mlp head zero-pads Phi_final past T' (the `none` / `state` fusions give T' = 1)."""
    cfg = tiny_cfg(head="mlp")
    h = _head(cfg)
    one = _cond(cfg, steps=1)
    assert h.sample(one, generator=torch.Generator().manual_seed(0)).shape == (2, CHUNK,
                                                                            ACTION_DIM)
    with pytest.raises(ValueError, match="condition tokens"):
        h.loss(_cond(cfg, steps=T + 1), torch.zeros(2, CHUNK, ACTION_DIM))
