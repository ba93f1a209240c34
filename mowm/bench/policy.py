"""``mowm bench policy``: latency of the MoWM planner per chunk and per control step.

For every variant of ``policy.variants``, one planning call (batch 1, what a rollout does) is
split into its parts, each timed on its own: ``pixel features`` (one UNet pass of G, eq. 3),
``latent rollout`` (E on the frame, then F's T-step rollout, eq. 2), ``fusion`` (eq. 4-6 or
the variant's own) and ``denoising`` (the head's DDIM sampling, eq. 7). A variant pays only
for the world models it reads. Per control step = per chunk / ``policy.execute_steps``. The
last figures give each variant's step relative to ``pixel_only`` (VPP's cost), then (``--batch``
B, default 8) a whole planning call for one env and for B envs at once, per env: what
``eval.batch``'s lockstep rollouts buy (:mod:`mowm.eval.lockstep`). Each part runs
in the precision the planner runs it in (world models: ``features.precision``; fusion and
head: ``policy.precision``; else ``base.precision``), and each variant's chunk gives its FLOPs
(``FlopCounterMode``) and the achieved GFLOP/s as a fraction of the bf16 ceiling measured in
this run (:func:`mowm.bench.peak.bf16_ceiling`).

Models have the profile's shapes; their weights are random (latency does not depend on them),
so the benchmark runs before anything is trained.
"""

from __future__ import annotations

import argparse
from typing import Any

import torch

from mowm.bench.core import Figure, benchmark, measure_rate
from mowm.config import Params
from mowm.data.formats import CALVIN_LAYOUT, FrameLayout

TEXT_DIM = 384


def _models(params: Params) -> dict[str, Any]:
    from transformers import VJEPA2Model

    from mowm.encoders.vjepa import build_config
    from mowm.world_models.latent import LatentWorldModel
    from mowm.world_models.pixel import PixelWorldModel

    torch.manual_seed(0)
    c = params.clips
    enc = VJEPA2Model(build_config(params.encoder, c.image_size)).eval()
    n_s = (params.tokens.grid or c.image_size // params.encoder.patch_size) ** 2
    latent = LatentWorldModel(params.latent_wm, n_s, params.encoder.hidden_size, TEXT_DIM, c.T,
                              params.text.max_tokens).eval()
    pixel = PixelWorldModel.build(params.pixel_wm, text_dim=TEXT_DIM, T=c.T,
                                  image_size=c.image_size, grid=params.tokens.grid or 1).eval()
    return {"encoder": enc, "latent": latent, "pixel": pixel, "n_s": n_s}


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--batch", type=int, default=8,
                   help="also time a whole planning call for this many envs at once, per env "
                        "(eval.batch's lockstep rollouts; 1: skip)")


@benchmark("policy", "planner latency per variant: pixel features, latent rollout, fusion, "
                     "denoising; batched planning per env", _add_arguments)
def measure(args: argparse.Namespace, params: Params) -> list[Figure]:
    """All figures of ``mowm bench policy``."""
    figs, _ = planner_figures(args, params)
    batch = int(getattr(args, "batch", 8))
    if batch > 1:
        figs += batched_figures(args, params, batch)
    return figs


def batched_figures(args: argparse.Namespace, params: Params, batch: int) -> list[Figure]:
    """A whole planning call (the world models a variant reads, fusion and denoising) for one
    env and for ``batch`` envs at once, per env: what ``eval.batch`` buys a rollout's planner
    (:mod:`mowm.eval.lockstep`)."""
    from mowm.encoders.vjepa import encode_frames
    from mowm.policy import Policy
    from mowm.train.precision import precision, stage_precision

    wm_kind = stage_precision(params.base, params.features)
    pol_kind = stage_precision(params.base, params.policy)
    quick = bool(getattr(args, "quick", False))
    seconds, repeats = (0.5, 2) if quick else (2.0, 3)
    m = _models(params)
    c, cfg = params.clips, params.policy
    figs: list[Figure] = []
    policies: dict[str, Any] = {}
    for b in (1, batch):
        frame = torch.rand(b, 3, c.image_size, c.image_size)
        text = torch.randn(b, params.text.max_tokens, TEXT_DIM)
        mask = torch.ones(b, params.text.max_tokens, dtype=torch.bool)

        def world_models(streams: tuple[str, ...], frame=frame, text=text, mask=mask
                         ) -> dict[str, torch.Tensor]:
            out = {}
            with precision(wm_kind):
                if "phi_pixel" in streams:
                    out["phi_pixel"] = m["pixel"].features(
                        frame, text, mask, torch.Generator().manual_seed(0), shared_noise=True)
                if "phi_latent" in streams:
                    out["phi_latent"] = m["latent"].predict(
                        encode_frames(m["encoder"], frame, params.tokens.grid), text, mask)
            return out

        with torch.no_grad():
            feats = world_models(("phi_pixel", "phi_latent"))
            for variant in cfg.variants:
                if variant not in policies:
                    pol = Policy(cfg, variant, c_low=feats["phi_pixel"].shape[-1],
                                 c_latent=feats["phi_latent"].shape[-1], d_text=TEXT_DIM,
                                 n_tokens=m["n_s"], image_size=c.image_size, T=c.T,
                                 chunk=c.chunk_len).eval()
                    pol.fit_statistics(torch.randn(64, 7), torch.randn(64, 15),
                                       torch.randn(64, 24), torch.randn(64, 6))
                    policies[variant] = pol
                pol = policies[variant]
                streams = tuple(s for s in ("phi_pixel", "phi_latent") if s in pol.needs())
                base = {"frame": frame, "text_pooled": torch.randn(b, TEXT_DIM),
                        "robot_obs": torch.randn(b, 15), "scene_obs": torch.randn(b, 24),
                        "target_obs": torch.randn(b, 6)}
                gens = [torch.Generator().manual_seed(i) for i in range(b)]

                def plan(p=pol, st=streams, base=base, gens=gens) -> torch.Tensor:
                    batch_in = {**base, **world_models(st)}
                    with precision(pol_kind):
                        return p.sample(batch_in, generator=gens if len(gens) > 1 else gens[0])

                r = measure_rate(plan, seconds, repeats)
                ms = 1e3 / r.median
                figs.append(Figure(f"batched ({variant})", f"planning call, {b} env(s), per env",
                                   ms / b, "ms", 1e3 / max(r.rates) / b, 1e3 / min(r.rates) / b,
                                   repeats))
    for variant in policies:
        one, many = (f for f in figs if f.section == f"batched ({variant})")
        figs.append(Figure(f"batched ({variant})", f"speed-up per env at batch {batch}",
                           one.value / many.value, "x"))
    return figs


def planner_figures(args: argparse.Namespace, params: Params,
                    layout: FrameLayout = CALVIN_LAYOUT) -> tuple[list[Figure], dict[str, float]]:
    """The figures of one planning call per variant for clips of ``layout`` (CALVIN's 7-d
    actions, or AgileX's 14 joints: :mod:`mowm.bench.agilex`), and each variant's ms per
    chunk."""
    from mowm.bench.peak import bf16_ceiling, count_flops
    from mowm.encoders.vjepa import encode_frames
    from mowm.policy import Policy
    from mowm.policy.features import STREAMS
    from mowm.train.precision import precision, stage_precision

    wm_kind = stage_precision(params.base, params.features)
    pol_kind = stage_precision(params.base, params.policy)
    ceiling, ceiling_fig = bf16_ceiling()
    quick = bool(getattr(args, "quick", False))
    seconds, repeats = (0.5, 2) if quick else (2.0, 3)
    m = _models(params)
    c, cfg = params.clips, params.policy
    frame = torch.rand(1, 3, c.image_size, c.image_size)
    text = torch.randn(1, params.text.max_tokens, TEXT_DIM)
    mask = torch.ones(1, params.text.max_tokens, dtype=torch.bool)
    with torch.no_grad():
        feats = {"phi_pixel": m["pixel"].features(frame, text, mask,
                                                  torch.Generator().manual_seed(0)),
                 "phi_latent": m["latent"].predict(encode_frames(m["encoder"], frame,
                                                                 params.tokens.grid), text, mask)}
    def in_kind(fn: Any, kind: str) -> Any:
        def call() -> Any:
            with precision(kind):
                return fn()
        return call

    parts = {
        "phi_pixel": in_kind(lambda: m["pixel"].features(frame, text, mask,
                                                         torch.Generator().manual_seed(0)),
                             wm_kind),
        "phi_latent": in_kind(lambda: m["latent"].predict(
            encode_frames(m["encoder"], frame, params.tokens.grid), text, mask), wm_kind),
    }
    names = {"phi_pixel": "pixel features", "phi_latent": "latent rollout"}
    part_ms: dict[str, float] = {}
    part_flops: dict[str, int] = {}
    figs: list[Figure] = [ceiling_fig]
    with torch.no_grad():
        for s in STREAMS:
            part_flops[s] = count_flops(parts[s])
            r = measure_rate(parts[s], seconds, repeats)
            part_ms[s] = 1e3 / r.median
            figs.append(Figure("world models", f"{names[s]} per chunk", part_ms[s], "ms",
                               1e3 / max(r.rates), 1e3 / min(r.rates), repeats))
        step_ms: dict[str, float] = {}
        chunk_of: dict[str, float] = {}
        a_dim, s_dim, sc_dim = layout.action_dim, layout.robot_obs, max(layout.scene_obs, 1)
        from mowm.policy.fusion import FUSIONS

        for variant in cfg.variants:
            if FUSIONS.get(variant).needs_scene and not layout.scene_obs:
                continue  # `state` reads a scene state these clips lack
            pol = Policy(cfg, variant, c_low=feats["phi_pixel"].shape[-1],
                         c_latent=feats["phi_latent"].shape[-1], d_text=TEXT_DIM,
                         n_tokens=m["n_s"], image_size=c.image_size, T=c.T,
                         chunk=c.chunk_len, action_dim=a_dim, state_dim=s_dim).eval()
            pol.fit_statistics(torch.randn(64, a_dim), torch.randn(64, s_dim),
                               torch.randn(64, sc_dim), torch.randn(64, 6))
            batch = {**feats, "frame": frame, "text_pooled": torch.randn(1, TEXT_DIM),
                     "robot_obs": torch.randn(1, s_dim), "scene_obs": torch.randn(1, sc_dim),
                     "target_obs": torch.randn(1, 6)}
            inputs = {k: batch[k] for k in pol.fusion.needs()}
            with precision(pol_kind):
                cond = pol.condition(batch)
            fuse = in_kind(lambda p=pol, i=inputs: p.fusion(**i), pol_kind)
            denoise = in_kind(lambda p=pol, cd=cond: p.head.sample(cd), pol_kind)
            r_f = measure_rate(fuse, seconds, repeats)
            r_d = measure_rate(denoise, seconds, repeats)
            wm_ms = sum(part_ms[s] for s in STREAMS if s in pol.needs())
            chunk_ms = wm_ms + 1e3 / r_f.median + 1e3 / r_d.median
            flops = (sum(part_flops[s] for s in STREAMS if s in pol.needs())
                     + count_flops(fuse) + count_flops(denoise))
            achieved = flops / (chunk_ms / 1e3) / 1e9
            step_ms[variant] = chunk_ms / cfg.execute_steps
            chunk_of[variant] = chunk_ms
            figs += [Figure(variant, "world models (the streams it reads)", wm_ms, "ms"),
                     Figure(variant, "fusion", 1e3 / r_f.median, "ms"),
                     Figure(variant, f"denoising ({cfg.diffusion_steps_sample} "
                                     f"{cfg.sampler} steps)", 1e3 / r_d.median, "ms"),
                     Figure(variant, "per chunk", chunk_ms, "ms",
                            detail={"world_models": wm_kind, "policy": pol_kind}),
                     Figure(variant, "FLOPs per chunk", flops / 1e9, "GFLOP"),
                     Figure(variant, "achieved / bf16 ceiling", 100 * achieved / ceiling, "%",
                            detail={"gflops": round(achieved, 2)}),
                     Figure(variant, f"per control step (chunk / {cfg.execute_steps})",
                            step_ms[variant], "ms")]
    if "pixel_only" in step_ms:
        for variant, ms in step_ms.items():
            figs.append(Figure("relative", f"{variant} step / pixel_only step",
                               ms / step_ms["pixel_only"], "x"))
    return figs, chunk_of


__all__ = ["batched_figures", "measure", "planner_figures"]
