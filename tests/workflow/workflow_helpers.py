"""Helpers of the workflow tests: where the checkout is, running snakemake."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# What a run of the workflow reads: the entry file, the rules, schema, overlays and profiles, the
# params, and the code that the rules list as inputs (the commands import the installed mowm).
WORKFLOW_FILES = ("Snakefile", "params.yaml", "workflow", "mowm")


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
