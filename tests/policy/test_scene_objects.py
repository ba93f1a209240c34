"""Tests of the scene's object tokens (policy.scene_tokens: objects)."""

from __future__ import annotations

import math

import pytest
import torch

from mowm.policy.scene_objects import (
    FEATURES,
    OBJECTS,
    YAW_FEATURES,
    SceneObjects,
    object_features,
)


def _state(b: int = 4) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return torch.randn(b, 24, generator=g), torch.randn(b, 15, generator=g)


def test_features_per_object() -> None:
    scene, robot = _state()
    f = object_features(scene, robot)
    k = len(OBJECTS)
    assert f.shape == (4, k, FEATURES)
    assert torch.equal(f[0, :, :k], torch.eye(k))  # one-hot identity
    assert torch.equal(f[:, 1, k:k + 6], scene[:, 12:18])  # the blue block's pose
    assert torch.allclose(f[:, 1, k + 6:k + 9], scene[:, 12:15] - robot[:, :3])
    assert torch.equal(f[:, OBJECTS.index("drawer"), -1], scene[:, 1])
    assert (f[:, 3:, k:k + 9] == 0).all()  # fixtures: no pose (the layout is not in scene_obs)


def test_yaw_features_repeat_every_pi_and_ignore_the_wrap() -> None:
    scene, robot = _state()
    f = object_features(scene, robot, yaw=True)
    assert f.shape[-1] == FEATURES + YAW_FEATURES
    turned = scene.clone()
    turned[:, 11] += math.pi  # the red block turned by pi: the same grasp
    wrapped = robot.clone()
    wrapped[:, 5] -= 2 * math.pi  # the TCP yaw written on the other side of the wrap
    for s, r in ((turned, robot), (scene, wrapped)):
        assert torch.allclose(object_features(s, r, yaw=True)[:, 0, FEATURES:],
                              f[:, 0, FEATURES:], atol=1e-5)
    aligned = scene.clone()
    aligned[:, 11] = robot[:, 5]
    assert torch.allclose(object_features(aligned, robot, yaw=True)[:, 0, FEATURES:],
                          torch.tensor([0.0, 1.0]).expand(4, 2), atol=1e-6)


def test_module_output_and_robot_dims() -> None:
    scene, robot = _state()
    m = SceneObjects(16, 6, 2, 2.0, 0.0, robot=(0, 1, 2, 3, 4, 5, 6, 14), yaw=True)
    m.fit(scene, robot)
    out = m(scene, robot, torch.randn(4, 6))
    assert out.shape == (4, 1, SceneObjects.tokens, 16) and SceneObjects.tokens == 1 + len(OBJECTS)
    joints = robot.clone()
    joints[:, 7:14] += 5.0  # not among the robot dims: no effect
    assert torch.equal(m(scene, joints, torch.zeros(4, 6)), m(scene, robot, torch.zeros(4, 6)))


def test_scene_layout_tokens_carry_the_fixture_positions() -> None:
    """policy.scene_layout: fixture tokens get their position (and minus the TCP's); moving the
    drawer handle changes the drawer token only, before the attention."""
    from mowm.policy.scene_objects import FEATURES, OBJECTS, object_features

    g = torch.Generator().manual_seed(0)
    scene, robot = torch.randn(2, 24, generator=g), torch.randn(2, 15, generator=g)
    fix = torch.rand(2, 6, 3, generator=g)
    plain = object_features(scene, robot)
    lay = object_features(scene, robot, fixtures=fix)
    k = len(OBJECTS)
    assert lay.shape == plain.shape == (2, k, FEATURES)
    assert torch.equal(lay[:, :3], plain[:, :3])  # the blocks' tokens are unchanged
    torch.testing.assert_close(lay[:, 3:, k:k + 3], fix)
    torch.testing.assert_close(lay[:, 3:, k + 6:k + 9], fix - robot[:, None, :3])
    moved = fix.clone()
    moved[:, 1, 1] += 0.1  # the drawer's handle
    diff = (object_features(scene, robot, fixtures=moved) != lay).any(-1)
    assert diff[:, 4].all() and diff.sum() == 2


def test_frame_fixtures_from_the_clips_scenes(tiny_clips) -> None:
    import numpy as np

    from mowm.data.clips import ClipDataset
    from mowm.policy.scene_objects import frame_fixtures
    from mowm.sim.scenes import SCENES, fixture_positions

    ds = ClipDataset(tiny_clips / "smoke" / "training")
    assert ds.meta["scenes"] == ["calvin_scene_A"] and (ds.index["frame_scene"] == 0).all()
    fix = frame_fixtures(ds)
    assert fix.shape == (len(ds.index["frame_ids"]), 6, 3)
    np.testing.assert_allclose(fix[3], fixture_positions(SCENES["A"], ds.index["scene_obs"][3]))
    ds.meta = {**ds.meta, "scenes": ["kitchen"]}
    with pytest.raises(ValueError, match="outside the sim's scenes"):
        frame_fixtures(ds)
    ds.index = {k: v for k, v in ds.index.items() if k != "frame_scene"}
    with pytest.raises(ValueError, match="frame_scene.*rerun `mowm preprocess`"):
        frame_fixtures(ds)
