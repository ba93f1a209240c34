"""Probe: ``torch.compile`` of the ``concat`` policy's training step against eager, fp32 and
bf16, one thread, the default sizes (batch 32, T = 4, 16 tokens, chunk 16); prints the compile
time and ms per step (the best of 4 x 8 steps).

    python experiments/probe_compile.py
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from probe_timing import best_ms, print_ms  # noqa: E402

from mowm.config import load_params
from mowm.policy import Policy
from mowm.train.precision import precision

ROOT = Path(__file__).resolve().parents[1]
B = 32


def main() -> None:
    torch.set_num_threads(1)
    cfg = load_params(ROOT / "params.yaml").policy
    torch.manual_seed(0)
    pol = Policy(cfg, "concat", c_low=224, c_latent=192, d_text=384, n_tokens=16,
                 image_size=64, T=4, chunk=16)
    pol.fit_statistics(torch.randn(64, 7), torch.randn(64, 15), target_obs=torch.randn(64, 6))
    batch = {"phi_pixel": torch.randn(B, 4, 16, 224), "phi_latent": torch.randn(B, 4, 16, 192),
             "text_pooled": torch.randn(B, 384), "robot_obs": torch.randn(B, 15),
             "target_obs": torch.randn(B, 6), "actions": torch.rand(B, 16, 7) * 2 - 1}
    opt = torch.optim.AdamW(pol.parameters(), lr=1e-4)
    compiled = torch.compile(pol)

    def step_fn(m: torch.nn.Module, kind: str) -> Callable[[], None]:
        def step() -> None:
            with precision(kind):
                loss = m(batch)
            loss.backward()
            opt.step()
            opt.zero_grad()
        return step

    t0 = time.perf_counter()
    step_fn(compiled, "bf16")()
    print(f"compile: {time.perf_counter() - t0:.1f} s")
    steps = {(n, k): step_fn(m, k) for n, m in (("eager", pol), ("compiled", compiled))
             for k in ("fp32", "bf16")}
    for f in steps.values():
        f()
    print_ms(best_ms(steps, rounds=4, reps=8), width=8)


if __name__ == "__main__":
    main()
