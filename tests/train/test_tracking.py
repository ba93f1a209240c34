"""MLflow tracking: URI precedence, one run per stage with params, batched metrics, the
checkpoint tag and artifact, and the same run continued after a resume (temp sqlite store)."""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import torch
from safetensors.torch import load_file

from mowm.config import ROOT
from mowm.tracking import Tracker, artifact_location, flatten, record_model, tracking_uri
from mowm.train import Trainer, seed_everything
from mowm.train.checkpoint import MODEL_FILE, TRAINER_FILE, list_checkpoints

sys.path.insert(0, str(Path(__file__).parent))
from mlp_job import Regression, config, make_loss, make_model  # noqa: E402

STEPS = 10


@pytest.fixture(scope="module")
def uri(tmp_path_factory: pytest.TempPathFactory) -> str:
    """One sqlite store for the module (creating its tables takes seconds)."""
    return f"sqlite:///{tmp_path_factory.mktemp('mlflow') / 'mlflow.db'}"


def test_tracking_uri_precedence(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.chdir(ROOT)
    assert tracking_uri() == f"sqlite:///{ROOT / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:///env.db")
    assert tracking_uri() == "sqlite:///env.db"
    assert tracking_uri("http://127.0.0.1:5000") == "http://127.0.0.1:5000"
    assert artifact_location("sqlite:////x/y/m.db", "e") == "file:///x/y/mlruns/e"
    assert artifact_location("http://h:5000", "e") is None
    assert flatten({"a": {"b": 1, "c": [1, 2]}, "d": None}) == {
        "a.b": "1", "a.c": "[1, 2]", "d": "None"}


def _fit(out: Path, uri: str) -> Trainer:
    seed_everything(0)
    trainer = Trainer(make_model(), Regression(), make_loss(), config(STEPS, 3), out,
                      stage="train_unit", params={"unit": {"width": 32}}, tracking_uri=uri,
                      experiment="mowm-test", progress=False,
                      eval_fn=lambda model, step: {"l1": 0.5}, eval_every=5)
    trainer.fit()
    return trainer


def test_run_params_metrics_and_resume(tmp_path: Path, uri: str,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from mlflow import MlflowClient

    calls = {"batch": 0}
    real_log_batch = MlflowClient.log_batch

    def counting(self: MlflowClient, *a: object, **kw: object) -> None:
        calls["batch"] += 1
        real_log_batch(self, *a, **kw)

    def no_single(*a: object, **kw: object) -> None:
        raise AssertionError("metrics must be sent with log_batch")

    monkeypatch.setattr(MlflowClient, "log_batch", counting)
    monkeypatch.setattr(MlflowClient, "log_metric", no_single)
    _fit(tmp_path, uri)
    assert 1 < calls["batch"] < STEPS  # batched, not one call per step or metric

    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("mowm-test")
    assert exp is not None and exp.artifact_location.endswith("/mlruns/mowm-test")
    (run,) = client.search_runs([exp.experiment_id])
    assert run.info.run_name == "train_unit" and run.info.status == "FINISHED"
    assert run.data.params["train.lr"] == "0.01" and run.data.params["unit.width"] == "32"
    loss = client.get_metric_history(run.info.run_id, "train/loss")
    assert sorted(m.step for m in loss) == list(range(1, STEPS + 1))
    assert {"train/lr", "train/grad_norm", "train/noise", "train/steps_per_s", "val/l1"} <= set(
        run.data.metrics)
    assert [m.step for m in client.get_metric_history(run.info.run_id, "val/l1")] == [5, 10]
    ckpt = Path(run.data.tags["mowm.checkpoint"])
    assert ckpt == list_checkpoints(tmp_path / "checkpoints")[-1] and ckpt.is_dir()
    assert run.data.tags["mowm.model"] == str(tmp_path / MODEL_FILE)
    from mowm.provenance import machine

    assert {f"mowm.{k}": v for k, v in machine().items()}.items() <= run.data.tags.items()
    assert [a.path for a in client.list_artifacts(run.info.run_id)] == [TRAINER_FILE]

    # resume: drop the final checkpoint and the model; the same run continues to equal weights
    first = load_file(str(tmp_path / MODEL_FILE))
    shutil.rmtree(ckpt)
    (tmp_path / MODEL_FILE).unlink()
    trainer = _fit(tmp_path, uri)
    assert trainer._run_id == run.info.run_id
    (again,) = client.search_runs([exp.experiment_id])
    assert again.info.status == "FINISHED" and "mowm.resumed_from" in again.data.tags
    second = load_file(str(tmp_path / MODEL_FILE))
    assert all(torch.equal(first[k], second[k]) for k in first)


def test_tracker_reopens_only_known_runs(uri: str) -> None:
    t = Tracker("stage_x", uri=uri, experiment="mowm-test-2", run_id="0" * 32)
    assert not t.resumed
    t.log_metrics({"a": 1.0, "b": 2.0}, step=3)
    t.finish()
    again = Tracker("stage_x", uri=uri, experiment="mowm-test-2", run_id=t.run_id)
    assert again.resumed and again.run_id == t.run_id
    again.finish()
    assert again.client.get_run(t.run_id).data.metrics == {"a": 1.0, "b": 2.0}


def test_the_experiment_is_tagged_for_model_training(uri: str) -> None:
    """A new experiment gets the kind tag, an older one without it gets it on the next run, and
    a kind a user set is kept."""
    from mowm.tracking import KIND, KIND_TAG

    t = Tracker("stage_k", uri=uri, experiment="mowm-kind")
    assert t.client.get_experiment(t.experiment_id).tags[KIND_TAG] == KIND
    old = t.client.create_experiment("mowm-old")
    Tracker("stage_k", uri=uri, experiment="mowm-old")
    assert t.client.get_experiment(old).tags[KIND_TAG] == KIND
    t.client.set_experiment_tag(old, KIND_TAG, "genai_development")
    Tracker("stage_k", uri=uri, experiment="mowm-old")
    assert t.client.get_experiment(old).tags[KIND_TAG] == "genai_development"


def test_record_model_tags_attaches_and_ends_the_run(uri: str, tmp_path: Path) -> None:
    """The end of a training stage: its run gets the final metrics, the model's path, the
    artifacts, and ends; an untracked stage (no run id) records nothing."""
    t = Tracker("stage_y", uri=uri, experiment="mowm-test-3")
    t.flush()
    metrics = tmp_path / "metrics.json"
    metrics.write_text('{"l1": 0.5}')
    tracking = type("Tracking", (), {"uri": uri, "experiment": "mowm-test-3"})()
    record_model(t.run_id, "stage_y", tracking, tmp_path / "model", (metrics,),
                 {"final/l1": 0.5}, step=7)
    run = t.client.get_run(t.run_id)
    assert run.info.status == "FINISHED" and run.data.metrics == {"final/l1": 0.5}
    assert run.data.tags["mowm.model"] == str(tmp_path / "model")
    assert [a.path for a in t.client.list_artifacts(t.run_id)] == ["metrics.json"]
    record_model(None, "stage_y", tracking, tmp_path / "model")  # untracked: a no-op


def _first_run(uri: str, go: Any, out: Any) -> None:
    go.wait()  # every process opens the fresh store at the same moment
    try:
        Tracker("race", uri=uri).finish()
        out.put("ok")
    except Exception as e:  # noqa: BLE001 (reported to the parent)
        out.put(f"{type(e).__name__}: {e}"[:300])


def test_processes_creating_a_fresh_store_at_once_all_run(tmp_path: Path) -> None:
    """Two stages that start together on a project without mlflow.db (two trainings at once)
    both get their run: the store's tables are created once, not raced (sqlite "duplicate
    column name")."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    for k in range(3):
        uri = f"sqlite:///{tmp_path / f'fresh{k}' / 'mlflow.db'}"
        (tmp_path / f"fresh{k}").mkdir()
        go, out = ctx.Event(), ctx.Queue()
        procs = [ctx.Process(target=_first_run, args=(uri, go, out)) for _ in range(3)]
        for p in procs:
            p.start()
        time.sleep(8)  # past their imports
        go.set()
        for p in procs:
            p.join(120)
        assert [out.get(timeout=5) for _ in procs] == ["ok"] * 3
