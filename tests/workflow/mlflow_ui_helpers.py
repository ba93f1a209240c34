"""Helpers of the MLflow UI test: ``mowm ui`` as a subprocess, its REST API, headless Chromium.

The server runs in its own process group (``mowm ui`` execs ``mlflow server``, which starts
uvicorn), so :func:`stop_server` ends all of it. Chromium's ``--dump-dom`` prints the DOM after
the page's scripts ran for ``--virtual-time-budget`` ms; :func:`visible_text` keeps its text
without scripts, styles and tags, so the checks match what the UI rendered, not its bundle.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterable
from pathlib import Path
from typing import Any

HOST = "127.0.0.1"
START_TIMEOUT_S = 240  # a cold mlflow server takes ~30 s on 2 busy cores
CHROMIUM = "chromium"
INSTALL_HINT = "headless Chromium is missing: install it with `apt-get install chromium`"


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def start_server(wf: Path, port: int, log: Path, extra: tuple[str, ...] = ()
                 ) -> subprocess.Popen[bytes]:
    """``mowm ui --port <port> <extra>`` in ``wf`` on the store ``<wf>/mlflow.db`` (as the
    stages of :func:`workflow_helpers.run_snakemake` used it); output to ``log``."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["MLFLOW_TRACKING_URI"] = f"sqlite:///{Path(wf).resolve() / 'mlflow.db'}"
    env.setdefault("OMP_NUM_THREADS", "1")
    script = Path(sys.executable).parent / "mowm"
    mowm = [str(script)] if script.is_file() else [sys.executable, "-m", "mowm.cli"]
    with open(log, "wb") as out:
        return subprocess.Popen([*mowm, "ui", "--port", str(port), *extra], cwd=wf, env=env,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)


def log_tail(log: Path, n: int = 3000) -> str:
    """The last ``n`` characters of the server's log."""
    return log.read_text(errors="replace")[-n:] if log.is_file() else "(no log)"


def wait_ready(proc: subprocess.Popen[bytes], base: str, log: Path,
               timeout: float = START_TIMEOUT_S) -> None:
    """Until ``<base>/health`` answers 200; AssertionError when the server exits or times out."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"mowm ui exited with {proc.returncode}:\n{log_tail(log)}")
        try:
            with urllib.request.urlopen(f"{base}/health", timeout=5) as r:
                if r.status == 200:
                    return
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            pass
        time.sleep(1)
    raise AssertionError(f"mowm ui did not answer at {base} in {timeout:.0f}s:\n{log_tail(log)}")


def stop_server(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM to the server's process group, SIGKILL after 30 s."""
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGTERM, 30), (signal.SIGKILL, 10)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
            break
        except subprocess.TimeoutExpired:
            continue
    try:  # workers that outlived the main process
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def api(base: str, path: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
    """GET (``body`` None) or POST JSON to ``<base>/api/2.0/mlflow/<path>``; the JSON answer."""
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(f"{base}/api/2.0/mlflow/{path}", data=data,
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read())


def experiment_id(base: str, name: str) -> str:
    """The id of the experiment ``name`` (REST ``experiments/get-by-name``)."""
    query = urllib.parse.urlencode({"experiment_name": name})
    return str(api(base, f"experiments/get-by-name?{query}")["experiment"]["experiment_id"])


def search_runs(base: str, exp_id: str) -> list[dict[str, Any]]:
    """Every run of the experiment (REST ``runs/search``, all pages)."""
    runs: list[dict[str, Any]] = []
    token: str | None = None
    while True:
        body: dict[str, Any] = {"experiment_ids": [exp_id], "max_results": 1000}
        if token:
            body["page_token"] = token
        page = api(base, "runs/search", body)
        runs += page.get("runs", [])
        token = page.get("next_page_token")
        if not token:
            return runs


def tags(run: dict[str, Any]) -> dict[str, str]:
    """A REST run's tags as a dict."""
    return {t["key"]: t["value"] for t in run.get("data", {}).get("tags", [])}


def metric_keys(run: dict[str, Any]) -> list[str]:
    """A REST run's metric keys (latest values), sorted."""
    return sorted({m["key"] for m in run.get("data", {}).get("metrics", [])})


def visible_text(dom: str) -> str:
    """The text of a dumped DOM: no scripts, styles or tags, entities decoded, spaces folded."""
    body = re.sub(r"<(script|style|noscript)\b.*?</\1>", " ", dom, flags=re.S | re.I)
    text = html.unescape(re.sub(r"<[^>]+>", " ", body))
    return re.sub(r"\s+", " ", text).strip()


def dump_dom(url: str, budget_ms: int) -> str:
    """The DOM of ``url`` after ``budget_ms`` of virtual time in headless Chromium."""
    exe = shutil.which(CHROMIUM)
    if exe is None:
        raise AssertionError(INSTALL_HINT)
    with tempfile.TemporaryDirectory(prefix="mowm-chromium-") as profile:
        proc = subprocess.run(
            [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
             "--no-first-run", f"--user-data-dir={profile}", "--window-size=1600,2400",
             f"--virtual-time-budget={budget_ms}", "--dump-dom", url],
            capture_output=True, text=True, timeout=300, check=False)
    if proc.returncode != 0:
        raise AssertionError(f"chromium exited with {proc.returncode} on {url}:\n"
                             f"{proc.stderr[-2000:]}")
    return proc.stdout


def rendered_text(url: str, expected: Iterable[str],
                  budgets_ms: tuple[int, ...] = (20_000, 60_000, 120_000)) -> str:
    """The visible text of ``url`` once it holds every ``expected`` string (retried with a
    longer virtual-time budget: a busy machine renders slowly); the last text otherwise."""
    text = ""
    for budget in budgets_ms:
        text = visible_text(dump_dom(url, budget))
        if all(s in text for s in expected):
            break
    return text
