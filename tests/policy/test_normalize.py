"""Tests of mowm.policy.normalize: statistics, round trips, the gripper snap, clip stats."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from mowm.policy.normalize import (
    GRIPPER_DIM,
    Normalizer,
    clip_statistics,
    clip_targets,
    commanded_offset,
    snap_gripper,
)


def _data(seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(200, 7, generator=g) * torch.arange(1, 8) + torch.arange(7)
    x[:, 3] = 0.25  # a constant dimension
    x[:, GRIPPER_DIM] = torch.where(torch.rand(200, generator=g) > 0.5, 1.0, -1.0)
    return x


@pytest.mark.parametrize("mode", ["minmax", "meanstd"])
def test_round_trip(mode: str) -> None:
    x = _data()
    n = Normalizer(7, mode).fit(x.reshape(20, 10, 7))  # leading dims are pooled
    y = n.normalize(x)
    assert torch.allclose(n.unnormalize(y), x, atol=1e-5)
    assert torch.isfinite(y).all() and y[:, 3].abs().max() < 1e-6  # constant: shifted only
    if mode == "minmax":
        assert torch.allclose(y.min(0).values[[0, 1, 2, 4, 5, 6]], torch.tensor(-1.0))
        assert torch.allclose(y.max(0).values[[0, 1, 2, 4, 5, 6]], torch.tensor(1.0))
        assert torch.equal(y[:, GRIPPER_DIM], x[:, GRIPPER_DIM])  # +-1 stays +-1
    else:
        keep = [0, 1, 2, 4, 5, 6]
        assert torch.allclose(y[:, keep].mean(0), torch.zeros(6), atol=1e-5)
        assert torch.allclose(y[:, keep].std(0, unbiased=False), torch.ones(6), atol=1e-4)


def test_statistics_are_saved_buffers() -> None:
    n = Normalizer(7).fit(_data())
    m = Normalizer(7)
    assert set(n.state_dict()) == {"offset", "scale", "fitted"}
    m.load_state_dict(n.state_dict())
    x = _data(1)
    assert bool(m.fitted) and torch.equal(m.normalize(x), n.normalize(x))


def test_unfitted_and_bad_input() -> None:
    with pytest.raises(RuntimeError, match="no statistics"):
        Normalizer(7).normalize(torch.zeros(1, 7))
    with pytest.raises(ValueError, match="samples"):
        Normalizer(7).fit(torch.zeros(4, 6))
    with pytest.raises(ValueError, match="NaN"):
        Normalizer(2).fit(torch.tensor([[0.0, float("nan")]]))
    with pytest.raises(ValueError, match="mode"):
        Normalizer(2, "robust")


def test_snap_gripper() -> None:
    a = torch.tensor([[0.3, -0.2, 0.0, 0.1, 0.0, 0.5, 0.2], [0.0] * 6 + [-0.01]])
    s = snap_gripper(a)
    assert s[:, GRIPPER_DIM].tolist() == [1.0, -1.0]
    assert torch.equal(s[:, :GRIPPER_DIM], a[:, :GRIPPER_DIM]) and a[0, GRIPPER_DIM] == 0.2


def test_clip_statistics(tiny_clips: Path) -> None:
    from mowm.data.clips import ClipDataset

    ds = ClipDataset(tiny_clips / "smoke" / "training")
    actions, robot_obs, scene_obs = clip_statistics(ds)
    assert actions.shape == (len(ds), ds.chunk, 7) and robot_obs.shape == (len(ds), 15)
    assert scene_obs.shape == (len(ds), 24)
    assert torch.equal(scene_obs[0], torch.from_numpy(
        ds.index["scene_obs"][ds.index["clip_frame_rows"][ds.clips[0], 0]]))
    assert torch.equal(robot_obs[0], ds[0]["robot_obs"])
    assert torch.equal(actions[0], ds[0]["actions"])
    n = Normalizer(7).fit(actions)
    assert n.normalize(actions).abs().max() <= 1.0 + 1e-6


def test_commanded_offset_in_action_units() -> None:
    """(target - tcp) / 0.02 m for the position, the wrapped euler difference / 0.05 rad."""
    robot = torch.zeros(2, 15)
    robot[:, 3] = 3.1  # roll near +pi ...
    target = torch.zeros(2, 6)
    target[0, :3] = torch.tensor([0.02, -0.01, 0.0])
    target[0, 3] = 3.15
    target[1, 3] = -3.1  # ... and its neighbour across the wrap
    off = commanded_offset(robot, target)
    torch.testing.assert_close(off[0], torch.tensor([1.0, -0.5, 0.0, 1.0, 0.0, 0.0]))
    assert abs(float(off[1, 3]) - (2 * torch.pi - 6.2) / 0.05) < 1e-3


def test_clip_targets(tiny_clips: Path) -> None:
    from mowm.data.clips import ClipDataset

    ds = ClipDataset(tiny_clips / "smoke" / "training")
    t = clip_targets(ds)
    assert t.shape == (len(ds), 6)
    assert torch.equal(t[0], torch.from_numpy(
        ds.index["target_obs"][ds.index["clip_frame_rows"][ds.clips[0], 0]]))
    ds.index = {k: v for k, v in ds.index.items() if k != "target_obs"}
    with pytest.raises(ValueError, match="target_obs.*rerun `mowm preprocess`"):
        clip_targets(ds)
