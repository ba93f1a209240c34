"""torch's bf16 Conv3d weight gradient against fp32's, per clip depth and width: the probe behind
mowm.train.precision.fp32_conv3d (NaN at depth 2 with >= 32 channels on an AMD EPYC with AVX-512
BF16, torch 2.13). Raw torch autocast, not the pipeline's precision context.

    python experiments/probe_conv3d_bf16.py
"""

from __future__ import annotations

import torch


def main() -> None:
    torch.manual_seed(0)
    for channels in (8, 32, 64):
        for depth in (1, 2, 3, 4, 5, 8, 15):
            conv = torch.nn.Conv3d(channels, channels, (3, 1, 1), padding=(1, 0, 0))
            ref = torch.nn.Conv3d(channels, channels, (3, 1, 1), padding=(1, 0, 0))
            ref.load_state_dict(conv.state_dict())
            x = torch.randn(4, channels, depth, 8, 8)
            with torch.autocast("cpu", torch.bfloat16):
                y = conv(x)
            y.float().pow(2).mean().backward()
            ref(x).pow(2).mean().backward()
            g, r = conv.weight.grad, ref.weight.grad
            err = ((g - r).abs().max() / r.abs().max()).item()
            print(f"channels {channels:3d} depth {depth:2d}: finite "
                  f"{bool(torch.isfinite(g).all())}, max rel. error {err:.4f}")


if __name__ == "__main__":
    main()
