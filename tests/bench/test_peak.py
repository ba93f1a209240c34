"""Tests of ``mowm bench peak``: FLOPs counted by FlopCounterMode, the ceiling, the figures."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from mowm.bench.core import Timing
from mowm.bench.peak import bf16_ceiling, count_flops, matmul, model_shapes
from mowm.cli import main
from mowm.config import load_params

ROOT = Path(__file__).resolve().parents[2]
TINY = Timing(seconds=0.02, repeats=1)


def test_flops_of_a_matmul_are_counted_not_guessed() -> None:
    assert count_flops(matmul(8, 16, 4, torch.float32)) == 2 * 8 * 16 * 4
    assert matmul(8, 16, 4, torch.bfloat16)().dtype == torch.bfloat16


def test_ceiling_is_a_positive_bf16_rate() -> None:
    value, fig = bf16_ceiling(TINY)
    assert value > 0 and fig.value == value and fig.unit == "GFLOP/s"
    assert fig.detail["threads"] == torch.get_num_threads()


def test_model_shapes_follow_the_profile() -> None:
    p = load_params(ROOT / "params.yaml")
    shapes = {name: (m, k, n) for name, m, k, n in model_shapes(p)}
    lw = p.latent_wm
    tokens = (p.clips.T + 1) * p.tokens.grid ** 2 + p.text.max_tokens
    assert shapes["latent WM SwiGLU"] == (lw.batch_size * tokens, lw.width,
                                          2 * int(lw.ffn_mult * lw.width))
    assert shapes["policy head FFN"][1] == p.policy.head_width


def test_bench_peak_end_to_end(tmp_path: Path, monkeypatch) -> None:
    import mowm.bench.peak as peak

    monkeypatch.setattr(peak, "SQUARE", (128, 256))
    monkeypatch.setattr(peak, "settings", lambda quick: TINY)
    out = tmp_path / "peak.json"
    assert main(["bench", "peak", "--params", str(ROOT / "params.yaml"), "--quick",
                 "--json", str(out)]) == 0
    figs = json.loads(out.read_text())["figures"]
    sections = {f["section"] for f in figs}
    assert {"attention", "ceiling"} <= sections and any(s.startswith("square") for s in sections)
    names = [f["name"] for f in figs if f["section"] == "ceiling"]
    assert "bf16 ceiling (best square matmul, all threads)" in names
    assert all(f["value"] > 0 for f in figs)
