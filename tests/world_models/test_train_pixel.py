"""``mowm train-pixel-wm`` and ``mowm visualize-pixel-wm`` end to end (smoke sizes, synthetic
clips of a moving square: 32 px, T=2)."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import pytest
import torch
import yaml

sys.path.insert(0, str(Path(__file__).parent))
from wm_synthetic import (  # noqa: E402
    assert_resumes,
    smoke_params,
    stage_metrics,
    write_clips,
    write_text,
)

from mowm.cli import main  # noqa: E402
from mowm.config import ROOT, Params  # noqa: E402
from mowm.paths import SPLITS, ckpt_dir, clips_split, model_dir, text_file  # noqa: E402
from mowm.world_models.pixel import load_pixel_wm  # noqa: E402
from mowm.world_models.train_pixel import STAGE, train_pixel_wm  # noqa: E402
from mowm.world_models.visualize_pixel import visualize_pixel_wm  # noqa: E402

METRICS = {"onestep_mse", "copy_mse", "onestep_gain", "loss", "onestep_mse_t1",
           "onestep_mse_t2", "step", "train_loss"}


def make_data(params, n_train: int = 24, n_val: int = 8) -> None:
    for split, n, seed in zip(SPLITS, (n_train, n_val), (1, 2), strict=True):
        write_clips(clips_split(params, split), n, params.clips.T, params.clips.image_size, seed)
    write_text(text_file(params))


def test_train_then_visualize(params: Params) -> None:
    make_data(params)
    s = train_pixel_wm(params, progress=False)
    out = model_dir(params.pixel_wm, params)
    metrics = stage_metrics(s, out, METRICS, params.pixel_wm.steps)
    assert metrics["onestep_gain"] == pytest.approx(1 - metrics["onestep_mse"]
                                                    / metrics["copy_mse"])
    model = load_pixel_wm(out)
    grid = params.tokens.grid
    frame = torch.rand(2, 3, 32, 32)
    text, mask = torch.randn(2, 6, 32), torch.ones(2, 6, dtype=torch.bool)
    phi = model.features(frame, text, mask, torch.Generator().manual_seed(0))
    assert phi.shape == (2, params.clips.T, grid * grid, model.c_low) and model.c_low == 64

    from mlflow import MlflowClient

    run = MlflowClient(params.tracking.uri).get_run(s["run_id"])
    assert run.info.status == "FINISHED" and run.data.tags["mowm.model"] == str(out)
    assert {"val/onestep_mse", "val/copy_mse", "val/onestep_gain", "train/loss"} <= set(
        run.data.metrics)

    # resumed past the end: same weights and metrics, same run
    assert_resumes(lambda: train_pixel_wm(params, progress=False), out, s, metrics)
    other = dataclasses.replace(params, pixel_wm=dataclasses.replace(params.pixel_wm,
                                                                     scaling_factor=2.0))
    ckpts = ckpt_dir(STAGE, params)
    fresh = train_pixel_wm(other, progress=False)  # never resumes another model's checkpoints
    assert fresh["run_id"] != s["run_id"]
    moved = list(ckpts.parent.glob(f"{ckpts.name}.superseded-*"))
    assert len(moved) == 1 and list(moved[0].glob("step_*")), moved  # kept, not deleted
    train_pixel_wm(params, progress=False)  # and back: the first model's settings start over

    v = visualize_pixel_wm(params, progress=False)
    viz = Path(params.pixel_wm.viz_out) / params.base.profile
    assert v["out"] == viz and [p.name for p in v["pngs"]] == ["clip_00.png", "clip_01.png"]
    from PIL import Image

    with Image.open(v["pngs"][0]) as im:
        assert im.width > 3 * 32 and im.height > 3 * 32
    vm = json.loads((viz / "metrics.json").read_text())
    assert vm["clips"] == params.pixel_wm.sample_clips and vm["sample_steps"] == 3
    assert {"onestep_mse", "sampled_mse", "copy_mse", "onestep_gain", "sampled_gain"} <= set(vm)


def test_cli_and_clear_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                              capsys: pytest.CaptureFixture[str], mlflow_uri: str) -> None:
    monkeypatch.chdir(tmp_path)
    overlay = tmp_path / "o.yaml"
    overlay.write_text(yaml.safe_dump({"tracking": {"uri": mlflow_uri},
                                       "pixel_wm": {"steps": 2, "checkpoint_every": 1}}))
    args = ["--params", str(ROOT / "params.yaml"), "--params",
            str(ROOT / "workflow" / "params" / "smoke.yaml"), "--params", str(overlay)]
    assert main(["train-pixel-wm", *args, "--no-progress"]) == 1  # no data yet
    assert "embed-text" in capsys.readouterr().err
    assert main(["visualize-pixel-wm", *args, "--no-progress"]) == 1
    assert "train-pixel-wm" in capsys.readouterr().err
    make_data(smoke_params(mlflow_uri), n_train=8, n_val=4)
    assert main(["train-pixel-wm", *args, "--no-progress"]) == 0
    assert "copy_mse" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"pixel_wm": {"pretrained": str(tmp_path / "no_svd"),
                                                "latent": "vae", "residual": False}}))
    assert main(["train-pixel-wm", *args, "--params", str(bad), "--no-progress"]) == 1
    assert "SVD img2vid" in capsys.readouterr().err
    out = tmp_path / "models" / "pixel_wm"
    assert (out / "smoke" / "metrics.json").is_file()  # the earlier model is left as it was
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
