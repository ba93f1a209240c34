"""``mowm pretrain-encoder``: JEPA pre-training of the small V-JEPA 2 (default / smoke only).

Trains :class:`~mowm.encoders.jepa.JEPA` with the shared trainer on the stills of the training
split's frame store (``<clips>/training/frames.npy``); ``val/loss`` is the JEPA loss on
validation-split frames with fixed masks. Then it writes ``<model_dir>/`` (=
``<pretrain_encoder.out>/<profile>/``):

* ``encoder/``: a ``VJEPA2Model`` ``save_pretrained`` dir holding the EMA target encoder (as
  V-JEPA releases and evaluates its encoders) and the predictor, what ``cache_tokens`` loads;
* ``probe.json``: held-out R^2 of a linear probe from the frozen pooled tokens to ``scene_obs``
  (:mod:`mowm.encoders.probe`) for the pre-trained encoder (``pretrained``) and for randomly
  initialised ones of the same config: ``random`` is the pre-training's own seed-``base.seed``
  initialisation, ``random_seeds`` the ``probe_random_seeds`` inits of seeds ``base.seed + i``
  (R^2 of each, mean and std), since one draw is a noisy baseline (on the default profile the
  spread over 10 inits is 0.407 to 0.422). Logged to the stage's MLflow run as
  ``probe/r2_pretrained``, ``probe/r2_random``, ``probe/r2_random_mean``,
  ``probe/r2_random_std`` and ``probe/r2_gain`` (pre-trained minus the random mean);
* the trainer's ``model.safetensors`` (the whole JEPA module) and ``trainer_state.json``.

Everything is written into a temp sibling directory renamed into place at the end, so a failure
leaves no partial ``<model_dir>``; checkpoints (``checkpoints/pretrain_encoder/<profile>``)
survive a kill and the next run resumes. With ``encoder.pretrained`` set (the paper profile's
frozen ViT-g) there is nothing to pre-train and the stage refuses.

A thin CLI module: building the parser of ``mowm`` does not import torch.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

from mowm.config import Params

STAGE = "pretrain_encoder"
ENCODER_DIR = "encoder"
PROBE_FILE = "probe.json"
EVAL_FRAMES = 128  # validation frames of val/loss


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``pretrain-encoder`` subcommand."""
    from mowm.cli import add_stage_parser

    add_stage_parser(subparsers, "pretrain-encoder",
                     "JEPA pre-training of the small V-JEPA 2 encoder + probe", run)


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry: pre-train, probe, print the summary; 0 on success."""
    summary = pretrain_encoder(params, progress=not args.no_progress)
    probe = summary["probe"]
    pre, rnd, many = probe["pretrained"]["r2"], probe["random"]["r2"], probe["random_seeds"]
    print(f"pretrain-encoder: {summary['steps']} steps, final loss {summary['loss']:.4f}; "
          f"probe R^2 to {probe['target']} (held out): pre-trained {pre:.3f}, random init "
          f"{rnd:.3f} ({many['mean']:.3f} +- {many['std']:.3f} over {len(many['seeds'])} inits)")
    print(f"pretrain-encoder: wrote {summary['model_dir']}")
    return 0


# ------------------------------------------------------------------------------ data
class FrameDataset:
    """The stills of a clips split's frame store: item ``i`` is float [3, H, W] in [0, 1]
    (row ``i`` of ``frames.npy``); :attr:`scene_obs` [F, 24] is the index's per-row state and
    :attr:`probe_target` what the probe regresses: ``scene_obs``, or ``robot_obs`` where the
    format has no scene state (AgileX: the 14 joints, which the top camera sees)."""

    def __init__(self, split_dir: str | os.PathLike[str]) -> None:
        import numpy as np

        from mowm.data.clips import FRAMES_FILE, load_index
        from mowm.data.safe_npy import DatasetError

        self.path = Path(split_dir)
        index, self.meta = load_index(self.path)
        self.scene_obs = index["scene_obs"]
        self.probe_target = "scene_obs" if self.scene_obs.shape[-1] else "robot_obs"
        self.targets = index[self.probe_target]
        try:
            self.frames = np.load(self.path / FRAMES_FILE, mmap_mode="r")
        except (OSError, ValueError) as e:
            raise DatasetError(self.path / FRAMES_FILE, f"unreadable frame store ({e})") from None
        if self.frames.ndim != 4 or self.frames.shape[-1] != 3 or self.frames.dtype != np.uint8:
            raise DatasetError(self.path / FRAMES_FILE, f"{self.frames.dtype}"
                               f"{self.frames.shape} is not uint8 [F, H, W, 3]")
        if len(self.scene_obs) != len(self.frames):
            raise DatasetError(self.path, f"{len(self.frames)} frames but "
                               f"{len(self.scene_obs)} scene_obs rows")

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, i: int) -> Any:
        import numpy as np
        import torch

        return torch.from_numpy(np.array(self.frames[i])).permute(2, 0, 1).float().div_(255.0)


def _open(params: Params, split: str) -> FrameDataset:
    from mowm.data.safe_npy import DatasetError
    from mowm.paths import clips_split

    ds = FrameDataset(clips_split(params, split))
    size = params.clips.image_size
    if ds.frames.shape[1:3] != (size, size):
        raise DatasetError(ds.path, f"frames are {ds.frames.shape[1]}x{ds.frames.shape[2]}, "
                                    f"clips.image_size is {size}; rerun `mowm preprocess`")
    return ds


def make_eval_fn(frames: Any, batch_size: int, seed: int) -> Any:
    """``eval_fn`` of the trainer: the JEPA loss on ``frames`` (float [N, 3, H, W]) with masks
    drawn once from ``seed``, so every evaluation scores the same problem."""
    import torch

    from mowm.encoders.jepa import sample_block_masks

    batches = list(torch.split(frames, batch_size))
    gen = torch.Generator().manual_seed(seed)
    masks: list[Any] = []

    def eval_fn(model: Any, step: int) -> dict[str, float]:
        if not masks:
            masks.extend(sample_block_masks(len(b), model.grid, model.mask_ratio,
                                            model.mask_blocks, gen) for b in batches)
        total, std = 0.0, 0.0
        for b, m in zip(batches, masks, strict=True):
            loss, metrics = model(b, masks=m)
            total += float(loss) * len(b)
            std += metrics["pred_std"] * len(b)
        n = sum(len(b) for b in batches)
        return {"loss": total / n, "pred_std": std / n}

    return eval_fn


# ----------------------------------------------------------------------------- probe
def run_probe(params: Params, encoder_path: Path, ds: FrameDataset) -> dict[str, Any]:
    """Linear probe of the saved encoder and of ``probe_random_seeds`` random inits of the same
    config (seeds ``base.seed + i``; the first is the pre-training's own init), on
    ``pretrain_encoder.probe_frames`` frames of ``ds`` spread over the split."""
    import numpy as np
    import torch
    from transformers import VJEPA2Model

    from mowm.encoders.probe import probe_r2, probe_rows, token_features
    from mowm.encoders.vjepa import encoder_hash, load_encoder

    sec, grid = params.pretrain_encoder, params.tokens.grid
    rows = probe_rows(len(ds), sec.probe_frames)
    frames, targets = ds.frames[rows], ds.targets[rows]
    pretrained = load_encoder(encoder_path)
    out: dict[str, Any] = {"split": ds.path.name, "frames": len(rows), "grid": grid,
                           "target": ds.probe_target, "encoder_hash": encoder_hash(encoder_path)}

    def score(model: VJEPA2Model) -> dict[str, Any]:
        feats = token_features(model, frames, grid)
        return probe_r2(feats, targets, ridge=sec.probe_ridge).as_dict()

    out["pretrained"] = score(pretrained)
    seeds = [params.base.seed + i for i in range(sec.probe_random_seeds)]
    r2s = []
    for seed in seeds:
        torch.manual_seed(seed)
        result = score(VJEPA2Model(pretrained.config).eval())
        if seed == params.base.seed:
            out["random"] = result
        r2s.append(result["r2"])
    out["random_seeds"] = {"seeds": seeds, "r2": r2s, "mean": float(np.mean(r2s)),
                           "std": float(np.std(r2s, ddof=1)) if len(r2s) > 1 else 0.0}
    return out


# ----------------------------------------------------------------------------- stage
def pretrain_encoder(params: Params, *, progress: bool = True,
                     track: bool = True) -> dict[str, Any]:
    """The stage (see the module docstring); returns the summary written to ``probe.json``
    plus ``steps``, ``loss``, ``model_dir`` and ``run_id``."""
    if params.encoder.pretrained:
        raise ValueError(f"encoder.pretrained is set ({params.encoder.pretrained}): that "
                         "encoder is loaded frozen, there is nothing to pre-train; "
                         "pretrain_encoder runs only in profiles without encoder.pretrained")
    import torch

    from mowm.encoders.jepa import JEPA, jepa_loss
    from mowm.encoders.probe import probe_rows
    from mowm.encoders.vjepa import build_config
    from mowm.io import write_json_atomic
    from mowm.paths import model_dir
    from mowm.tracking import record_model
    from mowm.train import seed_everything
    from mowm.train.distributed import launch_rank
    from mowm.train.stage import fit_stage, stage_dir

    sec, seed = params.pretrain_encoder, params.base.seed
    train, val = _open(params, "training"), _open(params, "validation")
    val_frames = torch.stack([val[int(i)] for i in probe_rows(len(val), EVAL_FRAMES)])
    config = build_config(params.encoder, params.clips.image_size)
    seed_everything(seed)
    model = JEPA(config, mask_ratio=sec.mask_ratio, mask_blocks=sec.mask_blocks,
                 ema_start=sec.ema_start, ema_end=sec.ema_end, total_steps=sec.steps)
    final = model_dir(sec, params)
    logged = {k: asdict(getattr(params, k))
              for k in ("base", "clips", "encoder", "pretrain_encoder", "tokens")}
    with stage_dir(final) as tmp:
        result = fit_stage(params, sec, model, train, jepa_loss, tmp, stage=STAGE,
                           eval_fn=make_eval_fn(val_frames, sec.batch_size, seed),
                           eval_every=sec.checkpoint_every, logged=logged, track=track,
                           progress=progress)
        model.save_encoder(tmp / ENCODER_DIR)
        summary = run_probe(params, tmp / ENCODER_DIR, train)
        write_json_atomic(tmp / PROBE_FILE, summary)
    if track and launch_rank() == 0:  # torchrun's other ranks: into a throwaway folder
        pre, many = summary["pretrained"]["r2"], summary["random_seeds"]
        record_model(result.run_id, STAGE, params.tracking, final / ENCODER_DIR,
                     (final / PROBE_FILE,), {"probe/r2_pretrained": pre,
                                             "probe/r2_random": summary["random"]["r2"],
                                             "probe/r2_random_mean": many["mean"],
                                             "probe/r2_random_std": many["std"],
                                             "probe/r2_gain": pre - many["mean"]},
                     result.step)
    return {"probe": summary, "steps": result.step, "loss": result.loss,
            "model_dir": str(final), "run_id": result.run_id}


__all__ = ["ENCODER_DIR", "PROBE_FILE", "STAGE", "FrameDataset", "make_eval_fn",
           "pretrain_encoder", "register", "run", "run_probe"]
