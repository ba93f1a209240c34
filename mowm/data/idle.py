"""Idle frames of a demonstration: steps where the demonstrator does nothing observable.

A step ``k`` is idle when its action leaves the controller's commanded target where it was and
the fingers are at rest:

* relative actions (CALVIN's ``rel_actions``): every arm component ``|a_k[i]| < eps`` and the
  gripper command (the last component) equal to frame ``k - 1``'s;
* absolute actions (AgileX's joint targets): every component within ``eps`` of frame
  ``k - 1``'s action;
* and the finger openings (``FrameLayout.gripper_obs``, indices into ``robot_obs``) move less
  than ``FINGER_REST`` from frame ``k`` to ``k + 1`` (a gripper closing on a block is not idle:
  the closing is visible and the wait is part of the grasp).

The scripted expert (:mod:`mowm.sim.skills`) idles while the measured TCP settles on a target
already at its waypoint, after the fingers have closed, while a block comes to rest, and for up
to 145 steps when a ``move`` is blocked before its waypoint (``max_steps`` + ``settle``): 16 % of
the default training frames (``experiments/idle_actions.py``). ``robot_obs`` holds neither the
target nor a velocity, so at such a state the demonstrations answer "do nothing", and a policy
that imitates them can stay there for good. ``clips.idle: drop`` builds the clips on the
episode's non-idle frames only (the filter of no-op steps that OpenVLA applies to its LIBERO
and Bridge data); the first frame of an episode is never idle.
"""

from __future__ import annotations

import numpy as np

from mowm.data.formats import FrameLayout

FINGER_REST = 1e-4
"""Finger-opening change per step (m for CALVIN's gripper width) below which fingers rest."""


def idle_mask(actions: np.ndarray, robot_obs: np.ndarray, layout: FrameLayout,
              eps: float) -> np.ndarray:
    """[T] bool: which steps of one episode (``actions`` [T, A], ``robot_obs`` [T, R]) idle."""
    actions = np.asarray(actions, dtype=np.float64)
    robot_obs = np.asarray(robot_obs, dtype=np.float64)
    n = len(actions)
    same = np.zeros(n, bool)
    if layout.absolute_actions:
        same[1:] = np.abs(np.diff(actions, axis=0)).max(axis=1) < eps
    else:
        arm_still = np.abs(actions[:, :-1]).max(axis=1) < eps
        same[1:] = arm_still[1:] & (actions[1:, -1] == actions[:-1, -1])
    fingers = robot_obs[:, list(layout.gripper_obs)]
    moving = np.zeros(n, bool)
    if fingers.shape[1]:
        moving[:-1] = np.abs(np.diff(fingers, axis=0)).max(axis=1) >= FINGER_REST
    return same & ~moving


def active_frames(split, start: int, end: int, eps: float) -> np.ndarray:
    """Source frame ids of episode ``[start, end]`` (inclusive) of ``split`` that are not idle."""
    lay = split.layout
    rows = [split.frame(i, [lay.action_key, "robot_obs"]) for i in range(start, end + 1)]
    actions = np.stack([r[lay.action_key] for r in rows])
    robot_obs = np.stack([r["robot_obs"] for r in rows])
    return np.arange(start, end + 1)[~idle_mask(actions, robot_obs, lay, eps)]


__all__ = ["FINGER_REST", "active_frames", "idle_mask"]
