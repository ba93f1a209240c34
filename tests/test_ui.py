"""``mowm ui``: the store it serves, the server command line, the missing-store error."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from mowm import ui
from mowm.cli import main
from mowm.config import ROOT

PARAMS = str(ROOT / "params.yaml")


def test_sqlite_file() -> None:
    assert ui.sqlite_file("sqlite:////tmp/x/mlflow.db") == Path("/tmp/x/mlflow.db")
    assert ui.sqlite_file("sqlite:///mlflow.db") == Path("mlflow.db")
    assert ui.sqlite_file("http://127.0.0.1:5000") is None


def test_a_missing_sqlite_store_is_one_error_naming_the_file(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "absent.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{db}")
    monkeypatch.setattr(os, "execv", lambda *a: pytest.fail(f"exec despite no store: {a}"))
    assert main(["ui", "--params", PARAMS]) == 1
    err = capsys.readouterr().err
    assert str(db) in err and err.count("error") == 1, err
    assert not db.exists()


def test_it_execs_mlflow_server_on_the_tracking_store(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    db = tmp_path / "mlflow.db"
    db.touch()
    uri = f"sqlite:///{db}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    monkeypatch.setenv(ui.JOB_EXECUTION_ENV, "")  # so that teardown restores its absence
    monkeypatch.delenv(ui.JOB_EXECUTION_ENV)
    calls: list[list[str]] = []
    monkeypatch.setattr(os, "execv", lambda exe, argv: calls.append(argv))
    assert main(["ui", "--params", PARAMS, "--port", "5123"]) == 0
    assert calls == [[sys.executable, "-m", "mlflow", "server", "--backend-store-uri", uri,
                      "--host", "127.0.0.1", "--port", "5123", "--workers", "1"]]
    assert os.environ[ui.JOB_EXECUTION_ENV] == "false"


def test_it_prints_the_experiments_runs_in_model_training_mode(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The URL printed opens the runs of params' experiment in the UI's model-training mode;
    the store is read, not written (an empty file stays empty)."""
    from mowm.tracking import Tracker

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    exp = Tracker("stage_u", uri=uri, experiment="mowm").experiment_id
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    monkeypatch.setattr(os, "execv", lambda exe, argv: None)
    assert main(["ui", "--params", PARAMS, "--port", "5124"]) == 0
    err = capsys.readouterr().err
    assert f"http://127.0.0.1:5124/#/experiments/{exp}/runs?workflowType=machine_learning" in err
    empty = tmp_path / "empty.db"
    empty.touch()
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{empty}")
    assert main(["ui", "--params", PARAMS, "--port", "5124"]) == 0
    assert "open http://127.0.0.1:5124/ " in capsys.readouterr().err
    assert empty.stat().st_size == 0


def test_serve_execs_a_tracking_server_with_its_artifact_root(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--serve`` on a store that does not exist yet: MLflow makes it; artifacts default to
    ``mlartifacts/`` beside the database and are served (proxied) by the server."""
    db = tmp_path / "team.db"
    calls: list[list[str]] = []
    monkeypatch.setattr(os, "execv", lambda exe, argv: calls.append(argv))
    assert main(["ui", "--params", PARAMS, "--serve", "--store", f"sqlite:///{db}",
                 "--host", "0.0.0.0", "--port", "5125", "--allowed-hosts", "node1:5125"]) == 0
    assert calls == [[sys.executable, "-m", "mlflow", "server", "--backend-store-uri",
                      f"sqlite:///{db}", "--host", "0.0.0.0", "--port", "5125", "--workers", "1",
                      "--serve-artifacts", "--artifacts-destination",
                      str(tmp_path / "mlartifacts"), "--allowed-hosts", "node1:5125"]]
    assert not db.exists()


@pytest.mark.parametrize(("argv", "needle"), [
    (["--store", "http://10.0.0.5:5000"], "serves its own UI"),
    (["--serve", "--store", "sqlite:////no/such/folder/team.db"], "/no/such/folder"),
    (["--artifacts", "art"], "needs --serve"),
])
def test_stores_it_cannot_serve_are_one_error(
        argv: list[str], needle: str, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(os, "execv", lambda *a: pytest.fail(f"exec despite the error: {a}"))
    assert main(["ui", "--params", PARAMS, *argv]) == 1
    err = capsys.readouterr().err
    assert needle in err and err.count("error") == 1, err


def test_a_postgresql_store_needs_its_driver(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "psycopg2" else real(name, *a))
    assert "pip install psycopg2-binary" in str(ui.store_error("postgresql://u@db/mlflow", True))
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object())
    assert ui.store_error("postgresql://u@db/mlflow", True) is None
