"""Probe: the policy head's decoder stack, torch's ``nn.TransformerDecoder`` against ours
(:mod:`mowm.policy.blocks`), one training step (forward, backward, AdamW) per precision, one
thread, the default head (width 128, 4 heads, FFN 512, depth 3; 16 action tokens attending
over 67 condition tokens, batch 32).

    python experiments/probe_decoder_blocks.py   # ms per step: the best of 5 x 10 steps
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parent))
from probe_timing import best_ms, print_ms  # noqa: E402

from mowm.policy.blocks import Decoder
from mowm.train.precision import precision

WIDTH, HEADS, HIDDEN, DEPTH, BATCH = 128, 4, 512, 3, 32


def step_fn(model: nn.Module, kind: str, x: torch.Tensor, mem: torch.Tensor
            ) -> Callable[[], None]:
    opt = torch.optim.AdamW(model.parameters())

    def step() -> None:
        with precision(kind):
            y = model(x, mem)
        y.float().square().mean().backward()
        opt.step()
        opt.zero_grad()

    return step


def main() -> None:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    layer = nn.TransformerDecoderLayer(WIDTH, HEADS, HIDDEN, 0.0, activation="gelu",
                                       batch_first=True, norm_first=True)
    models = {"torch nn.TransformerDecoder": nn.TransformerDecoder(layer, DEPTH),
              "mowm.policy.blocks.Decoder": Decoder(WIDTH, HEADS, HIDDEN, 0.0, DEPTH)}
    x, mem = torch.randn(BATCH, 16, WIDTH), torch.randn(BATCH, 67, WIDTH)
    steps = {(name, kind): step_fn(m, kind, x, mem) for name, m in models.items()
             for kind in ("fp32", "bf16")}
    print_ms(best_ms(steps, rounds=5, reps=10, warmup=2), width=30)


if __name__ == "__main__":
    main()
