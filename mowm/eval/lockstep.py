"""Rollouts as coroutines: one driven by its controller, or several in lockstep in one process.

A rollout (:func:`mowm.eval.worker.subtask_steps` and the chains and task starts built on it)
is a generator that yields ``(obs, instruction, first)`` whenever it needs an action (``first``:
the first step of a subtask, when CALVIN's loop calls ``policy.reset()``), is sent the action,
and returns its result. :func:`run_serial` drives one with its controller's ``step``: CALVIN's
loop. :func:`run_lockstep` drives several, one env and one controller each, a control step at a
time; when the controllers are views of one batched planner (``plan_many``, ``queue``,
``execute``, as :class:`mowm.policy.planner.MoWMPlanner`), every rollout whose chunk is used up
gets its next chunk from one batched call, so the world models and the denoiser run once for
all of them (``eval.batch``). Each item keeps its own sampler noise; a rollout's outcome can
still depend on which rollouts share its batch (a batch's matmuls round differently from a
single item's), so callers fix the groups by index (:func:`blocks`).
"""

from __future__ import annotations

from collections.abc import Generator, Sequence
from typing import Any

import numpy as np

Request = tuple[dict, str, bool]  # obs, instruction, first step of a subtask
Rollout = Generator[Request, np.ndarray, Any]


def run_serial(rollout: Rollout, policy: Any) -> Any:
    """Drive ``rollout`` with ``policy.reset()`` / ``policy.step(obs, instruction)``; its
    result."""
    try:
        obs, instruction, first = next(rollout)
        while True:
            if first:
                policy.reset()
            obs, instruction, first = rollout.send(policy.step(obs, instruction))
    except StopIteration as done:
        return done.value


def run_lockstep(rollouts: Sequence[Rollout], policies: Sequence[Any]) -> list[Any]:
    """Drive ``rollouts[i]`` with ``policies[i]``, all a control step at a time; their results
    in order. Controllers that offer ``plan_many`` (views of one planner) get the chunks of
    every rollout that needs one from a single batched call. On an error every rollout is
    closed (so each can abort what it records), then the error is raised."""
    if len(rollouts) != len(policies):
        raise ValueError(f"{len(rollouts)} rollouts for {len(policies)} controllers")
    results: list[Any] = [None] * len(rollouts)
    pending: dict[int, Request] = {}
    batched = bool(policies) and all(hasattr(p, "plan_many") for p in policies)
    try:
        for i, r in enumerate(rollouts):
            try:
                pending[i] = next(r)
            except StopIteration as done:
                results[i] = done.value
        while pending:
            for i, (_, _, first) in pending.items():
                if first:
                    policies[i].reset()
            if batched:
                need = [i for i in pending if not policies[i].queue]
                if need:
                    chunks = policies[need[0]].plan_many(
                        [policies[i] for i in need], [pending[i][0] for i in need],
                        [pending[i][1] for i in need])
                    for i, chunk in zip(need, chunks, strict=True):
                        policies[i].queue = list(chunk[:policies[i].execute])
            for i in list(pending):
                obs, instruction, _ = pending[i]
                try:
                    pending[i] = rollouts[i].send(policies[i].step(obs, instruction))
                except StopIteration as done:
                    results[i] = done.value
                    del pending[i]
    except BaseException:
        for r in rollouts:
            r.close()
        raise
    return results


def blocks(indices: Sequence[int], size: int) -> list[list[int]]:
    """``indices`` in consecutive groups of ``size`` (the last may be shorter): the fixed
    groups that roll out together, whichever worker takes them."""
    if size < 1:
        raise ValueError(f"block size {size} must be >= 1")
    return [list(indices[i:i + size]) for i in range(0, len(indices), size)]


__all__ = ["Request", "Rollout", "blocks", "run_lockstep", "run_serial"]
