"""Tests of mowm.policy.cameras: the other cameras' tokens, read once by the head."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from mowm.config_sections import ParamsError
from mowm.policy import Policy, load_policy, save_policy
from mowm.policy.cameras import CameraTokens
from tests.policy.policy_helpers import CHUNK, DIMS, IMAGE, STATE_DIM, T, make_inputs, tiny_cfg

CAMS = ("rgb_left_wrist", "rgb_right_wrist")


def _batch(p: Policy, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    x = make_inputs(2, seed)
    out = {k: x[k] for k in p.needs() if k in x}
    for key in CAMS:
        out[key] = torch.rand(2, 3, IMAGE, IMAGE, generator=g)
    out["robot_obs"] = torch.randn(2, STATE_DIM, generator=g)
    out["actions"] = torch.rand(2, CHUNK, 7, generator=g) - 0.5
    return out


def _policy(variant: str, **kw: object) -> Policy:
    torch.manual_seed(0)
    p = Policy(tiny_cfg(cameras=CAMS, camera_grid=2, **kw), variant, **DIMS, T=T, chunk=CHUNK)
    g = torch.Generator().manual_seed(1)
    p.fit_statistics(torch.rand(32, CHUNK, 7, generator=g) - 0.5,
                     torch.randn(32, STATE_DIM, generator=g), torch.randn(32, 24, generator=g))
    return p


def test_tokens_per_camera_and_shape_errors() -> None:
    tok = CameraTokens(CAMS, dim=16, grid=2, image_size=IMAGE)
    frames = {k: torch.rand(3, 3, IMAGE, IMAGE) for k in CAMS}
    out = tok(frames)
    assert out.shape == (3, 8, 16) and tok.out_tokens == 8
    other = dict(frames, rgb_right_wrist=torch.rand(3, 3, IMAGE, IMAGE))  # camera 2's tokens
    assert torch.equal(tok(other)[:, :4], out[:, :4]) and not torch.equal(tok(other)[:, 4:],
                                                                           out[:, 4:])
    with pytest.raises(ValueError, match="needs 'rgb_right_wrist'"):
        tok({"rgb_left_wrist": frames["rgb_left_wrist"]})
    with pytest.raises(ValueError, match="rgb_left_wrist has shape"):
        tok(dict(frames, rgb_left_wrist=torch.rand(3, 3, 8, 8)))
    with pytest.raises(ValueError, match="camera_grid"):
        CameraTokens(CAMS, dim=16, grid=8, image_size=IMAGE)


@pytest.mark.parametrize("variant, placement", [("none", None), ("concat", None),
                                                ("concat", "once"), ("concat", "every_step")])
def test_the_head_reads_the_cameras_and_a_saved_policy_keeps_them(
        variant: str, placement: str | None, tmp_path: Path) -> None:
    kw = {"perception": {"keypoints": 2, "placement": placement}} if placement else {}
    p = _policy(variant, **kw)
    assert set(CAMS) <= set(p.needs())
    batch = _batch(p)
    assert torch.isfinite(p.loss(batch))
    p.eval()
    want = p.sample(batch, generator=torch.Generator().manual_seed(3))
    changed = dict(batch, rgb_left_wrist=torch.rand(2, 3, IMAGE, IMAGE))
    assert not torch.equal(p.sample(changed, generator=torch.Generator().manual_seed(3)), want)
    save_policy(p, tmp_path / variant)
    q = load_policy(tmp_path / variant)
    assert q.cfg.cameras == CAMS and q.cameras is not None
    assert torch.equal(q.sample(batch, generator=torch.Generator().manual_seed(3)), want)


def test_state_reads_no_camera_and_bad_settings() -> None:
    p = _policy("state", scene_tokens="objects")
    assert p.cameras is None and not set(CAMS) & set(p.needs())
    assert p.config_dict()["cameras"] == []
    with pytest.raises(ParamsError, match="policy.cameras"):
        tiny_cfg(cameras=("rgb_static",))
    with pytest.raises(ParamsError, match="policy.camera_grid"):
        tiny_cfg(camera_grid=0)
