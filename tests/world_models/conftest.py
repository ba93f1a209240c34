"""Fixtures of the world-model tests."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
pytest.register_assert_rewrite("wm_synthetic")
from wm_synthetic import smoke_params  # noqa: E402

from mowm.config import Params  # noqa: E402


@pytest.fixture
def one_thread() -> Iterator[None]:
    """Run on one thread: faster than two for tiny models, and immune to the OpenMP slowdown
    (10x and more) when other processes share the two cores."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def mlflow_uri(tmp_path_factory: pytest.TempPathFactory) -> str:
    """One sqlite tracking store for the stage tests (creating one costs seconds)."""
    return f"sqlite:///{tmp_path_factory.mktemp('mlflow')}/mlflow.db"


@pytest.fixture
def params(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, mlflow_uri: str) -> Params:
    """The smoke params tracked to :func:`mlflow_uri`, with a fresh temp dir as the cwd (their
    paths are relative)."""
    monkeypatch.chdir(tmp_path)
    return smoke_params(mlflow_uri)
