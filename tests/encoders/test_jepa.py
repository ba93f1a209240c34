"""Tests for mowm.encoders.jepa: masks, the visible-only context encoder, EMA, the loss, resume."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

sys.path.insert(0, str(Path(__file__).parent))
from tiny_encoder import tiny_encoder_config  # noqa: E402

from mowm.encoders.jepa import (
    JEPA,
    ema_momentum,
    jepa_loss,
    random_resized_crop,
    sample_block_masks,
)
from mowm.encoders.vjepa import build_config, load_encoder, to_tubelet
from mowm.train import TrainConfig, Trainer, seed_everything
from mowm.train.checkpoint import MODEL_FILE, list_checkpoints

TINY = tiny_encoder_config(2)


def make_jepa(size: int = 32, **kw: float) -> JEPA:
    torch.manual_seed(0)
    return JEPA(build_config(TINY, size), **{"total_steps": 10, **kw})


@pytest.mark.parametrize("grid", [4, 8])
def test_block_masks_disjoint_stackable_about_ratio(grid: int) -> None:
    g = torch.Generator().manual_seed(0)
    ctx, tgt = sample_block_masks(16, grid, 0.6, 2, g)
    n = grid * grid
    assert ctx.dtype == tgt.dtype == torch.long and ctx.shape[0] == tgt.shape[0] == 16
    assert ctx.shape[1] >= 1 and tgt.shape[1] >= 1
    assert abs(tgt.shape[1] / n - 0.6) <= 0.15 and ctx.shape[1] + tgt.shape[1] <= n
    for c, t in zip(ctx, tgt, strict=True):
        assert torch.equal(c, c.sort().values) and torch.equal(t, t.sort().values)
        assert not set(c.tolist()) & set(t.tolist())
        assert 0 <= min(c.min(), t.min()) and max(c.max(), t.max()) < n
    again = sample_block_masks(16, grid, 0.6, 2, torch.Generator().manual_seed(0))
    assert torch.equal(again[0], ctx) and torch.equal(again[1], tgt)


def test_targets_are_blocks() -> None:
    """One block: the target set is a filled rectangle of the grid."""
    ctx, tgt = sample_block_masks(4, 8, 0.3, 1, torch.Generator().manual_seed(1))
    for t in tgt:
        r, c = t // 8, t % 8
        h, w = int(r.max() - r.min() + 1), int(c.max() - c.min() + 1)
        assert h * w == len(t)


def _pixel_mask(idx: torch.Tensor, grid: int, patch: int) -> torch.Tensor:
    """bool [grid*patch, grid*patch]: the pixels of the patches at ``idx``."""
    m = torch.zeros(grid * grid, dtype=torch.bool)
    m[idx] = True
    return m.reshape(grid, grid).repeat_interleave(patch, 0).repeat_interleave(patch, 1)


def test_context_sees_only_visible_tokens() -> None:
    model = make_jepa().eval()
    ctx, tgt = sample_block_masks(2, 4, 0.6, 2, torch.Generator().manual_seed(0))
    images = torch.rand(2, 3, 32, 32)
    other = images.clone()
    for b in range(2):  # new pixels everywhere outside the context patches
        hidden = ~_pixel_mask(ctx[b], 4, 8)
        other[b][:, hidden] = torch.rand(3, int(hidden.sum()))
    with torch.no_grad():
        a = model.encode_context(to_tubelet(images, model.config), ctx)
        b = model.encode_context(to_tubelet(other, model.config), ctx)
        torch.testing.assert_close(a, b, rtol=0, atol=1e-6)
        # transformers' path masks after the encoder: its context tokens saw the targets
        hf = [model.online(pixel_values_videos=to_tubelet(x, model.config), context_mask=[ctx],
                           skip_predictor=True).masked_hidden_state for x in (images, other)]
    assert (hf[0] - hf[1]).abs().max() > 1e-3
    assert (hf[0] - a).abs().max() > 1e-3


def test_context_with_every_token_is_the_full_encoder() -> None:
    """Passing positions to the layers keeps RoPE right: all tokens == the plain forward."""
    model = make_jepa().eval()
    video = to_tubelet(torch.rand(2, 3, 32, 32), model.config)
    every = torch.arange(16).repeat(2, 1)
    with torch.no_grad():
        full = model.online.encoder(pixel_values_videos=video).last_hidden_state
        torch.testing.assert_close(model.encode_context(video, every), full)
        shuffled = torch.stack([torch.randperm(16) for _ in range(2)])
        out = model.encode_context(video, shuffled)
    torch.testing.assert_close(out, torch.gather(full, 1, shuffled[..., None].expand(-1, -1, 32)))


def test_ema_update_math_and_schedule() -> None:
    assert ema_momentum(0, 0.99, 1.0, 10) == 0.99
    assert ema_momentum(5, 0.99, 1.0, 10) == pytest.approx(0.995)
    assert ema_momentum(20, 0.99, 1.0, 10) == 1.0
    model = make_jepa(ema_start=0.9, ema_end=1.0)
    assert "ema_steps" in model.state_dict()
    assert all(torch.equal(t, o) for t, o in zip(model.target.parameters(),
                                                model.online.encoder.parameters(), strict=True))
    assert model.update_target() == 1.0 and int(model.ema_steps) == 1  # before any step
    before = [t.clone() for t in model.target.parameters()]
    with torch.no_grad():
        for p in model.online.encoder.parameters():
            p.add_(torch.randn_like(p))
    m = model.update_target()  # after optimiser step 0: momentum(0)
    assert m == pytest.approx(0.9) and int(model.ema_steps) == 2
    for t0, t, o in zip(before, model.target.parameters(), model.online.encoder.parameters(),
                        strict=True):
        torch.testing.assert_close(t, 0.9 * t0 + 0.1 * o)
    assert model.update_target() == pytest.approx(0.91)  # momentum(1) of 10 steps
    assert not any(p.requires_grad for p in model.target.parameters())


def test_loss_is_l1_to_layer_normed_targets_and_decreases() -> None:
    model = make_jepa()
    coarse = torch.rand(8, 3, 2, 2, generator=torch.Generator().manual_seed(0))
    images = torch.nn.functional.interpolate(coarse, size=32, mode="bilinear",
                                             align_corners=True)  # smooth: predictable
    masks = sample_block_masks(8, 4, 0.6, 2, torch.Generator().manual_seed(0))
    with torch.no_grad():
        loss, _ = model(images, masks=masks)
        video = to_tubelet(images, model.config)
        h = model.target(pixel_values_videos=video).last_hidden_state
        h = torch.nn.functional.layer_norm(h, (32,))
        tgt = torch.gather(h, 1, masks[1][..., None].expand(-1, -1, 32))
        pred = model.predict(model.encode_context(video, masks[0]), *masks)
    torch.testing.assert_close(loss, (pred - tgt).abs().mean())
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    losses = []
    for _ in range(12):  # new masks every step, the EMA target moving
        loss, _ = jepa_loss(model, images)
        loss.backward()
        opt.step()
        opt.zero_grad()
        losses.append(float(loss.detach()))
    assert sum(losses[-3:]) / 3 < 0.95 * losses[0]
    assert all(p.grad is None for p in model.target.parameters())


def test_random_resized_crop() -> None:
    images = torch.rand(4, 3, 32, 32)
    torch.testing.assert_close(random_resized_crop(images, (1.0, 1.0), (1.0, 1.0)), images)
    g = torch.Generator().manual_seed(0)
    out = random_resized_crop(images, generator=g)
    assert out.shape == images.shape and not torch.allclose(out, images)
    ramp = torch.linspace(0, 1, 32).expand(1, 3, 32, 32)  # x ramp: a crop spans less of it
    half = random_resized_crop(ramp, (0.25, 0.25), (1.0, 1.0))
    span = half[0, 0, 0, -1] - half[0, 0, 0, 0]
    assert 0.4 < float(span) < 0.55


def test_save_encoder_roundtrip(tmp_path: Path) -> None:
    model = make_jepa().eval()
    with torch.no_grad():  # make target and online differ
        for p in model.online.encoder.parameters():
            p.add_(0.01 * torch.randn_like(p))
    video = to_tubelet(torch.rand(2, 3, 32, 32), model.config)
    for which, enc in (("target", model.target), ("online", model.online.encoder)):
        model.save_encoder(tmp_path / which, which=which)
        assert (tmp_path / which / "config.json").is_file()
        assert (tmp_path / which / "model.safetensors").is_file()
        loaded = load_encoder(tmp_path / which)
        with torch.no_grad():
            torch.testing.assert_close(loaded(pixel_values_videos=video,
                                              skip_predictor=True).last_hidden_state,
                                       enc(pixel_values_videos=video).last_hidden_state)
    assert model.online.encoder.layernorm.weight.requires_grad  # the module is untouched
    with pytest.raises(ValueError, match="target|online"):
        model.export_encoder("both")


class Stills(torch.utils.data.Dataset):
    def __init__(self) -> None:
        self.x = torch.rand(24, 3, 32, 32, generator=torch.Generator().manual_seed(3))

    def __len__(self) -> int:
        return len(self.x)

    def __getitem__(self, i: int) -> torch.Tensor:
        return self.x[i]


def _train(out: Path, ckpt: Path) -> None:
    seed_everything(0)
    model = JEPA(build_config(TINY, 32), total_steps=6)
    cfg = TrainConfig(steps=6, batch_size=4, lr=1e-3, checkpoint_every=3, seed=0)
    Trainer(model, Stills(), jepa_loss, cfg, out, stage="jepa_unit", ckpt_dir=ckpt,
            track=False, progress=False).fit()


def test_resume_is_bit_exact(tmp_path: Path) -> None:
    """Masks come from the trainer's RNG and the EMA counter is a buffer: a run resumed from
    its step-3 checkpoint ends with the same online and target weights."""
    _train(tmp_path / "a", tmp_path / "ca")
    first = list_checkpoints(tmp_path / "ca")[0]
    assert first.name == "step_00000003"
    shutil.copytree(first, tmp_path / "cb" / first.name)
    _train(tmp_path / "b", tmp_path / "cb")
    wa, wb = load_file(str(tmp_path / "a" / MODEL_FILE)), load_file(str(tmp_path / "b" /
                                                                        MODEL_FILE))
    assert wa.keys() == wb.keys() and int(wa["ema_steps"]) == 6
    assert any(k.startswith("target.") for k in wa)
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k
