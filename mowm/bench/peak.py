"""``mowm bench peak``: the machine's matmul ceiling, fp32 and bf16, on 1 thread and on all.

Every other ``mowm bench`` prints its achieved FLOP/s as a fraction of the bf16 ceiling that it
measures itself, in the same run (:func:`bf16_ceiling`), so a loaded machine lowers both
numbers together instead of making a stage look faster than the machine. Figures:

* ``square``: GFLOP/s of ``n x n`` matmuls, n = 256 .. 4096, fp32 and bf16 (the CPU's AMX /
  AVX-512 BF16 units), on 1 thread and on all of torch's threads;
* ``model shapes``: the same for the matmuls our models run at the profile's sizes
  ([rows, width] x [width, out] of each model's widest layer, rows = batch x tokens);
* ``attention``: forward + backward of ``scaled_dot_product_attention`` at the policy head's
  cross-attention shape in fp32, in bf16 with torch's own CPU kernel, and in bf16 through
  :func:`mowm.train.precision.fp32_sdpa` (what ``precision: bf16`` runs);
* ``ceiling``: the largest bf16 square-matmul rate on all threads, what the others divide by.

FLOPs are counted by ``torch.utils.flop_counter.FlopCounterMode``, not by hand.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as F

from mowm.bench.core import Figure, Timing, benchmark, measure_rate
from mowm.config import Params

SQUARE = (256, 512, 1024, 2048, 4096)
CEILING_SIZES = (1024, 2048)  # the quick ceiling of the other benches: AMX peaks here
DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16}


def settings(quick: bool) -> Timing:
    """The timing of each figure: 0.3 s x 2 with ``--quick``, else 1 s x 3."""
    return Timing.of(quick, (0.3, 2), (1.0, 3))


def count_flops(fn: Callable[[], Any]) -> int:
    """FLOPs of one call of ``fn`` (``FlopCounterMode``)."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def gflops_figure(section: str, name: str, fn: Callable[[], Any], st: Timing,
                  **detail: Any) -> Figure:
    """GFLOP/s of ``fn`` (median and range over repeats)."""
    flops = count_flops(fn)
    r = measure_rate(fn, st.seconds, st.repeats)
    g = [x * flops / 1e9 for x in r.rates]
    return Figure(section, name, r.median * flops / 1e9, "GFLOP/s", min(g), max(g), len(g),
                  {"gflop_per_call": round(flops / 1e9, 4), "threads": torch.get_num_threads(),
                   **detail})


def matmul(m: int, k: int, n: int, dtype: torch.dtype) -> Callable[[], torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    a = torch.randn(m, k, generator=g).to(dtype)
    b = torch.randn(k, n, generator=g).to(dtype)
    return lambda: a @ b


def bf16_ceiling(st: Timing | None = None) -> tuple[float, Figure]:
    """The bf16 ceiling on torch's current threads: the best median GFLOP/s of square bf16
    matmuls of :data:`CEILING_SIZES`, and its figure (section ``ceiling``)."""
    st = st or settings(True)
    figs = [gflops_figure("ceiling", f"bf16 matmul {n}x{n}", matmul(n, n, n, torch.bfloat16),
                          st, size=n) for n in CEILING_SIZES]
    best = max(figs, key=lambda f: f.value)
    fig = Figure("ceiling", "bf16 ceiling (best square matmul, all threads)", best.value,
                 "GFLOP/s", best.lo, best.hi, best.repeats, dict(best.detail))
    return best.value, fig


def ceiling_fraction(section: str, achieved_gflops: float, ceiling: float) -> Figure:
    """``achieved`` as a percentage of the bf16 ceiling measured in the same run."""
    return Figure(section, "achieved / bf16 ceiling", 100 * achieved_gflops / ceiling, "%",
                  detail={"ceiling_gflops": round(ceiling, 1)})


def model_shapes(params: Params) -> list[tuple[str, int, int, int]]:
    """``(name, rows, width, out)`` of each model's widest matmul at the profile's sizes."""
    c, e, lw, pol = params.clips, params.encoder, params.latent_wm, params.policy
    n_s = (params.tokens.grid or c.image_size // e.patch_size) ** 2
    enc_tokens = (c.image_size // e.patch_size) ** 2
    lat_tokens = (c.T + 1) * n_s + params.text.max_tokens
    pix = params.pixel_wm
    fine = c.image_size // pix.latent_factor  # the UNet's first level
    return [
        ("encoder MLP", params.pretrain_encoder.batch_size * enc_tokens, e.hidden_size,
         int(e.mlp_ratio * e.hidden_size)),
        ("latent WM SwiGLU", lw.batch_size * lat_tokens, lw.width, 2 * int(lw.ffn_mult * lw.width)),
        ("pixel WM level-1 1x1 / attention proj", pix.batch_size * c.T * (fine // 2) ** 2,
         pix.block_out_channels[min(1, len(pix.block_out_channels) - 1)],
         pix.block_out_channels[min(1, len(pix.block_out_channels) - 1)]),
        ("policy head FFN", pol.batch_size * c.chunk_len, pol.head_width,
         int(pol.ffn_mult * pol.head_width)),
        ("policy condition projection", pol.batch_size * c.T * n_s, pol.dim, pol.head_width),
    ]


def attention_figures(params: Params, st: Timing) -> list[Figure]:
    """SDPA forward + backward at the policy head's cross-attention shape."""
    from mowm.train.precision import fp32_sdpa

    pol, c = params.policy, params.clips
    n_s = (params.tokens.grid or c.image_size // params.encoder.patch_size) ** 2
    b, h = pol.batch_size, pol.head_heads
    d, lq, lk = pol.head_width // h, c.chunk_len, 3 + c.T * n_s
    figs = []
    for name, dtype, fn in (("fp32, torch kernel", torch.float32, F.scaled_dot_product_attention),
                            ("bf16, torch kernel", torch.bfloat16, F.scaled_dot_product_attention),
                            ("bf16, upcast to fp32 (precision: bf16)", torch.bfloat16, fp32_sdpa)):
        g = torch.Generator().manual_seed(0)
        q = torch.randn(b, h, lq, d, generator=g).to(dtype).requires_grad_()
        k = torch.randn(b, h, lk, d, generator=g).to(dtype).requires_grad_()
        v = torch.randn(b, h, lk, d, generator=g).to(dtype).requires_grad_()

        def call(f: Callable[..., torch.Tensor] = fn, q: torch.Tensor = q, k: torch.Tensor = k,
                 v: torch.Tensor = v) -> None:
            f(q, k, v).float().sum().backward()

        r = measure_rate(call, st.seconds, st.repeats)
        figs.append(Figure("attention", f"SDPA fwd+bwd {name}", 1e3 / r.median, "ms",
                           1e3 / max(r.rates), 1e3 / min(r.rates), len(r.rates),
                           {"q": [b, h, lq, d], "kv": [b, h, lk, d]}))
    return figs


@benchmark("peak", "the matmul ceiling: fp32 and bf16, square and model shapes, 1 and all "
                   "threads; SDPA in bf16")
def measure(args: argparse.Namespace, params: Params) -> list[Figure]:
    """All figures of ``mowm bench peak``."""
    st = settings(bool(getattr(args, "quick", False)))
    sizes = SQUARE[:4] if args.quick else SQUARE
    all_threads = torch.get_num_threads()
    figs: list[Figure] = []
    try:
        for threads in sorted({1, all_threads}):
            torch.set_num_threads(threads)
            tag = f"{threads} thread{'s' if threads > 1 else ''}"
            for label, dtype in DTYPES.items():
                for n in sizes:
                    figs.append(gflops_figure(f"square, {tag}", f"{label} {n}x{n}",
                                              matmul(n, n, n, dtype), st, size=n))
                for name, m, k, n in model_shapes(params):
                    figs.append(gflops_figure(f"model shapes, {tag}",
                                              f"{label} {name} [{m}x{k}]x[{k}x{n}]",
                                              matmul(m, k, n, dtype), st))
            if threads == 1:
                figs += attention_figures(params, st)
    finally:
        torch.set_num_threads(all_threads)
    best = max((f for f in figs if f.section.startswith("square") and f.name.startswith("bf16")
                and f.detail.get("threads") == all_threads), key=lambda f: f.value)
    figs.append(Figure("ceiling", "bf16 ceiling (best square matmul, all threads)", best.value,
                       "GFLOP/s", best.lo, best.hi, best.repeats, dict(best.detail)))
    fp32 = max((f for f in figs if f.section.startswith("square") and f.name.startswith("fp32")
                and f.detail.get("threads") == all_threads), key=lambda f: f.value)
    figs.append(Figure("ceiling", "fp32 best square matmul / bf16 ceiling",
                       100 * fp32.value / best.value, "%"))
    return figs


__all__ = ["settings", "attention_figures", "bf16_ceiling", "ceiling_fraction", "count_flops",
           "gflops_figure", "matmul", "measure", "model_shapes"]
