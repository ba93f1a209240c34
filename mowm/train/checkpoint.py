"""Checkpoints of the shared trainer: safetensors for tensors, JSON for everything else.

A checkpoint is a directory ``<ckpt_dir>/step_%08d/`` holding

* ``model.safetensors``: the (unwrapped) model's state dict (``safetensors.torch.save_model``,
  which also handles tied weights);
* ``state.safetensors``: the optimiser's tensors (``optim/<param>/<name>``) and each rank's
  torch (and CUDA) RNG state (``rng/<rank>/torch``, ``rng/<rank>/cuda/<device>``);
* ``trainer_state.json``: step, epoch, config, the optimiser's structure and non-tensor values,
  param groups, python and numpy RNG states per rank, the MLflow run id, free ``extra``.

It is written into a temp directory next to it and renamed into place, so a directory named
``step_*`` is always complete; :func:`latest_checkpoint` ignores leftovers of a killed write.
Nothing is unpickled on load.
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, load_model, save_file, save_model

from mowm.io import fsync as _fsync
from mowm.io import pid_alive, save_model_atomic, write_json_atomic

MODEL_FILE = "model.safetensors"
STATE_FILE = "state.safetensors"
TRAINER_FILE = "trainer_state.json"
FORMAT = "mowm-checkpoint/1"
_STEP_DIR = re.compile(r"step_(\d{8})")


# ------------------------------------------------------------------------------- RNG
def rng_state() -> dict[str, Any]:
    """This process's python, numpy, torch and CUDA RNG states (picklable, for gathering)."""
    py = random.getstate()
    name, keys, pos, has_gauss, gauss = np.random.get_state()
    return {
        "python": [py[0], list(py[1]), py[2]],
        "numpy": {"name": name, "keys": keys.tolist(), "pos": int(pos),
                  "has_gauss": int(has_gauss), "cached_gaussian": float(gauss)},
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
    }


def set_rng_state(state: Mapping[str, Any]) -> None:
    """Restore what :func:`rng_state` captured."""
    v, internal, gauss = state["python"]
    random.setstate((v, tuple(internal), gauss))
    n = state["numpy"]
    np.random.set_state((n["name"], np.asarray(n["keys"], dtype=np.uint32), n["pos"],
                         n["has_gauss"], n["cached_gaussian"]))
    torch.set_rng_state(state["torch"])
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def seed_everything(seed: int) -> None:
    """Seed python, numpy and torch (all devices)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


# ------------------------------------------------------------------------- optimiser
def flatten_optimizer(sd: Mapping[str, Any]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Split an optimiser state dict into named tensors and a JSON-able structure."""
    tensors: dict[str, torch.Tensor] = {}
    state: dict[str, dict[str, Any]] = {}
    for pid, entry in sd["state"].items():
        tensor_keys, values = [], {}
        for k, v in entry.items():
            if torch.is_tensor(v):
                tensors[f"optim/{pid}/{k}"] = v.detach().cpu().contiguous()
                tensor_keys.append(k)
            else:
                values[k] = v
        state[str(pid)] = {"tensors": tensor_keys, "values": values}
    return tensors, {"state": state, "param_groups": sd["param_groups"]}


def unflatten_optimizer(tensors: Mapping[str, torch.Tensor], meta: Mapping[str, Any],
                        current: Mapping[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`flatten_optimizer`; tuples (betas) restored after ``current``."""
    state: dict[int, dict[str, Any]] = {}
    for pid, entry in meta["state"].items():
        st = dict(entry["values"])
        st.update({k: tensors[f"optim/{pid}/{k}"] for k in entry["tensors"]})
        state[int(pid)] = st
    groups = []
    for saved, cur in zip(meta["param_groups"], current["param_groups"], strict=True):
        groups.append({k: tuple(v) if isinstance(cur.get(k), tuple) else v
                       for k, v in saved.items()})
    return {"state": state, "param_groups": groups}


# ------------------------------------------------------------------------- save/load
@dataclass(frozen=True)
class Checkpoint:
    """A complete checkpoint directory and its JSON state."""

    path: Path
    state: dict[str, Any]

    @property
    def step(self) -> int:
        """Optimiser steps taken when it was written."""
        return int(self.state["step"])


def save_checkpoint(ckpt_dir: Path, step: int, model: torch.nn.Module,
                    optimizer: torch.optim.Optimizer, rng_states: list[dict[str, Any]],
                    state: Mapping[str, Any], keep: int = 2,
                    extra_tensors: Mapping[str, torch.Tensor] | None = None) -> Path:
    """Write ``step_%08d/`` atomically, then prune to the ``keep`` newest; returns its path.
    ``extra_tensors`` (e.g. EMA weights, :mod:`mowm.train.ema`) go into the state file."""
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    final = ckpt_dir / f"step_{step:08d}"
    tmp = ckpt_dir / f".{final.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        save_model(model, str(tmp / MODEL_FILE))
        tensors, optim_meta = flatten_optimizer(optimizer.state_dict())
        tensors.update(extra_tensors or {})
        rng_json = []
        for rank, rs in enumerate(rng_states):
            tensors[f"rng/{rank}/torch"] = rs["torch"]
            for d, t in enumerate(rs["cuda"]):
                tensors[f"rng/{rank}/cuda/{d}"] = t
            rng_json.append({"python": rs["python"], "numpy": rs["numpy"],
                             "cuda_devices": len(rs["cuda"])})
        save_file(tensors, str(tmp / STATE_FILE))
        doc = {**state, "format": FORMAT, "step": step, "optimizer": optim_meta,
               "rng": rng_json}
        (tmp / TRAINER_FILE).write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
        for name in (MODEL_FILE, STATE_FILE, TRAINER_FILE):
            _fsync(tmp / name)
        if final.exists():
            shutil.rmtree(final)
        os.rename(tmp, final)
        _fsync(ckpt_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for old in list_checkpoints(ckpt_dir)[:-keep] if keep > 0 else []:
        shutil.rmtree(old, ignore_errors=True)
    return final


def list_checkpoints(ckpt_dir: Path) -> list[Path]:
    """Complete checkpoint directories, oldest first."""
    if not ckpt_dir.is_dir():
        return []
    found = [p for p in ckpt_dir.iterdir()
             if p.is_dir() and _STEP_DIR.fullmatch(p.name) and (p / TRAINER_FILE).is_file()]
    return sorted(found, key=lambda p: p.name)


def sweep_temp(ckpt_dir: Path) -> None:
    """Remove the leftovers of killed checkpoint writes: ``.step_*.tmp-<pid>`` of this process
    or of a pid that is gone (a live process's write in progress is never touched)."""
    if not ckpt_dir.is_dir():
        return
    for p in ckpt_dir.glob(".step_*.tmp-*"):
        pid = p.name.rsplit("-", 1)[-1]
        if pid.isdigit() and (int(pid) == os.getpid() or not pid_alive(int(pid))):
            shutil.rmtree(p, ignore_errors=True)


def read_checkpoint(path: Path) -> Checkpoint:
    """The checkpoint in ``path`` with its trainer state.

    Raises:
        ValueError: naming the file, when the trainer state is not readable JSON of this
            format.
    """
    f = path / TRAINER_FILE
    try:
        state = json.loads(f.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{f}: unreadable trainer state ({type(e).__name__}: {e})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        got = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise ValueError(f"{f}: format {got!r} is not {FORMAT}")
    return Checkpoint(path, state)


def latest_checkpoint(ckpt_dir: Path) -> Checkpoint | None:
    """The newest complete checkpoint, or None; removes leftovers of killed writes."""
    sweep_temp(ckpt_dir)
    found = list_checkpoints(ckpt_dir)
    return read_checkpoint(found[-1]) if found else None


def load_checkpoint(ckpt: Checkpoint, model: torch.nn.Module, optimizer: torch.optim.Optimizer,
                    rank: int, world_size: int) -> bool:
    """Load weights and optimiser state; restore this rank's RNG if saved for this world size.

    Returns whether the RNG state was restored (False after a change of world size).
    """
    load_model(model, str(ckpt.path / MODEL_FILE), strict=True)
    tensors = load_file(str(ckpt.path / STATE_FILE))
    optimizer.load_state_dict(unflatten_optimizer(tensors, ckpt.state["optimizer"],
                                                  optimizer.state_dict()))
    rng = ckpt.state["rng"]
    if len(rng) != world_size:
        return False
    mine = rng[rank]
    set_rng_state({"python": mine["python"], "numpy": mine["numpy"],
                   "torch": tensors[f"rng/{rank}/torch"],
                   "cuda": [tensors[f"rng/{rank}/cuda/{d}"]
                            for d in range(mine["cuda_devices"])]})
    return True


HOLD_ENV = "MOWM_HOLD_AFTER_CHECKPOINT"


def hold_after_checkpoint(stage: str) -> None:
    """A fault-injection point for the kill/resume tests: with ``MOWM_HOLD_AFTER_CHECKPOINT``
    set to ``<stage>:<seconds>``, that stage sleeps so long after each complete checkpoint, so
    a test kills it between a checkpoint and the stage's output on a machine of any speed.
    Unset (always, outside those tests) it does nothing."""
    spec = os.environ.get(HOLD_ENV, "")
    name, _, seconds = spec.rpartition(":")
    if spec and name == stage:
        try:
            time.sleep(float(seconds))
        except ValueError:
            raise ValueError(f"{HOLD_ENV}={spec!r}: expected <stage>:<seconds>") from None


def checkpoint_tensors(ckpt: Checkpoint) -> dict[str, torch.Tensor]:
    """Every tensor of the checkpoint's state file (optimiser, RNG, ``extra_tensors``)."""
    return load_file(str(ckpt.path / STATE_FILE))


__all__ = ["HOLD_ENV", "Checkpoint", "checkpoint_tensors", "hold_after_checkpoint",
           "latest_checkpoint", "list_checkpoints",
           "load_checkpoint", "rng_state", "save_checkpoint", "save_model_atomic",
           "seed_everything", "set_rng_state", "write_json_atomic"]
