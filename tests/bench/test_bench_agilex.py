"""`mowm bench agilex`: the dual-arm planner's split and the 50-step horizon beside 110 ms."""

from __future__ import annotations

import argparse

from mowm.config import load_params
from tests.conftest import ROOT


def test_agilex_bench_figures() -> None:
    from mowm.bench.agilex import PAPER_MS, measure

    params = load_params(ROOT / "params.yaml", ROOT / "workflow/params/smoke.yaml",
                         ROOT / "workflow/params/agilex.yaml",
                         ROOT / "workflow/params/agilex_smoke.yaml")
    figs = measure(argparse.Namespace(quick=True), params)
    by = {(f.section, f.name): f for f in figs}
    for v in params.policy.variants:  # no `state`: AgileX clips have no scene state
        whole = by[(f"{v} 50 steps", "whole chunks (2 x 30 steps)")]
        chunk = by[(v, "per chunk")]
        assert whole.value == 2 * chunk.value > 0
        ratio = by[(f"{v} 50 steps", "whole chunks / paper's 110 ms (its GPU)")]
        assert abs(ratio.value - whole.value / PAPER_MS) < 1e-9
    assert not any(f.section.startswith("state") for f in figs)
