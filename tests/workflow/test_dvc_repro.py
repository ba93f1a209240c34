"""``dvc repro`` from nothing runs the whole DAG and agrees with Snakemake: in a fresh copy of
the workflow (no outputs) with the smoke profile's params, DVC runs every stage of dvc.yaml, and
its tables equal those of the session's Snakemake smoke run (MLflow ids masked)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from dvc_helpers import (
    GITIGNORE,
    STATUS,
    dvc_layout,
    git,
    must,
    run_dvc,
    stage_names,
    stages_run,
    write_smoke_params,
)
from workflow_helpers import SMOKE_TIMEOUT_S, SmokeRun, assert_same_tables


def test_dvc_repro_from_scratch_agrees_with_snakemake(smoke_run: SmokeRun,
                                                      workflow_copy: Callable[[], Path]) -> None:
    assert smoke_run.proc.returncode == 0, smoke_run.proc.stdout[-4000:]
    wf = workflow_copy()
    profile = write_smoke_params(wf)["base"]["profile"]
    dvc_layout(wf, profile)
    (wf / ".gitignore").write_text(GITIGNORE)
    git(["init", "-q"], wf)
    must(run_dvc(["init", "-q"], wf))
    out = must(run_dvc(["repro"], wf, timeout=SMOKE_TIMEOUT_S))
    assert stages_run(out) == set(stage_names(wf)), out[-4000:]
    assert "up to date" in must(run_dvc(STATUS, wf))
    assert_same_tables(wf / "reports", smoke_run.wf / "reports" / profile,
                       ("snakemake", "dvc repro"))
