"""Spatial-softmax keypoints and their tokens (mowm.policy.keypoints)."""

from __future__ import annotations

import pytest
import torch

from mowm.policy.keypoints import KeypointTokens, SpatialSoftmax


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


def test_strides_set_the_maps_side() -> None:
    """The default keeps the maps at half the frame's side; ``(2, 2)`` at a quarter."""
    frame = torch.rand(2, 3, 16, 16)
    default, quarter = KeypointTokens(4, (8, 8), dim=16), KeypointTokens(4, (8, 8), 16, (2, 2))
    assert default.cnn(frame).shape[-2:] == (8, 8)
    assert quarter.cnn(frame).shape[-2:] == (4, 4)
    tokens, xy = quarter(frame)
    assert tokens.shape == (2, 4, 16) and xy.abs().max() <= 1.0
    with pytest.raises(ValueError, match="keypoint_strides"):
        KeypointTokens(4, (8, 8), 16, (2,))
