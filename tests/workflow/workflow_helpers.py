"""Helpers of the workflow tests: where the checkout is, running snakemake."""

from __future__ import annotations

import difflib
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# What a run of the workflow reads: the entry file, the rules, schema, overlays and profiles, the
# params, and the code that the rules list as inputs (the commands import the installed mowm).
WORKFLOW_FILES = ("Snakefile", "params.yaml", "dvc.yaml", ".dvcignore", "workflow", "mowm")


def snakemake_env() -> dict[str, str]:
    """The environment of a snakemake run: this interpreter's bin first, so `mowm` is found."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.pop("SNAKEMAKE_PROFILE", None)
    return env


def run_snakemake(args: list[str], cwd: Path, timeout: float = 120,
                  env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """``python -m snakemake ARGS`` in ``cwd`` (``env``: variables added to the run's);
    stdout and stderr together in ``.stdout``."""
    env = {**snakemake_env(), **(env or {})}
    # MLflow runs go to the scratch copy, never the user's store
    env["MLFLOW_TRACKING_URI"] = f"sqlite:///{Path(cwd).resolve() / 'mlflow.db'}"
    return subprocess.run([sys.executable, "-m", "snakemake", *args], cwd=cwd, env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=timeout, check=False)


def require_programs(programs: tuple[str, ...], hint: str) -> None:
    """System programs the README's pip install does not bring (looked for on PATH and in
    /usr/sbin, where Debian puts daemons): without one of them the test skips with ``hint`` (the
    install command), except under CI (``CI`` set), where it fails, so CI never skips it
    silently (.ci/run installs them)."""
    path = os.pathsep.join([os.environ.get("PATH", ""), "/usr/sbin", "/sbin"])
    missing = [p for p in programs if shutil.which(p, path=path) is None]
    if not missing:
        return
    if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        raise AssertionError(f"{hint} (CI: missing {missing} is a failure)")
    pytest.skip(f"{hint} (missing {missing})")


SMOKE = "workflow/params/smoke.yaml"
# what differs between two runs of the same tables: MLflow ids, the tracking store's path
VOLATILE = (re.compile(r"experiments/\d+/runs/[0-9a-f]{32}"), re.compile(r"`[0-9a-f]{8}`"),
            re.compile(r"sqlite:///\S+"))
SMOKE_TIMEOUT_S = 1800  # about 5 minutes on 2 idle cores; a hang fails instead of blocking CI


def copy_workflow(dst: Path) -> Path:
    """A scratch copy of the workflow at ``dst``, so runs never touch the checkout's outputs."""
    dst.mkdir(parents=True)
    for name in WORKFLOW_FILES:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dst / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(src, dst / name)
    return dst


@dataclass(frozen=True)
class SmokeRun:
    """The whole smoke DAG, run once per test session in a scratch copy: its folder and run."""

    wf: Path
    proc: subprocess.CompletedProcess[str]


def tables(reports: Path) -> dict[str, str]:
    """``table1.md`` and ``table2.md`` of a reports folder, their :data:`VOLATILE` parts
    masked."""
    out = {}
    for name in ("table1.md", "table2.md"):
        text = (reports / name).read_text()
        for pat in VOLATILE:
            text = pat.sub("<volatile>", text)
        out[name] = text
    return out


def assert_same_tables(got: Path, want: Path, labels: tuple[str, str]) -> None:
    """The two reports folders' tables agree (masked); else a unified diff of each."""
    g, w = tables(got), tables(want)
    for name in w:
        diff = "\n".join(difflib.unified_diff(w[name].splitlines(), g[name].splitlines(),
                                               *labels, lineterm=""))
        assert not diff, f"{name}:\n{diff}"
