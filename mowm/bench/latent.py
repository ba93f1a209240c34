"""``mowm bench latent``: training throughput of the latent world model F (eq. 2).

Figures (each timed here, on this machine, with the sizes of ``params``):

* ``ceiling``: the bf16 matmul ceiling of this machine, measured in this run
  (:func:`mowm.bench.peak.bf16_ceiling`);
* ``cached``: training steps/s and samples/s of F (forward, eq. 2 L1, backward, AdamW) on
  tokens read from the fp16 token cache (the real one of the profile if it exists, else a
  temporary memmap of the same shape) in the stage's precision (``latent_wm.precision``, else
  ``base.precision``), and the achieved GFLOP/s (FLOPs of one step counted by
  ``torch.utils.flop_counter``) as a fraction of the ceiling; ``cached, fp32`` / ``cached,
  bf16``: the same step in each precision;
* ``on the fly``: the same steps when each clip's T+1 frames are first encoded by the frozen
  V-JEPA 2 encoder (the profile's trained one if it exists, else a random one of its config),
  and the speed-up of caching (the ratio).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mowm.bench.core import Figure, Timing, benchmark, measure_rate
from mowm.config import Params


def _encoder(params: Params) -> Any:
    from transformers import VJEPA2Model

    from mowm.encoders.vjepa import build_config, load_encoder
    from mowm.paths import encoder_dir

    d = encoder_dir(params)
    if (d / "config.json").is_file():
        return load_encoder(d), str(d)
    torch.manual_seed(0)
    model = VJEPA2Model(build_config(params.encoder, params.clips.image_size)).eval()
    return model.requires_grad_(False), "random init (no trained encoder yet)"


def _tokens(params: Params, n_s: int, dim: int, frames: int, tmp: Path) -> tuple[np.ndarray, str]:
    from mowm.encoders.cache import TokenCache
    from mowm.paths import tokens_split

    d = tokens_split(params, "training")
    if (d / "meta.json").is_file():
        cache = TokenCache(d)
        if cache.tokens.shape[1:] == (n_s, dim):
            return cache.tokens, str(d)
    arr = np.lib.format.open_memmap(tmp / "tokens.npy", mode="w+", dtype=np.float16,
                                    shape=(frames, n_s, dim))
    arr[:] = np.random.default_rng(0).standard_normal(arr.shape).astype(np.float16)
    return arr, "temporary memmap (no token cache yet)"


def measure_training(params: Params, st: Timing, ceiling: float) -> list[Figure]:
    from torch.utils.flop_counter import FlopCounterMode

    from mowm.encoders.vjepa import encode_frames
    from mowm.train.precision import PRECISIONS, precision, stage_precision
    from mowm.world_models.latent import LatentWorldModel

    cfg, clips = params.latent_wm, params.clips
    own = stage_precision(params.base, cfg)
    encoder, enc_src = _encoder(params)
    size, T, bs = clips.image_size, clips.T, cfg.batch_size
    with torch.no_grad():
        probe = encode_frames(encoder, torch.rand(1, 3, size, size), params.tokens.grid)
    n_s, dim = int(probe.shape[1]), int(probe.shape[2])
    n_c, d_text = params.text.max_tokens, 384
    torch.manual_seed(0)
    model = LatentWorldModel(cfg, n_tokens=n_s, token_dim=dim, text_dim=d_text, T=T,
                             max_text_tokens=n_c)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    text, mask = torch.randn(bs, n_c, d_text), torch.ones(bs, n_c, dtype=torch.bool)
    frames = torch.rand(bs * (T + 1), 3, size, size)
    rng = np.random.default_rng(0)
    figs: list[Figure] = []
    with tempfile.TemporaryDirectory(prefix="mowm-bench-") as tmp:
        store, src = _tokens(params, n_s, dim, 4096, Path(tmp))

        def batch_from_cache() -> torch.Tensor:
            rows = np.sort(rng.choice(len(store) - T, size=bs, replace=False))
            idx = rows[:, None] + np.arange(T + 1)[None]
            return torch.from_numpy(store[idx.ravel()].astype(np.float32)).view(
                bs, T + 1, n_s, dim)

        def step(states: torch.Tensor, kind: str = own) -> None:
            with precision(kind):
                loss = model.loss(states, text, mask)
            loss.backward()
            opt.step()
            opt.zero_grad(set_to_none=True)

        def cached() -> None:
            step(batch_from_cache())

        def on_the_fly() -> None:
            with torch.no_grad():
                tok = encode_frames(encoder, frames, params.tokens.grid)
            step(tok.view(bs, T + 1, n_s, dim))

        with FlopCounterMode(display=False) as counter:
            step(batch_from_cache())
        flops = counter.get_total_flops()
        params_m = sum(p.numel() for p in model.parameters()) / 1e6
        detail = {"params_M": round(params_m, 3), "tokens_per_sample":
                  T * n_s + n_c, "batch": bs, "tokens": src, "encoder": enc_src}
        r_cached = measure_rate(cached, st.seconds, st.repeats)
        r_fly = measure_rate(on_the_fly, st.seconds, st.repeats)
        by_kind = {k: measure_rate(lambda k=k: step(batch_from_cache(), k), st.seconds,
                                   st.repeats) for k in PRECISIONS}
    figs.append(r_cached.figure("cached", "training steps/s", "steps/s", precision=own,
                                **detail))
    figs.append(Figure("cached", "samples/s", r_cached.median * bs, "samples/s",
                       min(r_cached.rates) * bs, max(r_cached.rates) * bs, st.repeats))
    figs.append(Figure("cached", "FLOPs per step (fwd+bwd)", flops / 1e9, "GFLOP"))
    achieved = flops * r_cached.median / 1e9
    figs.append(Figure("cached", "achieved", achieved, "GFLOP/s"))
    figs.append(Figure("cached", "achieved / bf16 ceiling", 100 * achieved / ceiling, "%"))
    for k, r in by_kind.items():
        figs.append(r.figure(f"cached, {k}", "training steps/s", "steps/s"))
        figs.append(Figure(f"cached, {k}", "achieved / bf16 ceiling",
                           100 * flops * r.median / 1e9 / ceiling, "%"))
    figs.append(Figure("cached", "bf16 speed-up over fp32", by_kind["bf16"].median /
                       by_kind["fp32"].median, "x"))
    figs.append(r_fly.figure("on the fly", "training steps/s (encode T+1 frames per clip)",
                             "steps/s", encoder=enc_src))
    figs.append(Figure("on the fly", "samples/s", r_fly.median * bs, "samples/s",
                       min(r_fly.rates) * bs, max(r_fly.rates) * bs, st.repeats))
    figs.append(Figure("on the fly", "speed-up of the token cache", r_cached.median /
                       r_fly.median, "x"))
    est = cfg.steps / r_cached.median
    figs.append(Figure("cached", f"estimated train-latent-wm time ({cfg.steps} steps)", est,
                       "s"))
    return figs


@benchmark("latent", "latent world model training: token cache vs on-the-fly encoding, FLOP/s")
def measure(args: argparse.Namespace, params: Params) -> list[Figure]:
    """All figures of ``mowm bench latent``."""
    from mowm.bench.peak import bf16_ceiling

    st = Timing.of(bool(getattr(args, "quick", False)), (1.0, 2), (4.0, 3))
    ceiling, fig = bf16_ceiling()
    return [fig, *measure_training(params, st, ceiling)]


__all__ = ["measure", "measure_training"]
