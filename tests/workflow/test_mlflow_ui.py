"""End to end: ``mowm ui`` serves the smoke run's MLflow store, over REST and in a real browser.

After the smoke DAG (the session fixture ``smoke_run``), ``mowm ui --port <free port>`` runs in
the scratch workflow folder on ``<wf>/mlflow.db``. The REST API must list a finished run for
every stage that logs one (``mowm.stage`` tag, the run's name too; ``cache_features`` logs none)
and a policy run with metrics. Headless Chromium then renders MLflow 3's UI (a hash router):

* ``#/experiments/<id>/runs``, the experiment's training-runs table (``#/experiments/<id>``
  alone redirects to an overview page without runs): it must show the experiment's name and
  the name of every stage's run;
* ``#/experiments/<id>/runs/<run id>``, a policy run's page: its name, one of its metric keys
  and the header ``Metrics (<number of metric keys>)`` of its metrics table;
* the URL ``mowm ui`` prints, the page a user opens first: the runs table in the UI's
  model-training mode (its "Model registry" tab, every stage's run), not the GenAI page
  ("Send your first trace") where MLflow 3.18 opens an experiment by default.

The text is the DOM after the scripts ran, without scripts, styles and tags, so only what the
React app rendered from the server's data can match.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mlflow_ui_helpers import (
    CHROMIUM,
    HOST,
    INSTALL_HINT,
    experiment_id,
    free_port,
    log_tail,
    metric_keys,
    rendered_text,
    search_runs,
    start_server,
    stop_server,
    tags,
    wait_ready,
)
from workflow_helpers import SMOKE, SmokeRun, require_programs

from mowm.config import Params, load_params

STAGE_TAG = "mowm.stage"
# The stages that open a mowm.tracking.Tracker (cache_features writes no run); the policy
# stage logs one run per variant, named train_policy_<variant>.
STAGES = ("pretrain_encoder", "train_latent_wm", "train_latent_decoder", "train_pixel_wm",
          "visualize_pixel_wm")
POLICY_STAGE = "train_policy"


def expected_stages(params: Params) -> list[str]:
    """The ``mowm.stage`` tag of every run a full DAG run of ``params`` logs."""
    return [*STAGES, *(f"{POLICY_STAGE}_{v}" for v in params.policy.variants)]


def finished_by_stage(runs: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The latest FINISHED run of each ``mowm.stage`` (REST runs/search lists newest first)."""
    out: dict[str, dict[str, Any]] = {}
    for run in runs:
        stage = tags(run).get(STAGE_TAG)
        if stage and run["info"]["status"] == "FINISHED":
            out.setdefault(stage, run)
    return out


def check_rest(base: str, params: Params) -> tuple[str, dict[str, dict[str, Any]]]:
    """The experiment id and the finished runs by stage; asserts every stage has one, named
    after its stage, and the first policy variant's run has metrics."""
    exp_id = experiment_id(base, params.tracking.experiment)
    runs = search_runs(base, exp_id)
    by_stage = finished_by_stage(runs)
    listed = sorted((tags(r).get(STAGE_TAG), r["info"]["status"]) for r in runs)
    missing = [s for s in expected_stages(params) if s not in by_stage]
    assert not missing, f"no FINISHED run of {missing} in {params.tracking.experiment}: {listed}"
    for stage, run in by_stage.items():
        assert run["info"]["run_name"] == stage, (stage, run["info"])
    policy = by_stage[f"{POLICY_STAGE}_{params.policy.variants[0]}"]
    assert metric_keys(policy), f"the policy run has no metrics: {policy}"
    return exp_id, by_stage


def check_runs_page(base: str, exp_id: str, params: Params) -> None:
    """The experiment's runs table shows its name and every stage's run."""
    url = f"{base}/#/experiments/{exp_id}/runs"
    expected = [params.tracking.experiment, *expected_stages(params)]
    text = rendered_text(url, expected)
    missing = [s for s in expected if s not in text]
    assert not missing, f"{url} does not show {missing}; its text:\n{text[:3000]}"


def check_run_page(base: str, exp_id: str, run: dict[str, Any]) -> None:
    """A run's page shows its name, a metric key and the size of its metrics table."""
    keys = metric_keys(run)
    key = "train/loss" if "train/loss" in keys else keys[0]
    url = f"{base}/#/experiments/{exp_id}/runs/{run['info']['run_id']}"
    expected = [run["info"]["run_name"], key, f"Metrics ({len(keys)})"]
    text = rendered_text(url, expected)
    missing = [s for s in expected if s not in text]
    assert not missing, f"{url} does not show {missing}; its text:\n{text[:3000]}"


def check_printed_url(base: str, log: Path, params: Params) -> None:
    """The URL in ``mowm ui``'s first line opens the stages' runs in model-training mode."""
    import re

    m = re.search(r"open (http://\S+)", log.read_text(errors="replace"))
    assert m and m.group(1).startswith(base), f"no URL of {base} in the log"
    expected = ["Model registry", *expected_stages(params)]
    text = rendered_text(m.group(1), expected)
    missing = [s for s in expected if s not in text]
    assert not missing, f"{m.group(1)} does not show {missing}; its text:\n{text[:3000]}"
    assert "Send your first trace" not in text, text[:3000]


def check_ui(wf: Path, params: Params, log: Path) -> None:
    """Serve ``<wf>/mlflow.db`` with ``mowm ui`` and check it over REST and in Chromium."""
    require_programs((CHROMIUM,), INSTALL_HINT)
    port = free_port()
    base = f"http://{HOST}:{port}"
    proc = start_server(wf, port, log)
    try:
        wait_ready(proc, base, log)
        exp_id, by_stage = check_rest(base, params)
        check_runs_page(base, exp_id, params)
        check_printed_url(base, log, params)
        check_run_page(base, exp_id, by_stage[f"{POLICY_STAGE}_{params.policy.variants[0]}"])
    except AssertionError as e:
        raise AssertionError(f"{e}\n--- mowm ui log:\n{log_tail(log)}") from None
    finally:
        stop_server(proc)


def test_mlflow_ui_serves_the_smoke_runs(smoke_run: SmokeRun, tmp_path: Path) -> None:
    wf = smoke_run.wf
    assert smoke_run.proc.returncode == 0, (
        f"the smoke DAG failed (exit {smoke_run.proc.returncode}), no store to serve:\n"
        f"{smoke_run.proc.stdout[-4000:]}")
    check_ui(wf, load_params(wf / "params.yaml", wf / SMOKE), tmp_path / "mowm_ui.log")
