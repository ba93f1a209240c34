"""Spatial-softmax keypoints (mowm.policy.keypoints) and the `none` variant's keypoint tokens."""

from __future__ import annotations

import pytest
import torch

from mowm.config_sections import ParamsError
from mowm.policy.fusion import build_fusion
from mowm.policy.keypoints import KeypointTokens, SpatialSoftmax
from tests.policy.policy_helpers import DIMS, N_S, make_inputs, tiny_cfg


def test_spatial_softmax_finds_a_peak_where_it_is() -> None:
    maps = torch.full((1, 2, 9, 17), -50.0)
    maps[0, 0, 0, 16] = 50.0   # top right
    maps[0, 1, 4, 8] = 50.0    # the centre
    xy = SpatialSoftmax()(maps)
    assert torch.allclose(xy[0, 0], torch.tensor([1.0, -1.0]), atol=1e-4)
    assert torch.allclose(xy[0, 1], torch.tensor([0.0, 0.0]), atol=1e-4)


def test_keypoint_tokens_move_with_what_the_frame_shows() -> None:
    torch.manual_seed(0)
    enc = KeypointTokens(4, (8, 8), dim=16)
    frame = torch.zeros(1, 3, 16, 16)
    a = frame.clone()
    a[..., 2:4, 2:4] = 1.0
    b = frame.clone()
    b[..., 12:14, 12:14] = 1.0
    (ta, xa), (tb, xb) = enc(a), enc(b)
    assert ta.shape == (1, 4, 16)
    assert xa.shape == (1, 4, 2) and not torch.allclose(xa, xb) and not torch.allclose(ta, tb)


def test_none_with_keypoints_adds_k_tokens_and_trains_them() -> None:
    cfg = tiny_cfg(fusion={"none": {"frame_channels": [8, 8], "keypoints": 5}})
    f = build_fusion("none", cfg, **DIMS)
    assert f.out_tokens == N_S + 5
    frame = torch.rand(2, 3, DIMS["image_size"], DIMS["image_size"])
    out = f(frame=frame)
    assert out.shape == (2, 1, N_S + 5, cfg.dim)
    out[:, :, N_S:].sum().backward()
    assert f.keypoints.cnn[0].weight.grad.abs().sum() > 0
    plain = build_fusion("none", tiny_cfg(), **DIMS)
    assert plain.out_tokens == N_S and plain.keypoints is None


def test_the_auxiliary_loss_trains_the_keypoints_on_the_objects() -> None:
    from mowm.policy.fusion.none import AUX_COLUMNS

    cfg = tiny_cfg(fusion={"none": {"frame_channels": [8, 8], "keypoints": 3,
                                    "aux_objects": 0.5}})
    f = build_fusion("none", cfg, **DIMS)
    assert f.aux_inputs() == ("scene_obs",)
    scene = torch.randn(6, 24)
    f.fit_statistics(scene)
    assert torch.allclose(f.aux_norm.offset, scene[:, list(AUX_COLUMNS)].mean(0))
    f.train()
    f(frame=torch.rand(6, 3, DIMS["image_size"], DIMS["image_size"]))
    loss = f.aux_loss(scene)
    assert loss.ndim == 0 and loss > 0
    loss.backward()
    assert f.keypoints.cnn[0].weight.grad.abs().sum() > 0
    f.eval()
    f(frame=torch.rand(1, 3, DIMS["image_size"], DIMS["image_size"]))
    with pytest.raises(ValueError, match="training batch"):
        f.aux_loss(scene[:1])
    plain = build_fusion("none", tiny_cfg(), **DIMS)
    assert plain.aux_inputs() == () and plain.aux_loss(scene) is None


def test_a_policy_with_the_auxiliary_loss_loads_scene_obs_only_to_train() -> None:
    from mowm.policy import Policy

    cfg = tiny_cfg(fusion={"none": {"frame_channels": [8, 8], "keypoints": 3,
                                    "aux_objects": 1.0}})
    p = Policy(cfg, "none", **DIMS, T=3, chunk=8)
    assert "scene_obs" not in p.needs() and "scene_obs" in p.train_needs()


def test_perceived_objects_are_object_tokens_of_the_read_out() -> None:
    from mowm.policy.scene_objects import SceneObjects

    cfg = tiny_cfg(fusion={"none": {"frame_channels": [8, 8], "keypoints": 3,
                                    "aux_objects": 1.0, "perceived_objects": True}})
    f = build_fusion("none", cfg, **DIMS)
    assert f.out_tokens == N_S + 3 + SceneObjects.tokens
    assert {"robot_obs", "text_pooled"} <= set(f.needs())
    scene, robot = torch.randn(6, 24), torch.randn(6, 15)
    f.fit_statistics(scene, robot)
    inputs = make_inputs(6)
    f.train()
    out = f(**{k: inputs[k] for k in f.needs()})
    assert out.shape == (6, 1, f.out_tokens, cfg.dim)
    est = f.perceived_scene(f._keypoints)
    assert not est.requires_grad and torch.allclose(est[:, 8], scene[:, 8].mean().expand(6))


@pytest.mark.parametrize("bad", [{"keypoints": -1}, {"keypoint_channels": [0]},
                                 {"aux_objects": 1.0},
                                 {"keypoints": 2, "perceived_objects": True}])
def test_bad_keypoint_settings_name_the_key(bad: dict) -> None:
    with pytest.raises((ParamsError, ValueError), match=list(bad)[-1]):
        build_fusion("none", tiny_cfg(fusion={"none": bad}), **DIMS)


def test_a_policy_with_perceived_objects_trains_saves_and_loads(tmp_path) -> None:
    from mowm.policy import Policy, load_policy, save_policy

    cfg = tiny_cfg(fusion={"none": {"frame_channels": [8, 8], "keypoints": 3,
                                    "aux_objects": 1.0, "perceived_objects": True}})
    torch.manual_seed(0)
    p = Policy(cfg, "none", **DIMS, T=3, chunk=8)
    g = torch.Generator().manual_seed(1)
    p.fit_statistics(torch.rand(16, 8, 7, generator=g) - 0.5, torch.randn(16, 15, generator=g),
                     torch.randn(16, 24, generator=g))
    batch = {k: v for k, v in make_inputs(4).items() if k in p.train_needs()}
    batch["actions"] = torch.rand(4, 8, 7, generator=g) - 0.5
    p.train()
    loss = p.loss(batch)
    loss.backward()
    assert torch.isfinite(loss) and p.fusion.aux_head.weight.grad.abs().sum() > 0
    p.eval()
    want = p.sample(batch, generator=torch.Generator().manual_seed(3))
    save_policy(p, tmp_path / "none")
    q = load_policy(tmp_path / "none")
    assert torch.equal(q.fusion.scene_mean, p.fusion.scene_mean)
    assert torch.equal(q.sample(batch, generator=torch.Generator().manual_seed(3)), want)
