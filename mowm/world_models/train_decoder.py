"""``mowm train-latent-decoder``: the visualisation decoder of section 4.3 and its PNG strip.

The decoder (:mod:`mowm.world_models.latent_decoder`) learns frozen tokens -> frame with MSE on
every (token, frame) pair of the training split; ``val/mse`` is measured on up to
``VAL_FRAMES`` evenly spaced frames of the validation split (scene D). Afterwards the trained
latent world model F (``<latent_wm.out>/<profile>``, eq. 2) rolls out T steps from s_0 of the
first ``PRED_CLIPS`` validation clips, and the decoded predictions are compared with the
frames (``pred_mse``) next to the decoded copy of s_0 (``copy_mse``, the do-nothing baseline).

``<latent_decoder.out>/<profile>/`` gets ``model.safetensors``, ``model_config.json``,
``trainer_state.json``, ``metrics.json`` and ``strip.png``: per validation clip (the first
``latent_decoder.strip_clips``) a row of ground-truth frames 0..T, a row of decoded
ground-truth tokens, and a row of decoded F predictions (column 0: decoded s_0, the input).
The directory is built in a temp sibling and renamed (complete or absent); the strip is also
an artifact of the stage's MLflow run.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mowm.config import Params

if TYPE_CHECKING:  # torch is imported when a stage runs, not when the CLI is built
    import torch

STAGE = "train_latent_decoder"
METRICS_FILE = "metrics.json"  # = mowm.train.stage.METRICS_FILE
STRIP_FILE = "strip.png"
VAL_FRAMES = 512  # validation frames of val/mse
PRED_CLIPS = 64  # validation clips of pred_mse / copy_mse
EVAL_BATCH = 64


def decode(decoder: torch.nn.Module, tokens: torch.Tensor) -> torch.Tensor:
    """Decode tokens [..., N_s, D] in eval-mode batches -> images [..., 3, S, S]."""
    import torch

    was = decoder.training
    decoder.eval()
    lead = tokens.shape[:-2]
    flat = tokens.reshape(-1, *tokens.shape[-2:])
    with torch.no_grad():
        out = torch.cat([decoder(flat[i:i + EVAL_BATCH])
                         for i in range(0, len(flat), EVAL_BATCH)])
    decoder.train(was)
    return out.view(*lead, *out.shape[1:])


def strip_image(frames: np.ndarray, decoded: np.ndarray, predicted: np.ndarray,
                captions: list[str], scale: int) -> Any:
    """PIL image: per clip a caption line and rows truth / decoded s / decoded F(s_0), each
    [T+1, 3, H, W] float in [0, 1], frames upscaled ``scale`` times."""
    from PIL import Image, ImageDraw

    n, cols, _, h, w = frames.shape
    th, tw, pad, label, cap = h * scale, w * scale, 2, 96, 14
    rows = ("truth", "decoded s", "decoded F(s_0)")
    height = n * (cap + len(rows) * (th + pad)) + pad
    img = Image.new("RGB", (label + cols * (tw + pad) + pad, height), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    y = pad
    for i in range(n):
        draw.text((pad, y), captions[i][:120], fill=(0, 0, 0))
        y += cap
        for name, block in zip(rows, (frames[i], decoded[i], predicted[i]), strict=True):
            draw.text((pad, y + th // 2 - 6), name, fill=(0, 0, 0))
            for t in range(cols):
                tile = (np.clip(block[t].transpose(1, 2, 0), 0, 1) * 255).round().astype(np.uint8)
                tile = tile.repeat(scale, 0).repeat(scale, 1)
                img.paste(Image.fromarray(tile), (label + pad + t * (tw + pad), y))
            y += th + pad
    return img


def train_latent_decoder(params: Params, *, encoder_hash: str | None, progress: bool = True,
                         track: bool = True) -> dict[str, Any]:
    """Train the decoder, measure it, draw the strip; write the model directory (see module).
    ``encoder_hash`` None skips the token caches' encoder check (tests)."""
    import torch

    from mowm.encoders.text import load_text_embeddings
    from mowm.paths import clips_split, model_dir, text_file, tokens_split
    from mowm.tracking import record_model
    from mowm.train import seed_everything
    from mowm.train.distributed import launch_rank
    from mowm.train.stage import finish_model_dir, fit_stage, stage_dir
    from mowm.world_models.latent import load_latent_wm
    from mowm.world_models.latent_data import (
        LatentClips,
        TokenFrames,
        frames_to_tensor,
        token_stats,
    )
    from mowm.world_models.latent_decoder import LatentDecoder, decoder_mse

    t0 = time.perf_counter()
    cfg = params.latent_decoder
    kw = {"encoder_hash": encoder_hash, "grid": params.tokens.grid}
    train = TokenFrames(clips_split(params, "training"), tokens_split(params, "training"), **kw)
    val = TokenFrames(clips_split(params, "validation"), tokens_split(params, "validation"),
                      **kw)
    size = int(train.frames.shape[1])
    if size != params.clips.image_size:
        raise ValueError(f"{train.path}: frames are {size} px but clips.image_size is "
                         f"{params.clips.image_size} (rerun `mowm preprocess`)")
    wm_dir = model_dir(params.latent_wm, params)
    wm = load_latent_wm(wm_dir)
    if wm.extra.get("encoder_hash") != train.cache.encoder_hash:
        raise ValueError(f"{wm_dir}: the latent world model was trained on tokens of encoder "
                         f"{str(wm.extra.get('encoder_hash'))[:12]}, the token cache is of "
                         f"{train.cache.encoder_hash[:12]} (rerun `mowm train-latent-wm`)")
    seed_everything(params.base.seed)
    decoder = LatentDecoder(train.cache.grid, train.cache.dim, cfg.channels, size)
    decoder.set_token_stats(*token_stats(train.cache.tokens))
    pick = np.unique(np.linspace(0, len(val) - 1, min(VAL_FRAMES, len(val))).astype(np.int64))
    val_tokens = torch.from_numpy(np.asarray(val.cache.tokens[pick], dtype=np.float32))
    val_frames = frames_to_tensor(val.frames[pick])

    def eval_fn(m: torch.nn.Module, step: int) -> dict[str, float]:
        return {"mse": float(decoder_mse(decode(m, val_tokens), val_frames))}

    def loss_fn(m: torch.nn.Module, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return decoder_mse(m(batch["tokens"]), batch["frame"])

    final = model_dir(cfg, params)
    logged = {"latent_decoder": dataclasses.asdict(cfg), "tokens.grid": train.cache.grid,
              "model": {**decoder.config_dict(), "train_frames": len(train),
                        "parameters": sum(p.numel() for p in decoder.parameters())}}
    with stage_dir(final) as tmp:
        result = fit_stage(params, cfg, decoder, train, loss_fn, tmp, stage=STAGE,
                           eval_fn=eval_fn, eval_every=cfg.checkpoint_every, logged=logged,
                           track=track, progress=progress)
        decoder.eval()
        # decoded predictions of F on the unseen scene, against decoded copies of s_0
        clips = LatentClips(clips_split(params, "validation"), tokens_split(params, "validation"),
                            load_text_embeddings(text_file(params)), limit=PRED_CLIPS, **kw)
        b = clips.batch()
        with torch.no_grad():
            pred = wm.predict(b["states"][:, 0], b["text"], b["text_mask"])
        truth = frames_to_tensor(val.frames[clips.rows.reshape(-1)]).view(
            len(clips), clips.T + 1, 3, size, size)
        dec_pred, dec_s0 = decode(decoder, pred), decode(decoder, b["states"][:, :1])
        metrics = {"val_mse": eval_fn(decoder, result.step)["mse"],
                   "pred_mse": float(decoder_mse(dec_pred, truth[:, 1:])),
                   "copy_mse": float(decoder_mse(dec_s0.expand_as(dec_pred), truth[:, 1:])),
                   "step": result.step, "train_loss": result.loss, "pred_clips": len(clips)}
        n = min(cfg.strip_clips, len(clips))
        strip = strip_image(truth[:n].numpy(), decode(decoder, b["states"][:n]).numpy(),
                            torch.cat([dec_s0[:n], dec_pred[:n]], 1).numpy(),
                            [f"scene D clip {i}: {clips.instructions[i]}" for i in range(n)],
                            scale=max(1, min(4, 128 // size)))
        strip.save(tmp / STRIP_FILE)
        main = launch_rank() == 0  # torchrun's other ranks: into a throwaway folder
        if main:
            decoder.save_config(tmp, {"encoder_hash": train.cache.encoder_hash,
                                      "latent_wm": str(wm_dir), "stage": STAGE})
            finish_model_dir(tmp, final, metrics)
    if track and main:
        record_model(result.run_id, STAGE, params.tracking, final,
                     (final / STRIP_FILE, final / METRICS_FILE),
                     {f"final/{k}": v for k, v in metrics.items() if k.endswith("mse")},
                     result.step)
    return {"out": final, "metrics": metrics, "run_id": result.run_id, "strip": final / STRIP_FILE,
            "train_frames": len(train), "seconds": time.perf_counter() - t0}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``train-latent-decoder`` subcommand."""
    from mowm.cli import add_stage_parser

    add_stage_parser(subparsers, "train-latent-decoder",
                     "tokens -> frames decoder (paper 4.3) and the PNG strip", run)


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry: tokens checked against the frozen encoder's hash; 0 on success."""
    from mowm.encoders.vjepa import encoder_hash
    from mowm.paths import encoder_dir

    s = train_latent_decoder(params, encoder_hash=encoder_hash(encoder_dir(params)),
                             progress=not args.no_progress)
    m = s["metrics"]
    print(f"train-latent-decoder: {m['step']} steps on {s['train_frames']} frames in "
          f"{s['seconds']:.0f} s; val mse {m['val_mse']:.4f}; decoded F predictions mse "
          f"{m['pred_mse']:.4f} vs decoded copy-last {m['copy_mse']:.4f} "
          f"({m['pred_clips']} scene D clips) -> {Path(s['strip'])}")
    return 0


__all__ = ["METRICS_FILE", "PRED_CLIPS", "STAGE", "STRIP_FILE", "VAL_FRAMES", "decode",
           "register", "run", "strip_image", "train_latent_decoder"]
