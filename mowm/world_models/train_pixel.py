"""``mowm train-pixel-wm``: fine-tune / train the pixel world model G with eq. 1.

Training reads the clips of the training split (scenes A, B, C) with their instruction tokens
from the text cache. Every ``pixel_wm.eval_every`` steps and at the end, ``pixel_wm.eval_clips``
clips spread over the validation split (the unseen scene D) give

* ``val/onestep_mse``: MSE in [0, 1] pixels of the single-pass prediction of :meth:`features`
  (one UNet pass at ``feature_sigma`` from seeded noise) against the T future frames, and per
  step ``val/onestep_mse_t<i>``;
* ``val/copy_mse``: the do-nothing baseline, x_0 copied for every future frame;
* ``val/onestep_gain`` = 1 - onestep_mse / copy_mse (> 0: G beats copying the first frame);
* ``val/loss``: eq. 1 on those clips (seeded).

``<pixel_wm.out>/<profile>/`` gets ``model.safetensors``, ``model_config.json``,
``trainer_state.json`` and ``metrics.json`` (the final validation metrics, a DVC metrics file);
it is built in a temp sibling directory and renamed, so it is complete or absent. Checkpoints
(and resume) live in ``checkpoints/train_pixel_wm/<profile>``; they resume only a run of the same
:func:`model_spec` (the trainer's fingerprint), others are moved aside.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable
from typing import Any

import torch

from mowm.config import Params
from mowm.world_models.clip_chunks import clip_chunks, eval_mode

STAGE = "train_pixel_wm"
METRICS_FILE = "metrics.json"  # = mowm.train.stage.METRICS_FILE
EVAL_BATCH = 32
EVAL_SEED = 1234
#: pixel_wm keys that may change between a killed run and its resume (the trainer's own
#: optimisation keys are checked by the trainer)
RESUME_FREE = ("out", "eval_every", "eval_clips", "strip_clips", "sample_clips", "viz_out",
               "sample_steps", "feature_sigma", "feature_blocks", "sigma_min", "sigma_max",
               "noise_aug_strength", "checkpoint_every", "log_every", "num_workers", "steps",
               "batch_size", "lr", "final_lr", "warmup", "weight_decay", "final_weight_decay",
               "grad_clip")


@torch.no_grad()
def one_step_error(model: Any, batch: dict[str, torch.Tensor], batch_size: int = EVAL_BATCH,
             seed: int = EVAL_SEED) -> dict[str, float]:
    """One-step MSE (overall and per future step), copy-first MSE and eq. 1 loss over the clips
    of ``batch`` (``frames`` [N, T+1, 3, H, W], ``text``, ``text_mask``), seeded noise."""
    gen = torch.Generator().manual_seed(seed)
    one = copy = loss = 0.0
    per_t: torch.Tensor | None = None
    with eval_mode(model):
        for w, f, text, mask in clip_chunks(batch, "frames", batch_size):
            pred = model.predict_one_step(f[:, 0], text, mask, gen)
            err = (pred - f[:, 1:]) ** 2
            one += w * float(err.mean())
            t_err = err.mean(dim=(0, 2, 3, 4)) * w
            per_t = t_err if per_t is None else per_t + t_err
            copy += w * float(((f[:, :1] - f[:, 1:]) ** 2).mean())
            loss += w * float(model(f, text, mask, gen))
    assert per_t is not None
    out = {"onestep_mse": one, "copy_mse": copy, "loss": loss,
           "onestep_gain": 1.0 - one / copy if copy > 0 else 0.0}
    out.update({f"onestep_mse_t{t + 1}": float(v) for t, v in enumerate(per_t)})
    return out


def model_spec(model: Any) -> dict[str, Any]:
    """What a resumed run must share: the model config with the params section flattened,
    minus the keys that only steer evaluation, sampling and logging."""
    cfg = model.config_dict()
    section = {f"pixel_wm.{k}": v for k, v in cfg.pop("pixel_wm").items() if k not in RESUME_FREE}
    cfg.pop("c_low", None)
    cfg.pop("grid", None)
    for k in ("unet", "vae"):  # diffusers' own bookkeeping keys (_diffusers_version, ...)
        if cfg.get(k):
            cfg[k] = {n: v for n, v in cfg[k].items() if not n.startswith("_")}
    return {**cfg, **section}


def make_loss() -> Callable[[torch.nn.Module, dict[str, torch.Tensor]], Any]:
    """The trainer's loss: eq. 1 through the model's forward (so DDP sees the call)."""

    def loss_fn(model: torch.nn.Module, batch: dict[str, torch.Tensor]) -> Any:
        return model(batch["frames"], batch["text"], batch["text_mask"])

    return loss_fn


def train_pixel_wm(params: Params, *, progress: bool = True, track: bool = True
                   ) -> dict[str, Any]:
    """Train G on the training split, evaluate on validation, write the model directory."""
    from mowm.encoders.text import load_text_embeddings
    from mowm.paths import clips_split, model_dir, text_file
    from mowm.train import seed_everything
    from mowm.train.stage import fit_model_dir
    from mowm.world_models.pixel import PixelWorldModel
    from mowm.world_models.pixel_data import PixelClips

    t0 = time.perf_counter()
    cfg = params.pixel_wm
    text = load_text_embeddings(text_file(params))
    train = PixelClips(clips_split(params, "training"), text)
    val = PixelClips(clips_split(params, "validation"), text, limit=cfg.eval_clips)
    if train.T != params.clips.T or val.T != params.clips.T:
        raise ValueError(f"clips.T is {params.clips.T} but the clips hold T={train.T} "
                         "(rerun `mowm preprocess`)")
    grid = params.tokens.grid or train.image_size // cfg.latent_factor
    seed_everything(params.base.seed)
    model = PixelWorldModel.build(cfg, text_dim=text.dim, T=train.T, image_size=train.image_size,
                                  grid=grid)
    n_params = sum(p.numel() for p in model.parameters() if p.requires_grad)
    val_batch = val.batch()
    final = model_dir(cfg, params)
    extra = {"stage": STAGE, "profile": params.base.profile, "text_encoder": text.encoder}
    logged = {"pixel_wm": dataclasses.asdict(cfg), "clips": dataclasses.asdict(params.clips),
              "model": {"parameters": n_params, "c_low": model.c_low, "grid": grid,
                        "latent": model.codec.kind, "train_clips": len(train),
                        "val_clips": len(val)}}
    result, metrics = fit_model_dir(params, cfg, model, train, make_loss(), final, stage=STAGE,
                                    evaluate=lambda m: one_step_error(m, val_batch), extra=extra,
                                    logged=logged, identity=model_spec(model), track=track,
                                    progress=progress)
    return {"out": final, "metrics": metrics, "run_id": result.run_id, "parameters": n_params,
            "train_clips": len(train), "val_clips": len(val), "c_low": model.c_low,
            "seconds": time.perf_counter() - t0}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``train-pixel-wm`` subcommand."""
    from mowm.cli import add_stage_parser

    add_stage_parser(subparsers, "train-pixel-wm", "train the pixel world model G (eq. 1)", run)


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry; 0 on success."""
    s = train_pixel_wm(params, progress=not args.no_progress)
    m = s["metrics"]
    print(f"train-pixel-wm: {m['step']} steps, {s['parameters'] / 1e6:.2f}M params, "
          f"{s['train_clips']} train / {s['val_clips']} val clips in {s['seconds']:.0f} s; "
          f"val onestep_mse {m['onestep_mse']:.5f} vs copy_mse {m['copy_mse']:.5f} "
          f"(gain {m['onestep_gain']:+.1%}); features C_low {s['c_low']} -> {s['out']}")
    return 0


__all__ = ["METRICS_FILE", "RESUME_FREE", "STAGE",
           "make_loss", "model_spec", "one_step_error", "register", "run", "train_pixel_wm"]
