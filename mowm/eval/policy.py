"""Policies the CALVIN-protocol evaluator can run, and the registry that names them.

A policy follows CALVIN's model interface: ``reset()`` at the start of every subtask and
``step(obs, instruction) -> action`` (a 7-d relative action) once per control step. It declares
``needs_images``: when false the evaluator builds its env without rendering (the software renderer
is the cost of the simulator). :data:`POLICIES` maps a name to a factory ``factory(env, params)``;
a factory may itself carry ``needs_images`` (e.g. a class with that class attribute), which lets
the evaluator build the right env before it calls the factory.

The ``expert`` policy drives the privileged scripted expert of :mod:`mowm.sim.expert` from the
instruction text alone (the instruction is mapped back to its task).
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from typing import Any, Protocol, runtime_checkable

import numpy as np

from mowm.config import Params
from mowm.registry import Registry, import_plugins
from mowm.sim.language import EVAL_ANNOTATIONS, TRAIN_ANNOTATIONS


@runtime_checkable
class Controller(Protocol):
    """CALVIN's model interface: what an evaluation steps (the expert, a trained policy's
    planner). Not :class:`mowm.policy.Policy`, the trained network a planner wraps."""

    needs_images: bool

    def reset(self) -> None:
        """Forget the current subtask (called before every subtask of a chain)."""

    def step(self, obs: dict, instruction: str) -> np.ndarray:
        """The 7-d relative action for observation ``obs`` under ``instruction``."""


PolicyFactory = Callable[[Any, Params], Controller]
POLICIES: Registry[PolicyFactory] = Registry("policy")
"""Policy factories ``factory(env, params) -> Controller`` by name."""

POLICY_MODULES: tuple[str, ...] = ("mowm.policy.planner",)
"""Modules that register further policies when imported (the learned MoWM planners)."""


def load_policies() -> list[str]:
    """Import :data:`POLICY_MODULES`; returns the registered policy names."""
    import_plugins(POLICY_MODULES, "policy")
    return POLICIES.names()


def factory_identity(factory: PolicyFactory, params: Params) -> str | None:
    """What decides a chain besides the code (e.g. a hash of trained weights), if the factory
    says: part of the resume header, so a retrained policy never resumes old chains."""
    identity = getattr(factory, "identity", None)
    return None if identity is None else str(identity(params))


def factory_needs_images(factory: PolicyFactory) -> bool:
    """Whether a factory's policies need rendered images (true unless it says otherwise)."""
    return bool(getattr(factory, "needs_images", True))


def _build_instruction_index() -> dict[str, str]:
    index: dict[str, str] = {}
    pairs = [(p, t) for t, p in EVAL_ANNOTATIONS.items()]
    pairs += [(p, t) for t, ps in TRAIN_ANNOTATIONS.items() for p in ps]
    for phrase, task in pairs:
        key = _normalise(phrase)
        if index.get(key, task) != task:
            raise ValueError(f"instruction {phrase!r} names two tasks: {index[key]}, {task}")
        index[key] = task
    return index


def _normalise(text: str) -> str:
    return " ".join(text.lower().split())


_INSTRUCTIONS: dict[str, str] = _build_instruction_index()


def instruction_to_task(instruction: str) -> str:
    """The CALVIN task an evaluation or training instruction names (case and spacing ignored).

    Raises:
        KeyError: if the instruction is none of :data:`EVAL_ANNOTATIONS` or
            :data:`TRAIN_ANNOTATIONS`.
    """
    task = _INSTRUCTIONS.get(_normalise(instruction))
    if task is None:
        raise KeyError(f"unknown instruction {instruction!r}: not an evaluation or training "
                       "annotation of any task")
    return task


@POLICIES.register("expert")
class ExpertPolicy:
    """The scripted expert behind the policy interface (privileged: it reads the simulator).

    A new plan starts on :meth:`reset` or when the instruction changes; once the plan is
    exhausted (done or given up) the policy holds still with the current gripper state.
    """

    needs_images = False

    def __init__(self, env: Any, params: Params | None = None):
        self.env = env
        self.params = params
        self.task: str | None = None
        self._instruction: str | None = None
        self._plan: Generator[np.ndarray, None, bool] | None = None

    def reset(self) -> None:
        """Drop the current plan; the next :meth:`step` starts a fresh one."""
        self._instruction = None
        self._plan = None
        self.task = None

    def step(self, obs: dict, instruction: str) -> np.ndarray:
        """The plan's next action, or a hold-still action once the plan is exhausted."""
        if instruction != self._instruction:
            from mowm.sim.expert import Expert

            self.task = instruction_to_task(instruction)
            self._instruction = instruction
            self._plan = Expert(self.env).plan(self.task)
        if self._plan is not None:
            try:
                return np.asarray(next(self._plan), dtype=float)
            except StopIteration:
                self._plan = None
        return self.hold_action()

    def hold_action(self) -> np.ndarray:
        """Zero motion with the current gripper state."""
        action = np.zeros(7)
        action[6] = float(self.env.robot.gripper_action)
        return action


__all__ = ["POLICIES", "POLICY_MODULES", "Controller", "ExpertPolicy", "PolicyFactory",
           "factory_identity", "factory_needs_images", "instruction_to_task", "load_policies"]
