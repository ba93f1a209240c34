"""The frame front-end any image variant can add (mowm.policy.perception, policy.perception)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from mowm.config_sections import ParamsError
from mowm.policy import Policy, load_policy, save_policy
from mowm.policy.denoisers import TOKEN_DIM
from mowm.policy.perception import AUX_COLUMNS, Perception, perception_settings
from mowm.policy.scene_objects import SceneObjects
from tests.policy.policy_helpers import DIMS, IMAGE, T, make_inputs, tiny_cfg

KP = {"keypoints": 3}
AUX = {**KP, "aux_objects": 0.5}
OBJ = {**KP, "aux_objects": 1.0, "perceived_objects": True}


def _perception(raw: dict) -> Perception:
    cfg = tiny_cfg()
    return Perception(perception_settings(raw), dim=cfg.dim, d_text=DIMS["d_text"],
                      heads=cfg.fusion_heads, ffn_mult=cfg.ffn_mult, dropout=0.0,
                      robot_dims=tuple(range(15)), image_size=IMAGE)


def test_keypoint_tokens_of_the_frame_train() -> None:
    p = _perception({"keypoints": 5, "keypoint_channels": [8, 8]})
    assert p.out_tokens == 5 and p.needs() == ("frame",) and p.aux_inputs() == ()
    out = p(torch.rand(2, 3, IMAGE, IMAGE))
    assert out.shape == (2, 5, tiny_cfg().dim)
    out.sum().backward()
    assert p.keypoints.cnn[0].weight.grad.abs().sum() > 0
    assert p.aux_loss(torch.randn(2, 24)) is None
    with pytest.raises(ValueError, match="frame has shape"):
        p(torch.rand(2, 3, IMAGE // 2, IMAGE // 2))


def test_keypoint_strides_reach_the_cnn() -> None:
    p = _perception({"keypoints": 5, "keypoint_channels": [8, 8], "keypoint_strides": [2, 2]})
    assert [c.stride for c in p.keypoints.cnn if isinstance(c, torch.nn.Conv2d)][:2] == \
        [(2, 2), (2, 2)]
    assert p(torch.rand(2, 3, IMAGE, IMAGE)).shape == (2, 5, tiny_cfg().dim)


def test_the_auxiliary_loss_trains_the_keypoints_on_the_objects() -> None:
    p = _perception({**AUX, "keypoint_channels": [8, 8]})
    assert p.aux_inputs() == ("scene_obs",)
    scene = torch.randn(6, 24)
    p.fit_statistics(scene, None)
    assert torch.allclose(p.aux_norm.offset, scene[:, list(AUX_COLUMNS)].mean(0))
    p.train()
    p(torch.rand(6, 3, IMAGE, IMAGE))
    loss = p.aux_loss(scene)
    assert loss.ndim == 0 and loss > 0
    loss.backward()
    assert p.keypoints.cnn[0].weight.grad.abs().sum() > 0
    p.eval()
    p(torch.rand(1, 3, IMAGE, IMAGE))
    with pytest.raises(ValueError, match="training batch"):
        p.aux_loss(scene[:1])


def test_perceived_objects_are_object_tokens_of_the_read_out() -> None:
    p = _perception({**OBJ, "keypoint_channels": [8, 8]})
    assert p.out_tokens == 3 + SceneObjects.tokens
    assert set(p.needs()) == {"frame", "robot_obs", "text_pooled"}
    scene, robot = torch.randn(6, 24), torch.randn(6, 15)
    p.fit_statistics(scene, robot)
    inputs = make_inputs(6)
    p.train()
    out = p(inputs["frame"], inputs["robot_obs"], inputs["text_pooled"])
    assert out.shape == (6, p.out_tokens, tiny_cfg().dim)
    est = p.perceived_scene(p._keypoints)
    assert not est.requires_grad and torch.allclose(est[:, 8], scene[:, 8].mean().expand(6))


@pytest.mark.parametrize("bad", [{"keypoints": -1}, {"keypoint_channels": [0]},
                                 {"keypoints": 2, "keypoint_strides": [2]},
                                 {"keypoints": 2, "keypoint_strides": [2, 0]},
                                 {"aux_objects": 1.0},
                                 {"keypoints": 2, "perceived_objects": True},
                                 {"keypoints": 2, "placement": "twice"},
                                 {"keypoint": 2}])
def test_bad_settings_name_the_key(bad: dict) -> None:
    with pytest.raises(ParamsError, match=f"policy.perception.*{list(bad)[-1]}"):
        Policy(tiny_cfg(perception=bad), "none", **DIMS, T=T, chunk=8)


@pytest.mark.parametrize("variant", ["none", "concat", "pixel_only"])
def test_every_image_variant_takes_the_frame_tokens_at_each_step(variant: str) -> None:
    torch.manual_seed(0)
    plain = Policy(tiny_cfg(), variant, **DIMS, T=T, chunk=8)
    p = Policy(tiny_cfg(perception=AUX), variant, **DIMS, T=T, chunk=8)
    assert plain.perception is None and "frame" in p.needs()
    assert "scene_obs" not in p.needs() and "scene_obs" in p.train_needs()
    inputs = make_inputs(2)
    p.fit_statistics(torch.rand(2, 8, 7) - 0.5, inputs["robot_obs"], inputs["scene_obs"])
    cond = p.condition(inputs)
    steps = 1 if variant == "none" else T
    assert cond.tokens.shape == (2, steps, p.fusion.out_tokens + 3, tiny_cfg().dim)
    # the frame's tokens are the same at every step
    assert torch.equal(cond.tokens[:, 0, -3:], cond.tokens[:, -1, -3:])


@pytest.mark.parametrize("head", ["transformer", "mlp"])
def test_placement_once_reads_the_frame_tokens_once(head: str) -> None:
    """``placement: once``: Phi_final keeps its T' x N_s tokens and the head reads the frame's
    once (HeadCondition.extra): the transformer's memory is (T' - 1) x N_p tokens smaller (the
    same for ``none``, T' = 1), the MLP's flattened condition (T - 1) x N_p tokens."""
    inputs = make_inputs(2)
    sizes = {}
    for variant in ("none", "concat"):
        for placement in ("every_step", "once"):
            torch.manual_seed(0)
            p = Policy(tiny_cfg(head=head, perception={**AUX, "placement": placement}), variant,
                       **DIMS, T=T, chunk=8)
            p.fit_statistics(torch.rand(2, 8, 7) - 0.5, inputs["robot_obs"], inputs["scene_obs"])
            cond = p.condition(inputs)
            steps = 1 if variant == "none" else T
            if placement == "once":
                assert cond.tokens.shape == (2, steps, p.fusion.out_tokens, tiny_cfg().dim)
                assert cond.extra.shape == (2, 3, tiny_cfg().dim)
            else:
                assert cond.extra is None
            memory = p.head.encode_condition(cond)
            sizes[variant, placement] = memory.shape[1] if head == "transformer" else \
                p.head.net.cond_in[0].in_features
            p.train()
            batch = {k: v for k, v in inputs.items() if k in p.train_needs()}
            loss = p.loss({**batch, "actions": torch.rand(2, 8, 7) - 0.5})
            loss.backward()
            assert p.perception.keypoints.cnn[0].weight.grad.abs().sum() > 0
            with pytest.raises(ValueError, match="extra condition tokens"):
                p.head.encode_condition(dataclasses.replace(
                    cond, extra=None if placement == "once" else cond.tokens[:, 0, :3]))
    if head == "transformer":  # its memory holds T' steps
        assert sizes["none", "once"] == sizes["none", "every_step"]
        assert sizes["concat", "every_step"] - sizes["concat", "once"] == (T - 1) * 3
    else:  # the flattened condition pads Phi_final to T steps, `none`'s too
        for v in ("none", "concat"):
            assert sizes[v, "every_step"] - sizes[v, "once"] == (T - 1) * 3 * TOKEN_DIM


def test_a_variant_without_a_camera_trains_without_it() -> None:
    """``state`` reads no camera: the profile's front-end does not apply to it."""
    torch.manual_seed(0)
    p = Policy(tiny_cfg(perception=KP), "state", **DIMS, T=T, chunk=8)
    torch.manual_seed(0)
    plain = Policy(tiny_cfg(), "state", **DIMS, T=T, chunk=8)
    assert p.perception is None and "frame" not in p.needs()
    assert [n for n, _ in p.named_parameters()] == [n for n, _ in plain.named_parameters()]


@pytest.mark.parametrize("variant,placement", [("none", "every_step"), ("concat", "every_step"),
                                               ("concat", "once")])
def test_a_policy_with_perceived_objects_trains_saves_and_loads(variant: str, placement: str,
                                                                tmp_path: Path) -> None:
    torch.manual_seed(0)
    p = Policy(tiny_cfg(perception={**OBJ, "placement": placement}), variant, **DIMS, T=T,
               chunk=8)
    g = torch.Generator().manual_seed(1)
    p.fit_statistics(torch.rand(16, 8, 7, generator=g) - 0.5, torch.randn(16, 15, generator=g),
                     torch.randn(16, 24, generator=g))
    batch = {k: v for k, v in make_inputs(4).items() if k in p.train_needs()}
    batch["actions"] = torch.rand(4, 8, 7, generator=g) - 0.5
    p.train()
    loss = p.loss(batch)
    loss.backward()
    assert torch.isfinite(loss) and p.perception.aux_head.weight.grad.abs().sum() > 0
    p.eval()
    want = p.sample(batch, generator=torch.Generator().manual_seed(3))
    save_policy(p, tmp_path / variant)
    q = load_policy(tmp_path / variant)
    assert q.perception_settings == p.perception_settings
    assert torch.equal(q.perception.scene_mean, p.perception.scene_mean)
    assert torch.equal(q.sample(batch, generator=torch.Generator().manual_seed(3)), want)
