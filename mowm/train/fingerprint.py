"""What makes a training run the same run (its fingerprint), and moving another run's
checkpoints aside: a checkpoint resumes only a run with its own fingerprint
(:class:`mowm.train.trainer.Trainer`)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.utils.data import Dataset

from mowm.train.checkpoint import Checkpoint
from mowm.train.optim import TrainConfig


def jsonable_config(cfg: TrainConfig) -> dict[str, Any]:
    """``cfg`` as plain JSON types."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def _digest(obj: Any, h: Any) -> None:
    """Feed ``obj`` (tensors, arrays, mappings, sequences, scalars) into the hash ``h``."""
    if torch.is_tensor(obj):
        obj = obj.detach().cpu().contiguous().numpy()
    if isinstance(obj, np.ndarray):
        h.update(f"{obj.dtype}{obj.shape}".encode())
        h.update(np.ascontiguousarray(obj).tobytes())
    elif isinstance(obj, Mapping):
        for k in sorted(obj, key=str):
            h.update(str(k).encode())
            _digest(obj[k], h)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            _digest(v, h)
    else:
        h.update(repr(obj).encode())


def weights_digest(model: nn.Module) -> str:
    """sha256 of the model's state dict (names, dtypes, shapes, values): the same on every rank
    of a DDP job that stayed in step."""
    h = hashlib.sha256()
    _digest(model.state_dict(), h)
    return h.hexdigest()


def _strip_free(obj: Any) -> Any:
    """``obj`` without the :data:`TrainConfig.RESUME_FREE` keys of its mappings."""
    if isinstance(obj, Mapping):
        return {k: _strip_free(v) for k, v in obj.items() if k not in TrainConfig.RESUME_FREE}
    return obj


def run_fingerprint(cfg: TrainConfig, params: Mapping[str, Any], model: nn.Module,
                    dataset: Dataset) -> str:
    """What makes a run the same run, hashed: the optimisation settings and the stage's
    identity (its logged params unless it names one; both without the resume-free keys), the
    model's parameter names and shapes, and the data (its length and three samples: first,
    middle, last). A checkpoint resumes only a run with its fingerprint."""
    h = hashlib.sha256()
    doc = {"train": _strip_free(jsonable_config(cfg)), "params": _strip_free(params),
           "shapes": {k: list(v.shape) for k, v in model.state_dict().items()}}
    h.update(json.dumps(doc, sort_keys=True, default=str).encode())
    n = len(dataset)  # type: ignore[arg-type]
    h.update(str(n).encode())
    for i in sorted({0, n // 2, n - 1} if n else set()):
        _digest(dataset[i], h)
    return h.hexdigest()[:16]


def supersede(ckpt: Checkpoint, fingerprint: str) -> Path:
    """Move the checkpoints of another run aside (never deleted: renamed to
    ``<dir>.superseded-<time>``, with ``-<n>`` added when that name is taken, e.g. by a second
    supersede in the same second) so this run starts fresh; returns where they went."""
    src = ckpt.path.parent
    stem = f"{src.name}.superseded-{time.strftime('%Y%m%dT%H%M%S')}"
    dst, n = src.with_name(stem), 1
    while dst.exists():
        n += 1
        dst = src.with_name(f"{stem}-{n}")
    src.rename(dst)
    print(f"{src}: checkpoints of another run (fingerprint {ckpt.state.get('fingerprint')}, "
          f"this run {fingerprint}: other settings, model or data) moved to {dst}; starting "
          "fresh", file=sys.stderr, flush=True)
    return dst


__all__ = ["jsonable_config", "run_fingerprint", "supersede", "weights_digest"]
