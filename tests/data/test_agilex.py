"""Tests of mowm.data.agilex: the AgileX HDF5 layout read, checked and turned into clips."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import h5py
import numpy as np
import pytest

from mowm.cli import main
from mowm.config import ClipsConfig
from mowm.data.agilex import CAMERAS, JOINTS, open_split, write_episode
from mowm.data.clips import META_FILE, ClipDataset, build_split, load_index
from mowm.data.formats import open_dataset_split
from mowm.data.safe_npy import DatasetError

LENGTHS = (40, 35)
SIZE = 12
TEXT = "fold the T-shirt into a rectangle"


def episode_arrays(ep: int, steps: int, size: int = SIZE) -> dict:
    """Step t of episode ep: qpos[t, j] = 100 ep + t + j / 100, action = qpos + 0.5, every
    pixel of camera c = (t + 10 c) % 256."""
    t = np.arange(steps, dtype=np.float64)[:, None]
    qpos = 100 * ep + t + np.arange(JOINTS)[None, :] / 100
    images = {cam: np.broadcast_to(((np.arange(steps) + 10 * c) % 256).astype(np.uint8)
                                   [:, None, None, None], (steps, size, size, 3)).copy()
              for c, cam in enumerate(CAMERAS)}
    return {"qpos": qpos, "action": qpos + 0.5, "images": images}


def write_dataset(root: Path, instruction_attr: bool = True) -> Path:
    for split in ("training", "validation"):
        for ep, n in enumerate(LENGTHS):
            write_episode(root / split / f"episode_{ep}.hdf5", **episode_arrays(ep, n),
                          instruction=TEXT if instruction_attr else None)
    return root


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("agilex"))


def test_reads_episodes_back_to_back(dataset: Path) -> None:
    split = open_dataset_split("agilex", dataset, "training")
    assert split.ep_start_end_ids.tolist() == [[0, 39], [40, 74]]
    assert split.lang["info"]["indx"] == [(0, 39), (40, 74)]
    assert split.lang["language"]["ann"] == [TEXT, TEXT]
    f = split.frame(45)  # episode 1, step 5
    assert f["robot_obs"].shape == (JOINTS,) and f["robot_obs"][0] == pytest.approx(105)
    assert f["action"][3] == pytest.approx(105.53, abs=1e-4)
    assert f["rgb_static"].shape == (SIZE, SIZE, 3) and int(f["rgb_static"][0, 0, 0]) == 5
    assert int(f["rgb_right_wrist"][0, 0, 0]) == 25
    assert split.frame(3, ["scene_obs"])["scene_obs"].shape == (0,)
    assert split.frame_path(45).name == "episode_1.hdf5"
    with pytest.raises(DatasetError, match="outside"):
        split.frame(75)
    assert pickle.loads(pickle.dumps(split)).frame(2)["robot_obs"][0] == pytest.approx(2)


def test_natural_order_and_instruction_file(tmp_path: Path) -> None:
    for ep in (10, 2):
        write_episode(tmp_path / "training" / f"episode_{ep}.hdf5", **episode_arrays(ep, 5))
    with pytest.raises(DatasetError, match="instruction.txt"):
        open_split(tmp_path, "training")
    (tmp_path / "instruction.txt").write_text(TEXT + "\n")
    split = open_split(tmp_path, "training")
    assert [p.name for p in split.files] == ["episode_2.hdf5", "episode_10.hdf5"]
    assert split.frame(0)["robot_obs"][0] == pytest.approx(200)
    assert split.lang["language"]["task"] == [TEXT, TEXT]


def _bad_copy(src: Path, dst: Path, edit) -> Path:
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_bytes(src.read_bytes())
    with h5py.File(dst, "r+") as f:
        edit(f)
    return dst


def test_bad_files_one_clear_error_each(dataset: Path, tmp_path: Path) -> None:
    good = dataset / "training" / "episode_0.hdf5"

    def expect(name: str, edit, match: str) -> None:
        d = tmp_path / name / "training"
        bad = _bad_copy(good, d / "episode_0.hdf5", edit)
        with pytest.raises(DatasetError, match=match) as e:
            open_split(tmp_path / name, "training")
        assert str(bad) in str(e.value)

    expect("camera", lambda f: f.__delitem__("observations/images/cam_left_wrist"),
           r"lacks camera\(s\) \['cam_left_wrist'\]")

    def joints(f):
        del f["observations/qpos"]
        f["observations/qpos"] = np.zeros((40, 7), np.float32)
    expect("joints", joints, r"qpos has float32\(40, 7\), expected float \(T, 14\)")

    def nan(f):
        f["action"][7, 3] = np.nan
    expect("nan", nan, "step 7, joint 3")

    def short(f):
        del f["action"]
        f["action"] = np.zeros((39, JOINTS), np.float32)
    expect("length", short, "39 steps where /observations/qpos has 40")

    trunc = tmp_path / "trunc" / "training" / "episode_0.hdf5"
    trunc.parent.mkdir(parents=True)
    trunc.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(DatasetError, match="not a readable HDF5 file") as e:
        open_split(tmp_path / "trunc", "training")
    assert str(trunc) in str(e.value)
    with pytest.raises(DatasetError, match="no \\*.hdf5"):
        (tmp_path / "empty" / "training").mkdir(parents=True)
        open_split(tmp_path / "empty", "training")


def test_compressed_images_decode(tmp_path: Path) -> None:
    import cv2

    arrays = episode_arrays(0, 4)
    path = write_episode(tmp_path / "training" / "episode_0.hdf5", **arrays, instruction=TEXT)
    with h5py.File(path, "r+") as f:
        f.attrs["compress"] = True
        for cam in CAMERAS:
            rows = [cv2.imencode(".png", img[:, :, ::-1])[1].ravel()
                    for img in arrays["images"][cam]]
            width = max(len(r) for r in rows) + 7  # zero padding, as AgileX's tools pad
            padded = np.zeros((len(rows), width), np.uint8)
            for i, r in enumerate(rows):
                padded[i, : len(r)] = r
            del f[f"observations/images/{cam}"]
            f[f"observations/images/{cam}"] = padded
    split = open_split(tmp_path, "training")
    np.testing.assert_array_equal(split.frame(2)["rgb_left_wrist"],
                                  arrays["images"]["cam_left_wrist"][2])


def test_clips_have_14d_joint_chunks(dataset: Path, tmp_path: Path) -> None:
    cfg = ClipsConfig(T=3, interval=10, stride=4, image_size=8)  # 30-step chunks, as the paper
    meta = build_split(open_split(dataset, "training"), cfg, tmp_path / "training",
                       source=str(dataset), progress=False)
    assert meta["layout"]["action_dim"] == JOINTS and meta["layout"]["scene_obs"] == 0
    index, _ = load_index(tmp_path / "training")
    # clip starts k = 0, 4, 8 in episode 0 (k + 30 <= 39) and 40, 44 in episode 1 (<= 74)
    assert index["action_slice"][:, 0].tolist() == [0, 4, 8, 40, 44]
    assert index["actions"].shape == (5, 30, JOINTS)
    np.testing.assert_allclose(index["actions"][3, :, 0], 100 + np.arange(30) + 0.5)
    ds = ClipDataset(tmp_path / "training")
    item = ds[1]
    assert item["robot_obs"].shape == (JOINTS,) and float(item["robot_obs"][0]) == pytest.approx(4)
    assert float(item["frames"][1, 0, 0, 0]) == pytest.approx(14 / 255, abs=1e-6)
    # the commanded target before step k is /action of step k-1; qpos at an episode start
    rows = index["frame_ids"]
    tgt = index["target_obs"]
    assert tgt.shape == (len(rows), JOINTS)
    assert tgt[list(rows).index(4), 0] == pytest.approx(3.5)
    assert tgt[list(rows).index(40), 0] == pytest.approx(100)
    assert ds.tasks == [TEXT, TEXT]


def test_held_clips_keep_the_episode_end(dataset: Path, tmp_path: Path) -> None:
    """episode_end: hold starts clips up to the last frame; past it the last frame and the
    last joint target repeat (the robot at rest), never the next episode's."""
    cfg = ClipsConfig(T=3, interval=10, stride=4, image_size=8, episode_end="hold")
    meta = build_split(open_split(dataset, "training"), cfg, tmp_path / "training",
                       source=str(dataset), progress=False)
    index, _ = load_index(tmp_path / "training")
    starts = index["action_slice"][:, 0].tolist()
    assert starts == [*range(0, 40, 4), *range(40, 75, 4)]
    assert meta["counts"]["held_past_episode_end"] == len(starts) - 5
    assert meta["counts"]["dropped_past_episode_end"] == 0
    k = starts.index(36)  # episode 0 ends at frame 39
    assert index["clip_frame_ids"][k].tolist() == [36, 39, 39, 39]
    np.testing.assert_allclose(index["actions"][k, :, 0], [36.5, 37.5, 38.5] + [39.5] * 27)
    k = starts.index(72)  # episode 1: frames 40..74
    assert index["clip_frame_ids"][k].tolist() == [72, 74, 74, 74]
    np.testing.assert_allclose(index["actions"][k, -1, 0], 100 + 34 + 0.5)


def test_hold_refuses_relative_actions(tmp_path: Path) -> None:
    from mowm.config_sections import ParamsError
    from mowm.data.calvin import CalvinSplit
    from mowm.data.clips import plan_clips

    class Relative:  # a CALVIN split's layout: relative actions cannot be held
        layout = CalvinSplit.layout
        path = tmp_path / "training"

    with pytest.raises(ParamsError, match="clips.episode_end: hold.*relative"):
        plan_clips(Relative(), ClipsConfig(episode_end="hold"))  # type: ignore[arg-type]
    with pytest.raises(ParamsError, match="clips.episode_end"):
        ClipsConfig(episode_end="pad")


def test_cli_preprocess_agilex(dataset: Path, tmp_path: Path,
                               capsys: pytest.CaptureFixture[str]) -> None:
    from mowm.config import ROOT

    overlay = tmp_path / "o.yaml"
    overlay.write_text("data: {format: agilex}\nclips: {T: 3, interval: 10, stride: 4, "
                       "image_size: 16}\n")
    args = ["preprocess", "--params", str(ROOT / "params.yaml"), "--params", str(overlay),
            "--out", str(tmp_path / "clips"), "--no-progress"]
    assert main([*args, "--root", str(dataset)]) == 0
    assert "training: 5 clips" in capsys.readouterr().out
    meta = json.loads((tmp_path / "clips" / "default" / "validation" / META_FILE).read_text())
    assert meta["layout"]["robot_obs"] == JOINTS
    bad = tmp_path / "bad"
    _bad_copy(dataset / "training" / "episode_0.hdf5", bad / "training" / "episode_0.hdf5",
              lambda f: f.__delitem__("observations/images/cam_high"))
    (bad / "validation").mkdir()
    assert main([*args[:-3], "--out", str(tmp_path / "clips2"), "--no-progress",
                 "--root", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "episode_0.hdf5" in err and "cam_high" in err and "Traceback" not in err
    assert not (tmp_path / "clips2" / "default").exists()


def test_clips_store_the_wrist_cameras(dataset: Path, tmp_path: Path) -> None:
    """clips.cameras: each other camera's frames beside the top one's, the same rows."""
    cfg = ClipsConfig(T=3, interval=10, stride=4, image_size=8,
                      cameras=("rgb_left_wrist", "rgb_right_wrist"))
    build_split(open_split(dataset, "training"), cfg, tmp_path / "training",
                source=str(dataset), progress=False)
    ds = ClipDataset(tmp_path / "training")
    index, meta = load_index(tmp_path / "training")
    assert meta["params"]["cameras"] == ["rgb_left_wrist", "rgb_right_wrist"]
    ids = index["frame_ids"]  # step t of its episode: pixel = (t + 10 c) % 256 for camera c
    t = np.where(ids < LENGTHS[0], ids, ids - LENGTHS[0])
    for c, key in ((1, "rgb_left_wrist"), (2, "rgb_right_wrist")):
        store = ds.camera(key)
        assert store.shape == ds.frames.shape
        np.testing.assert_array_equal(store[:, 0, 0, 0], (t + 10 * c) % 256)
    np.testing.assert_array_equal(ds.frames[:, 0, 0, 0], t % 256)  # the top camera
    with pytest.raises(DatasetError, match="clips.cameras"):
        ds.camera("rgb_gripper")
    pickle.loads(pickle.dumps(ds)).camera("rgb_left_wrist")  # a worker opens its own map


def test_a_camera_the_format_lacks_is_one_error(dataset: Path, tmp_path: Path) -> None:
    cfg = ClipsConfig(T=3, interval=10, stride=4, image_size=8, cameras=("rgb_gripper",))
    with pytest.raises(DatasetError, match=r"clips.cameras \['rgb_gripper'\].*rgb_gripper"):
        build_split(open_split(dataset, "training"), cfg, tmp_path / "training",
                    source=str(dataset), progress=False)
    assert not (tmp_path / "training").exists()
    with pytest.raises(ValueError, match="clips.cameras"):
        ClipsConfig(cameras=("rgb_static",))
