"""Tests of `mowm generate-agilex-data` (mowm.agilex.generate): episodes the reader takes,
resume from staging, nothing foreign overwritten."""

from __future__ import annotations

from pathlib import Path

import h5py
import pytest

from mowm.agilex.generate import generate, plan
from mowm.cli import main
from mowm.config import ROOT, load_params
from mowm.data.agilex import open_split
from mowm.data.safe_npy import DatasetError


def _params(tmp_path: Path, **agilex):
    overlay = tmp_path / "o.yaml"
    keys = {"episodes_per_task": 1, "val_episodes_per_task": 1, "image_size": 16, "workers": 1,
            **agilex}
    overlay.write_text("agilex: {" + ", ".join(f"{k}: {v}" for k, v in keys.items()) + "}\n")
    return load_params(ROOT / "params.yaml", overlay), overlay


def test_plan_interleaves_tasks() -> None:
    cfg = load_params(ROOT / "params.yaml").agilex
    jobs = plan(cfg)
    assert jobs[:2] == [("training", 0, "fold_cloth", 0), ("training", 1, "push_together", 0)]
    assert len(jobs) == 2 * (cfg.episodes_per_task + cfg.val_episodes_per_task)


def test_generate_reads_back_and_resumes(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    params, overlay = _params(tmp_path, tasks="[push_together]", val_episodes_per_task=2)
    root = tmp_path / "agx"
    s = generate(params, root=root, progress=False)
    assert s["episodes"] == 3 and s["per_task"]["push_together"]["episodes"] == 3
    split = open_split(root, "validation")
    assert len(split.files) == 2 and split.lang["language"]["ann"][0] == \
        "push the two blocks together"
    with h5py.File(split.files[0]) as f:
        assert f.attrs["task"] == "push_together" and f["action"].shape[1] == 14
    assert generate(params, root=root, progress=False)["skipped"]
    # a killed run: the staging keeps its finished episodes, the next run reuses them
    staging = root.with_name(root.name + ".staging")
    root.rename(staging)
    (staging / "validation" / "episode_1.hdf5").unlink()
    s = generate(params, root=root, progress=False)
    assert s["reused"] == 2 and s["episodes"] == 3 and not staging.exists()
    assert len(open_split(root, "validation").files) == 2


def test_foreign_or_other_settings_root_is_refused(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    params, overlay = _params(tmp_path, tasks="[push_together]")
    mine = tmp_path / "mine"
    (mine / "notes.txt").parent.mkdir()
    (mine / "notes.txt").write_text("a user's file")
    with pytest.raises(DatasetError, match="not written by"):
        generate(params, root=mine, progress=False)
    assert (mine / "notes.txt").read_text() == "a user's file"
    root = tmp_path / "agx"
    generate(params, root=root, progress=False)
    other, overlay2 = _params(tmp_path, tasks="[push_together]", image_size=20)
    rc = main(["generate-agilex-data", "--params", str(ROOT / "params.yaml"), "--params",
               str(overlay2), "--root", str(root), "--no-progress"])
    assert rc == 1 and "other agilex settings" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("agilex: {tasks: [juggle]}\n")
    with pytest.raises(Exception, match="agilex.tasks"):
        load_params(ROOT / "params.yaml", bad)
