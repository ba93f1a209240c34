"""``mowm pretrain-encoder`` end to end on the moving-square clips (smoke profile), its outputs,
MLflow run, atomic output directory and refusal in the paper profile."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mowm.cli import main
from mowm.config import load_params
from tests.conftest import ROOT

SMOKE = ROOT / "workflow" / "params" / "smoke.yaml"


def _overlay(tmp_path: Path, clips: Path, extra: str = "") -> Path:
    o = tmp_path / "overlay.yaml"
    o.write_text(f"base: {{profile: smoke}}\nclips: {{root: {clips}}}\n"
                 f"pretrain_encoder: {{out: {tmp_path / 'models'}}}\n"
                 f"tracking: {{uri: 'sqlite:///{tmp_path / 'mlflow.db'}', experiment: t}}\n"
                 + extra)
    return o


def _argv(overlay: Path) -> list[str]:
    return ["pretrain-encoder", "--no-progress", "--params", str(ROOT / "params.yaml"),
            "--params", str(SMOKE), "--params", str(overlay)]


def test_cli_writes_encoder_probe_and_mlflow(tmp_path: Path, tiny_clips: Path,
                                             monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    from mlflow import MlflowClient

    from mowm.encoders.vjepa import encoder_hash, load_encoder

    monkeypatch.chdir(tmp_path)
    overlay = _overlay(tmp_path, tiny_clips)
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    (tmp_path / "models" / f".smoke.tmp-{gone}").mkdir(parents=True)  # a killed run's temp
    assert main(_argv(overlay)) == 0
    assert "probe R^2" in capsys.readouterr().out
    out = tmp_path / "models" / "smoke"
    params = load_params(ROOT / "params.yaml", SMOKE, overlay)
    assert sorted(p.name for p in out.iterdir()) == [
        "encoder", "model.safetensors", "probe.json", "trainer_state.json"]
    assert [p.name for p in (tmp_path / "models").iterdir()] == ["smoke"]  # no temp dirs left
    enc = load_encoder(out / "encoder")
    assert enc.config.crop_size == 32 and enc.config.hidden_size == params.encoder.hidden_size
    probe = json.loads((out / "probe.json").read_text())
    assert probe["grid"] == params.tokens.grid and probe["encoder_hash"] == encoder_hash(
        out / "encoder")
    for name in ("pretrained", "random"):
        # scored: the square's position dims that move on the held-out frames, nothing else
        assert probe[name]["dims"] and set(probe[name]["dims"]) <= {0, 1}
        assert -10 < probe[name]["r2"] <= 1
    steps = params.pretrain_encoder.steps
    assert (tmp_path / "checkpoints" / "pretrain_encoder" / "smoke" / f"step_{steps:08d}").is_dir()
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    (run,) = client.search_runs([client.get_experiment_by_name("t").experiment_id])
    assert run.info.status == "FINISHED" and run.info.run_name == "pretrain_encoder"
    m = run.data.metrics
    assert m["probe/r2_pretrained"] == pytest.approx(probe["pretrained"]["r2"])
    assert m["probe/r2_random"] == pytest.approx(probe["random"]["r2"])
    many = probe["random_seeds"]  # smoke: 2 inits, the first the pre-training's own
    assert many["seeds"] == [params.base.seed, params.base.seed + 1]
    assert many["r2"][0] == probe["random"]["r2"] and many["r2"][0] != many["r2"][1]
    assert many["mean"] == pytest.approx(sum(many["r2"]) / 2)
    assert many["std"] == pytest.approx(abs(many["r2"][0] - many["r2"][1]) / 2 ** 0.5)
    assert m["probe/r2_random_mean"] == pytest.approx(many["mean"])
    assert m["probe/r2_gain"] == pytest.approx(probe["pretrained"]["r2"] - many["mean"])
    assert len(client.get_metric_history(run.info.run_id, "train/loss")) == steps
    assert "val/loss" in m and run.data.params["encoder.hidden_size"] == "48"


def test_probe_settings_rescore_without_retraining(tmp_path: Path, tiny_clips: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """A change of the probe's settings resumes the finished run (no retraining, no checkpoints
    moved aside) and rescores; a training setting starts a fresh run."""
    monkeypatch.chdir(tmp_path)
    assert main(_argv(_overlay(tmp_path, tiny_clips))) == 0
    out = tmp_path / "models" / "smoke"
    weights = (out / "model.safetensors").read_bytes()
    ckpts = tmp_path / "checkpoints" / "pretrain_encoder"
    extra = "pretrain_encoder: {out: %s, probe_random_seeds: 3}\n" % (tmp_path / "models")
    assert main(_argv(_overlay(tmp_path, tiny_clips, extra))) == 0
    runs = lambda: sorted(p.name for p in ckpts.iterdir() if p.name != ".smoke.lock")  # noqa: E731
    assert runs() == ["smoke"]
    assert (out / "model.safetensors").read_bytes() == weights
    assert len(json.loads((out / "probe.json").read_text())["random_seeds"]["r2"]) == 3
    extra = "pretrain_encoder: {out: %s, mask_ratio: 0.5}\n" % (tmp_path / "models")
    assert main(_argv(_overlay(tmp_path, tiny_clips, extra))) == 0
    assert runs()[1].startswith("smoke.superseded-")


def test_failure_leaves_no_output_dir(tmp_path: Path, tiny_clips: Path,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    import mowm.encoders.pretrain as stage

    def broken(*a: object, **kw: object) -> None:
        raise RuntimeError("probe failed")

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(stage, "run_probe", broken)
    params = load_params(ROOT / "params.yaml", SMOKE, _overlay(tmp_path, tiny_clips))
    with pytest.raises(RuntimeError, match="probe failed"):
        stage.pretrain_encoder(params, progress=False, track=False)
    assert list((tmp_path / "models").iterdir()) == []


def test_paper_profile_is_refused(tmp_path: Path, tiny_clips: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    overlay = _overlay(tmp_path, tiny_clips, f"encoder: {{pretrained: {tmp_path / 'vitg'}}}\n")
    assert main(_argv(overlay)) == 1
    assert "encoder.pretrained is set" in capsys.readouterr().err
    assert not (tmp_path / "models").exists()


def test_missing_clips_name_the_directory(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(_argv(_overlay(tmp_path, tmp_path / "no_clips"))) == 1
    assert str(tmp_path / "no_clips" / "smoke" / "training") in capsys.readouterr().err


def test_random_baseline_is_the_pretraining_init() -> None:
    """probe/r2_random scores exactly the weights the pre-training started from."""
    import torch
    from transformers import VJEPA2Model

    from mowm.encoders.jepa import JEPA
    from mowm.encoders.vjepa import build_config
    from mowm.train import seed_everything

    params = load_params(ROOT / "params.yaml", SMOKE)
    cfg = build_config(params.encoder, params.clips.image_size)
    seed_everything(params.base.seed)
    start = JEPA(cfg).online.state_dict()
    torch.manual_seed(params.base.seed)
    baseline = VJEPA2Model(cfg).state_dict()
    assert start.keys() == baseline.keys()
    assert all(torch.equal(start[k], baseline[k]) for k in start)
