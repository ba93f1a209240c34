"""Tests of mowm.train.precision: the bf16 context, fp32 attention under it, the stage's
precision from params, and bf16 training in the shared trainer (fp32 master weights)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F
from safetensors.torch import load_file
from torch import nn

from mowm.config import ParamsError, load_params
from mowm.train import Trainer, seed_everything
from mowm.train.checkpoint import MODEL_FILE
from mowm.train.precision import fp32_conv3d, fp32_sdpa, precision, stage_precision

sys.path.insert(0, str(Path(__file__).parent))
from mlp_job import Regression, config, make_loss, make_model  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def test_fp32_is_a_no_op_and_bf16_autocasts_matmuls() -> None:
    lin = nn.Linear(8, 4)
    x = torch.randn(3, 8)
    with precision("fp32"):
        assert lin(x).dtype == torch.float32
        assert F.scaled_dot_product_attention is not fp32_sdpa
    with precision("bf16"):
        y = lin(x)
        assert y.dtype == torch.bfloat16 and lin.weight.dtype == torch.float32
        assert F.scaled_dot_product_attention is fp32_sdpa
    assert F.scaled_dot_product_attention is not fp32_sdpa
    with pytest.raises(ValueError, match="precision"):
        with precision("fp16"):
            pass


def test_attention_is_restored_after_an_error_and_nested_contexts() -> None:
    with pytest.raises(RuntimeError):
        with precision("bf16"):
            with precision("bf16"):
                pass
            assert F.scaled_dot_product_attention is fp32_sdpa  # the outer one still holds
            raise RuntimeError("boom")
    assert F.scaled_dot_product_attention is not fp32_sdpa
    assert F.conv3d is not fp32_conv3d


@pytest.mark.parametrize("depth", [2, 4])
def test_bf16_temporal_conv_has_finite_gradients(depth: int) -> None:
    """diffusers' (3, 1, 1) temporal conv under bf16: the weight gradient is finite and close to
    fp32's at clip depth 2 too (there torch's bf16 kernel gives NaN on some CPUs, so it runs in
    fp32); at depth 4 it stays bf16 (unchanged numbers)."""
    torch.manual_seed(0)
    conv = nn.Conv3d(32, 32, (3, 1, 1), padding=(1, 0, 0))
    x = torch.randn(4, 32, depth, 8, 8)
    conv(x).pow(2).mean().backward()
    ref = conv.weight.grad.clone()
    conv.weight.grad = None
    with precision("bf16"):
        y = conv(x)
        assert F.conv3d is fp32_conv3d
    assert y.dtype == (torch.float32 if depth < 3 else torch.bfloat16)
    y.float().pow(2).mean().backward()
    assert torch.isfinite(conv.weight.grad).all()
    torch.testing.assert_close(conv.weight.grad, ref, atol=0.02 * ref.abs().max().item(), rtol=0)


def test_fp32_sdpa_computes_in_fp32() -> None:
    g = torch.Generator().manual_seed(0)
    q, k, v = (torch.randn(2, 2, 5, 8, generator=g) for _ in range(3))
    mask = torch.rand(5, 5, generator=g) > 0.3
    mask[:, 0] = True
    ref = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    assert torch.equal(fp32_sdpa(q, k, v, attn_mask=mask), ref)  # fp32 in: torch's own call
    out = fp32_sdpa(q.bfloat16(), k.bfloat16(), v.bfloat16(), attn_mask=mask)
    assert out.dtype == torch.bfloat16
    torch.testing.assert_close(out.float(), ref, atol=3e-2, rtol=3e-2)
    # the upcast result equals fp32 attention on the rounded inputs, rounded once
    want = F.scaled_dot_product_attention(q.bfloat16().float(), k.bfloat16().float(),
                                          v.bfloat16().float(), attn_mask=mask).bfloat16()
    assert torch.equal(out, want)


def test_stage_precision_from_params(tmp_path: Path) -> None:
    over = tmp_path / "o.yaml"
    over.write_text("base: {precision: bf16}\nlatent_decoder: {precision: fp32}\n")
    p = load_params(ROOT / "params.yaml", over)
    assert stage_precision(p.base, p.pixel_wm) == "bf16"  # null: base.precision
    assert stage_precision(p.base, p.latent_decoder) == "fp32"
    for bad, key in (("base: {precision: fp16}\n", "base.precision"),
                     ("policy: {precision: half}\n", "policy.precision")):
        over.write_text(bad)
        with pytest.raises(ParamsError, match=key):
            load_params(ROOT / "params.yaml", over)


def _fit(out: Path, kind: str) -> dict[str, torch.Tensor]:
    seed_everything(0)
    model = make_model()
    Trainer(model, Regression(), make_loss(), config(8, 4, kind), out, stage="unit",
            track=False, progress=False).fit()
    assert all(p.dtype == torch.float32 for p in model.parameters())  # fp32 master weights
    return load_file(str(out / MODEL_FILE))


def test_bf16_training_differs_from_fp32_and_repeats_exactly(tmp_path: Path) -> None:
    a, b = _fit(tmp_path / "a", "bf16"), _fit(tmp_path / "b", "bf16")
    f = _fit(tmp_path / "f", "fp32")
    assert all(torch.equal(a[k], b[k]) for k in a)  # deterministic on CPU
    assert any(not torch.equal(a[k], f[k]) for k in a)  # bf16 did run in bf16
    assert all(a[k].dtype == torch.float32 for k in a)
