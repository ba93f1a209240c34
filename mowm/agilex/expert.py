"""The dual-arm table's scripted expert and the episode it records.

:func:`expert_actions` turns a task's :class:`~mowm.agilex.tasks.Segment` s into 14-d joint
targets: per segment both arms' fingertips move on straight lines (at most :data:`MAX_STEP` per
control step, at least the segment's ``steps``) and every waypoint is solved by the arm's
inverse kinematics (:mod:`.kinematics`), seeded with the previous solution so the joints move
smoothly. :func:`record_episode` plays them and keeps per step the measured ``qpos``, the
three camera images before the step and the action: the HDF5 layout's arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mowm.agilex.env import BASES, GRIPPER_CLOSED, JOINTS, DualArmEnv
from mowm.agilex.kinematics import ArmKinematics
from mowm.agilex.tasks import Segment, Task

MAX_STEP = 0.01  # m of fingertip travel per control step (0.3 m/s at 30 Hz)
_KIN: list[ArmKinematics] = []


def kinematics() -> list[ArmKinematics]:
    """One kinematic copy per arm (made once per process)."""
    if not _KIN:
        _KIN.extend(ArmKinematics(b) for b in BASES)
    return _KIN


def expert_actions(env: DualArmEnv, segments: list[Segment]) -> list[np.ndarray]:
    """The joint targets [14] of every control step of ``segments``, from the arms' state."""
    kin = kinematics()
    q = env.target.copy()
    tips = [env.tcp(a)[0] for a in range(2)]
    yaws = [0.0, 0.0]
    out = []
    for seg in segments:
        goals = [np.asarray(g, np.float64) for g in seg.goals]
        dist = max(float(np.linalg.norm(g - t)) for g, t in zip(goals, tips, strict=True))
        n = max(seg.steps, int(np.ceil(dist / MAX_STEP)))
        for i in range(1, n + 1):
            f = i / n
            action = q.copy()
            for a in range(2):
                tip = tips[a] + f * (goals[a] - tips[a])
                yaw = yaws[a] + f * (seg.yaw[a] - yaws[a])
                action[7 * a:7 * a + 6] = kin[a].solve(tip, yaw, seed=q[7 * a:7 * a + 6])
                action[7 * a + 6] = GRIPPER_CLOSED if seg.closed[a] else 0.0
            out.append(action)
            q = action
        tips, yaws = goals, list(seg.yaw)
    return out


def record_episode(env: DualArmEnv, task: Task, rng: np.random.Generator) -> dict[str, Any]:
    """Set ``task`` up on a cleared table, play the expert, and return the episode:
    ``qpos`` / ``action`` [T, 14], per camera [T, S, S, 3] images, ``success``."""
    env.clear()
    task.setup(env, rng)
    actions = expert_actions(env, task.plan(env))
    qpos, images = [], []
    obs = env.observe()
    for act in actions:
        qpos.append(obs["qpos"])
        images.append({k: v for k, v in obs.items() if k != "qpos"})
        obs = env.step(act)
    for _ in range(10):  # let the scene come to rest before judging
        env.step(env.target)
    cams = images[0].keys() if images and images[0] else ()
    return {"qpos": np.array(qpos).reshape(-1, JOINTS), "action": np.array(actions),
            "images": {c: np.stack([im[c] for im in images]) for c in cams},
            "success": task.success(env)}


__all__ = ["MAX_STEP", "expert_actions", "kinematics", "record_episode"]
