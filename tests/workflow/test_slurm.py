"""The smoke DAG through ``--profile workflow/profiles/slurm`` on a real one-node SLURM cluster
(``.ci/slurm_cluster.sh``: munge, MariaDB, slurmdbd, slurmctld, slurmd on localhost): every job
goes through ``sbatch``, the GPU rules on the ``gpu`` partition with one GPU each (the profile's
``set-resources``), Snakemake reads the jobs' states from ``sacct``, and the tables equal those
of the session's local smoke run (MLflow ids masked)."""

from __future__ import annotations

import os
import re
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml
from workflow_helpers import (
    ROOT,
    SMOKE,
    SMOKE_TIMEOUT_S,
    SmokeRun,
    assert_same_tables,
    require_programs,
    run_snakemake,
)

SCRIPT = ROOT / ".ci" / "slurm_cluster.sh"
PROGRAMS = ("munged", "mariadbd", "slurmdbd", "slurmctld", "slurmd", "sbatch", "sacct")
INSTALL_HINT = "apt-get install slurm-wlm slurmdbd munge mariadb-server"
DEFAULT_CONF = Path("/etc/slurm/slurm.conf")


@pytest.fixture(scope="module")
def slurm_conf(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A private cluster for this module: up before, down after; yields its SLURM_CONF."""
    require_programs(PROGRAMS, INSTALL_HINT)
    if DEFAULT_CONF.exists() and not os.environ.get("CI"):
        pytest.skip(f"{DEFAULT_CONF} exists: this machine has a SLURM of its own")
    d = tmp_path_factory.mktemp("slurm")
    up = subprocess.run(["bash", str(SCRIPT), "up", str(d)], capture_output=True, text=True,
                        timeout=300, check=False)
    try:
        assert up.returncode == 0, up.stdout[-2000:] + up.stderr[-4000:]
        yield str(d / "slurm.conf")
    finally:
        subprocess.run(["bash", str(SCRIPT), "down", str(d)], timeout=120, check=False)
    assert not DEFAULT_CONF.is_symlink(), "down left the default config's link"


def sacct_jobs(conf: str, ids: list[str]) -> dict[str, tuple[str, str, str]]:
    """Job id -> (partition, final state, allocated TRES) in the cluster's accounting."""
    out = subprocess.run(["sacct", "-X", "-n", "-P", "-o", "JobIDRaw,Partition,State,AllocTRES",
                          "-j", ",".join(ids)], env={**os.environ, "SLURM_CONF": conf},
                         capture_output=True, text=True, timeout=60, check=True).stdout
    rows = (line.split("|") for line in out.splitlines() if line)
    return {job_id: (part, state, tres) for job_id, part, state, tres in rows}


def gpu_rules() -> set[str]:
    """The rules the profile's ``set-resources`` give a GPU."""
    profile = yaml.safe_load((ROOT / "workflow/profiles/slurm/config.yaml").read_text())
    return {rule for rule, res in profile["set-resources"].items() if res.get("gpu")}


def test_smoke_dag_through_the_slurm_profile(slurm_conf: str, smoke_run: SmokeRun,
                                             workflow_copy: Callable[[], Path]) -> None:
    assert smoke_run.proc.returncode == 0, smoke_run.proc.stdout[-4000:]
    wf = workflow_copy()
    proc = run_snakemake(["--profile", "workflow/profiles/slurm", "all", "--configfile", SMOKE],
                         cwd=wf, timeout=SMOKE_TIMEOUT_S, env={"SLURM_CONF": slurm_conf})
    assert proc.returncode == 0, proc.stdout[-6000:]
    jobs = re.findall(r"submitted with SLURM jobid (\d+) \(log: \S*/slurm_logs/rule_(\w+)/",
                      proc.stdout)
    rules = set(re.findall(r"^rule (\w+):", proc.stdout, re.M)) - {"all"}
    submitted = {rule for _, rule in jobs}
    assert len(rules) >= 10, proc.stdout[-4000:]
    assert rules <= submitted, f"rules run without a SLURM job: {sorted(rules - submitted)}"
    acct = sacct_jobs(slurm_conf, [job_id for job_id, _ in jobs])
    assert set(acct) == {job_id for job_id, _ in jobs}, f"sacct knows {sorted(acct)} of {jobs}"
    assert all(state == "COMPLETED" for _, state, _ in acct.values()), acct
    gpu = gpu_rules()
    assert {"train_policy", "train_pixel_wm", "train_latent_wm"} <= gpu
    for job_id, rule in jobs:  # the profile's per-rule resources reach the scheduler
        part, _, tres = acct[job_id]
        want = ("gpu", True) if rule in gpu else ("cpu", False)
        assert (part, "gres/gpu=1" in tres) == want, f"{rule} (job {job_id}): {part}, {tres}"
    profile = "smoke"
    assert_same_tables(wf / "reports" / profile, smoke_run.wf / "reports" / profile,
                       ("snakemake --cores 2", "snakemake --profile workflow/profiles/slurm"))


def test_the_cluster_script_refuses_a_site_config(tmp_path: Path) -> None:
    """A config at Slurm's default path that is not the script's own link stops it, before it
    starts a daemon or writes there."""
    require_programs(PROGRAMS, INSTALL_HINT)
    site = tmp_path / "etc" / "slurm.conf"
    site.parent.mkdir()
    site.write_text("ClusterName=site\n")
    proc = subprocess.run(["bash", str(SCRIPT), "up", str(tmp_path / "c")], capture_output=True,
                          text=True, timeout=60, check=False,
                          env={**os.environ, "MOWM_SLURM_DEFAULT_CONF": str(site)})
    assert proc.returncode == 1
    assert f"{site} exists" in proc.stderr and "not starting" in proc.stderr, proc.stderr
    assert site.read_text() == "ClusterName=site\n"
    assert not (tmp_path / "c" / "slurm.conf").exists()
