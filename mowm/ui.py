"""``mowm ui``: the MLflow UI of the project's tracking store, served on 127.0.0.1.

The store is the one the training stages log to (:func:`mowm.tracking.tracking_uri`: params
``tracking.uri``, else ``$MLFLOW_TRACKING_URI``, else ``sqlite:///<working dir>/mlflow.db``).
The command replaces itself (exec) with ``python -m mlflow server`` of this interpreter, so the
UI runs until it is interrupted and the process id is the server's. A sqlite store whose
database file does not exist is an error: MLflow would silently create an empty one.
MLflow's job runner (GenAI scorer jobs: seven ``huey`` worker processes) is off unless
``MLFLOW_SERVER_ENABLE_JOB_EXECUTION`` is set; the stages' runs need none of it.

MLflow 3.18's UI opens every experiment in its GenAI mode ("Send your first trace to MLflow"):
its mode is a browser setting (``workflowType``, default ``genai``) that overrides the
experiment's ``mlflow.experimentKind`` tag (which the stages set, for UIs that read it). So the
command prints the experiment's runs page with ``?workflowType=machine_learning``
(:func:`runs_url`), where the runs table opens (tests/workflow/test_mlflow_ui.py checks both
pages in Chromium).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from mowm.config import Params

HOST = "127.0.0.1"
DEFAULT_PORT = 5000
SQLITE_PREFIX = "sqlite:///"
JOB_EXECUTION_ENV = "MLFLOW_SERVER_ENABLE_JOB_EXECUTION"
ML_MODE = "workflowType=machine_learning"  # the UI's "Model training" mode


def sqlite_file(uri: str) -> Path | None:
    """The database file of a ``sqlite:///`` URI (relative to the working directory when the
    path is relative); None for any other store."""
    if not uri.startswith(SQLITE_PREFIX):
        return None
    return Path(uri.removeprefix(SQLITE_PREFIX).split("?", 1)[0])


def experiment_id(db: Path, name: str) -> str | None:
    """The id of experiment ``name`` in the sqlite store ``db``, read-only; None when it has
    none (or is no MLflow store yet)."""
    import sqlite3

    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
            row = con.execute("SELECT experiment_id FROM experiments WHERE name = ?",
                              (name,)).fetchone()
    except sqlite3.Error:
        return None
    return None if row is None else str(row[0])


def runs_url(port: int, exp_id: str | None) -> str:
    """The URL a user opens: the experiment's runs in the UI's model-training mode (the
    experiments list when there is no experiment yet)."""
    base = f"http://{HOST}:{port}/"
    return base if exp_id is None else f"{base}#/experiments/{exp_id}/runs?{ML_MODE}"


def server_command(uri: str, port: int, workers: int = 1) -> list[str]:
    """The ``mlflow server`` command line serving ``uri`` on ``127.0.0.1:<port>``."""
    return [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", uri,
            "--host", HOST, "--port", str(port), "--workers", str(workers)]


def run(args: argparse.Namespace, params: Params) -> int:
    """Entry point of ``mowm ui``: check the store, then exec the MLflow server."""
    from mowm.tracking import tracking_uri

    uri = tracking_uri(params.tracking.uri)
    db = sqlite_file(uri)
    if db is not None and not db.is_file():
        print(f"mowm: error: the tracking store {db.resolve()} does not exist (no stage has "
              f"logged a run to {uri} yet)", file=sys.stderr)
        return 1
    cmd = server_command(uri, args.port, args.workers)
    url = runs_url(args.port, None if db is None else experiment_id(db, params.tracking.experiment))
    print(f"mowm ui: {uri} at http://{HOST}:{args.port}/; open {url} (Ctrl-C stops it)",
          file=sys.stderr, flush=True)
    sys.stdout.flush()
    os.environ.setdefault(JOB_EXECUTION_ENV, "false")
    os.execv(cmd[0], cmd)
    return 0  # not reached: execv replaces the process


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``mowm ui``."""
    from mowm.cli import add_params_arg

    p = subparsers.add_parser("ui", help="the MLflow UI of the tracking store on 127.0.0.1",
                              description=__doc__.splitlines()[0])
    add_params_arg(p)
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"port on {HOST} (default: {DEFAULT_PORT})")
    p.add_argument("--workers", type=int, default=1,
                   help="server worker processes (default: 1)")
    p.set_defaults(func=run)
