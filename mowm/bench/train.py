"""``mowm bench train``: one training step of every trainer, fp32 against bf16, profiled.

For each training stage (``pretrain_encoder``, ``train_latent_wm``, ``train_latent_decoder``,
``train_pixel_wm`` and ``train_policy`` per variant of ``policy.variants``) the stage's model is
built at the profile's sizes and one step of the shared trainer's work (the stage's loss under
:func:`mowm.train.precision.precision`, backward, gradient clipping, AdamW) is timed on a
fixed random batch of the stage's batch size. Per stage and precision:

* ``s/step`` and ``samples/s``; the FLOPs of one step (``FlopCounterMode``), the achieved
  GFLOP/s and its fraction of the bf16 ceiling measured in the same run
  (:func:`mowm.bench.peak.bf16_ceiling`); the bf16 speed-up over fp32;
* a ``torch.profiler`` split of a few steps: time in aten kernels that average under
  :data:`SMALL_US` microseconds per call ("small kernels"), in the larger ones, and the rest of
  the wall time (Python, autograd and dispatch: "framework");
* ``data``: seconds to collate one batch from the stage's real dataset through a DataLoader
  (only when the profile's data exist), against the step it feeds.

Train on ``--threads`` torch threads (default: the stage's own, ``base.threads`` or
``policy.threads``), as the stage commands do. ``--stages`` picks a subset.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from mowm.bench.core import Figure, benchmark, measure_rate
from mowm.bench.peak import bf16_ceiling, count_flops
from mowm.config import Params
from mowm.train.precision import PRECISIONS, precision

TEXT_DIM = 384
SMALL_US = 20.0  # an aten kernel averaging less than this per call counts as "small"


@dataclass
class StageStep:
    """What one step of a trainer needs: the model, a batch, its loss, the samples per step
    and a loader of real batches (None without the profile's data)."""

    model: nn.Module
    batch: Any
    loss: Callable[[nn.Module, Any], Any]
    samples: int
    threads: int | None
    loader: Callable[[], Any] | None = None


def _real(make: Callable[[], Any], batch_size: int,
          collate_fn: Callable[[Any], Any] | None = None) -> Callable[[], Any] | None:
    """A function collating one batch of the dataset ``make()`` builds (through the stage's own
    ``collate_fn``, where its trainer has one), or None when the profile's data do not exist
    yet."""
    from torch.utils.data import DataLoader

    from mowm.data.safe_npy import DatasetError

    try:
        ds = make()
    except (FileNotFoundError, DatasetError, ValueError, KeyError):
        return None
    if len(ds) < batch_size:
        return None
    order = torch.randperm(len(ds), generator=torch.Generator().manual_seed(0))
    loader = DataLoader(ds, batch_size=batch_size, sampler=order.tolist(), collate_fn=collate_fn)

    def one() -> Any:
        return next(iter(loader))

    return one


def _grid(params: Params) -> int:
    return params.tokens.grid or params.clips.image_size // params.encoder.patch_size


def pretrain_step(params: Params) -> StageStep:
    from mowm.encoders.jepa import JEPA, jepa_loss
    from mowm.encoders.pretrain import FrameDataset
    from mowm.encoders.vjepa import build_config
    from mowm.paths import clips_split

    sec, size = params.pretrain_encoder, params.clips.image_size
    model = JEPA(build_config(params.encoder, size), mask_ratio=sec.mask_ratio,
                 mask_blocks=sec.mask_blocks, ema_start=sec.ema_start, ema_end=sec.ema_end,
                 total_steps=sec.steps)
    batch = torch.rand(sec.batch_size, 3, size, size, generator=torch.Generator().manual_seed(0))
    loader = _real(lambda: FrameDataset(clips_split(params, "training")), sec.batch_size)
    return StageStep(model, batch, jepa_loss, sec.batch_size, params.base.threads, loader)


def latent_step(params: Params) -> StageStep:
    from mowm.encoders.text import load_text_embeddings
    from mowm.paths import clips_split, text_file, tokens_split
    from mowm.world_models.latent import LatentWorldModel
    from mowm.world_models.latent_data import LatentClips
    from mowm.world_models.train_latent import make_loss

    cfg, c, n_c = params.latent_wm, params.clips, params.text.max_tokens
    n_s, dim, bs = _grid(params) ** 2, params.encoder.hidden_size, cfg.batch_size
    model = LatentWorldModel(cfg, n_s, dim, TEXT_DIM, c.T, n_c)
    g = torch.Generator().manual_seed(0)
    batch = {"states": torch.randn(bs, c.T + 1, n_s, dim, generator=g),
             "text": torch.randn(bs, n_c, TEXT_DIM, generator=g),
             "text_mask": torch.ones(bs, n_c, dtype=torch.bool)}
    loader = _real(lambda: LatentClips(clips_split(params, "training"),
                                       tokens_split(params, "training"),
                                       load_text_embeddings(text_file(params)),
                                       encoder_hash=None, grid=params.tokens.grid), bs)
    return StageStep(model, batch, make_loss(), bs, params.base.threads, loader)


def decoder_step(params: Params) -> StageStep:
    from mowm.paths import clips_split, tokens_split
    from mowm.world_models.latent_data import TokenFrames
    from mowm.world_models.latent_decoder import LatentDecoder, decoder_mse

    cfg, size, grid = params.latent_decoder, params.clips.image_size, _grid(params)
    dim, bs = params.encoder.hidden_size, cfg.batch_size
    model = LatentDecoder(grid, dim, cfg.channels, size)
    g = torch.Generator().manual_seed(0)
    batch = {"tokens": torch.randn(bs, grid * grid, dim, generator=g),
             "frame": torch.rand(bs, 3, size, size, generator=g)}
    loader = _real(lambda: TokenFrames(clips_split(params, "training"),
                                       tokens_split(params, "training"), encoder_hash=None,
                                       grid=params.tokens.grid), bs)
    return StageStep(model, batch, lambda m, b: decoder_mse(m(b["tokens"]), b["frame"]), bs,
                     params.base.threads, loader)


def pixel_step(params: Params) -> StageStep:
    from mowm.encoders.text import load_text_embeddings
    from mowm.paths import clips_split, text_file
    from mowm.world_models.pixel import PixelWorldModel
    from mowm.world_models.pixel_data import PixelClips
    from mowm.world_models.train_pixel import make_loss

    cfg, c, n_c = params.pixel_wm, params.clips, params.text.max_tokens
    grid = params.tokens.grid or c.image_size // cfg.latent_factor
    model = PixelWorldModel.build(cfg, text_dim=TEXT_DIM, T=c.T, image_size=c.image_size,
                                  grid=grid)
    bs, g = cfg.batch_size, torch.Generator().manual_seed(0)
    batch = {"frames": torch.rand(bs, c.T + 1, 3, c.image_size, c.image_size, generator=g),
             "text": torch.randn(bs, n_c, TEXT_DIM, generator=g),
             "text_mask": torch.ones(bs, n_c, dtype=torch.bool)}
    loader = _real(lambda: PixelClips(clips_split(params, "training"),
                                      load_text_embeddings(text_file(params))), bs)
    return StageStep(model, batch, make_loss(), bs, params.base.threads, loader)


def policy_step(params: Params, variant: str) -> StageStep:
    from mowm.encoders.text import load_text_embeddings
    from mowm.paths import clips_split, features_dir, text_file
    from mowm.policy import Policy
    from mowm.policy.data import PolicyClips, collate_batch

    cfg, c = params.policy, params.clips
    n_s, bs = _grid(params) ** 2, cfg.batch_size
    c_low = sum(params.pixel_wm.block_out_channels[::-1][i] for i in params.pixel_wm.feature_blocks)
    c_latent = params.encoder.hidden_size
    model = Policy(cfg, variant, c_low=c_low, c_latent=c_latent, d_text=TEXT_DIM, n_tokens=n_s,
                   image_size=c.image_size, T=c.T, chunk=c.chunk_len)
    model.fit_statistics(torch.randn(256, 7), torch.randn(256, 15), torch.randn(256, 24),
                         torch.randn(256, 6))
    g = torch.Generator().manual_seed(0)
    batch = {"phi_pixel": torch.randn(bs, c.T, n_s, c_low, generator=g),
             "phi_latent": torch.randn(bs, c.T, n_s, c_latent, generator=g),
             "frame": torch.rand(bs, 3, c.image_size, c.image_size, generator=g),
             "text_pooled": torch.randn(bs, TEXT_DIM, generator=g),
             "robot_obs": torch.randn(bs, 15, generator=g),
             "scene_obs": torch.randn(bs, 24, generator=g),
             "target_obs": torch.randn(bs, 6, generator=g),
             "actions": torch.rand(bs, c.chunk_len, 7, generator=g) * 2 - 1}
    loader = _real(lambda: PolicyClips(clips_split(params, "training"),
                                       features_dir(params, "training"),
                                       load_text_embeddings(text_file(params)), model.needs()),
                   bs, collate_batch)
    return StageStep(model, batch, lambda m, b: m(b), bs, cfg.threads or params.base.threads,
                     loader)


def stage_steps(params: Params) -> dict[str, Callable[[], StageStep]]:
    """Every trainer's step builder, by stage name (the policy per variant)."""
    steps: dict[str, Callable[[], StageStep]] = {
        "pretrain_encoder": lambda: pretrain_step(params),
        "train_latent_wm": lambda: latent_step(params),
        "train_latent_decoder": lambda: decoder_step(params),
        "train_pixel_wm": lambda: pixel_step(params),
    }
    for v in params.policy.variants:
        steps[f"train_policy[{v}]"] = lambda v=v: policy_step(params, v)
    return steps


def step_fn(st: StageStep, kind: str) -> Callable[[], None]:
    """One trainer step of ``st`` in precision ``kind`` (fresh AdamW, fp32 master weights)."""
    opt = torch.optim.AdamW([p for p in st.model.parameters() if p.requires_grad], lr=1e-4)
    st.model.train()

    def step() -> None:
        with precision(kind):
            out = st.loss(st.model, st.batch)
        loss = out if torch.is_tensor(out) else out[0]
        loss.backward()
        nn.utils.clip_grad_norm_(st.model.parameters(), 1.0)
        opt.step()
        opt.zero_grad(set_to_none=True)

    return step


def profile_split(step: Callable[[], None], steps: int) -> dict[str, float]:
    """Seconds per step in small aten kernels, larger ones and the framework around them."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        wall = time.perf_counter() - t0
    small = large = 0.0
    for e in prof.key_averages():
        if not e.key.startswith("aten::") or e.count == 0:
            continue
        self_s = e.self_cpu_time_total / 1e6
        if e.self_cpu_time_total / e.count < SMALL_US:
            small += self_s
        else:
            large += self_s
    return {"wall": wall / steps, "small": small / steps, "large": large / steps,
            "framework": max(0.0, wall - small - large) / steps}


def measure_stage(name: str, st: StageStep, seconds: float, repeats: int,
                  ceiling: float, profile_steps: int) -> list[Figure]:
    flops = count_flops(step_fn(st, "fp32"))
    figs: list[Figure] = [Figure(name, "FLOPs per step (fwd+bwd)", flops / 1e9, "GFLOP",
                                 detail={"samples": st.samples, "threads":
                                         torch.get_num_threads()})]
    rates: dict[str, float] = {}
    for kind in PRECISIONS:
        step = step_fn(st, kind)
        r = measure_rate(step, seconds, repeats, min_calls=2)
        rates[kind] = r.median
        achieved = r.median * flops / 1e9
        figs += [Figure(name, f"{kind} s/step", 1 / r.median, "s", 1 / max(r.rates),
                        1 / min(r.rates), len(r.rates)),
                 Figure(name, f"{kind} samples/s", r.median * st.samples, "samples/s"),
                 Figure(name, f"{kind} achieved / bf16 ceiling", 100 * achieved / ceiling, "%",
                        detail={"gflops": round(achieved, 1)})]
        split = profile_split(step, profile_steps)
        for part in ("small", "large", "framework"):
            figs.append(Figure(name, f"{kind} profile: {part}", 100 * split[part] /
                               max(split["wall"], 1e-12), "% of step"))
    figs.append(Figure(name, "bf16 speed-up over fp32", rates["bf16"] / rates["fp32"], "x"))
    if st.loader is not None:
        r = measure_rate(st.loader, seconds, repeats, min_calls=2)
        figs.append(Figure(name, "data: one batch from the dataset", 1e3 / r.median, "ms",
                           detail={"vs fp32 step ms": round(1e3 / rates["fp32"], 1)}))
    return figs


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--stages", nargs="*", default=None, metavar="STAGE",
                   help="a subset of the stages (e.g. train_pixel_wm 'train_policy[concat]')")
    p.add_argument("--threads", type=int, default=None,
                   help="torch threads (default: each stage's own, as its command pins)")


@benchmark("train", "one training step of every trainer: fp32 vs bf16, FLOP/s vs the bf16 "
                    "ceiling, profiler split, data loading", _add_arguments)
def measure(args: argparse.Namespace, params: Params) -> list[Figure]:
    """All figures of ``mowm bench train``."""
    quick = bool(getattr(args, "quick", False))
    seconds, repeats, prof = (1.0, 2, 2) if quick else (3.0, 3, 4)
    builders = stage_steps(params)
    chosen = args.stages or list(builders)
    unknown = [s for s in chosen if s not in builders]
    if unknown:
        raise ValueError(f"bench train --stages: unknown {unknown}; known: {list(builders)}")
    default_threads = torch.get_num_threads()
    figs: list[Figure] = []
    ceilings: dict[int, float] = {}
    try:
        for name in chosen:
            torch.manual_seed(0)
            st = builders[name]()
            threads = args.threads or st.threads or default_threads
            torch.set_num_threads(threads)
            if threads not in ceilings:
                ceilings[threads], fig = bf16_ceiling()
                figs.append(Figure(fig.section, f"{fig.name.split(' (')[0]} ({threads} "
                                   f"thread{'s' if threads > 1 else ''})", fig.value, fig.unit,
                                   fig.lo, fig.hi, fig.repeats, fig.detail))
            figs += measure_stage(name, st, seconds, repeats, ceilings[threads], prof)
    finally:
        torch.set_num_threads(default_threads)
    assert all(math.isfinite(f.value) for f in figs)
    return figs


__all__ = ["SMALL_US", "StageStep", "measure", "measure_stage", "profile_split", "stage_steps",
           "step_fn"]
