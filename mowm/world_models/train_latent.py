"""``mowm train-latent-wm``: train the latent world model F with eq. 2 (teacher forcing).

Training reads the clips of the training split (scenes A, B, C) from the token and text
caches; every ``latent_wm.eval_every`` steps and at the end the first ``latent_wm.eval_clips``
clips of the validation split (the unseen scene D) give

* ``val/l1``: eq. 2 with teacher forcing;
* ``val/rollout_l1``: L1 of ``F.predict(s_0)`` (T autoregressive steps) against s_1 .. s_T,
  and per step ``val/rollout_l1_t<i>``;
* ``val/copy_l1``: the do-nothing baseline, s_0 copied for every step;
* ``val/rollout_gain`` = 1 - rollout_l1 / copy_l1 (> 0: F beats copying the last frame).

``<latent_wm.out>/<profile>/`` gets ``model.safetensors``, ``model_config.json`` (with the
encoder hash), ``trainer_state.json`` and ``metrics.json`` (the final validation metrics, a DVC
metrics file); it is built in a temp sibling directory and renamed, so it is complete or absent.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from mowm.config import Params
from mowm.world_models.clip_chunks import clip_chunks, eval_mode

if TYPE_CHECKING:  # torch is imported when a stage runs, not when the CLI is built
    import torch

STAGE = "train_latent_wm"
METRICS_FILE = "metrics.json"  # = mowm.train.stage.METRICS_FILE
EVAL_BATCH = 64


def rollout_error(model: Any, batch: dict[str, torch.Tensor], batch_size: int = EVAL_BATCH
             ) -> dict[str, float]:
    """Teacher-forced eq. 2 L1, rollout L1 (overall and per step) and copy-last L1 over the
    clips of ``batch`` (``states`` [N, T+1, N_s, D], ``text``, ``text_mask``)."""
    import torch

    with torch.no_grad():
        return _rollout_error(model, batch, batch_size)


def _rollout_error(model: Any, batch: dict[str, torch.Tensor], batch_size: int) -> dict[str, float]:
    tf = roll = copy = 0.0
    roll_t: torch.Tensor | None = None
    with eval_mode(model):
        for w, s, text, mask in clip_chunks(batch, "states", batch_size):
            target = s[:, 1:]
            tf += w * float((model(s[:, :-1], text, mask) - target).abs().mean())
            err = (model.predict(s[:, 0], text, mask, steps=target.shape[1]) - target).abs()
            roll += w * float(err.mean())
            step_err = err.mean(dim=(0, 2, 3)) * w
            roll_t = step_err if roll_t is None else roll_t + step_err
            copy += w * float((s[:, :1] - target).abs().mean())
    out = {"l1": tf, "rollout_l1": roll, "copy_l1": copy,
           "rollout_gain": 1.0 - roll / copy if copy > 0 else 0.0}
    assert roll_t is not None
    out.update({f"rollout_l1_t{t + 1}": float(v) for t, v in enumerate(roll_t)})
    return out


def make_loss() -> Callable[[torch.nn.Module, dict[str, torch.Tensor]], Any]:
    """The trainer's loss: eq. 2 with teacher forcing (through the model's forward, so DDP
    sees the call), plus the batch's copy-last L1 for reference."""
    from mowm.world_models.latent import latent_l1

    def loss_fn(model: torch.nn.Module, batch: dict[str, torch.Tensor]) -> Any:
        s = batch["states"]
        loss = latent_l1(model(s[:, :-1], batch["text"], batch["text_mask"]), s[:, 1:])
        copy = (s[:, :1] - s[:, 1:]).abs().mean().detach()
        return loss, {"l1": loss.detach(), "copy_l1": copy}

    return loss_fn


def train_latent_wm(params: Params, *, encoder_hash: str | None, progress: bool = True,
                    track: bool = True) -> dict[str, Any]:
    """Train F on the training split, evaluate on validation, write the model directory.

    ``encoder_hash`` (the frozen encoder's, :func:`mowm.encoders.vjepa.encoder_hash`) is
    checked against the token caches; None skips the check (tests). Returns a summary.
    """

    from mowm.encoders.text import load_text_embeddings
    from mowm.paths import clips_split, model_dir, text_file, tokens_split
    from mowm.train import seed_everything
    from mowm.train.stage import fit_model_dir
    from mowm.world_models.latent import LatentWorldModel
    from mowm.world_models.latent_data import LatentClips, token_stats

    t0 = time.perf_counter()
    cfg = params.latent_wm
    text = load_text_embeddings(text_file(params))
    kw = {"encoder_hash": encoder_hash, "grid": params.tokens.grid}
    train = LatentClips(clips_split(params, "training"), tokens_split(params, "training"), text,
                        **kw)
    val = LatentClips(clips_split(params, "validation"), tokens_split(params, "validation"),
                      text, limit=cfg.eval_clips, **kw)
    if train.T != params.clips.T or val.T != params.clips.T:
        raise ValueError(f"clips.T is {params.clips.T} but the clips hold T={train.T} "
                         "(rerun `mowm preprocess`)")
    if (val.n_tokens, val.dim) != (train.n_tokens, train.dim):
        raise ValueError(f"{val.cache.path}: tokens {val.n_tokens}x{val.dim} differ from the "
                         f"training split's {train.n_tokens}x{train.dim}")
    seed_everything(params.base.seed)
    model = LatentWorldModel(cfg, train.n_tokens, train.dim, text.dim, train.T, text.max_tokens)
    model.set_token_stats(*token_stats(train.cache.tokens))
    n_params = sum(p.numel() for p in model.parameters())
    val_batch = val.batch()
    final = model_dir(cfg, params)
    extra = {"encoder_hash": train.cache.encoder_hash, "grid": train.cache.grid,
             "stage": STAGE, "profile": params.base.profile}
    logged = {"latent_wm": dataclasses.asdict(cfg), "tokens": dataclasses.asdict(params.tokens),
              "clips": dataclasses.asdict(params.clips),
              "model": {**model.config_dict(), "parameters": n_params,
                        "train_clips": len(train), "val_clips": len(val)}}
    result, metrics = fit_model_dir(params, cfg, model, train, make_loss(), final, stage=STAGE,
                                    evaluate=lambda m: rollout_error(m, val_batch), extra=extra,
                                    logged=logged, track=track, progress=progress)
    return {"out": final, "metrics": metrics, "run_id": result.run_id, "parameters": n_params,
            "train_clips": len(train), "val_clips": len(val),
            "seconds": time.perf_counter() - t0}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``train-latent-wm`` subcommand."""
    from mowm.cli import add_stage_parser

    add_stage_parser(subparsers, "train-latent-wm", "train the latent world model F (eq. 2)", run)


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry: tokens checked against the frozen encoder's hash; 0 on success."""
    from mowm.encoders.vjepa import encoder_hash
    from mowm.paths import encoder_dir

    s = train_latent_wm(params, encoder_hash=encoder_hash(encoder_dir(params)),
                        progress=not args.no_progress)
    m = s["metrics"]
    print(f"train-latent-wm: {m['step']} steps, {s['parameters'] / 1e6:.2f}M params, "
          f"{s['train_clips']} train / {s['val_clips']} val clips in {s['seconds']:.0f} s; "
          f"val l1 {m['l1']:.4f}, rollout_l1 {m['rollout_l1']:.4f} vs copy_l1 "
          f"{m['copy_l1']:.4f} (gain {m['rollout_gain']:+.1%}) -> {s['out']}")
    return 0


__all__ = ["METRICS_FILE", "STAGE", "make_loss", "register", "rollout_error", "run",
           "train_latent_wm"]
