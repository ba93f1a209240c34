"""``mowm bench agilex``: the planner's latency on the AgileX branch beside the paper's 110 ms.

The paper's dual-arm policy infers a 50-step horizon in 110 ms (section 4.1, on the robot's
GPU, not this CPU). This runs ``mowm bench policy``'s split (world-model features, fusion,
denoising; :func:`mowm.bench.policy.planner_figures`) with AgileX's shapes: 14 joint targets
per step, the 14 joint angles as the state, no scene state, chunks of the profile's
``clips.T * clips.interval`` steps (run it with ``--params workflow/params/agilex.yaml`` for the
branch's 30). A 50-step horizon takes ``ceil(50 / chunk)`` planning calls when every chunk is
executed whole, ``ceil(50 / policy.execute_steps)`` when the planner replans as the rollouts
do; both are printed per variant with their ratio to 110 ms.
"""

from __future__ import annotations

import argparse
import math

from mowm.bench.core import Figure, benchmark
from mowm.config import Params

PAPER_MS = 110.0  # the paper's inference time for 50 steps (AgileX, its GPU)
HORIZON = 50


@benchmark("agilex", "AgileX planner latency (14 joints, 30-step chunks) for a 50-step "
                     "horizon, beside the paper's 110 ms")
def measure(args: argparse.Namespace, params: Params) -> list[Figure]:
    """All figures of ``mowm bench agilex``."""
    from mowm.bench.policy import planner_figures
    from mowm.data.agilex import LAYOUT

    figs, chunk_ms = planner_figures(args, params, LAYOUT)
    chunk, execute = params.clips.chunk_len, params.policy.execute_steps
    whole, replan = math.ceil(HORIZON / chunk), math.ceil(HORIZON / execute)
    for variant, ms in chunk_ms.items():
        figs += [
            Figure(f"{variant} 50 steps", f"whole chunks ({whole} x {chunk} steps)",
                   whole * ms, "ms", detail={"paper_ms_gpu": PAPER_MS}),
            Figure(f"{variant} 50 steps", "whole chunks / paper's 110 ms (its GPU)",
                   whole * ms / PAPER_MS, "x"),
            Figure(f"{variant} 50 steps", f"replanning every {execute} steps ({replan} plans)",
                   replan * ms, "ms"),
        ]
    return figs


__all__ = ["HORIZON", "PAPER_MS", "measure"]
