"""Tests for mowm.data.clips: aligned temporal sampling, dropping, index and metadata."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from mowm.cli import main
from mowm.config import ClipsConfig, Params, ParamsError
from mowm.data.calvin import CalvinWriter, DatasetError, open_split
from mowm.data.clips import (
    FRAMES_FILE,
    INDEX_FILE,
    META_FILE,
    ClipDataset,
    build_split,
    load_index,
    plan_clips,
    preprocess,
)

EPISODES = [(0, 39), (40, 69)]
WINDOWS = [(0, 20), (40, 69), (50, 60)]
TASKS = ["open_drawer", "push_button", "lift_red_block_table"]
CFG = ClipsConfig(T=3, interval=2, stride=5, image_size=16)  # span 6, chunk 6


def write_known_motion(split_dir: Path, size: int = 20) -> None:
    """Frame i encodes i: pixels ``i % 256``, ``rel_actions[i, 0] = robot_obs[i, 0] = i``."""
    with CalvinWriter(split_dir) as w:
        for ep, (a, b) in enumerate(EPISODES):
            for i in range(a, b + 1):
                rel = np.zeros(7)
                rel[0], rel[1] = i, ep
                obs = np.zeros(15)
                obs[0] = i
                w.write_frame(i, rgb_static=np.full((size, size, 3), i % 256, np.uint8),
                              actions=rel.copy(), rel_actions=rel, robot_obs=obs,
                              scene_obs=np.full(24, float(i)))
        lang = {"info": {"episodes": [], "indx": WINDOWS},
                "language": {"ann": [t.replace("_", " ") for t in TASKS], "task": TASKS,
                             "emb": np.zeros((3, 1, 8), np.float32)}}
        w.commit(np.array(EPISODES), {"calvin_scene_A": [0, 69]}, lang)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny two-split dataset with known motion (20x20 images: preprocessing resizes)."""
    root = tmp_path_factory.mktemp("known_motion")
    for split in ("training", "validation"):
        write_known_motion(root / split)
    return root


def expected_starts() -> list[tuple[int, int]]:
    """(k, window) of every clip: k in the window, k + span within the episode."""
    out = []
    for j, (s, e) in enumerate(WINDOWS):
        ep_end = next(b for a, b in EPISODES if a <= s <= b)
        out += [(k, j) for k in range(s, e + 1, CFG.stride) if k + CFG.span <= ep_end]
    return out


def test_alignment_step_for_step(dataset: Path, tmp_path: Path) -> None:
    build_split(open_split(dataset, "training"), CFG, tmp_path / "training", source=str(dataset),
                progress=False)
    ds = ClipDataset(tmp_path / "training")
    assert len(ds) == len(expected_starts())
    for i, (k, j) in enumerate(expected_starts()):
        item = ds[i]
        assert item["frames"].shape == (CFG.T + 1, 3, 16, 16)
        assert item["frames"].dtype == torch.float32
        assert item["actions"].shape == (CFG.span, 7)
        assert item["robot_obs"].shape == (15,)
        # frame t of the clip is source frame k + t * interval
        for t in range(CFG.T + 1):
            assert torch.all(item["frames"][t] == ((k + t * CFG.interval) % 256) / 255.0)
        # the action chunk covers the same physical time at the control rate: frames k..k+span-1
        assert item["actions"][:, 0].tolist() == list(range(k, k + CFG.span))
        # the action that leads to future frame t is the last one of the interval before it
        for t in range(1, CFG.T + 1):
            assert item["actions"][t * CFG.interval - 1, 0] == k + t * CFG.interval - 1
        assert item["robot_obs"][0] == k
        assert item["lang_index"] == j and item["task"] == TASKS[j]
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=4)))
    assert batch["frames"].shape == (4, CFG.T + 1, 3, 16, 16) and len(batch["task"]) == 4


def test_target_obs_is_the_previous_commanded_pose(dataset: Path, tmp_path: Path) -> None:
    """target_obs of frame k: frame k-1's absolute action inside an episode (``actions[0] =
    k - 1, actions[1] = episode``), the measured TCP (robot_obs) at an episode's first frame."""
    build_split(open_split(dataset, "training"), CFG, tmp_path / "training", source="x",
                progress=False)
    idx = load_index(tmp_path / "training")[0]
    target, ids = idx["target_obs"], idx["frame_ids"]
    assert target.shape == (len(ids), 6)
    for row, k in enumerate(ids):
        ep = next(e for e, (a, b) in enumerate(EPISODES) if a <= k <= b)
        if k == EPISODES[ep][0]:
            assert target[row].tolist() == [float(k), 0, 0, 0, 0, 0]  # robot_obs[:6]
        else:
            assert target[row].tolist() == [float(k - 1), float(ep), 0, 0, 0, 0]
    assert 0 in ids and 40 in ids  # both kinds of rows occur


def test_shorter_chunk(dataset: Path, tmp_path: Path) -> None:
    cfg = ClipsConfig(T=3, interval=2, stride=5, image_size=20, chunk=4)
    build_split(open_split(dataset, "training"), cfg, tmp_path / "s", source="x", progress=False)
    item = ClipDataset(tmp_path / "s")[1]
    assert item["actions"][:, 0].tolist() == [5, 6, 7, 8]
    assert item["frames"].shape == (4, 3, 20, 20)
    with pytest.raises(ParamsError, match="clips.chunk"):
        ClipsConfig(T=3, interval=2, chunk=7)


def test_clips_past_episode_end_are_dropped(dataset: Path) -> None:
    plan = plan_clips(open_split(dataset, "training"), CFG)
    assert [(int(k), int(j)) for k, j in zip(plan.action_start, plan.lang_index, strict=True)] \
        == expected_starts()
    assert plan.dropped == 1  # k = 65 in window (40, 69) would need frame 71 of episode [40, 69]
    for ids, ep in zip(plan.frame_ids, plan.episode, strict=True):
        a, b = EPISODES[ep]
        assert a <= ids[0] and ids[-1] <= b  # never across an episode boundary
    # in_window: the last future frame is inside the annotated window
    assert plan.in_window.tolist() == [k + CFG.span <= WINDOWS[j][1] for k, j in expected_starts()]
    assert 0 < plan.in_window.sum() < len(plan.in_window)


def test_no_clip_fits_is_an_error(dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no clip fits"):
        build_split(open_split(dataset, "training"), ClipsConfig(T=20, interval=4), tmp_path,
                    source="x", progress=False)


def test_odd_image_size_names_both_frames(tmp_path: Path) -> None:
    write_known_motion(tmp_path / "training")
    f = tmp_path / "training" / "episode_0000000.npz"  # the first frame read is the odd one
    frame = dict(np.load(f))
    frame["rgb_static"] = np.zeros((24, 24, 3), np.uint8)
    np.savez(f, **frame)
    with pytest.raises(DatasetError, match=r"episode_0000002\.npz.*\(20, 20, 3\) differs "
                                           r"from \(24, 24, 3\) of episode_0000000\.npz"):
        build_split(open_split(tmp_path, "training"), CFG, tmp_path / "out", source="x",
                    progress=False)


def _digest(d: Path) -> dict[str, str]:
    return {p.relative_to(d).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.rglob("*")) if p.is_file()}


def test_index_and_meta_round_trip(dataset: Path, tmp_path: Path) -> None:
    params = Params(clips=CFG)
    summary = preprocess(params, source=str(dataset), out=str(tmp_path / "a"), progress=False)
    out = tmp_path / "a" / "default"
    assert sorted(p.name for p in out.iterdir()) == [META_FILE, "training", "validation"]
    assert not any(p.name.startswith(".") for p in (tmp_path / "a").iterdir())  # no temp left
    index, meta = load_index(out / "training")
    starts = expected_starts()
    n = len(starts)
    k = np.array([s for s, _ in starts])
    offsets = np.arange(CFG.T + 1) * CFG.interval
    np.testing.assert_array_equal(index["clip_frame_ids"], k[:, None] + offsets)
    np.testing.assert_array_equal(index["action_slice"], np.stack([k, k + CFG.span], 1))
    np.testing.assert_array_equal(index["lang_index"], [j for _, j in starts])
    # the frame store holds exactly the frames the clips use, rows aligned with frame_ids
    np.testing.assert_array_equal(index["frame_ids"], np.unique(k[:, None] + offsets))
    np.testing.assert_array_equal(index["frame_ids"][index["clip_frame_rows"]],
                                  index["clip_frame_ids"])
    frames = np.load(out / "training" / FRAMES_FILE, mmap_mode="r")
    assert isinstance(frames, np.memmap) and frames.shape == (len(index["frame_ids"]), 16, 16, 3)
    np.testing.assert_array_equal(frames[:, 0, 0, 0], index["frame_ids"] % 256)
    np.testing.assert_array_equal(index["scene_obs"][:, 0], index["frame_ids"])
    assert meta["source"]["root"] == str(dataset)
    assert meta["params"]["T"] == 3 and meta["params"]["chunk_len"] == 6
    assert meta["image_shape"] == [16, 16, 3] and meta["source_image_shape"] == [20, 20, 3]
    assert meta["counts"]["clips"] == n and meta["counts"]["dropped_past_episode_end"] == 1
    assert meta["counts"]["frames"] == len(index["frame_ids"])
    assert meta["lang"]["task"] == TASKS
    assert summary["splits"]["validation"]["clips"] == n
    assert json.loads((out / META_FILE).read_text())["splits"]["training"]["clips"] == n
    # deterministic: a second build writes the same bytes; a rerun replaces the output
    preprocess(params, source=str(dataset), out=str(tmp_path / "b"), progress=False)
    assert _digest(out) == _digest(tmp_path / "b" / "default")
    preprocess(params, source=str(dataset), out=str(tmp_path / "a"), progress=False)
    assert _digest(out) == _digest(tmp_path / "b" / "default")


def test_load_index_refuses_other_dirs(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="run `mowm preprocess`"):
        ClipDataset(tmp_path)
    (tmp_path / META_FILE).write_text(json.dumps({"format": "other"}))
    np.savez(tmp_path / INDEX_FILE, a=np.zeros(1))
    with pytest.raises(DatasetError, match="format"):
        load_index(tmp_path)


def test_cli_preprocess(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mowm.config import ROOT

    overlay = tmp_path / "o.yaml"
    overlay.write_text("clips: {T: 3, interval: 2, stride: 5, image_size: 16}\n")
    rc = main(["preprocess", "--params", str(ROOT / "params.yaml"), "--params", str(overlay),
               "--root", str(dataset), "--out", str(tmp_path / "clips"), "--no-progress"])
    assert rc == 0
    assert f"training: {len(expected_starts())} clips" in capsys.readouterr().out
    assert len(ClipDataset(tmp_path / "clips" / "default" / "validation")) == len(expected_starts())
    rc = main(["preprocess", "--params", str(ROOT / "params.yaml"), "--root", str(tmp_path / "no"),
               "--out", str(tmp_path / "clips2"), "--no-progress"])
    assert rc == 1 and "missing" in capsys.readouterr().err
    assert not (tmp_path / "clips2" / "default").exists()
