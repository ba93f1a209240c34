"""``mowm train-latent-wm`` end to end on synthetic clips and token caches (smoke sizes)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parent))
from wm_synthetic import HASH, assert_resumes, make_data, stage_metrics  # noqa: E402

from mowm.config import ROOT, Params  # noqa: E402
from mowm.data.safe_npy import DatasetError  # noqa: E402
from mowm.paths import ckpt_dir, model_dir  # noqa: E402
from mowm.world_models.latent import load_latent_wm  # noqa: E402
from mowm.world_models.train_latent import STAGE, train_latent_wm  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_thread")

METRICS = {"l1", "rollout_l1", "copy_l1", "rollout_gain", "rollout_l1_t1", "rollout_l1_t2"}


def test_stage_end_to_end_and_resume(params: Params) -> None:
    make_data(params)
    s = train_latent_wm(params, encoder_hash=HASH, progress=False)
    out = model_dir(params.latent_wm, params)
    metrics = stage_metrics(s, out, METRICS, params.latent_wm.steps)
    assert metrics["rollout_gain"] == pytest.approx(1 - metrics["rollout_l1"]
                                                    / metrics["copy_l1"])
    state = json.loads((out / "trainer_state.json").read_text())
    assert state["model"] == str(out / "model.safetensors")
    model = load_latent_wm(out)
    assert model.extra["encoder_hash"] == HASH and model.T == params.clips.T
    assert model.n_tokens == params.tokens.grid ** 2

    from mlflow import MlflowClient

    run = MlflowClient(params.tracking.uri).get_run(s["run_id"])
    assert run.info.status == "FINISHED"
    assert {"val/l1", "val/rollout_l1", "val/copy_l1", "val/rollout_gain",
            "train/l1", "train/copy_l1"} <= set(run.data.metrics)
    assert run.data.tags["mowm.model"] == str(out)

    # a second run resumes from the final checkpoint: same weights, same metrics, same run
    assert_resumes(lambda: train_latent_wm(params, encoder_hash=HASH, progress=False), out, s,
                   metrics)
    assert (ckpt_dir(STAGE, params)).is_dir()


def test_stale_cache_and_bad_params_are_refused(params: Params) -> None:
    make_data(params, n_train=8, n_val=4)
    with pytest.raises(DatasetError, match="stale token cache"):
        train_latent_wm(params, encoder_hash="another-encoder", progress=False, track=False)
    assert not model_dir(params.latent_wm, params).exists()
    import dataclasses

    bad = dataclasses.replace(params, tokens=dataclasses.replace(params.tokens, grid=1))
    with pytest.raises(DatasetError, match="tokens.grid"):
        train_latent_wm(bad, encoder_hash=HASH, progress=False, track=False)


def test_cli(params: Params, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
             capsys: pytest.CaptureFixture[str]) -> None:
    make_data(params, n_train=16, n_val=4)
    overlay = tmp_path / "overlay.yaml"
    overlay.write_text(yaml.safe_dump({"tracking": {"uri": params.tracking.uri},
                                       "latent_wm": {"steps": 2, "warmup": 1}}))
    monkeypatch.setattr("mowm.encoders.vjepa.encoder_hash", lambda path: HASH)
    from mowm.cli import main

    argv = ["train-latent-wm", "--no-progress", "--params", str(ROOT / "params.yaml"),
            "--params", str(ROOT / "workflow" / "params" / "smoke.yaml"), "--params",
            str(overlay)]
    assert main(argv) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("train-latent-wm: 2 steps") and "rollout_l1" in line
    monkeypatch.setattr("mowm.encoders.vjepa.encoder_hash", lambda path: "retrained")
    assert main(argv) == 1
    assert "stale token cache" in capsys.readouterr().err
