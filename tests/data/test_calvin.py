"""Tests for mowm.data.calvin: CALVIN dataset format reader/writer."""

from __future__ import annotations

import io
import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.lib import format as npy_format

from mowm.data.calvin import (
    EP_FILE,
    LANG_FILE,
    ROBOT_OBS,
    ROBOT_OBS_DIM,
    SCENE_FILE,
    SCENE_OBS,
    SCENE_OBS_DIM,
    CalvinSplit,
    CalvinWriter,
    DatasetError,
    atomic_dir,
    is_complete,
    load_npy,
    load_pickled_dict,
    open_split,
)

EPISODES = np.array([[0, 4], [5, 9]])


def make_frame(rng: np.random.Generator, extra: bool = True) -> dict[str, np.ndarray]:
    """One synthetic frame; ``extra`` adds real-CALVIN-only keys."""
    frame = {
        "rgb_static": rng.integers(0, 256, (64, 64, 3), dtype=np.uint8),
        "rgb_gripper": rng.integers(0, 256, (32, 32, 3), dtype=np.uint8),
        "actions": rng.standard_normal(7),
        "rel_actions": np.clip(rng.standard_normal(7), -1, 1),
        "robot_obs": rng.standard_normal(15),
        "scene_obs": rng.standard_normal(24),
    }
    if extra:
        frame["depth_static"] = rng.random((64, 64), dtype=np.float32)
    return frame


def make_lang(rng: np.random.Generator) -> dict[str, Any]:
    """Annotation dict with random embeddings, windows inside EPISODES."""
    return {
        "info": {"episodes": [], "indx": [(0, 3), (5, 9), (6, 8)]},
        "language": {
            "ann": ["open the drawer", "push the button", "lift the red block"],
            "task": ["open_drawer", "press_button", "lift_red_block_table"],
            "emb": rng.standard_normal((3, 1, 384)).astype(np.float32),
        },
    }


def write_split(split_dir: Path, seed: int = 0) -> dict[int, dict[str, np.ndarray]]:
    """Write a tiny split; return the frames written."""
    rng = np.random.default_rng(seed)
    frames = {i: make_frame(rng, extra=i % 2 == 0) for i in range(10)}
    with CalvinWriter(split_dir) as w:
        for i, f in frames.items():
            w.write_frame(i, **f)
        w.commit(EPISODES, {"calvin_scene_A": [0, 9]}, make_lang(rng))
    return frames


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """A complete tiny dataset root."""
    root = tmp_path / "ds"
    write_split(root / "training", seed=0)
    write_split(root / "validation", seed=1)
    return root


def test_round_trip(root: Path) -> None:
    frames = write_split(root.parent / "again", seed=0)
    split = open_split(root, "training")
    np.testing.assert_array_equal(split.ep_start_end_ids, EPISODES)
    assert split.ep_start_end_ids.dtype == np.int64
    assert split.scene_info == {"calvin_scene_A": [0, 9]}
    lang = split.lang
    expected = make_lang(np.random.default_rng(0))
    assert lang["language"]["ann"] == expected["language"]["ann"]
    assert lang["language"]["task"] == expected["language"]["task"]
    assert lang["info"]["indx"] == expected["info"]["indx"]
    assert lang["language"]["emb"].shape == (3, 1, 384)
    assert lang["language"]["emb"].dtype == np.float32
    for i, f in frames.items():
        got = split.frame(i)
        assert set(got) == set(f)
        for k in f:
            np.testing.assert_array_equal(got[k], f[k])
    stacked = split.frames(5, 9, keys=["rgb_static", "actions"])
    assert set(stacked) == {"rgb_static", "actions"}
    assert stacked["rgb_static"].shape == (5, 64, 64, 3)
    np.testing.assert_array_equal(stacked["actions"][-1], frames[9]["actions"])
    assert split.validate() == 10
    assert split.validate(sample=3) == 3
    assert is_complete(root)


def test_extra_keys_tolerated(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    frame = make_frame(rng) | {"rgb_tactile": np.zeros((160, 120, 6), np.uint8),
                               "depth_gripper": np.zeros((32, 32), np.float32)}
    np.savez(tmp_path / "episode_0000007.npz", **frame)
    got = CalvinSplit(tmp_path).frame(7)
    assert {"depth_static", "rgb_tactile", "depth_gripper"} <= set(got)


class _SystemPayload:
    def __init__(self, sentinel: Path) -> None:
        self.sentinel = sentinel

    def __reduce__(self) -> tuple[Any, ...]:
        return (os.system, (f"touch '{self.sentinel}'",))


class _EvalPayload(_SystemPayload):
    def __reduce__(self) -> tuple[Any, ...]:
        return (eval, (f"open({str(self.sentinel)!r}, 'w').close()",))


@pytest.mark.parametrize("payload", [_SystemPayload, _EvalPayload])
def test_malicious_pickle_refused(root: Path, tmp_path: Path, payload: type) -> None:
    sentinel = tmp_path / "pwned"
    lang_path = root / "training" / LANG_FILE
    evil = make_lang(np.random.default_rng(0))
    evil["info"]["episodes"] = [payload(sentinel)]
    np.save(lang_path, np.array(evil, dtype=object), allow_pickle=True)
    assert not sentinel.exists()
    with pytest.raises(DatasetError) as err:
        _ = CalvinSplit(root / "training").lang
    assert str(lang_path) in str(err.value)
    assert "refused pickle global" in str(err.value)
    assert ("system" in str(err.value)) or ("eval" in str(err.value))
    assert not sentinel.exists()
    with pytest.raises(DatasetError):
        load_npy(lang_path)
    assert not sentinel.exists()
    # the payload is live: an unrestricted np.load does run it
    np.load(lang_path, allow_pickle=True)
    assert sentinel.exists()


def test_legacy_numpy_core_pickle_accepted(tmp_path: Path) -> None:
    """Real CALVIN files were written by numpy 1.x (numpy.core.*, protocol 3)."""
    lang = make_lang(np.random.default_rng(0))
    lang["info"]["indx"] = [(np.int64(0), np.int64(3))] + lang["info"]["indx"][1:]
    arr = np.array(lang, dtype=object)
    payload = pickle.dumps(arr, protocol=3)
    assert b"numpy._core.multiarray" in payload
    payload = payload.replace(b"numpy._core.multiarray", b"numpy.core.multiarray")
    buf = io.BytesIO()
    npy_format.write_array_header_1_0(buf, npy_format.header_data_from_array_1_0(arr))
    path = tmp_path / "auto_lang_ann.npy"
    path.write_bytes(buf.getvalue() + payload)
    got = load_pickled_dict(path)
    assert got["info"]["indx"][0] == (0, 3)
    np.testing.assert_array_equal(got["language"]["emb"], lang["language"]["emb"])


def test_plain_npy_loaded_without_pickle(tmp_path: Path) -> None:
    path = tmp_path / "a.npy"
    np.save(path, np.arange(6).reshape(3, 2))
    np.testing.assert_array_equal(load_npy(path), np.arange(6).reshape(3, 2))
    with pytest.raises(DatasetError, match="a.npy"):
        load_pickled_dict(path)
    path.write_bytes(b"garbage, not npy")
    with pytest.raises(DatasetError, match="a.npy"):
        load_npy(path)


@pytest.mark.parametrize("keep", [0, 10, 0.5, -3])
def test_corrupt_npz(root: Path, keep: float) -> None:
    path = root / "training" / "episode_0000003.npz"
    data = path.read_bytes()
    cut = int(len(data) * keep) if isinstance(keep, float) else keep
    path.write_bytes(data[:cut])
    with pytest.raises(DatasetError) as err:
        CalvinSplit(root / "training").frame(3)
    assert "episode_0000003.npz" in str(err.value)
    with pytest.raises(DatasetError, match="episode_0000003.npz"):
        CalvinSplit(root / "training").validate()


def test_missing_frame(root: Path) -> None:
    (root / "training" / "episode_0000009.npz").unlink()
    with pytest.raises(DatasetError, match="episode_0000009.npz.*missing"):
        CalvinSplit(root / "training").frame(9)
    assert not is_complete(root)


def test_missing_annotations(root: Path) -> None:
    (root / "training" / LANG_FILE).unlink()
    split = open_split(root, "training")
    with pytest.raises(DatasetError) as err:
        _ = split.lang
    assert "auto_lang_ann.npy" in str(err.value)
    assert err.value.path == root / "training" / LANG_FILE
    assert not is_complete(root)


def test_wrong_robot_obs_shape(root: Path, tmp_path: Path) -> None:
    frame = make_frame(np.random.default_rng(0))
    frame["robot_obs"] = np.zeros(14)
    np.savez(root / "training" / "episode_0000002.npz", **frame)
    with pytest.raises(DatasetError, match="episode_0000002.npz.*robot_obs"):
        CalvinSplit(root / "training").frame(2)
    with pytest.raises(DatasetError, match="robot_obs"):
        CalvinSplit(root / "training").validate()
    with pytest.raises(DatasetError, match="robot_obs"), CalvinWriter(tmp_path / "w") as w:
        w.write_frame(0, **frame)


@pytest.mark.parametrize("key, bad", [("actions", np.nan), ("robot_obs", np.inf),
                                      ("scene_obs", -np.inf), ("rel_actions", np.nan)])
def test_non_finite_values_refused(root: Path, tmp_path: Path, key: str, bad: float) -> None:
    frame = make_frame(np.random.default_rng(0))
    frame[key] = frame[key].copy()
    frame[key][3] = bad
    np.savez(root / "training" / "episode_0000002.npz", **frame)
    with pytest.raises(DatasetError, match=f"episode_0000002.npz.*{key}.*non-finite.*index 3"):
        CalvinSplit(root / "training").frame(2)
    with pytest.raises(DatasetError, match=key), CalvinWriter(tmp_path / "w") as w:
        w.write_frame(0, **frame)


def test_missing_required_key(root: Path) -> None:
    frame = make_frame(np.random.default_rng(0))
    del frame["rel_actions"]
    np.savez(root / "training" / "episode_0000001.npz", **frame)
    with pytest.raises(DatasetError, match="rel_actions"):
        CalvinSplit(root / "training").frame(1, keys=["rgb_static"])


def test_validate_metadata(root: Path) -> None:
    split_dir = root / "training"
    lang = load_pickled_dict(split_dir / LANG_FILE)
    lang["info"]["indx"][1] = (3, 6)  # straddles the two episodes
    np.save(split_dir / LANG_FILE, np.array(lang, dtype=object), allow_pickle=True)
    with pytest.raises(DatasetError, match="not within"):
        CalvinSplit(split_dir).validate(sample=0)
    lang["info"]["indx"] = lang["info"]["indx"][:2]
    np.save(split_dir / LANG_FILE, np.array(lang, dtype=object), allow_pickle=True)
    with pytest.raises(DatasetError, match="differ"):
        _ = CalvinSplit(split_dir).lang
    np.save(split_dir / EP_FILE, np.array([[0, 5], [5, 9]]))
    with pytest.raises(DatasetError, match="overlap"):
        _ = CalvinSplit(split_dir).ep_start_end_ids
    np.save(split_dir / SCENE_FILE, np.array({"a": "x"}, dtype=object), allow_pickle=True)
    with pytest.raises(DatasetError, match="scene_info.npy"):
        _ = CalvinSplit(split_dir).scene_info


def test_writer_checks(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="without commit"), CalvinWriter(tmp_path / "a"):
        pass
    rng = np.random.default_rng(0)
    with CalvinWriter(tmp_path / "b") as w:
        w.write_frame(0, **make_frame(rng))
        with pytest.raises(DatasetError, match="not written"):
            w.commit([[0, 1]], {"s": [0, 1]}, make_lang(rng))
        w.commit([[0, 0]], {"s": [0, 0]}, {
            "info": {"episodes": [], "indx": [(0, 0)]},
            "language": {"ann": ["a"], "task": ["t"], "emb": np.zeros((1, 1, 8))}})
    assert CalvinSplit(tmp_path / "b").validate() == 1


def test_open_split_missing(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="validation"):
        open_split(tmp_path, "validation")
    assert not is_complete(tmp_path)


def test_atomic_dir(tmp_path: Path) -> None:
    final = tmp_path / "dataset"
    with pytest.raises(RuntimeError), atomic_dir(final) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".dataset.tmp-")
        (tmp / "f").write_text("x")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []

    with atomic_dir(final) as tmp:
        (tmp / "f").write_text("1")
    assert (final / "f").read_text() == "1"
    assert [p.name for p in tmp_path.iterdir()] == ["dataset"]

    with pytest.raises(DatasetError, match="not empty"), atomic_dir(final):
        pass
    assert (final / "f").read_text() == "1"
    assert [p.name for p in tmp_path.iterdir()] == ["dataset"]

    with atomic_dir(final, overwrite=True) as tmp:
        (tmp / "g").write_text("2")
    assert [p.name for p in final.iterdir()] == ["g"]
    assert [p.name for p in tmp_path.iterdir()] == ["dataset"]

    empty = tmp_path / "empty"
    empty.mkdir()
    with atomic_dir(empty) as tmp:
        (tmp / "h").write_text("3")
    assert (empty / "h").read_text() == "3"


def test_obs_layout() -> None:
    for layout, dim in ((ROBOT_OBS, ROBOT_OBS_DIM), (SCENE_OBS, SCENE_OBS_DIM)):
        covered = np.concatenate([np.arange(dim)[s] for s in layout.values()])
        np.testing.assert_array_equal(covered, np.arange(dim))
    assert ROBOT_OBS["gripper_action"] == slice(14, 15)
    assert SCENE_OBS["blue_block"] == slice(12, 18)
