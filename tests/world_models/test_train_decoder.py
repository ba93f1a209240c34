"""``mowm train-latent-decoder`` end to end on synthetic clips and token caches (smoke sizes)."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import pytest
from PIL import Image

sys.path.insert(0, str(Path(__file__).parent))
from wm_synthetic import HASH, make_data  # noqa: E402

from mowm.config import Params, ParamsError  # noqa: E402
from mowm.data.safe_npy import DatasetError  # noqa: E402
from mowm.paths import model_dir  # noqa: E402
from mowm.world_models.latent_decoder import load_latent_decoder  # noqa: E402
from mowm.world_models.train_decoder import train_latent_decoder  # noqa: E402
from mowm.world_models.train_latent import train_latent_wm  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_thread")


def test_stage_end_to_end(params: Params) -> None:
    make_data(params, n_train=24, n_val=8)
    with pytest.raises(FileNotFoundError, match="train-latent-wm"):
        train_latent_decoder(params, encoder_hash=HASH, progress=False, track=False)
    train_latent_wm(params, encoder_hash=HASH, progress=False, track=False)
    s = train_latent_decoder(params, encoder_hash=HASH, progress=False)
    out = model_dir(params.latent_decoder, params)
    assert sorted(p.name for p in out.iterdir()) == [
        "metrics.json", "model.safetensors", "model_config.json", "strip.png",
        "trainer_state.json"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert {"val_mse", "pred_mse", "copy_mse"} <= set(metrics)
    assert metrics["step"] == params.latent_decoder.steps and metrics["pred_clips"] == 8
    dec = load_latent_decoder(out)
    assert dec.image_size == params.clips.image_size and len(dec.up) == 4

    # strip: per clip a caption and 3 rows (truth, decoded s, decoded F) of T+1 frames, x4
    n, cols, side = params.latent_decoder.strip_clips, params.clips.T + 1, 32 * 4
    w, h = Image.open(out / "strip.png").size
    assert w == 96 + cols * (side + 2) + 2 and h == n * (14 + 3 * (side + 2)) + 2

    from mlflow import MlflowClient

    client = MlflowClient(params.tracking.uri)
    run = client.get_run(s["run_id"])
    assert run.info.status == "FINISHED" and "val/mse" in run.data.metrics
    assert "strip.png" in {a.path for a in client.list_artifacts(s["run_id"])}


def test_refusals(params: Params) -> None:
    make_data(params, n_train=8, n_val=4, encoder_hash="old-encoder")
    train_latent_wm(params, encoder_hash=None, progress=False, track=False)
    with pytest.raises(DatasetError, match="stale token cache"):
        train_latent_decoder(params, encoder_hash=HASH, progress=False, track=False)
    make_data(params, n_train=8, n_val=4)  # tokens of a new encoder, the WM of the old one
    with pytest.raises(ValueError, match="rerun `mowm train-latent-wm`"):
        train_latent_decoder(params, encoder_hash=HASH, progress=False, track=False)
    train_latent_wm(params, encoder_hash=HASH, progress=False, track=False)
    bad = dataclasses.replace(params, latent_decoder=dataclasses.replace(
        params.latent_decoder, channels=(8, 8, 8)))
    with pytest.raises(ParamsError, match="clips.image_size"):
        train_latent_decoder(bad, encoder_hash=HASH, progress=False, track=False)
    assert not model_dir(params.latent_decoder, params).exists()
