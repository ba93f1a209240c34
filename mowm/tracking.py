"""MLflow helpers: one run per stage, params, batched per-step metrics, tags and artifacts.

The tracking URI is the explicit argument, else ``MLFLOW_TRACKING_URI``, else
``sqlite:///<working dir>/mlflow.db`` (the project root where Snakemake and DVC run the
stages, also when mowm is installed elsewhere; MLflow 3 refuses the old ``./mlruns`` file store as a
tracking backend). For a sqlite store the experiment's artifacts go next to the database in
``mlruns/<experiment>/``, whatever the working directory. Metrics are buffered and sent with
``log_batch`` (one call per flush: 1000 single ``log_metric`` calls take 7.6 s here, one
``log_batch`` 0.3 s). ``mlflow`` is imported only when a :class:`Tracker` is made. Trackers
of several processes open a sqlite store in turn (a lock file ``.mlflow.db.lock`` beside it),
so stages that start together on a fresh project do not race to create its tables.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

DEFAULT_EXPERIMENT = "mowm"
MAX_METRICS_PER_BATCH = 1000  # MLflow's log_batch limits
MAX_PARAMS_PER_BATCH = 100
MAX_PARAM_LENGTH = 6000
# MLflow 3's UI opens an experiment without this tag on its GenAI page ("Send your first trace");
# with it, on the training runs (the value its bundle knows: ExperimentKind)
KIND_TAG, KIND = "mlflow.experimentKind", "custom_model_development"


def tracking_uri(uri: str | None = None) -> str:
    """``uri`` (params ``tracking.uri``), else ``$MLFLOW_TRACKING_URI``, else the sqlite
    database ``mlflow.db`` of the working directory."""
    if uri:
        return uri
    env = os.environ.get("MLFLOW_TRACKING_URI")
    if env:
        return env
    return f"sqlite:///{Path.cwd().resolve() / 'mlflow.db'}"


def artifact_location(uri: str, experiment: str) -> str | None:
    """``<db dir>/mlruns/<experiment>`` for a sqlite URI; None (MLflow's default) otherwise."""
    if not uri.startswith("sqlite:///"):
        return None
    db = Path(uri.removeprefix("sqlite:///"))
    return (db.resolve().parent / "mlruns" / experiment).as_uri()


def flatten(params: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested mapping -> ``{"a.b": "value"}`` (strings, cut to MLflow's length limit)."""
    out: dict[str, str] = {}
    for k, v in params.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{key}."))
        else:
            out[key] = str(v)[:MAX_PARAM_LENGTH]
    return out


class Tracker:
    """One MLflow run (per stage) driven through ``MlflowClient`` (no global fluent state).

    ``run_id`` reopens an existing run (a resumed training stage keeps its run); when that run
    is not in this store a new one is created.
    """

    def __init__(self, stage: str, *, uri: str | None = None,
                 experiment: str = DEFAULT_EXPERIMENT, run_id: str | None = None,
                 tags: Mapping[str, str] | None = None) -> None:
        from contextlib import nullcontext

        from mlflow import MlflowClient

        from mowm.io import taking_turns

        self.uri = tracking_uri(uri)
        db = Path(self.uri.removeprefix("sqlite:///")) if self.uri.startswith("sqlite:///") \
            else None
        # a fresh sqlite store's tables are made by the first client: two stages starting
        # together on a project without one (two trainings at once) raced there
        with taking_turns(db.with_name(f".{db.name}.lock")) if db else nullcontext():
            self.client = MlflowClient(self.uri)
            self.experiment_id = self._experiment(experiment)
        self._metrics: list[Any] = []
        run = self._reopen(run_id) if run_id else None
        if run is None:
            from mowm.provenance import machine

            facts = {f"mowm.{k}": v for k, v in machine().items()}  # what decides the bits
            run = self.client.create_run(self.experiment_id, run_name=stage,
                                         tags={"mowm.stage": stage, **facts, **(tags or {})})
        self.run_id: str = run.info.run_id
        self.resumed = run_id is not None and self.run_id == run_id

    def _experiment(self, name: str) -> str:
        from mlflow.exceptions import MlflowException

        exp = self.client.get_experiment_by_name(name)
        if exp is not None:
            if KIND_TAG not in exp.tags:  # made by an older mowm; a kind set by hand is kept
                self.client.set_experiment_tag(exp.experiment_id, KIND_TAG, KIND)
            return exp.experiment_id
        try:
            return self.client.create_experiment(
                name, artifact_location=artifact_location(self.uri, name), tags={KIND_TAG: KIND})
        except MlflowException:  # created by a concurrent process meanwhile
            exp = self.client.get_experiment_by_name(name)
            if exp is None:
                raise
            return exp.experiment_id

    def _reopen(self, run_id: str) -> Any:
        from mlflow.exceptions import MlflowException

        try:
            run = self.client.get_run(run_id)
        except MlflowException:
            return None
        if run.info.experiment_id != self.experiment_id:
            return None
        self.client.update_run(run_id, status="RUNNING")
        return run

    def log_params(self, params: Mapping[str, Any]) -> None:
        """Log (nested) params; keys the run already has are kept as they are."""
        from mlflow.entities import Param

        have = self.client.get_run(self.run_id).data.params
        new = [Param(k, v) for k, v in sorted(flatten(params).items()) if k not in have]
        for i in range(0, len(new), MAX_PARAMS_PER_BATCH):
            self.client.log_batch(self.run_id, params=new[i:i + MAX_PARAMS_PER_BATCH])

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        """Buffer ``metrics`` of ``step``; they are sent by :meth:`flush`."""
        from mlflow.entities import Metric

        ts = int(time.time() * 1000)
        self._metrics += [Metric(k, float(v), ts, int(step)) for k, v in metrics.items()]

    def flush(self) -> None:
        """Send the buffered metrics in as few ``log_batch`` calls as MLflow allows."""
        buf, self._metrics = self._metrics, []
        for i in range(0, len(buf), MAX_METRICS_PER_BATCH):
            self.client.log_batch(self.run_id, metrics=buf[i:i + MAX_METRICS_PER_BATCH])

    def set_tag(self, key: str, value: Any) -> None:
        """Set a run tag (e.g. ``mowm.checkpoint``)."""
        self.client.set_tag(self.run_id, key, str(value))

    def log_artifact(self, path: str | os.PathLike[str], artifact_path: str | None = None) -> None:
        """Copy a local file into the run's artifacts."""
        self.client.log_artifact(self.run_id, str(path), artifact_path)

    def finish(self, status: str = "FINISHED") -> None:
        """Flush and end the run (``FINISHED``, ``FAILED`` or ``KILLED``)."""
        self.flush()
        self.client.set_terminated(self.run_id, status)


def record_model(run_id: str | None, stage: str, tracking: Any, model: str | os.PathLike[str],
                 artifacts: tuple[str | os.PathLike[str], ...] = (),
                 metrics: Mapping[str, float] | None = None, step: int = 0) -> None:
    """After a training stage wrote its final model: reopen its run ``run_id`` (nothing when
    ``None``, i.e. untracked), log the final ``metrics`` at ``step``, tag ``mowm.model`` with
    the model's path, attach the ``artifacts`` files and end the run. ``tracking`` is the
    params' ``tracking`` section (``uri``, ``experiment``)."""
    if run_id is None:
        return
    tracker = Tracker(stage, uri=tracking.uri, experiment=tracking.experiment, run_id=run_id)
    if metrics:
        tracker.log_metrics(metrics, step)
    tracker.set_tag("mowm.model", model)
    for path in artifacts:
        tracker.log_artifact(path)
    tracker.finish()


__all__ = ["Tracker", "artifact_location", "flatten", "record_model", "tracking_uri"]
