"""The skeleton every training stage fills in: data, model, loss, eval, save.

A training stage (``train_latent_wm``, ``train_latent_decoder``, ``train_pixel_wm``,
``train_policy``, ``pretrain_encoder``) does, in this order:

1. data: open its training and validation sets (stage-specific, with its own checks);
2. model: ``seed_everything(base.seed)``, then build the model (so its init is the seed's);
3. loss and eval: a ``loss_fn(model, batch)`` and an ``eval_fn(model, step)`` for the trainer;
   wrapped in :class:`LastEval`, the last evaluation is kept for ``metrics.json``;
4. fit: :func:`fit_stage` runs the shared :class:`~mowm.train.Trainer` with the optimisation
   settings of the stage's params section (:meth:`TrainConfig.for_stage`), checkpoints in
   ``checkpoints/<stage>/<profile>`` and the stage's MLflow run, into the temp dir of
   :func:`mowm.io.atomic_dir`; the trainer writes ``model.safetensors`` and
   ``trainer_state.json`` there;
5. save: the model's config (:meth:`mowm.saved_model.SavedModel.save_config`), then
   :func:`finish_model_dir` (``trainer_state.json`` pointed at the final directory,
   ``metrics.json``), and after the rename :func:`mowm.tracking.record_model`.

Under ``torchrun`` every rank runs the stage and trains in step (DDP); rank 0 alone writes the
model directory, its metrics and its MLflow run (:func:`stage_dir`; the other ranks train and
evaluate into a throwaway directory, and ``mowm`` silences their stdout), and the trainer
checks at the end that every rank holds the same weights.

Only the stage-specific parts live in the stage modules.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from torch import nn

from mowm.config import Params
from mowm.io import write_json_atomic
from mowm.train.checkpoint import MODEL_FILE, TRAINER_FILE
from mowm.train.distributed import launch_rank
from mowm.train.trainer import LossFn, TrainConfig, Trainer, TrainResult

METRICS_FILE = "metrics.json"


class LastEval:
    """The trainer's ``eval_fn`` that keeps its last result: ``evaluate(model)`` -> metrics,
    called every ``eval_every`` steps and at the end; :attr:`step` and :attr:`metrics` are
    those of the last call."""

    def __init__(self, evaluate: Callable[[nn.Module], dict[str, float]]) -> None:
        self.evaluate = evaluate
        self.step: int | None = None
        self.metrics: dict[str, float] = {}

    def __call__(self, model: nn.Module, step: int) -> dict[str, float]:
        self.step, self.metrics = step, self.evaluate(model)
        return self.metrics

    def ensure(self, model: nn.Module, step: int, precision_kind: str) -> dict[str, float]:
        """The metrics at ``step``: a run resumed past its end ran no final evaluation, so it
        runs here, in the trainer's precision (as the trainer's own evaluations)."""
        if self.step != step:
            from mowm.train.precision import precision

            with precision(precision_kind):
                self(model, step)
        return self.metrics


@contextmanager
def stage_dir(final: Path) -> Iterator[Path]:
    """The temp dir a stage writes ``final`` in: on rank 0 :func:`mowm.io.atomic_dir` (renamed
    into place on success, removed on an error); on the other ranks of a ``torchrun`` job, which
    train in step but write nothing, a throwaway directory."""
    from mowm.io import atomic_dir

    if launch_rank() == 0:
        with atomic_dir(final, overwrite=True) as tmp:
            yield tmp
        return
    with tempfile.TemporaryDirectory(prefix=f"mowm-rank{launch_rank()}-") as tmp:
        yield Path(tmp)


def fit_stage(params: Params, section: Any, model: nn.Module, data: Any, loss_fn: LossFn,
              out_dir: Path, *, stage: str, ckpt: Path | None = None,
              eval_fn: LastEval | Callable[[nn.Module, int], dict[str, float]] | None = None,
              eval_every: int = 0, logged: Mapping[str, Any] | None = None, track: bool = True,
              progress: bool = True, **trainer_kw: Any) -> TrainResult:
    """Train ``model`` on ``data`` with the shared trainer and the settings of ``section`` (a
    params section; ``base`` gives seed and precision) into ``out_dir``; checkpoints in
    ``ckpt`` (default ``checkpoints/<stage>/<profile>``), tracked to ``params.tracking``.
    A :class:`LastEval` ``eval_fn`` has evaluated the final step when this returns.
    ``trainer_kw``: further :class:`Trainer` keywords (``collate_fn``, ``identity``)."""
    from mowm.paths import ckpt_dir

    config = TrainConfig.for_stage(section, params.base)
    result = Trainer(model, data, loss_fn, config, out_dir, stage=stage,
                     ckpt_dir=ckpt if ckpt is not None else ckpt_dir(stage, params),
                     eval_fn=eval_fn, eval_every=eval_every, params=logged,
                     tracking_uri=params.tracking.uri, experiment=params.tracking.experiment,
                     track=track, progress=progress, **trainer_kw).fit()
    if isinstance(eval_fn, LastEval):  # also on torchrun's other ranks: each one reports
        eval_fn.ensure(model, result.step, config.precision)
    return result


def final_metrics(metrics: Mapping[str, Any], result: TrainResult, **more: Any
                  ) -> dict[str, Any]:
    """``metrics.json``: the last evaluation plus the step and final training loss."""
    return {**metrics, "step": result.step, "train_loss": result.loss, **more}


def finish_model_dir(tmp: Path, final: Path, metrics: Mapping[str, Any], *,
                     point_state: bool = True) -> None:
    """In the stage's temp dir ``tmp`` (renamed to ``final`` next): ``trainer_state.json``'s
    ``model`` pointed at ``final``'s weights (``point_state``), ``metrics.json`` written."""
    if point_state:
        state = json.loads((tmp / TRAINER_FILE).read_text())
        write_json_atomic(tmp / TRAINER_FILE, {**state, "model": str(final / MODEL_FILE)})
    write_json_atomic(tmp / METRICS_FILE, metrics)


def fit_model_dir(params: Params, section: Any, model: Any, data: Any, loss_fn: LossFn,
                  final: Path, *, stage: str, evaluate: Callable[[nn.Module], dict[str, float]],
                  extra: Mapping[str, Any], logged: Mapping[str, Any], track: bool = True,
                  progress: bool = True, **trainer_kw: Any) -> tuple[TrainResult, dict[str, Any]]:
    """Steps 3 to 5 for a stage whose model directory ``final`` holds one
    :class:`~mowm.saved_model.SavedModel`: :func:`fit_stage` (evaluated by ``evaluate`` every
    ``section.eval_every`` steps and at the end) into the temp dir of
    :func:`mowm.io.atomic_dir`, the model config with ``extra``, :func:`finish_model_dir`;
    after the rename the tracked model (with its metrics and config files). Returns the
    trainer's result and the ``metrics.json`` written."""
    from mowm.saved_model import CONFIG_FILE
    from mowm.tracking import record_model

    ev = LastEval(evaluate)
    main = launch_rank() == 0
    with stage_dir(final) as tmp:
        result = fit_stage(params, section, model, data, loss_fn, tmp, stage=stage, eval_fn=ev,
                           eval_every=section.eval_every, logged=logged, track=track,
                           progress=progress, **trainer_kw)
        metrics = final_metrics(ev.metrics, result)
        if main:
            model.save_config(tmp, extra)
            finish_model_dir(tmp, final, metrics)
    if track and main:
        record_model(result.run_id, stage, params.tracking, final,
                     (final / METRICS_FILE, final / CONFIG_FILE))
    return result, metrics


__all__ = ["METRICS_FILE", "LastEval", "final_metrics", "finish_model_dir", "fit_model_dir",
           "fit_stage", "stage_dir"]
