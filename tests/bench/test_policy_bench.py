"""`mowm bench policy --batch B`: a whole planning call for one env and for B envs, per env."""

from __future__ import annotations

import argparse

from mowm.config import load_params
from tests.conftest import ROOT


def test_batched_planning_figures_per_variant() -> None:
    from mowm.bench.policy import batched_figures

    params = load_params(ROOT / "params.yaml", ROOT / "workflow/params/smoke.yaml")
    figs = batched_figures(argparse.Namespace(quick=True), params, 3)
    by = {(f.section, f.name): f for f in figs}
    for v in params.policy.variants:
        one = by[(f"batched ({v})", "planning call, 1 env(s), per env")]
        three = by[(f"batched ({v})", "planning call, 3 env(s), per env")]
        up = by[(f"batched ({v})", "speed-up per env at batch 3")]
        assert one.value > 0 and three.value > 0
        assert abs(up.value - one.value / three.value) < 1e-9
    assert len(figs) == 3 * len(params.policy.variants)
