"""``mowm bench pixel``: cost of the pixel world model G (eq. 1) and of its features (eq. 3).

Figures (each timed here, on this machine, with the sizes of ``params``; the weights are the
profile's trained model if it exists, else a random init: the cost is the same):

* ``ceiling``: the bf16 matmul ceiling measured in this run (:mod:`mowm.bench.peak`);
* ``train``: seconds per training step (eq. 1: forward, backward, AdamW) on a batch of
  ``pixel_wm.batch_size`` clips of T+1 frames in the stage's precision (``pixel_wm.precision``,
  else ``base.precision``), its FLOPs (``torch.utils.flop_counter``), the achieved GFLOP/s as a
  fraction of the ceiling, and the estimated ``train-pixel-wm`` time; ``train, fp32`` /
  ``train, bf16``: the step in each precision;
* ``control step``: in ``features.precision``, seconds of one ``features()`` call (ONE UNet
  pass, eq. 3) for one frame
  and instruction, what a control step of the policy costs, against a full multi-step video
  sample (``pixel_wm.sample_steps`` passes of SVD's Euler sampler) and their ratio, the reason
  the policy reads single-pass features;
* ``memory``: peak resident set size of the process after each part (``ru_maxrss``).
"""

from __future__ import annotations

import argparse
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from mowm.bench.core import Figure, benchmark
from mowm.config import Params


@dataclass(frozen=True)
class Settings:
    repeats: int  # timed calls of each figure (the median is reported)
    train_repeats: int

    @classmethod
    def of(cls, quick: bool) -> Settings:
        return cls(repeats=2, train_repeats=2) if quick else cls(repeats=5, train_repeats=4)


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (MiB; Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def timed(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> list[float]:
    """Seconds of each of ``repeats`` calls of ``fn`` after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _figure(section: str, name: str, secs: list[float], unit: str = "s", **detail: Any
            ) -> Figure:
    s = sorted(secs)
    return Figure(section, name, s[len(s) // 2], unit, s[0], s[-1], len(s), dict(detail))


def _model(params: Params) -> tuple[Any, str]:
    from mowm.paths import model_dir
    from mowm.world_models.pixel import CONFIG_FILE, PixelWorldModel, load_pixel_wm

    d = model_dir(params.pixel_wm, params)
    if (d / CONFIG_FILE).is_file():
        return load_pixel_wm(d), str(d)
    torch.manual_seed(0)
    grid = params.tokens.grid or params.clips.image_size // params.pixel_wm.latent_factor
    model = PixelWorldModel.build(params.pixel_wm, text_dim=384, T=params.clips.T,
                                  image_size=params.clips.image_size, grid=grid)
    return model, "random init (no trained pixel WM yet)"


def control_figures(model: Any, frames: torch.Tensor, text: torch.Tensor, mask: torch.Tensor,
                    cfg: Any, st: Settings) -> list[Figure]:
    """features() for one frame and a batch, against a multi-step sample (eval mode)."""
    figs: list[Figure] = []
    model.eval()
    f1, t1, m1 = frames[:1, 0], text[:1], mask[:1]
    feats = timed(lambda: model.features(f1, t1, m1, torch.Generator().manual_seed(0)),
                  st.repeats)
    phi = model.features(f1, t1, m1)
    figs.append(_figure("control step", "features(): one UNet pass, 1 frame", feats,
                        shape=list(phi.shape), c_low=model.c_low,
                        feature_sigma=cfg.feature_sigma))
    figs.append(Figure("memory", "peak RSS after features()", peak_rss_mb(), "MiB"))
    samp = timed(lambda: model.sample(f1, t1, m1, generator=torch.Generator().manual_seed(0)),
                 max(1, st.repeats // 2))
    figs.append(_figure("control step", f"sample(): {cfg.sample_steps}-step video, 1 frame",
                        samp))
    ratio = sorted(samp)[len(samp) // 2] / sorted(feats)[len(feats) // 2]
    figs.append(Figure("control step", "sample() / features()", ratio, "x"))
    fb = timed(lambda: model.features(frames[:, 0], text, mask), st.repeats)
    figs.append(_figure("control step", f"features(), batch of {len(frames)} frames", fb))
    figs.append(Figure("memory", "peak RSS after sample()", peak_rss_mb(), "MiB"))
    return figs


def measure_all(params: Params, st: Settings, ceiling: float) -> list[Figure]:
    from torch.utils.flop_counter import FlopCounterMode

    from mowm.train.precision import PRECISIONS, precision, stage_precision

    cfg, clips = params.pixel_wm, params.clips
    model, src = _model(params)
    size, T, bs, n_c = clips.image_size, clips.T, cfg.batch_size, params.text.max_tokens
    g = torch.Generator().manual_seed(0)
    frames = torch.rand(bs, T + 1, 3, size, size, generator=g)
    text, mask = torch.randn(bs, n_c, 384, generator=g), torch.ones(bs, n_c, dtype=torch.bool)
    text_dim = model.text_dim
    text = text[..., :text_dim] if text_dim <= 384 else torch.randn(bs, n_c, text_dim)
    n_params = sum(p.numel() for p in model.unet.parameters())
    detail = {"unet_params_M": round(n_params / 1e6, 3), "batch": bs, "T": T,
              "latent": f"{model.codec.kind} {model.codec.channels}x{size // model.codec.factor}"
                        f"^2", "weights": src, "threads": torch.get_num_threads()}
    figs: list[Figure] = []

    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr)

    own, feats_kind = stage_precision(params.base, cfg), stage_precision(params.base,
                                                                         params.features)

    def step(kind: str = own) -> None:
        with precision(kind):
            loss = model(frames, text, mask)
        loss.backward()
        opt.step()
        opt.zero_grad(set_to_none=True)

    with FlopCounterMode(display=False) as counter:
        step()
    flops = counter.get_total_flops()
    secs = timed(step, st.train_repeats, warmup=0)
    med = sorted(secs)[len(secs) // 2]
    figs.append(_figure("train", f"training step ({bs} clips x {T} frames)", secs, "s/step",
                        precision=own, **detail))
    figs.append(Figure("train", "FLOPs per step (fwd+bwd)", flops / 1e9, "GFLOP"))
    figs.append(Figure("train", "achieved", flops / med / 1e9, "GFLOP/s"))
    figs.append(Figure("train", "achieved / bf16 ceiling", 100 * flops / med / 1e9 / ceiling,
                       "%"))
    meds = {}
    for kind in PRECISIONS:
        ks = timed(lambda k=kind: step(k), st.train_repeats)
        meds[kind] = sorted(ks)[len(ks) // 2]
        figs.append(_figure(f"train, {kind}", "training step", ks, "s/step"))
        figs.append(Figure(f"train, {kind}", "achieved / bf16 ceiling",
                           100 * flops / meds[kind] / 1e9 / ceiling, "%"))
    figs.append(Figure("train", "bf16 speed-up over fp32", meds["fp32"] / meds["bf16"], "x"))
    figs.append(Figure("train", f"estimated train-pixel-wm time ({cfg.steps} steps)",
                       cfg.steps * med, "s"))
    figs.append(Figure("memory", "peak RSS after training steps", peak_rss_mb(), "MiB"))

    with precision(feats_kind):
        figs += control_figures(model, frames, text, mask, cfg, st)
    return figs


@benchmark("pixel", "pixel world model: training step, features() vs multi-step sampling, RSS")
def measure(args: argparse.Namespace, params: Params) -> list[Figure]:
    """All figures of ``mowm bench pixel``."""
    from mowm.bench.peak import bf16_ceiling

    ceiling, fig = bf16_ceiling()
    return [fig, *measure_all(params, Settings.of(bool(getattr(args, "quick", False))), ceiling)]


__all__ = ["Settings", "measure", "measure_all", "peak_rss_mb", "timed"]
