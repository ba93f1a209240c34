"""Tests for mowm.world_models.pixel: SVD's input layout and scalings (eq. 1), features (eq. 3)."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from diffusers import (
    AutoencoderKLTemporalDecoder,
    EulerDiscreteScheduler,
    UNetSpatioTemporalConditionModel,
)

from mowm.config import ParamsError, PixelWMConfig
from mowm.world_models.pixel import (
    SVD_SCHEDULER,
    PixelWorldModel,
    bilinear_to_grid,
    edm_scalings,
    load_pixel_wm,
    save_pixel_wm,
    v_target,
)

T, SIZE, GRID, TEXT_DIM, N_C = 2, 16, 2, 12, 5
# absolute latents (the default profile's are residual, scaled by 6.0 and p_mean 3.0)
TINY = PixelWMConfig(latent_factor=2, block_out_channels=(32, 32), attention=(False, True),
                     num_attention_heads=(1, 1), cross_attention_dim=16,
                     addition_time_embed_dim=8, feature_blocks=(0, 1), sample_steps=3,
                     residual=False, scaling_factor=3.4, p_mean=0.7)


def tiny(cfg: PixelWMConfig = TINY) -> PixelWorldModel:
    torch.manual_seed(0)
    return PixelWorldModel.build(cfg, text_dim=TEXT_DIM, T=T, image_size=SIZE, grid=GRID).eval()


def inputs(b: int = 3) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(1)
    mask = torch.ones(b, N_C, dtype=torch.bool)
    mask[0, 3:] = False
    return (torch.rand(b, 3, SIZE, SIZE, generator=g), torch.randn(b, N_C, TEXT_DIM, generator=g),
            mask)


def test_unet_input_is_noisy_latents_then_conditioning_latent_per_frame() -> None:
    m = tiny()
    assert m.unet.config.in_channels == 2 * 12 and m.unet.config.out_channels == 12
    frame, text, mask = inputs()
    seen: dict[str, torch.Tensor] = {}
    m.unet.conv_in.register_forward_hook(lambda _m, i, _o: seen.update(x=i[0]))
    cond = m.condition(frame, torch.zeros(3))  # no noise augmentation: the clean latent
    assert torch.equal(cond, torch.nn.functional.pixel_unshuffle(frame * 2 - 1, 2))
    z = torch.randn(3, T, 12, 8, 8)
    sigma = torch.tensor([0.5, 3.0, 80.0])
    m.denoise(z, sigma, cond, m.encode_text(text, mask), m.added_time_ids(torch.zeros(3)))
    x = seen["x"].unflatten(0, (3, T))  # [B, T, 2C, h, w]
    c_in = edm_scalings(sigma)["c_in"][:, None, None, None, None]
    torch.testing.assert_close(x[:, :, :12], z * c_in)
    for t in range(T):
        torch.testing.assert_close(x[:, t, 12:], cond)


def test_svd_layout_with_a_local_img2vid_dir(tmp_path) -> None:
    """The paper path: UNet + AutoencoderKLTemporalDecoder from a local dir, 8 input channels."""
    torch.manual_seed(0)
    unet = UNetSpatioTemporalConditionModel(
        sample_size=8, in_channels=8, out_channels=4, block_out_channels=(32, 32),
        down_block_types=("CrossAttnDownBlockSpatioTemporal", "DownBlockSpatioTemporal"),
        up_block_types=("UpBlockSpatioTemporal", "CrossAttnUpBlockSpatioTemporal"),
        addition_time_embed_dim=8, projection_class_embeddings_input_dim=24, layers_per_block=1,
        cross_attention_dim=16, num_attention_heads=(1, 1), num_frames=T)
    vae = AutoencoderKLTemporalDecoder(block_out_channels=(32, 32), layers_per_block=1,
                                       down_block_types=("DownEncoderBlock2D",) * 2)
    unet.save_pretrained(tmp_path / "svd" / "unet")
    vae.save_pretrained(tmp_path / "svd" / "vae")
    cfg = dataclasses.replace(TINY, pretrained=str(tmp_path / "svd"), latent="vae")
    m = PixelWorldModel.build(cfg, text_dim=TEXT_DIM, T=T, image_size=SIZE, grid=GRID).eval()
    assert m.codec.kind == "vae" and m.unet.config.in_channels == 8
    assert m.codec.scaling_factor == pytest.approx(0.18215)
    assert not any(p.requires_grad for p in m.codec.parameters())
    frame, text, mask = inputs(2)
    phi, pred = m.features(frame, text, mask, torch.Generator().manual_seed(0),
                           return_denoised=True)
    assert phi.shape == (2, T, GRID * GRID, 64) and pred.shape == (2, T, 3, SIZE, SIZE)
    with torch.no_grad():
        assert float(m(torch.rand(2, T + 1, 3, SIZE, SIZE), text, mask)) > 0
    save_pixel_wm(m, tmp_path / "saved")  # reloads from its own dir, not the SVD dir
    (tmp_path / "svd" / "unet" / "config.json").unlink()
    again = load_pixel_wm(tmp_path / "saved")
    torch.testing.assert_close(again.features(frame, text, mask, torch.Generator().manual_seed(0)),
                               phi)


def test_missing_pretrained_dir_is_one_clear_error(tmp_path) -> None:
    cfg = dataclasses.replace(TINY, pretrained=str(tmp_path / "nope"), latent="vae")
    with pytest.raises(FileNotFoundError, match=r"pixel_wm.pretrained: .*nope.* SVD img2vid"):
        PixelWorldModel.build(cfg, text_dim=TEXT_DIM, T=T, image_size=SIZE, grid=GRID)
    with pytest.raises(ParamsError, match="vae"):
        PixelWMConfig(latent="vae")
    with pytest.raises(ParamsError, match="one entry per UNet level"):
        PixelWMConfig(attention=(True,))
    with pytest.raises(ParamsError, match="residual"):
        PixelWMConfig(pretrained="/svd", latent="vae", residual=True)


def test_added_time_ids_are_svds() -> None:
    m = tiny()
    ids = m.added_time_ids(torch.tensor([0.02, 0.3]))
    torch.testing.assert_close(ids, torch.tensor([[6.0, 127.0, 0.02], [6.0, 127.0, 0.3]]))
    assert m.unet.config.projection_class_embeddings_input_dim == 3 * 8
    seen: dict[str, torch.Tensor] = {}
    m.unet.add_time_proj.register_forward_hook(lambda _m, i, _o: seen.update(ids=i[0]))
    frame, text, mask = inputs(2)
    m.features(frame, text, mask[:2])
    torch.testing.assert_close(seen["ids"], torch.tensor([6.0, 127.0, 0.02] * 2))


@pytest.mark.parametrize("steps", [4, 25])
def test_scalings_match_diffusers_euler_v_prediction(steps: int) -> None:
    sched = EulerDiscreteScheduler(**SVD_SCHEDULER, sigma_min=0.002, sigma_max=700.0)
    sched.set_timesteps(steps)
    assert float(sched.sigmas[0]) == pytest.approx(700.0)
    g = torch.Generator().manual_seed(0)
    for i, t in enumerate(sched.timesteps[:-1]):
        sigma = sched.sigmas[i].double()
        s = edm_scalings(sigma[None])
        z0, eps = torch.randn(2, 4, generator=g).double(), torch.randn(2, 4, generator=g).double()
        x = z0 + sigma * eps
        assert float(t) == pytest.approx(float(s["c_noise"]), abs=1e-5)
        torch.testing.assert_close(sched.scale_model_input(x, t), x * s["c_in"])
        v = torch.randn(2, 4, generator=g).double()
        out = sched.step(v, t, x.clone())
        torch.testing.assert_close(out.pred_original_sample, s["c_skip"] * x + s["c_out"] * v)
        sched._step_index = i  # replay the step with the true v target
        exact = sched.step(v_target(z0, eps, sigma), t, x.clone()).pred_original_sample
        torch.testing.assert_close(exact, z0)  # the denoised estimate is exact
        sched._step_index = i + 1
        # SVD's weighted x0 error is the v error
        den = s["c_skip"] * x + s["c_out"] * v
        torch.testing.assert_close(s["weight"] * (den - z0) ** 2,
                                   (v - v_target(z0, eps, sigma)) ** 2)


def test_bilinear_resize_against_a_hand_computation() -> None:
    v = torch.tensor([[0.0, 1.0], [2.0, 3.0]])[None, None]  # up 2x2 -> 4x4
    w = torch.tensor([[1, 0], [0.75, 0.25], [0.25, 0.75], [0, 1]])  # align_corners=False
    want = (w @ v[0, 0] @ w.T).flatten()
    torch.testing.assert_close(bilinear_to_grid(v, 4)[0, :, 0], want)
    x = torch.arange(9.0).reshape(1, 1, 3, 3)  # down 3x3 -> 2x2: samples at 0.25 and 1.75
    d = torch.tensor([[0.75, 0.25, 0], [0, 0.25, 0.75]])
    got = bilinear_to_grid(torch.cat([x, -x], 1), 2)
    assert got.shape == (1, 4, 2)
    torch.testing.assert_close(got[0, :, 0], (d @ x[0, 0] @ d.T).flatten())
    torch.testing.assert_close(got[0, :, 1], -(d @ x[0, 0] @ d.T).flatten())


def test_features_shapes_channels_and_resize_of_the_hooked_up_blocks() -> None:
    m = tiny()
    assert m.c_low == 32 + 32
    frame, text, mask = inputs()
    seen: dict[int, torch.Tensor] = {}
    for i, blk in enumerate(m.unet.up_blocks):
        blk.register_forward_hook(lambda _m, _i, o, i=i: seen.update({i: o}))
    phi = m.features(frame, text, mask, torch.Generator().manual_seed(5))
    assert phi.shape == (3, T, GRID * GRID, m.c_low)
    assert seen[0].shape[-2:] == (8, 8)  # up-block 0 ends with an upsampler: 4x4 -> 8x8
    want = torch.cat([bilinear_to_grid(seen[i], GRID) for i in (0, 1)], -1).unflatten(0, (3, T))
    torch.testing.assert_close(phi, want)
    again = m.features(frame, text, mask, torch.Generator().manual_seed(5))
    other = m.features(frame, text, mask, torch.Generator().manual_seed(6))
    assert torch.equal(phi, again) and not torch.allclose(phi, other)
    assert m.features(frame, text, mask, grid=3).shape == (3, T, 9, m.c_low)
    only = tiny(dataclasses.replace(TINY, feature_blocks=(1,)))
    assert only.features(frame, text, mask).shape == (3, T, GRID * GRID, 32)


def test_shared_noise_batch_equals_items_alone() -> None:
    """``shared_noise``: a batch's features are those of each item with its own generator of
    the same seed (how the feature cache batches what the planner computes per frame)."""
    m = tiny()
    frame, text, mask = inputs()
    batch = m.features(frame, text, mask, torch.Generator().manual_seed(5), shared_noise=True)
    alone = torch.cat([m.features(frame[i:i + 1], text[i:i + 1], mask[i:i + 1],
                                  torch.Generator().manual_seed(5)) for i in range(3)])
    torch.testing.assert_close(batch, alone, rtol=1e-4, atol=1e-5)
    drawn = m.features(frame, text, mask, torch.Generator().manual_seed(5))
    assert not torch.allclose(drawn[1:], alone[1:])  # without it, items draw their own noise


def test_loss_sample_and_save_load_round_trip(tmp_path) -> None:
    m = tiny()
    frame, text, mask = inputs(2)
    clips = torch.rand(2, T + 1, 3, SIZE, SIZE)
    m.train()
    loss = m(clips, text, mask, torch.Generator().manual_seed(0))
    loss.backward()
    assert torch.isfinite(loss) and m.text_proj.weight.grad is not None
    m.eval()
    video = m.sample(frame, text, mask, steps=2, generator=torch.Generator().manual_seed(0))
    assert video.shape == (2, T, 3, SIZE, SIZE)
    assert 0 <= float(video.min()) <= float(video.max()) <= 1
    one = m.predict_one_step(frame, text, mask, torch.Generator().manual_seed(0))
    assert one.shape == video.shape
    save_pixel_wm(m, tmp_path, {"note": "x"})
    again = load_pixel_wm(tmp_path)
    assert again.extra == {"note": "x"} and again.c_low == m.c_low
    torch.testing.assert_close(again.predict_one_step(frame, text, mask,
                                                      torch.Generator().manual_seed(0)), one)
    with pytest.raises(FileNotFoundError, match="train-pixel-wm"):
        load_pixel_wm(tmp_path / "absent")


def test_residual_latents_make_an_untrained_model_copy_the_first_frame() -> None:
    m = tiny(dataclasses.replace(TINY, residual=True))
    frame, text, mask = inputs(2)
    clips = torch.rand(2, T + 1, 3, SIZE, SIZE)
    z = m.encode_frames(clips[:, 1:], clips[:, 0])
    torch.testing.assert_close(z, torch.nn.functional.pixel_unshuffle(
        (clips[:, 1:] - clips[:, :1]) * 2, 2) * m.codec.scaling_factor)
    torch.testing.assert_close(m.decode_latents(z, clips[:, 0]), clips[:, 1:])
    one = m.predict_one_step(frame, text, mask, torch.Generator().manual_seed(0))
    # c_skip * z_noisy ~ sqrt(s^2+1) / (s^2+1) * noise: a few 1e-4 at sigma 700
    torch.testing.assert_close(one, frame[:, None].expand_as(one), atol=5e-3, rtol=0)


def test_sampler_with_an_oracle_unet_returns_the_target() -> None:
    """SVD's Euler sampler (diffusers) and our preconditioning agree: a UNet answering the true
    v of a fixed future makes ``sample`` return exactly that future."""
    m = tiny(dataclasses.replace(TINY, residual=True))
    frame, text, mask = inputs(2)
    future = torch.rand(2, T, 3, SIZE, SIZE)
    z0 = m.encode_frames(future, frame).double()

    def oracle(x, t, encoder_hidden_states=None, added_time_ids=None, return_dict=False):
        sigma = torch.exp(4 * t[0].double())  # t = c_noise = log(sigma) / 4
        z = x[:, :, :z0.shape[2]].double() * (sigma ** 2 + 1).sqrt()  # undo c_in
        return (v_target(z0, (z - z0) / sigma, sigma).float(),)

    m.unet.forward = oracle
    for steps in (3, 25):
        out = m.sample(frame, text, mask, steps=steps, generator=torch.Generator().manual_seed(0))
        torch.testing.assert_close(out, future, atol=1e-5, rtol=0)
