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

``mowm ui --serve`` starts a tracking server for a team instead: runs in ``--store`` (a sqlite
or PostgreSQL SQLAlchemy URI; default the project's store, made when it does not exist),
artifacts proxied by the server into ``--artifacts`` (default ``mlartifacts/`` beside a sqlite
database), bound to ``--host``. Stages anywhere then log to it over HTTP with
``tracking: {uri: http://<host>:<port>}`` in an overlay (tests/test_tracking_server.py: a stage
logs to a real server and its run is read back through the REST API). A ``tracking.uri`` that
is already an http URI names a running server, which serves its own UI: plain ``mowm ui`` says
so and exits.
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
HTTP_PREFIXES = ("http://", "https://")
POSTGRES_PREFIXES = ("postgresql://", "postgresql+psycopg2://", "postgres://")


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


def server_command(uri: str, port: int, workers: int = 1, host: str = HOST,
                   artifacts: str | None = None, allowed_hosts: str | None = None) -> list[str]:
    """The ``mlflow server`` command line serving ``uri`` on ``<host>:<port>``; with
    ``artifacts``, the server also stores and serves the runs' artifacts there (clients upload
    them over HTTP: ``mlflow-artifacts:/``)."""
    cmd = [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", uri,
           "--host", host, "--port", str(port), "--workers", str(workers)]
    if artifacts is not None:
        cmd += ["--serve-artifacts", "--artifacts-destination", artifacts]
    if allowed_hosts:
        cmd += ["--allowed-hosts", allowed_hosts]
    return cmd


def artifact_root(store: str, given: str | None) -> str:
    """Where a served store keeps its artifacts: ``given`` (a folder, made absolute, or a URI
    such as ``s3://...``), else ``mlartifacts/`` beside a sqlite database (the working
    directory's for any other store)."""
    if given is not None:
        return given if "://" in given else str(Path(given).resolve())
    db = sqlite_file(store)
    return str((db.resolve().parent if db is not None else Path.cwd()) / "mlartifacts")


def store_error(store: str, serving: bool) -> str | None:
    """Why ``store`` cannot be served, in a sentence; None when it can."""
    if store.startswith(HTTP_PREFIXES):
        return (f"the tracking store is the server {store}, which serves its own UI there; "
                "`mowm ui --serve --store <sqlite or postgresql URI>` starts such a server")
    if store.startswith(POSTGRES_PREFIXES):
        import importlib.util

        if importlib.util.find_spec("psycopg2") is None:
            return (f"the store {store} is PostgreSQL, whose driver is not installed: "
                    "`pip install psycopg2-binary`")
        return None
    db = sqlite_file(store)
    if db is not None and not serving and not db.is_file():
        return (f"the tracking store {db.resolve()} does not exist (no stage has logged a run "
                f"to {store} yet)")
    if db is not None and not db.parent.is_dir():
        return f"the folder of the tracking store {db.resolve()} does not exist"
    return None


def run(args: argparse.Namespace, params: Params) -> int:
    """Entry point of ``mowm ui``: check the store, then exec the MLflow server."""
    from mowm.tracking import tracking_uri

    store = args.store or tracking_uri(params.tracking.uri)
    error = store_error(store, args.serve)
    if args.artifacts is not None and not args.serve:
        error = "--artifacts is the artifact root of a tracking server: it needs --serve"
    if error is not None:
        print(f"mowm: error: {error}", file=sys.stderr)
        return 1
    db = sqlite_file(store)
    artifacts = artifact_root(store, args.artifacts) if args.serve else None
    cmd = server_command(store, args.port, args.workers, args.host, artifacts,
                         args.allowed_hosts)
    exp = None if db is None or not db.is_file() else experiment_id(db, params.tracking.experiment)
    url = runs_url(args.port, exp)
    print(f"mowm ui: {store} at http://{args.host}:{args.port}/; open {url} (Ctrl-C stops it)",
          file=sys.stderr, flush=True)
    if args.serve:
        print(f"mowm ui: artifacts in {artifacts}; stages log here with `tracking: {{uri: "
              f"http://<this host>:{args.port}}}` in an overlay", file=sys.stderr, flush=True)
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
    p.add_argument("--host", default=HOST,
                   help=f"interface to bind (default: {HOST}; 0.0.0.0 for a team server)")
    p.add_argument("--serve", action="store_true",
                   help="a tracking server: stages log to it over HTTP, artifacts included")
    p.add_argument("--store", default=None,
                   help="backend store URI (sqlite:///... or postgresql://...; default: the "
                        "project's tracking store)")
    p.add_argument("--artifacts", default=None,
                   help="with --serve: the artifact root (default: mlartifacts/ beside a "
                        "sqlite store)")
    p.add_argument("--allowed-hosts", default=None,
                   help="Host headers the server accepts besides localhost and private IPs "
                        "(MLflow's --allowed-hosts)")
    p.set_defaults(func=run)
