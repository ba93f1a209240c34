"""Tests for mowm.data.idle and ``clips.idle: drop``: idle steps leave the clips' timeline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mowm.config import ClipsConfig, ParamsError
from mowm.data.agilex import LAYOUT as AGILEX
from mowm.data.calvin import CalvinWriter, open_split
from mowm.data.clips import build_split, load_index, plan_clips
from mowm.data.formats import CALVIN_LAYOUT
from mowm.data.idle import active_frames, idle_mask

IDLE = range(10, 20)  # frames of episode 0 where the arm waits with the fingers at rest


def calvin_steps(n: int = 8) -> tuple[np.ndarray, np.ndarray]:
    actions = np.zeros((n, 7))
    actions[:, 0] = 0.5
    actions[:, 6] = 1.0
    return actions, np.zeros((n, 15))


def test_relative_idle_needs_a_still_arm_the_same_grip_and_resting_fingers() -> None:
    actions, obs = calvin_steps()
    actions[3:6, :6] = 0.0  # steps 3, 4, 5 do nothing
    actions[4, 2] = 0.01  # below eps: still idle
    assert idle_mask(actions, obs, CALVIN_LAYOUT, 0.02).tolist() == \
        [False, False, False, True, True, True, False, False]
    actions[5, 6] = -1.0  # a gripper command change is an action
    assert not idle_mask(actions, obs, CALVIN_LAYOUT, 0.02)[5]
    obs[:, 6] = 0.08
    obs[5:, 6] = 0.07  # the fingers close between frames 4 and 5: a visible wait
    assert idle_mask(actions, obs, CALVIN_LAYOUT, 0.02).tolist()[3:6] == [True, False, False]


def test_an_episode_starts_active() -> None:
    actions, obs = calvin_steps(3)
    actions[:, :6] = 0.0
    assert idle_mask(actions, obs, CALVIN_LAYOUT, 0.02).tolist() == [False, True, True]


def test_absolute_idle_is_an_unchanged_target() -> None:
    actions = np.cumsum(np.full((6, 14), 0.1), axis=0)
    actions[3] = actions[2] + 0.001  # the target stays
    obs = np.zeros((6, 14))
    assert idle_mask(actions, obs, AGILEX, 0.02).tolist() == \
        [False, False, False, True, False, False]
    obs[3:5, 13] = [0.0, 0.01]  # the right gripper moves from frame 3 to 4
    assert not idle_mask(actions, obs, AGILEX, 0.02)[3]


@pytest.fixture(scope="module")
def waiting(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Episodes [0, 39] and [40, 59]; ``rel_actions[i, 1] = i`` records the source frame, the
    arm moves except on frames 10..19, where it waits (zero arm action, fingers at rest)."""
    root = tmp_path_factory.mktemp("waiting")
    with CalvinWriter(root / "training") as w:
        for i in range(60):
            rel = np.zeros(7)
            rel[6] = 1.0
            if i not in IDLE:
                rel[0] = 0.5
            act = rel.copy()
            act[1] = i  # the absolute action's y records the frame too (target_obs)
            w.write_frame(i, rgb_static=np.full((8, 8, 3), i, np.uint8), actions=act,
                          rel_actions=rel, robot_obs=np.full(15, float(i % 7) * 1e-5),
                          scene_obs=np.zeros(24))
        lang = {"info": {"episodes": [], "indx": [(0, 30), (40, 55)]},
                "language": {"ann": ["open the drawer", "push the button"],
                             "task": ["open_drawer", "push_button"],
                             "emb": np.zeros((2, 1, 8), np.float32)}}
        w.commit(np.array([(0, 39), (40, 59)]), {"calvin_scene_A": [0, 59]}, lang)
    return root


def test_active_frames_skip_the_wait(waiting: Path) -> None:
    split = open_split(waiting, "training")
    line = active_frames(split, 0, 39, 0.02)
    # frame 10 is idle too: its gripper command is frame 9's and its arm action is zero
    assert line.tolist() == [*range(0, 10), *range(20, 40)]
    assert active_frames(split, 40, 59, 0.02).tolist() == list(range(40, 60))


def test_clips_run_on_the_active_timeline(waiting: Path, tmp_path: Path) -> None:
    split = open_split(waiting, "training")
    keep = plan_clips(split, ClipsConfig(T=2, interval=3, stride=4, image_size=8))
    drop = plan_clips(split, ClipsConfig(T=2, interval=3, stride=4, image_size=8, idle="drop"))
    assert keep.idle == 0 and drop.idle == len(IDLE)
    line = [*range(0, 10), *range(20, 40)]
    # window (0, 30): starts at timeline positions 0, 4, 8, ... while the frame is <= 30
    starts = [p for p in range(0, len(line), 4) if line[p] <= 30 and p + 6 < len(line)]
    assert drop.frame_ids[:len(starts)].tolist() == \
        [[line[p], line[p + 3], line[p + 6]] for p in starts]
    assert drop.action_ids[1].tolist() == [line[p] for p in range(4, 10)]  # 4..9, then 20
    assert not np.isin(drop.action_ids, list(IDLE)).any()
    assert keep.frame_ids[1].tolist() == [4, 7, 10]  # keep: every frame counts
    cfg = ClipsConfig(T=2, interval=3, stride=4, image_size=8, idle="drop")
    meta = build_split(split, cfg, tmp_path / "c", source="x", progress=False)
    assert meta["counts"]["idle_frames_dropped"] == len(IDLE)
    index = load_index(tmp_path / "c")[0]
    assert index["actions"][1, :, 0].tolist() == [0.5] * 6
    # after the wait the commanded target is still the one frame 19 (idle) left: frame 19's
    row = int(np.searchsorted(index["frame_ids"], 20))
    assert index["target_obs"][row, 1] == 19.0


def test_idle_values_are_checked() -> None:
    with pytest.raises(ParamsError, match="clips.idle"):
        ClipsConfig(idle="skip")
    with pytest.raises(ParamsError, match="clips.idle_eps"):
        ClipsConfig(idle_eps=0.0)
