"""Fixtures of the workflow tests."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from workflow_helpers import ROOT, WORKFLOW_FILES


@pytest.fixture
def workflow_copy(tmp_path: Path) -> Callable[[], Path]:
    """A factory of a scratch copy of the workflow, so runs never touch the checkout's outputs."""

    def make() -> Path:
        dst = tmp_path / "wf"
        dst.mkdir()
        for name in WORKFLOW_FILES:
            src = ROOT / name
            if src.is_dir():
                shutil.copytree(src, dst / name,
                                ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
            else:
                shutil.copy2(src, dst / name)
        return dst

    return make
