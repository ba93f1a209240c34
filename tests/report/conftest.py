"""Hand-made results of every policy variant in a temporary project folder."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
from report_helpers import ROOT, write_results, write_tasks

from mowm.config import Params, load_params


@pytest.fixture
def params() -> Params:
    return load_params(ROOT / "params.yaml")


@pytest.fixture
def project(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
            params: Params) -> Callable[..., Path]:
    """``make(variants=None)``: results of ``variants`` (default all) under ``tmp_path``, which
    becomes the working directory; returns it."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'absent.db'}")

    def make(variants: Sequence[str] | None = None) -> Path:
        for k, v in enumerate(variants if variants is not None else params.policy.variants):
            write_results(tmp_path / "results" / "eval" / f"mowm_{v}_D", [k % 6, 5, 2, 0],
                          variant=v)
            write_results(tmp_path / "results" / "eval" / f"mowm_{v}_seen", [5, k % 6, 1, 3],
                          variant=v, scene="A")
            write_tasks(tmp_path / "results" / "eval_tasks" / f"mowm_{v}", k)
        return tmp_path

    return make
