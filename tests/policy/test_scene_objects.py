"""Tests of the scene's object tokens (policy.scene_tokens: objects)."""

from __future__ import annotations

import math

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
