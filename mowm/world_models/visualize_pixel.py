"""``mowm visualize-pixel-wm``: PNG strips and sampled metrics of the trained pixel WM G.

From the model in ``<pixel_wm.out>/<profile>`` and clips spread over the validation split (the
unseen scene D):

* ``clip_<k>.png`` (the first ``pixel_wm.strip_clips`` clips): the instruction, then rows
  ground truth x_0 .. x_T, the one-step prediction of :meth:`features` (one UNet pass) and a
  multi-step sample (SVD's Euler sampler, ``pixel_wm.sample_steps`` passes); column 0 of each
  prediction row is the conditioning frame x_0;
* ``metrics.json``: over ``pixel_wm.sample_clips`` clips, ``onestep_mse``, ``sampled_mse`` and
  ``copy_mse`` (x_0 copied; MSE in [0, 1] pixels against x_1 .. x_T) with the gains
  ``1 - mse / copy_mse`` and the seconds of each.

Output: ``<pixel_wm.viz_out>/<profile>/`` (temp sibling, renamed: complete or absent); the PNGs
and metrics are artifacts of the stage's MLflow run.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
import torch

from mowm.config import Params
from mowm.paths import pixel_viz_dir

STAGE = "visualize_pixel_wm"
METRICS_FILE = "metrics.json"
SEED = 4321


def strip_image(rows: dict[str, np.ndarray], caption: str, scale: int) -> Any:
    """PIL image: ``caption`` then one labelled row per entry of ``rows`` ([cols, 3, H, W]
    float in [0, 1]), tiles upscaled ``scale`` times (nearest)."""
    from PIL import Image, ImageDraw

    cols, _, h, w = next(iter(rows.values())).shape
    th, tw, pad, label, cap = h * scale, w * scale, 2, 84, 14
    img = Image.new("RGB", (label + cols * (tw + pad) + pad, cap + len(rows) * (th + pad) + pad),
                    (255, 255, 255))
    draw = ImageDraw.Draw(img)
    draw.text((pad, pad), caption[:120], fill=(0, 0, 0))
    y = cap + pad
    for name, block in rows.items():
        draw.text((pad, y + th // 2 - 6), name, fill=(0, 0, 0))
        for t in range(cols):
            tile = (np.clip(block[t].transpose(1, 2, 0), 0, 1) * 255).round().astype(np.uint8)
            img.paste(Image.fromarray(tile.repeat(scale, 0).repeat(scale, 1)),
                      (label + pad + t * (tw + pad), y))
        y += th + pad
    return img


def _mse(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(((a - b) ** 2).mean())


def visualize_pixel_wm(params: Params, *, track: bool = True, progress: bool = True
                       ) -> dict[str, Any]:
    """Strips and metrics of G on the validation split (see the module); returns a summary."""
    from tqdm import tqdm

    from mowm.encoders.text import load_text_embeddings
    from mowm.io import atomic_dir, write_json_atomic
    from mowm.paths import clips_split, model_dir, text_file
    from mowm.tracking import Tracker
    from mowm.train.precision import precision, stage_precision
    from mowm.world_models.pixel import load_pixel_wm
    from mowm.world_models.pixel_data import PixelClips

    t0 = time.perf_counter()
    cfg = params.pixel_wm
    model = load_pixel_wm(model_dir(cfg, params))
    n = max(cfg.sample_clips, cfg.strip_clips)
    clips = PixelClips(clips_split(params, "validation"), load_text_embeddings(text_file(params)),
                       limit=n)
    b = clips.batch()
    frames, fut = b["frames"], b["frames"][:, 1:]
    gen = torch.Generator().manual_seed(SEED)
    kind = stage_precision(params.base, cfg)  # as G trained
    t1 = time.perf_counter()
    with precision(kind):
        one = torch.cat([model.predict_one_step(frames[i:i + 16, 0], b["text"][i:i + 16],
                                                b["text_mask"][i:i + 16], gen)
                         for i in range(0, len(frames), 16)]).float()
        t2 = time.perf_counter()
        starts = tqdm(range(0, len(frames), 16), desc=f"{STAGE} sample", unit="batch",
                      disable=not progress, leave=False)
        sampled = torch.cat([model.sample(frames[i:i + 16, 0], b["text"][i:i + 16],
                                          b["text_mask"][i:i + 16], generator=gen)
                             for i in starts]).float()
    t3 = time.perf_counter()
    copy = _mse(frames[:, :1].expand_as(fut), fut)
    m1, ms = _mse(one, fut), _mse(sampled, fut)
    metrics = {"clips": len(frames), "onestep_mse": m1, "sampled_mse": ms, "copy_mse": copy,
               "onestep_gain": 1 - m1 / copy if copy > 0 else 0.0,
               "sampled_gain": 1 - ms / copy if copy > 0 else 0.0,
               "sample_steps": cfg.sample_steps, "onestep_seconds": t2 - t1,
               "sampled_seconds": t3 - t2}
    out = pixel_viz_dir(params)
    scale = max(1, min(4, 128 // clips.image_size))
    with atomic_dir(out, overwrite=True) as tmp:
        for k in range(min(cfg.strip_clips, len(frames))):
            x0 = frames[k, :1]
            rows = {"truth": frames[k].numpy(),
                    "one-step": torch.cat([x0, one[k]]).numpy(),
                    f"sampled ({cfg.sample_steps})": torch.cat([x0, sampled[k]]).numpy()}
            strip_image(rows, f"scene D clip {int(clips.pick[k])}: {clips.instructions[k]}",
                        scale).save(tmp / f"clip_{k:02d}.png")
        write_json_atomic(tmp / METRICS_FILE, metrics)
    pngs = sorted(out.glob("clip_*.png"))
    if track:
        tracker = Tracker(STAGE, uri=params.tracking.uri, experiment=params.tracking.experiment)
        tracker.log_params({"pixel_wm": {"sample_steps": cfg.sample_steps,
                                         "feature_sigma": cfg.feature_sigma},
                            "model": str(model_dir(cfg, params))})
        tracker.log_metrics({k: v for k, v in metrics.items() if "mse" in k or "gain" in k}, 0)
        for f in [*pngs, out / METRICS_FILE]:
            tracker.log_artifact(f)
        tracker.finish()
    return {"out": out, "metrics": metrics, "pngs": pngs, "seconds": time.perf_counter() - t0}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``visualize-pixel-wm`` subcommand."""
    from mowm.cli import add_stage_parser

    add_stage_parser(subparsers, "visualize-pixel-wm",
                     "PNG strips and one-step / sampled error of the pixel WM", run)


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry; 0 on success."""
    s = visualize_pixel_wm(params, progress=not args.no_progress)
    m = s["metrics"]
    print(f"visualize-pixel-wm: {m['clips']} scene D clips; one-step mse {m['onestep_mse']:.5f} "
          f"({m['onestep_seconds']:.1f} s), sampled mse {m['sampled_mse']:.5f} "
          f"({m['sample_steps']} steps, {m['sampled_seconds']:.1f} s) vs copy "
          f"{m['copy_mse']:.5f}; {len(s['pngs'])} strips in {s['seconds']:.0f} s -> {s['out']}")
    return 0


__all__ = ["METRICS_FILE", "STAGE", "register", "run", "strip_image", "visualize_pixel_wm"]
