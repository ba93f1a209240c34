"""Helpers of the workflow tests: where the checkout is, running snakemake."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# What a run of the workflow reads: the entry file, the rules, schema, overlays and profiles, the
# params, and the code that the rules list as inputs (the commands import the installed mowm).
WORKFLOW_FILES = ("Snakefile", "params.yaml", "dvc.yaml", "workflow", "mowm")


def snakemake_env() -> dict[str, str]:
    """The environment of a snakemake run: this interpreter's bin first, so `mowm` is found."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.pop("SNAKEMAKE_PROFILE", None)
    return env


def run_snakemake(args: list[str], cwd: Path, timeout: float = 120
                  ) -> subprocess.CompletedProcess[str]:
    """``python -m snakemake ARGS`` in ``cwd``; stdout and stderr together in ``.stdout``."""
    env = snakemake_env()  # MLflow runs go to the scratch copy, never the user's store
    env["MLFLOW_TRACKING_URI"] = f"sqlite:///{Path(cwd).resolve() / 'mlflow.db'}"
    return subprocess.run([sys.executable, "-m", "snakemake", *args], cwd=cwd, env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=timeout, check=False)


SMOKE = "workflow/params/smoke.yaml"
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
