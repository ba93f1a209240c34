"""The shared training loop every training stage uses.

A stage builds a model, a map-style dataset, a loss function and a :class:`TrainConfig` (from
its params section), and calls ``Trainer(...).fit()``. The trainer brings

* AdamW with decoupled weight decay on weights (not biases or norms) and a per-step cosine
  schedule with linear warmup (:mod:`mowm.train.optim`; paper section 4.1), gradient
  clipping, seeds (python, numpy, torch; ``seed + rank``), the stage's precision
  (:mod:`mowm.train.precision`: fp32, or bf16 autocast with fp32 master weights and optimizer
  state, on CPU and CUDA) around every loss and evaluation;
* ``torchrun`` DDP when ``WORLD_SIZE`` > 1 (gloo on CPU, NCCL on GPUs), a
  ``DistributedSampler`` (``batch_size`` is per rank), logging and checkpoints on rank 0;
* checkpoints (:mod:`mowm.train.checkpoint`) every ``checkpoint_every`` steps and at the end,
  and automatic resume from the newest one. The data order is a pure function of
  ``(seed, epoch)`` and a resumed epoch skips the batches already seen, so a killed and resumed
  run ends with the same weights as an uninterrupted one on CPU (for datasets that draw no
  random numbers in DataLoader workers);
* one MLflow run per stage (:mod:`mowm.tracking`; reopened on resume): params, per-step
  ``train/*`` metrics sent in batches every ``log_every`` steps, ``val/*`` metrics of an
  optional ``eval_fn`` (run on rank 0 with the RNG state put back afterwards, so evaluation
  never changes training), the checkpoint path as tag ``mowm.checkpoint``, the final
  ``trainer_state.json`` as an artifact; a tqdm bar with loss and steps/s;
* with ``ema`` > 0, EMA weights (:mod:`mowm.train.ema`, in the checkpoints too): what
  ``eval_fn`` sees and what is saved.

The final weights go to ``<out_dir>/model.safetensors`` with ``<out_dir>/trainer_state.json``;
checkpoints to ``ckpt_dir`` (default ``<out_dir>/checkpoints``).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from torch import nn
from torch.utils.data import DataLoader, Dataset, DistributedSampler
from tqdm import tqdm

from mowm.io import hold_lock
from mowm.tracking import DEFAULT_EXPERIMENT, Tracker
from mowm.train.checkpoint import (
    MODEL_FILE,
    TRAINER_FILE,
    Checkpoint,
    checkpoint_tensors,
    hold_after_checkpoint,
    list_checkpoints,
    load_checkpoint,
    read_checkpoint,
    rng_state,
    save_checkpoint,
    save_model_atomic,
    seed_everything,
    set_rng_state,
    sweep_temp,
    write_json_atomic,
)
from mowm.train.distributed import (
    DistInfo,
    barrier,
    gather_objects,
    same_on_every_rank,
    setup_distributed,
    teardown_distributed,
)
from mowm.train.ema import WeightAverage
from mowm.train.fingerprint import jsonable_config, run_fingerprint, supersede, weights_digest
from mowm.train.optim import TrainConfig, apply_schedule, build_optimizer
from mowm.train.precision import precision

LossOutput = torch.Tensor | tuple[torch.Tensor, Mapping[str, float | torch.Tensor]]
LossFn = Callable[[nn.Module, Any], LossOutput]
EvalFn = Callable[[nn.Module, int], Mapping[str, float]]


@dataclass(frozen=True)
class TrainResult:
    """What :meth:`Trainer.fit` leaves behind."""

    step: int
    loss: float
    model_path: Path
    checkpoint: Path | None
    run_id: str | None


def to_device(batch: Any, device: torch.device) -> Any:
    """Move the tensors of a (nested) batch to ``device``."""
    if torch.is_tensor(batch):
        return batch.to(device, non_blocking=True)
    if isinstance(batch, Mapping):
        return {k: to_device(v, device) for k, v in batch.items()}
    if isinstance(batch, tuple) and hasattr(batch, "_fields"):  # namedtuple
        return type(batch)(*(to_device(v, device) for v in batch))
    if isinstance(batch, list | tuple):
        return type(batch)(to_device(v, device) for v in batch)
    return batch


class Trainer:
    """Train ``model`` on ``dataset`` by minimising ``loss_fn(model, batch)``.

    ``loss_fn`` gets the (possibly DDP-wrapped) model and must call it (its forward) so that
    DDP synchronises gradients; it returns the loss or ``(loss, {name: value})``. ``eval_fn``
    (rank 0, ``no_grad``, eval mode) gets the unwrapped model and the step every
    ``eval_every`` steps and at the end, and returns metrics logged as ``val/<name>``.
    """

    def __init__(self, model: nn.Module, dataset: Dataset, loss_fn: LossFn, config: TrainConfig,
                 out_dir: str | Path, *, stage: str, ckpt_dir: str | Path | None = None,
                 collate_fn: Callable[[list[Any]], Any] | None = None,
                 eval_fn: EvalFn | None = None, eval_every: int = 0,
                 params: Mapping[str, Any] | None = None,
                 identity: Mapping[str, Any] | None = None, tracking_uri: str | None = None,
                 experiment: str = DEFAULT_EXPERIMENT, track: bool = True,
                 progress: bool = True) -> None:
        self.model, self.dataset, self.loss_fn, self.config = model, dataset, loss_fn, config
        self.out_dir = Path(out_dir)
        self.ckpt_dir = Path(ckpt_dir) if ckpt_dir is not None else self.out_dir / "checkpoints"
        self.stage, self.collate_fn = stage, collate_fn
        self.eval_fn, self.eval_every = eval_fn, eval_every
        self.params = dict(params or {})
        # what a resumed run must share besides the optimisation settings (default: params)
        self.identity = dict(identity) if identity is not None else self.params
        self.tracking_uri, self.experiment, self.track = tracking_uri, experiment, track
        self.progress = progress
        self._run_id: str | None = None
        self._fingerprint = ""
        self._start_step = 0
        self._ema: WeightAverage | None = None

    # ------------------------------------------------------------------------ data
    def _sampler(self, info: DistInfo, epoch: int) -> DistributedSampler:
        s = DistributedSampler(self.dataset, num_replicas=info.world_size, rank=info.rank,
                               shuffle=True, seed=self.config.seed, drop_last=True)
        s.set_epoch(epoch)
        return s

    def steps_per_epoch(self, info: DistInfo) -> int:
        """Full batches per rank and epoch."""
        per_rank = len(self._sampler(info, 0))
        spe = per_rank // self.config.batch_size
        if spe < 1:
            raise ValueError(f"{self.stage}: {len(self.dataset)} samples give no full batch of "
                             f"{self.config.batch_size} per rank on {info.world_size} rank(s)")
        return spe

    def _loader(self, info: DistInfo, epoch: int, skip: int, spe: int) -> DataLoader:
        """Batches ``skip..spe-1`` of ``epoch`` (order a function of seed and epoch only)."""
        bs = self.config.batch_size
        order = list(self._sampler(info, epoch))[skip * bs: spe * bs]
        gen = torch.Generator().manual_seed(self.config.seed * 1_000_003 + epoch)
        return DataLoader(self.dataset, batch_size=bs, sampler=order, drop_last=True,
                          num_workers=self.config.num_workers, collate_fn=self.collate_fn,
                          pin_memory=info.device.type == "cuda", generator=gen)

    # ------------------------------------------------------------------------- fit
    def fit(self) -> TrainResult:
        """Train to ``config.steps`` (resuming from the newest checkpoint); see the module."""
        info = setup_distributed()
        lock = None
        try:
            if info.is_main:  # one run per output: a second one fails here, naming the holder
                lock = hold_lock(self.ckpt_dir.with_name(f".{self.ckpt_dir.name}.lock"),
                                 f"{self.stage}: another run is training into {self.ckpt_dir}")
            return self._fit(info)
        finally:
            if lock is not None:
                lock.close()
            teardown_distributed(info)

    def _fit(self, info: DistInfo) -> TrainResult:
        cfg = self.config
        seed_everything(cfg.seed + info.rank)
        model = self.model.to(info.device)
        optimizer = build_optimizer(model, cfg)
        self._ema = WeightAverage(model, cfg.ema) if cfg.ema > 0 else None
        self._fingerprint = run_fingerprint(cfg, self.identity, model, self.dataset)
        seed_everything(cfg.seed + info.rank)  # as if no sample had been read
        ckpt = self._resume(model, optimizer, info)
        step, run_id, loss = 0, None, math.nan
        if ckpt is not None:
            step, run_id = ckpt.step, ckpt.state.get("run_id")
            loss = float(ckpt.state.get("loss", math.nan))
            if info.rank == 0:
                print(f"resuming from {ckpt.path} (step {step} of {cfg.steps})",
                      file=sys.stderr, flush=True)
        wrapped: nn.Module = model
        if info.world_size > 1:
            ids = [info.local_rank] if info.device.type == "cuda" else None
            wrapped = nn.parallel.DistributedDataParallel(model, device_ids=ids)
        self._start_step = step
        tracker = self._open_tracker(run_id, info, resumed_from=ckpt)
        self._run_id = tracker.run_id if tracker else run_id
        try:
            path = ckpt.path if ckpt is not None else None
            if step < cfg.steps:
                step, loss, path = self._loop(model, wrapped, optimizer, step, info, tracker)
            result = self._finish(model, step, loss, path, info, tracker)
        except BaseException as e:
            if tracker is not None:
                tracker.finish("KILLED" if isinstance(e, KeyboardInterrupt) else "FAILED")
            raise
        return result

    def _resume(self, model: nn.Module, optimizer: torch.optim.Optimizer,
                info: DistInfo) -> Checkpoint | None:
        """Load the newest checkpoint of this run that loads (weights, optimiser, RNG, EMA) and
        return it; None to start fresh. A checkpoint that does not load (truncated or corrupt
        files) is skipped with a message naming it and the cause, and the next older one is
        tried; checkpoints of another run (other fingerprint) are moved aside."""
        cfg = self.config
        sweep_temp(self.ckpt_dir)
        found = list_checkpoints(self.ckpt_dir)
        if not found:
            return None
        fresh_model = {k: v.detach().clone() for k, v in model.state_dict().items()}
        fresh_optim = copy.deepcopy(optimizer.state_dict())
        for n, path in enumerate(reversed(found)):
            try:
                ckpt = read_checkpoint(path)
                if ckpt.state.get("fingerprint") != self._fingerprint:
                    if n == 0:  # the newest one belongs to another run: all of them do
                        if info.is_main:
                            supersede(ckpt, self._fingerprint)
                        barrier(info)
                        return None
                    raise ValueError(f"fingerprint {ckpt.state.get('fingerprint')} is another "
                                     "run's")
                if not load_checkpoint(ckpt, model, optimizer, info.rank, info.world_size):
                    seed_everything(cfg.seed + info.rank + 7919 * ckpt.step)  # other world size
                if self._ema is not None:
                    self._ema.load_state_tensors(checkpoint_tensors(ckpt),
                                                 int(ckpt.state.get("ema_steps", ckpt.step)))
                return ckpt
            except (OSError, RuntimeError, ValueError, KeyError, TypeError,
                    SafetensorError) as e:
                if info.rank == 0:
                    print(f"{path}: skipped, it does not load ({type(e).__name__}: {e}); "
                          "trying the previous checkpoint", file=sys.stderr, flush=True)
                model.load_state_dict(fresh_model)
                optimizer.load_state_dict(fresh_optim)
                if self._ema is not None:
                    self._ema = WeightAverage(model, cfg.ema)
        if info.rank == 0:
            print(f"{self.ckpt_dir}: no checkpoint loads; starting fresh", file=sys.stderr,
                  flush=True)
        seed_everything(cfg.seed + info.rank)
        return None

    def _open_tracker(self, run_id: str | None, info: DistInfo,
                      resumed_from: Checkpoint | None) -> Tracker | None:
        if not (self.track and info.is_main):
            return None
        tracker = Tracker(self.stage, uri=self.tracking_uri, experiment=self.experiment,
                          run_id=run_id, tags={"mowm.world_size": str(info.world_size),
                                               "mowm.device": info.device.type})
        tracker.log_params({"train": dataclasses.asdict(self.config), **self.params})
        tracker.set_tag("mowm.threads", torch.get_num_threads())  # the CPU threads of its sums
        if resumed_from is not None:
            tracker.set_tag("mowm.resumed_from", resumed_from.path)
        return tracker

    def _loop(self, model: nn.Module, wrapped: nn.Module, optimizer: torch.optim.Optimizer,
              step: int, info: DistInfo, tracker: Tracker | None) -> tuple[int, float, Path]:
        cfg = self.config
        spe = self.steps_per_epoch(info)
        bar = tqdm(total=cfg.steps, initial=step, desc=self.stage, unit="step", file=sys.stderr,
                   disable=not (self.progress and info.is_main), dynamic_ncols=True)
        t0, s0, rate, loss_value = time.perf_counter(), step, math.nan, math.nan
        path: Path | None = None
        wrapped.train()
        with bar:
            while step < cfg.steps:
                epoch, skip = divmod(step, spe)
                for batch in self._loader(info, epoch, skip, spe):
                    lr, wd = apply_schedule(optimizer, step, cfg)
                    with precision(cfg.precision, info.device):
                        out = self.loss_fn(wrapped, to_device(batch, info.device))
                    loss, extra = (out, {}) if torch.is_tensor(out) else out
                    if not torch.isfinite(loss.detach()):
                        raise FloatingPointError(f"{self.stage}: loss is {loss.item()} at step "
                                                 f"{step + 1}")
                    loss.backward()
                    max_norm = cfg.grad_clip if cfg.grad_clip > 0 else math.inf
                    grad_norm = nn.utils.clip_grad_norm_(model.parameters(), max_norm)
                    optimizer.step()
                    optimizer.zero_grad(set_to_none=True)
                    if self._ema is not None:
                        self._ema.step()
                    step += 1
                    loss_value = float(loss.detach().item())
                    if step % cfg.log_every == 0 or step == cfg.steps:
                        now = time.perf_counter()
                        rate, t0, s0 = (step - s0) / max(now - t0, 1e-9), now, step
                    bar.update(1)
                    bar.set_postfix(loss=f"{loss_value:.4g}", steps_s=f"{rate:.2f}", refresh=False)
                    if tracker is not None:
                        metrics = {"train/loss": loss_value, "train/lr": lr,
                                   "train/weight_decay": wd, "train/grad_norm": float(grad_norm),
                                   **{f"train/{k}": float(v) for k, v in extra.items()}}
                        if step % cfg.log_every == 0:
                            metrics["train/steps_per_s"] = rate
                        tracker.log_metrics(metrics, step)
                        if step % cfg.log_every == 0:
                            tracker.flush()
                    if self.eval_fn is not None and (step == cfg.steps or (
                            self.eval_every > 0 and step % self.eval_every == 0)):
                        self._evaluate(model, step, info, tracker)
                    if step % cfg.checkpoint_every == 0 or step == cfg.steps:
                        path = self._checkpoint(model, optimizer, step, loss_value, spe, info,
                                                tracker)
                    if step >= cfg.steps:
                        break
        assert path is not None
        return step, loss_value, path

    def _evaluate(self, model: nn.Module, step: int, info: DistInfo,
                  tracker: Tracker | None) -> None:
        """Run ``eval_fn`` on rank 0 without touching training's RNG or train/eval modes."""
        assert self.eval_fn is not None
        if info.is_main:
            state = rng_state()
            modes = [(m, m.training) for m in model.modules()]
            model.eval()
            averaged = self._ema.applied() if self._ema is not None else contextlib.nullcontext()
            try:
                with torch.no_grad(), precision(self.config.precision, info.device), averaged:
                    metrics = dict(self.eval_fn(model, step))
            finally:
                for m, training in modes:
                    m.train(training)
                set_rng_state(state)
            if tracker is not None:
                tracker.log_metrics({k if "/" in k else f"val/{k}": float(v)
                                     for k, v in metrics.items()}, step)
                tracker.flush()
        barrier(info)

    def _checkpoint(self, model: nn.Module, optimizer: torch.optim.Optimizer, step: int,
                    loss: float, spe: int, info: DistInfo, tracker: Tracker | None) -> Path:
        states = gather_objects(rng_state(), info)
        path = self.ckpt_dir / f"step_{step:08d}"
        if info.is_main:
            state = {"config": jsonable_config(self.config), "stage": self.stage, "loss": loss,
                     "epoch": step // spe, "world_size": info.world_size,
                     "run_id": self._run_id, "fingerprint": self._fingerprint}
            extra = None
            if self._ema is not None:
                state["ema_steps"], extra = self._ema.steps, self._ema.state_tensors()
            path = save_checkpoint(self.ckpt_dir, step, model, optimizer, states, state,
                                   keep=self.config.keep_checkpoints, extra_tensors=extra)
            if tracker is not None:
                tracker.set_tag("mowm.checkpoint", path)
                tracker.flush()
            hold_after_checkpoint(self.stage)
        barrier(info)
        return path

    def _finish(self, model: nn.Module, step: int, loss: float, ckpt: Path | None,
                info: DistInfo, tracker: Tracker | None) -> TrainResult:
        model_path = self.out_dir / MODEL_FILE
        if self._ema is not None:
            self._ema.copy_to_model()  # the averaged weights are the result
        if info.world_size > 1 and not same_on_every_rank(weights_digest(model), info):
            raise RuntimeError(f"{self.stage}: the {info.world_size} ranks hold different "
                               f"weights at step {step}: DDP fell out of step")
        if info.is_main:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            save_model_atomic(model, model_path)
            summary = {"stage": self.stage, "step": step, "loss": loss,
                       "config": jsonable_config(self.config), "run_id": self._run_id,
                       "checkpoint": str(ckpt) if ckpt else None, "model": str(model_path),
                       "resumed_from_step": self._start_step}
            write_json_atomic(self.out_dir / TRAINER_FILE, summary)
            if tracker is not None:
                tracker.set_tag("mowm.model", model_path)
                tracker.log_artifact(self.out_dir / TRAINER_FILE)
                tracker.finish()
        barrier(info)
        return TrainResult(step=step, loss=loss, model_path=model_path, checkpoint=ckpt,
                           run_id=self._run_id)


__all__ = ["EvalFn", "LossFn", "TrainConfig", "TrainResult", "Trainer", "to_device"]
