"""Helpers of the DVC tests: a DVC repository made from a finished smoke run, and running DVC.

Snakemake runs the smoke profile as an overlay (``--configfile workflow/params/smoke.yaml``);
DVC runs params.yaml as it is. So the copy's params.yaml becomes the deep merge of the two, and
``${base.profile}`` & co. in dvc.yaml resolve to the smoke run's paths. Two folders differ: for a
profile other than the default, Snakemake (and ``mowm render-report``, which reads the rollouts
there) use ``results/<profile>/`` and ``reports/<profile>/``, while dvc.yaml names
``results/eval/...`` and ``reports/...``. :func:`dvc_layout` moves their contents up to where DVC
expects them and leaves ``results/<profile>`` and ``reports/<profile>`` as links to their parent,
so the mowm commands, reading and writing the profile's folders, meet the same files.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import yaml
from workflow_helpers import SMOKE, snakemake_env

DVC_TIMEOUT_S = 900  # an experiment retrains every policy variant: minutes on 2 cores
# `dvc status` of the CALVIN branch: a bare `dvc status` also reports every dvc.yaml below
# (workflow/agilex/dvc.yaml, the AgileX branch, which these runs never reproduce)
STATUS = ["status", "dvc.yaml"]
GITIGNORE = "/logs/\n/benchmarks/\n/mlruns/\n/mlflow.db*\n/.snakemake/\n__pycache__/\n"


def merge(a: dict, b: dict) -> dict:
    """``b`` over ``a``, mappings merged key by key (as mowm and Snakemake merge overlays)."""
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def dvc_env(wf: Path) -> dict[str, str]:
    """The environment of a DVC run in ``wf``: the venv's bin first (``mowm``), no analytics,
    MLflow runs in the copy's own store, a git identity for the experiment commits."""
    env = snakemake_env()
    env["DVC_NO_ANALYTICS"] = "1"
    env["MLFLOW_TRACKING_URI"] = f"sqlite:///{wf.resolve() / 'mlflow.db'}"
    env["OMP_NUM_THREADS"] = env.get("OMP_NUM_THREADS", "1")
    for who in ("AUTHOR", "COMMITTER"):
        env[f"GIT_{who}_NAME"] = "mowm tests"
        env[f"GIT_{who}_EMAIL"] = "tests@mowm.invalid"
    return env


def run_dvc(args: list[str], wf: Path, timeout: float = 300
            ) -> subprocess.CompletedProcess[str]:
    """``python -m dvc ARGS`` in ``wf``; stdout and stderr together in ``.stdout``."""
    return subprocess.run([sys.executable, "-m", "dvc", *args], cwd=wf, env=dvc_env(wf),
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=timeout, check=False)


def must(proc: subprocess.CompletedProcess[str]) -> str:
    """``proc``'s output, after asserting that it succeeded."""
    assert proc.returncode == 0, f"{proc.args}:\n{proc.stdout}"
    return proc.stdout


def git(args: list[str], wf: Path) -> str:
    """``git ARGS`` in ``wf``, which must succeed; its output."""
    return must(subprocess.run(["git", *args], cwd=wf, env=dvc_env(wf), stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, check=False))


def write_smoke_params(wf: Path) -> dict:
    """``wf/params.yaml`` := params.yaml merged with the smoke overlay; returns the merge."""
    merged = merge(yaml.safe_load((wf / "params.yaml").read_text()),
                   yaml.safe_load((wf / SMOKE).read_text()))
    (wf / "params.yaml").write_text(yaml.safe_dump(merged, sort_keys=False))
    return merged


def dvc_layout(wf: Path, profile: str) -> None:
    """Move ``results/<profile>/*`` and ``reports/<profile>/*`` up one level (where dvc.yaml
    names them) and link ``<profile>`` to ``.`` so mowm's profile folders are the same files."""
    for top in ("results", "reports"):
        src = wf / top / profile
        if src.is_symlink():
            continue
        (wf / top).mkdir(exist_ok=True)
        if src.is_dir():
            for child in src.iterdir():
                dst = wf / top / child.name
                assert not dst.exists(), dst
                shutil.move(str(child), dst)
            src.rmdir()
        src.symlink_to(".", target_is_directory=True)


def make_dvc_repo(wf: Path, remote: Path) -> None:
    """Turn a finished smoke run in ``wf`` into a git + DVC repository whose dvc.lock records
    the existing outputs (``dvc commit -f``: nothing reruns), with ``remote`` as its default
    DVC remote. sim_report, which ``snakemake all`` leaves out, runs here through DVC."""
    profile = write_smoke_params(wf)["base"]["profile"]
    dvc_layout(wf, profile)
    (wf / ".gitignore").write_text(GITIGNORE)
    git(["init", "-q"], wf)
    git(["config", "user.name", "mowm tests"], wf)
    git(["config", "user.email", "tests@mowm.invalid"], wf)
    must(run_dvc(["init", "-q"], wf))
    stages = [s for s in stage_names(wf) if s != "sim_report"]
    must(run_dvc(["commit", "-f", "-q", *stages], wf, timeout=DVC_TIMEOUT_S))
    must(run_dvc(["repro", "sim_report"], wf, timeout=DVC_TIMEOUT_S))
    must(run_dvc(["remote", "add", "-d", "local", str(remote)], wf))
    git(["add", "-A"], wf)
    git(["commit", "-q", "-m", "smoke run, recorded by dvc commit"], wf)


def stage_names(wf: Path) -> list[str]:
    """Every stage of ``wf``'s dvc.yaml, foreach stages expanded (``train_policy@concat``)."""
    out = must(run_dvc(["stage", "list", "--name-only"], wf))
    return [line.strip() for line in out.splitlines() if line.strip()]


def stages_run(output: str) -> set[str]:
    """The stages that a ``dvc repro`` / ``dvc exp run`` output says it ran."""
    prefix = "Running stage '"
    return {line.split("'")[1] for line in output.splitlines() if line.startswith(prefix)}


def digests(wf: Path, paths: list[str]) -> dict[str, str]:
    """sha256 of each file below each of ``paths`` (relative to ``wf``), by relative path."""
    out: dict[str, str] = {}
    for rel in paths:
        root = wf / rel
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        # git's, not DVC's; Snakemake's marker in directory outputs, which .dvcignore skips
        files = [f for f in files if f.name not in (".gitignore", ".snakemake_timestamp")]
        for f in files:
            out[f.relative_to(wf).as_posix()] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def remove(wf: Path, paths: list[str]) -> None:
    """Delete each of ``paths`` (files or folders) below ``wf``."""
    for rel in paths:
        p = wf / rel
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            os.remove(p)
