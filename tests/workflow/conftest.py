"""Fixtures of the workflow tests."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from workflow_helpers import SMOKE, SMOKE_TIMEOUT_S, SmokeRun, copy_workflow, run_snakemake


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> SmokeRun:
    """``snakemake --cores 2 all --configfile smoke.yaml`` in a fresh copy (shared by the tests
    that read its outputs: the DAG checks, the MLflow UI)."""
    wf = copy_workflow(tmp_path_factory.mktemp("smoke") / "wf")
    proc = run_snakemake(["--cores", "2", "all", "--configfile", SMOKE], cwd=wf,
                         timeout=SMOKE_TIMEOUT_S)
    return SmokeRun(wf, proc)


@pytest.fixture
def workflow_copy(tmp_path: Path) -> Callable[[], Path]:
    """A factory of a scratch copy of the workflow, so runs never touch the checkout's outputs."""

    def make() -> Path:
        return copy_workflow(tmp_path / "wf")

    return make
