"""``mowm train-policy --variant V``: stage 2 (paper 3.2, 4.1) for one fusion variant.

The policy (fusion ``V``, eq. 4-6, and the diffusion head, eq. 7) trains on the cached
features of the frozen world models (:mod:`mowm.policy.features`) with the shared trainer.
Every variant sees the same clips, seed and schedule. Validation: the action error of DDIM
samples against the demonstrated chunks on the first ``policy.eval_clips`` clips of the unseen
scene (``val/action_mse``, ``val/action_mse_first`` for the executed part, ``val/gripper_acc``).
Writes ``<policy.out>/<profile>/<V>/`` (model_config.json, model.safetensors,
trainer_state.json, metrics.json): complete or absent.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from typing import Any

import torch

from mowm.config import Params

STAGE = "train_policy"
METRICS_FILE = "metrics.json"  # = mowm.train.stage.METRICS_FILE
EVAL_SEED = 4321


@torch.no_grad()
def action_error(model: Any, batch: dict[str, torch.Tensor], execute: int) -> dict[str, float]:
    """Action errors of seeded samples on ``batch`` (raw action units)."""
    was = model.training
    model.eval()
    gen = torch.Generator().manual_seed(EVAL_SEED)
    pred = model.sample(batch, generator=gen, snap=True)
    model.train(was)
    target = batch["actions"]
    err = (pred - target) ** 2
    if not model.binary_gripper:  # AgileX's joint targets: every dimension is continuous
        return {"action_mse": float(err.mean()), "action_mse_first": float(err[:, :execute].mean())}
    return {"action_mse": float(err[..., :6].mean()),
            "action_mse_first": float(err[:, :execute, :6].mean()),
            "gripper_acc": float((pred[..., 6] == target[..., 6].sign()).float().mean())}


def train_policy(params: Params, variant: str, *, progress: bool = True,
                 track: bool = True) -> dict[str, Any]:
    """Train the policy of ``variant``; returns a summary (``out``, ``metrics``, ...)."""
    from mowm.data.clips import clips_layout
    from mowm.encoders.text import load_text_embeddings
    from mowm.paths import ckpt_dir, clips_split, features_dir, model_dir, text_file
    from mowm.policy import Policy, save_policy
    from mowm.policy.data import PolicyClips, collate_batch
    from mowm.policy.features import FeatureCache
    from mowm.policy.fusion import FUSIONS, check_variants
    from mowm.policy.instructions import TaskConditions, task_phrases
    from mowm.policy.normalize import clip_statistics, clip_targets
    from mowm.tracking import record_model
    from mowm.train import seed_everything
    from mowm.train.distributed import launch_rank
    from mowm.train.precision import stage_precision
    from mowm.train.stage import LastEval, final_metrics, finish_model_dir, fit_stage, stage_dir

    check_variants([variant], params.policy)
    if variant not in params.policy.variants:
        raise ValueError(f"policy.variants: {variant!r} is not listed {params.policy.variants}")
    t0 = time.perf_counter()
    cfg, clips = params.policy, params.clips
    text = load_text_embeddings(text_file(params))
    fusion = FUSIONS.get(variant)
    if fusion.needs_pixel or fusion.needs_latent:
        feats = FeatureCache(features_dir(params, "training"))
        shapes, hashes = feats.meta["shapes"], feats.meta["hashes"]
    else:  # `none` and `state` read no world model: no feature cache needed
        shapes = {}
        hashes = {"precision": stage_precision(params.base, params.features)}
    c_low = shapes["phi_pixel"][-1] if "phi_pixel" in shapes else 1
    c_latent = shapes["phi_latent"][-1] if "phi_latent" in shapes else 1
    n_tokens = next(iter(shapes.values()))[2] if shapes else params.tokens.grid ** 2
    layout = clips_layout(clips_split(params, "training"))  # CALVIN's 7-d or AgileX's 14-d
    if fusion.needs_scene and not layout.scene_obs:
        raise ValueError(f"policy.variants: {variant!r} reads scene_obs, which these clips "
                         f"(data.format {params.data.format}) do not have; drop it from the list")
    if cfg.commanded_pose and layout.absolute_actions:
        raise ValueError("policy.commanded_pose: the offset CALVIN's relative actions add to "
                         "(the commanded TCP pose); these clips' actions (data.format "
                         f"{params.data.format}) are absolute targets; set it to false")
    seed_everything(params.base.seed)
    model = Policy(cfg, variant, c_low=c_low, c_latent=c_latent, d_text=text.dim,
                   n_tokens=n_tokens, image_size=clips.image_size, T=clips.T,
                   chunk=clips.chunk_len, action_dim=layout.action_dim,
                   state_dim=layout.robot_obs)
    if "scene_obs" in model.train_needs() and not layout.scene_obs:
        raise ValueError("policy.perception.aux_objects: its targets are scene_obs, which "
                         f"these clips (data.format {params.data.format}) do not have; set it "
                         "to 0")
    phrases = task_phrases(clips_split(params, "training")) if cfg.text == "task" else None
    tasks = TaskConditions(text, phrases) if phrases is not None else None
    train = PolicyClips(clips_split(params, "training"), features_dir(params, "training"), text,
                        model.train_needs(), hashes=hashes, paraphrases=cfg.paraphrases,
                        tasks=tasks)
    val = PolicyClips(clips_split(params, "validation"), features_dir(params, "validation"),
                      text, model.needs(), hashes=hashes, limit=cfg.eval_clips, tasks=tasks)
    targets = clip_targets(train.clips) if "target_obs" in model.needs() else None
    fixtures = None
    if train.fixtures is not None:  # fusion.state.scene_layout: the clips' current frames'
        rows = train.clips.index["clip_frame_rows"][train.clips.clips, 0]
        fixtures = torch.from_numpy(train.fixtures[rows])
    model.fit_statistics(*clip_statistics(train.clips), target_obs=targets, fixtures=fixtures)
    val_batch = val.batch()
    n_params = sum(p.numel() for p in model.parameters())
    ev = LastEval(lambda m: action_error(m, val_batch, cfg.execute_steps))

    def loss_fn(m: torch.nn.Module, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return m(batch)

    final = model_dir(cfg, params) / variant
    logged = {"policy": dataclasses.asdict(cfg), "variant": variant, "world_models": hashes,
              "model": {"parameters": n_params, "needs": list(model.needs()),
                        "train_clips": len(train), "val_clips": len(val)}}
    stage, main = f"{STAGE}_{variant}", launch_rank() == 0
    with stage_dir(final) as tmp:  # rank 0 writes it; torchrun's other ranks train in step
        result = fit_stage(params, cfg, model, train, loss_fn, tmp, stage=stage,
                           ckpt=ckpt_dir(STAGE, params) / variant, eval_fn=ev,
                           eval_every=cfg.eval_every, logged=logged, collate_fn=collate_batch,
                           track=track, progress=progress)
        metrics = final_metrics(ev.metrics, result, parameters=n_params)
        # the trainer wrote the weights; trainer_state.json keeps the path it wrote them to
        extra = {"world_models": hashes, "profile": params.base.profile}
        if phrases is not None:  # what a rollout maps an instruction to a task condition with
            extra["task_phrases"] = phrases
        if main:
            save_policy(model, tmp, extra, weights=False)
            finish_model_dir(tmp, final, metrics, point_state=False)
    if track and main:
        record_model(result.run_id, stage, params.tracking, final, (final / METRICS_FILE,))
    return {"out": final, "metrics": metrics, "run_id": result.run_id, "parameters": n_params,
            "seconds": time.perf_counter() - t0}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``train-policy`` subcommand."""
    from mowm.cli import add_stage_parser

    p = add_stage_parser(subparsers, "train-policy", "stage 2: one fusion variant's policy", run)
    p.add_argument("--variant", required=True, help="a fusion variant of policy.variants")


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry; 0 on success. Trains on ``policy.threads`` torch threads (if set: the CLI
    pins them, :func:`mowm.cli.command_threads`)."""
    s = train_policy(params, args.variant, progress=not args.no_progress)
    m = s["metrics"]
    print(f"train-policy {args.variant}: {m['step']} steps, {s['parameters'] / 1e6:.2f}M "
          f"params, {s['seconds']:.0f} s; val action_mse {m['action_mse']:.4f} (first "
          f"executed {m['action_mse_first']:.4f})"
          + (f", gripper acc {m['gripper_acc']:.3f}" if "gripper_acc" in m else "")
          + f" -> {s['out']}")
    print(json.dumps(m))
    return 0


__all__ = ["action_error", "register", "run", "train_policy"]
