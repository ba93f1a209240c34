"""Numeric precision of a stage: ``fp32`` or ``bf16`` (autocast), on CPU as on CUDA.

``precision(kind, device)`` is the one context every training step and every inference pass
of the pipeline runs under:

* ``fp32``: nothing changes (the numbers of every run before the key existed);
* ``bf16``: ``torch.autocast(device, dtype=torch.bfloat16)``: matmuls and convolutions run on
  the CPU's AMX / AVX-512 BF16 units (or CUDA's tensor cores) while the weights, their
  gradients and the optimizer state stay fp32 (autocast casts a copy per step, cached within
  the region; AdamW updates the fp32 master weights). Losses are reduced in fp32 (autocast's
  fp32 ops: ``mse_loss``, ``layer_norm``, softmax, ...).

On CPU, torch's fused attention kernel is several times slower in bf16 than in fp32 at our
shapes: forward + backward at the policy head's cross-attention shape ([32, 4, 16, 32] queries
over [32, 4, 67, 32] keys), one thread, torch 2.13, idle: 10.8 ms in bf16 against 1.9 ms in
fp32, and 2.4 ms for the fp32 kernel on inputs upcast from bf16 (``mowm bench peak``, section
``attention``; ``experiments/results/bench_peak.md``). So under ``bf16`` on CPU,
``torch.nn.functional.scaled_dot_product_attention`` is routed, for the duration of the
context, through :func:`fp32_sdpa`, which upcasts bf16 inputs, runs the fp32 kernel and casts
the result back. That covers our own blocks and the libraries' (diffusers' attention processors
and transformers' ``sdpa`` attention look the function up on ``torch.nn.functional`` at call
time). Outside a ``bf16`` context the function is torch's own.

Likewise ``torch.nn.functional.conv3d`` goes through :func:`fp32_conv3d`: on an AMD EPYC with
AVX-512 BF16 (no AMX; torch 2.13) the bf16 weight gradient of a temporal convolution whose
input is shallower than its kernel (diffusers' (3, 1, 1) temporal convs on clips of T = 2, 32
or more channels) comes out NaN, where fp32 and depths >= 3 are fine; such a call runs in fp32
(the smoke profile's pixel WM; the default profile's T = 4 is unchanged).
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

import torch
import torch.nn.functional as F

from mowm.config_sections import PRECISIONS, BaseConfig

_TORCH_SDPA = F.scaled_dot_product_attention
_TORCH_CONV3D = F.conv3d
_lock = threading.Lock()
_depth = 0


def check_precision(value: str, key: str) -> str:
    """``value`` if it is one of :data:`PRECISIONS`, else a ``ValueError`` naming ``key``."""
    if value not in PRECISIONS:
        raise ValueError(f"{key}: {value!r} is not one of {'|'.join(PRECISIONS)}")
    return value


def stage_precision(base: BaseConfig, section: Any) -> str:
    """The precision of a stage: its section's ``precision`` if set, else ``base.precision``."""
    own = getattr(section, "precision", None)
    return check_precision(own if own is not None else base.precision, "precision")


def fp32_sdpa(query: torch.Tensor, key: torch.Tensor, value: torch.Tensor,
              *args: Any, **kwargs: Any) -> torch.Tensor:
    """torch's ``scaled_dot_product_attention`` computed in fp32 when its inputs are bf16 on
    CPU (the result in the inputs' dtype); otherwise torch's own call, unchanged."""
    if query.device.type == "cpu" and query.dtype == torch.bfloat16:
        mask = kwargs.get("attn_mask", args[0] if args else None)
        if mask is not None and mask.dtype == torch.bfloat16:
            if args:
                args = (mask.float(), *args[1:])
            else:
                kwargs["attn_mask"] = mask.float()
        with torch.autocast("cpu", enabled=False):
            out = _TORCH_SDPA(query.float(), key.float(), value.float(), *args, **kwargs)
        return out.to(query.dtype)
    return _TORCH_SDPA(query, key, value, *args, **kwargs)


def fp32_conv3d(input: torch.Tensor, weight: torch.Tensor, *args: Any,
                **kwargs: Any) -> torch.Tensor:
    """torch's ``conv3d`` computed in fp32 on CPU when autocast would run it in bf16 and the
    input is shallower than the kernel (the case whose bf16 weight gradient is NaN); otherwise
    torch's own call, unchanged."""
    if (input.device.type == "cpu" and torch.is_autocast_enabled("cpu")
            and input.dim() == 5 and input.shape[2] < weight.shape[2]):
        if "bias" in kwargs:
            bias, rest = kwargs.pop("bias"), args
        else:
            bias, rest = (args[0], args[1:]) if args else (None, ())
        with torch.autocast("cpu", enabled=False):
            return _TORCH_CONV3D(input.float(), weight.float(),
                                 None if bias is None else bias.float(), *rest, **kwargs)
    return _TORCH_CONV3D(input, weight, *args, **kwargs)


@contextlib.contextmanager
def _fp32_kernels() -> Iterator[None]:
    global _depth
    with _lock:
        _depth += 1
        F.scaled_dot_product_attention = fp32_sdpa
        F.conv3d = fp32_conv3d
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                F.scaled_dot_product_attention = _TORCH_SDPA
                F.conv3d = _TORCH_CONV3D


@contextlib.contextmanager
def precision(kind: str, device: torch.device | str = "cpu") -> Iterator[None]:
    """Run the block in ``kind`` precision on ``device`` (see the module docstring)."""
    check_precision(kind, "precision")
    if kind == "fp32":
        yield
        return
    dev = torch.device(device)
    with contextlib.ExitStack() as stack:
        stack.enter_context(torch.autocast(dev.type, dtype=torch.bfloat16))
        if dev.type == "cpu":
            stack.enter_context(_fp32_kernels())
        yield


__all__ = ["PRECISIONS", "check_precision", "fp32_conv3d", "fp32_sdpa", "precision",
           "stage_precision"]
