"""The MLflow training run behind each measured row: its UI link and its loss history.

The run id comes from the policy's ``trainer_state.json`` (:func:`mowm.report.collect.
training_run_id`); the experiment id and the metric history are read from the tracking store
(``tracking.uri``, see :func:`mowm.tracking.tracking_uri`). A store that is absent or does not
know the run gives a link without experiment and no history: the report never fails on MLflow.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

LOCAL_UI = "http://127.0.0.1:5000/"  # `mlflow ui --backend-store-uri <uri>` serves it here
LOSS_KEY = "train/loss"


@dataclass(frozen=True)
class RunRef:
    """A training run: id, experiment id (None: unknown) and its MLflow UI address."""

    run_id: str
    experiment_id: str | None
    url: str


def ui_base(uri: str) -> str:
    """The MLflow UI's address for a tracking ``uri``: the server itself for http(s), else the
    local ``mlflow ui`` default."""
    if uri.startswith(("http://", "https://")):
        return uri.rstrip("/") + "/"
    return LOCAL_UI


def run_url(uri: str, run_id: str, experiment_id: str | None) -> str:
    """``<ui>#/experiments/<exp id>/runs/<run id>`` (``<ui>#/runs/<run id>`` without the
    experiment, which MLflow's UI redirects)."""
    if experiment_id is None:
        return f"{ui_base(uri)}#/runs/{run_id}"
    return f"{ui_base(uri)}#/experiments/{experiment_id}/runs/{run_id}"


def display_uri(uri: str, root: Path | None = None) -> str:
    """``uri`` as a committed report shows it: a sqlite store inside the project (``root``,
    default the working directory) as a path relative to it, so the report names no machine
    path and its ``mlflow ui --backend-store-uri`` command works in any clone; others as
    they are."""
    if not uri.startswith("sqlite:///"):
        return uri
    db = Path(uri.removeprefix("sqlite:///"))
    try:
        return f"sqlite:///{db.resolve().relative_to((root or Path.cwd()).resolve())}"
    except ValueError:
        return uri


def store_exists(uri: str) -> bool:
    """False for a sqlite URI whose database file is absent (MLflow would create it)."""
    if uri.startswith("sqlite:///"):
        return Path(uri.removeprefix("sqlite:///")).is_file()
    return True


def open_client(uri: str) -> Any:
    """An ``MlflowClient`` of ``uri``, or None when the store is absent or unreadable."""
    if not store_exists(uri):
        return None
    try:
        from mlflow import MlflowClient

        return MlflowClient(uri)
    except Exception:  # noqa: BLE001 - a report never fails on the tracking store
        return None


def run_ref(client: Any, uri: str, run_id: str) -> RunRef:
    """The run's reference; the experiment id is looked up with ``client`` (may be None)."""
    experiment_id = None
    if client is not None:
        try:
            experiment_id = str(client.get_run(run_id).info.experiment_id)
        except Exception:  # noqa: BLE001 - unknown run: a link without experiment
            experiment_id = None
    return RunRef(run_id, experiment_id, run_url(uri, run_id, experiment_id))


def loss_history(client: Any, run_id: str, key: str = LOSS_KEY) -> list[tuple[int, float]]:
    """``(step, value)`` of ``key`` in the run, sorted by step; empty when unavailable."""
    if client is None:
        return []
    try:
        history = client.get_metric_history(run_id, key)
    except Exception:  # noqa: BLE001 - no history: the figure is left out
        return []
    return sorted((int(m.step), float(m.value)) for m in history)


__all__ = ["LOSS_KEY", "RunRef", "loss_history", "open_client", "run_ref", "run_url",
           "store_exists", "ui_base"]
