"""``mowm ui --serve``: a real MLflow tracking server that a stage logs to over HTTP.

The server is a subprocess (``mowm ui --serve --store sqlite:///<tmp>/team.db --artifacts
<tmp>/artifacts``); ``mowm train-latent-wm``'s stage function, on the smoke sizes with synthetic
clips, logs to it with ``tracking.uri: http://127.0.0.1:<port>``. The run is then read back
through the REST API (params, metrics, tags, artifacts), and the artifact files lie under the
server's artifact root, not in the client's working directory.
"""

from __future__ import annotations

import dataclasses
import sys
import urllib.parse
from pathlib import Path

import pytest

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE / "workflow"))
sys.path.insert(0, str(HERE / "world_models"))
from mlflow_ui_helpers import (  # noqa: E402
    HOST,
    api,
    experiment_id,
    free_port,
    log_tail,
    metric_keys,
    search_runs,
    start_server,
    stop_server,
    tags,
    wait_ready,
)
from wm_synthetic import HASH, make_data, smoke_params  # noqa: E402

from mowm.config import ROOT, TrackingConfig  # noqa: E402
from mowm.paths import model_dir  # noqa: E402
from mowm.world_models.train_latent import train_latent_wm  # noqa: E402


def test_a_stage_logs_to_a_served_store_over_http(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import torch

    server_dir, work = tmp_path / "server", tmp_path / "work"
    server_dir.mkdir()
    work.mkdir()
    store, artifacts = server_dir / "team.db", server_dir / "artifacts"
    port = free_port()
    base = f"http://{HOST}:{port}"
    log = tmp_path / "server.log"
    proc = start_server(server_dir, port, log, (
        "--params", str(ROOT / "params.yaml"), "--serve", "--store", f"sqlite:///{store}",
        "--artifacts", str(artifacts)))
    threads = torch.get_num_threads()
    try:
        wait_ready(proc, base, log)
        assert "artifacts in" in log_tail(log), log_tail(log)
        monkeypatch.chdir(work)  # the stage's relative paths, as the smoke profile has them
        params = smoke_params(base)
        params = dataclasses.replace(params, tracking=TrackingConfig(uri=base,
                                                                     experiment="team"))
        make_data(params, n_train=16, n_val=4)
        torch.set_num_threads(1)
        s = train_latent_wm(params, encoder_hash=HASH, progress=False)

        (run,) = search_runs(base, experiment_id(base, "team"))
        assert run["info"]["run_id"] == s["run_id"]
        assert run["info"]["status"] == "FINISHED" and run["info"]["run_name"] == "train_latent_wm"
        assert {"val/rollout_l1", "val/copy_l1", "train/l1"} <= set(metric_keys(run))
        assert tags(run)["mowm.model"] == str(model_dir(params.latent_wm, params))
        have = {p["key"]: p["value"] for p in run["data"]["params"]}
        assert have["latent_wm.steps"] == str(params.latent_wm.steps)

        query = urllib.parse.urlencode({"run_id": s["run_id"]})
        listed = {f["path"] for f in api(base, f"artifacts/list?{query}").get("files", [])}
        assert "metrics.json" in listed, listed
        stored = {p.name for p in artifacts.rglob("*") if p.is_file()}
        assert "metrics.json" in stored, sorted(stored)
        assert not (work / "mlruns").exists() and not (work / "mlflow.db").exists()
        assert store.is_file()
    finally:
        torch.set_num_threads(threads)
        stop_server(proc)
