"""Tests for mowm.data.generate / mowm.data.play: expert play data in CALVIN's format."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import mowm.data.generate as gen
from mowm.config import Params, load_params
from mowm.data.calvin import CalvinSplit, DatasetError, is_complete, open_split
from mowm.data.play import (
    EpisodeConfig,
    Job,
    clean_action,
    lang_windows,
    record_job,
    run_episode,
)
from mowm.sim.language import EVAL_ANNOTATIONS, TRAIN_ANNOTATIONS

REPO = Path(__file__).resolve().parents[2]


def tiny_params(seed: int = 0) -> Params:
    """One job per split (A / D), two tasks per episode, 32 px images."""
    p = load_params(REPO / "params.yaml")
    return dataclasses.replace(
        p, base=dataclasses.replace(p.base, seed=seed),
        sim=dataclasses.replace(p.sim, image_size=32),
        data=dataclasses.replace(p.data, train_scenes=("A",), val_scenes=("D",),
                                 episodes_per_scene=1, val_episodes_per_scene=1,
                                 tasks_per_episode=2, workers=1))


def contents(root: Path) -> dict[str, Any]:
    """What determinism must preserve: actions, observations and annotations per split."""
    out: dict[str, Any] = {}
    for split in ("training", "validation"):
        sp = open_split(root, split)
        eps = sp.ep_start_end_ids
        frames = sp.frames(int(eps[0, 0]), int(eps[-1, 1]),
                           keys=["rel_actions", "actions", "robot_obs", "rgb_static"])
        lang = sp.lang
        out[split] = {"eps": eps.tolist(), "scene_info": sp.scene_info, **frames,
                      "ann": lang["language"]["ann"], "task": lang["language"]["task"],
                      "indx": [tuple(w) for w in lang["info"]["indx"]],
                      "emb": lang["language"]["emb"]}
    return out


def assert_same(a: dict[str, Any], b: dict[str, Any]) -> None:
    for split in a:
        for key, va in a[split].items():
            vb = b[split][key]
            if key == "emb":
                np.testing.assert_allclose(va, vb, atol=1e-5)
            elif isinstance(va, np.ndarray):
                np.testing.assert_array_equal(va, vb, err_msg=f"{split}/{key}")
            else:
                assert va == vb, f"{split}/{key}"


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_mtime_ns, p.stat().st_size)
            for p in sorted(root.rglob("*"))}


@pytest.fixture(scope="module")
def ref(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    root = tmp_path_factory.mktemp("ref") / "calvin"
    summary = gen.generate(tiny_params(), root=root, workers=1, progress=False)
    return root, summary


def test_tiny_generation_is_a_valid_calvin_dataset(ref: tuple[Path, dict[str, Any]]) -> None:
    root, summary = ref
    assert is_complete(root)
    assert not root.with_name(root.name + ".staging").exists()
    for split, scene in (("training", "A"), ("validation", "D")):
        sp = open_split(root, split)
        n = sp.validate()
        assert n == summary["frames"][split] > 0
        assert sp.ep_start_end_ids.tolist() == [[0, n - 1]]
        assert sp.scene_info == {f"calvin_scene_{scene}": [0, n - 1]}
        frames = sp.frames(0, n - 1)
        assert frames["rgb_static"].shape == (n, 32, 32, 3)
        rel = frames["rel_actions"]
        assert np.abs(rel).max() <= 1.0 and set(np.unique(rel[:, 6])) <= {-1.0, 1.0}
        np.testing.assert_array_equal(frames["actions"][:, 6], rel[:, 6])
        lang = sp.lang
        ann, tasks = lang["language"]["ann"], lang["language"]["task"]
        emb = lang["language"]["emb"]
        assert lang["info"]["episodes"] == []
        assert emb.shape == (len(ann), 1, 384) and emb.dtype == np.float32
        for (s, e), task, a in zip(lang["info"]["indx"], tasks, ann, strict=True):
            assert 0 <= s <= e < n and e - s + 1 <= tiny_params().data.ann_window
            if split == "training":
                assert a in TRAIN_ANNOTATIONS[task]
            else:
                assert a == EVAL_ANNOTATIONS[task]
        succeeded = summary["tasks"][scene]["succeeded"]
        assert len(ann) == succeeded
    marker = json.loads((root / gen.ROOT_MARK).read_text())
    assert [j["job"]["scene"] for j in marker["jobs"]] == ["A", "D"]


def test_scene_d_only_in_validation(ref: tuple[Path, dict[str, Any]]) -> None:
    root, _ = ref
    assert not any("D" in k for k in open_split(root, "training").scene_info)
    assert "calvin_scene_D" in open_split(root, "validation").scene_info
    p = tiny_params()
    bad = dataclasses.replace(p, data=dataclasses.replace(p.data, train_scenes=("A", "D")))
    with pytest.raises(ValueError, match="held out"):
        gen.plan_jobs(bad)
    jobs = gen.plan_jobs(load_params(REPO / "params.yaml"))
    assert {j.scene for j in jobs if j.split == "training"} == {"A", "B", "C"}
    assert {j.scene for j in jobs if j.split == "validation"} == {"D"}


def test_same_seed_and_two_workers_give_the_same_dataset(
        ref: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    root2 = tmp_path / "calvin"
    gen.generate(tiny_params(), root=root2, workers=2, progress=False)
    assert_same(contents(ref[0]), contents(root2))


def test_seeding_is_per_job() -> None:
    cfg = EpisodeConfig(seed=0, tasks_per_episode=1, image_size=16)
    a = run_episode(Job("training", "B", 0), cfg, render=False)
    b = run_episode(Job("training", "B", 0), cfg, render=False)
    c = run_episode(Job("training", "B", 1), cfg, render=False)
    assert a == b
    assert (a["initial_state"], a["tasks"]) != (c["initial_state"], c["tasks"])
    assert Job("validation", "D", 0).seed_seq(3) == [3, 3, 0, 1]
    assert Job("training", "A", 2).seed_seq(3) == [3, 0, 2]


TINY_OVERLAY = """\
sim: {image_size: 32}
data: {train_scenes: [A], val_scenes: [D], episodes_per_scene: 1, val_episodes_per_scene: 1,
       tasks_per_episode: 2, workers: 1}
"""


def spy_jobs(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Record the names of the jobs that :func:`generate` runs (one worker: in-process)."""
    ran: list[str] = []
    real = gen.run_job

    def spy(index: int, job: Job, *args: Any, **kwargs: Any) -> dict[str, Any]:
        ran.append(job.name)
        return real(index, job, *args, **kwargs)

    monkeypatch.setattr(gen, "run_job", spy)
    return ran


def test_gripper_camera_frames(tmp_path: Path) -> None:
    cfg = EpisodeConfig(seed=0, tasks_per_episode=1, image_size=24, gripper_camera=True,
                        gripper_image_size=16)
    rec = record_job(Job("training", "C", 0), cfg, tmp_path / "job")
    sp = CalvinSplit(tmp_path / "job")
    first, last = sp.frame(0), sp.frame(rec["length"] - 1)
    assert first["rgb_static"].shape == (24, 24, 3)
    assert last["rgb_gripper"].shape == (16, 16, 3)


def test_resume_redoes_only_unfinished_jobs(ref: tuple[Path, dict[str, Any]], tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "calvin"
    staging = tmp_path / "calvin.staging"

    def crash(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt("killed during assembly")

    with monkeypatch.context() as m:
        m.setattr(gen, "assemble", crash)
        with pytest.raises(KeyboardInterrupt):
            gen.generate(tiny_params(), root=root, progress=False)
    assert not root.exists()
    assert (staging / "training_A_0" / gen.DONE_FILE).is_file()
    (staging / "validation_D_0" / gen.DONE_FILE).unlink()  # as if killed while recording it
    ran = spy_jobs(monkeypatch)
    summary = gen.generate(tiny_params(), root=root, progress=False)
    assert ran == ["validation_D_0"]
    assert (summary["jobs_run"], summary["jobs_reused"]) == (1, 1)
    assert not staging.exists()
    assert_same(contents(ref[0]), contents(root))


def test_resume_after_killing_a_run(ref: tuple[Path, dict[str, Any]], tmp_path: Path,
                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """SIGKILL a CLI run once its first job is done; the rerun redoes only the second."""
    root = tmp_path / "calvin"
    done = tmp_path / "calvin.staging" / "training_A_0" / gen.DONE_FILE
    overlay = tmp_path / "tiny.yaml"
    overlay.write_text(TINY_OVERLAY)
    cmd = [sys.executable, "-m", "mowm.cli", "generate-sim-data", "--params",
           str(REPO / "params.yaml"), "--params", str(overlay), "--root", str(root),
           "--no-progress"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1"}
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while not done.is_file() and proc.poll() is None and time.time() < deadline:
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    if is_complete(root):
        pytest.skip("the run finished before it could be killed")
    assert done.is_file() and not root.exists()
    ran = spy_jobs(monkeypatch)
    gen.generate(tiny_params(), root=root, progress=False)
    assert ran == ["validation_D_0"]
    assert_same(contents(ref[0]), contents(root))


def test_complete_dataset_is_left_untouched(ref: tuple[Path, dict[str, Any]],
                                            capsys: pytest.CaptureFixture[str]) -> None:
    root, _ = ref
    before = snapshot(root)
    out = gen.generate(tiny_params(seed=5), root=root, progress=False)
    assert out["skipped"] is True
    assert "already a complete dataset" in capsys.readouterr().out
    assert snapshot(root) == before


def test_foreign_incomplete_root_is_refused(tmp_path: Path) -> None:
    root = tmp_path / "mine"
    root.mkdir()
    (root / "notes.txt").write_text("user data")
    with pytest.raises(DatasetError, match="not written by"):
        gen.generate(tiny_params(), root=root, progress=False)
    assert (root / "notes.txt").read_text() == "user data"
    assert not (tmp_path / "mine.staging").exists()


def test_foreign_staging_is_refused(tmp_path: Path) -> None:
    (tmp_path / "ds.staging").mkdir()
    with pytest.raises(DatasetError, match="not a staging folder"):
        gen.generate(tiny_params(), root=tmp_path / "ds", progress=False)


def test_our_incomplete_root_is_replaced(ref: tuple[Path, dict[str, Any]],
                                         tmp_path: Path) -> None:
    root = tmp_path / "calvin"
    shutil.copytree(ref[0], root)
    (root / "validation" / "ep_start_end_ids.npy").unlink()
    assert not is_complete(root)
    gen.generate(tiny_params(), root=root, progress=False)
    assert is_complete(root)
    assert_same(contents(ref[0]), contents(root))


def test_lang_windows_and_clean_action() -> None:
    tasks = [{"task": "open_drawer", "start": 0, "end": 100, "success": True, "ann": "a"},
             {"task": "close_drawer", "start": 100, "end": None, "success": False, "ann": None},
             {"task": "turn_on_led", "start": 150, "end": 170, "success": True, "ann": "b"},
             {"task": None, "start": 170, "end": None, "success": False, "ann": None}]
    assert lang_windows(tasks, 1000, 64) == [(1037, 1100, "open_drawer", "a"),
                                             (1150, 1170, "turn_on_led", "b")]
    a = clean_action(np.array([2.0, -3.0, 0.5, 0.0, 0.0, 0.1, 0.3]))
    np.testing.assert_array_equal(a, [1.0, -1.0, 0.5, 0.0, 0.0, 0.1, 1.0])
    assert clean_action(np.zeros(7))[6] == -1.0
