"""The dual-arm table's bimanual tasks: scene setup, success oracle and the expert's plan.

Each task (registered in :data:`TASKS`) sets its objects up on an empty table from an rng,
judges success from the simulator's state, and plans the scripted expert's motion as
:class:`Segment` s, both arms moving at once (:mod:`.expert` turns them into joint targets).

* ``fold_cloth`` ("fold the cloth in half"): the paper's AgileX task is folding a T-shirt; here a
  square cloth (pybullet's deformable ``cloth_z_up.obj``, 5 x 5 vertices) lies in front of the
  arms and each arm brings one far corner onto the near corner on its side. Success: both far
  corners within :data:`FOLD_TOLERANCE` (in the table plane) of their near corners, the near
  corners where they were, the cloth released and lying on the table.
* ``push_together`` ("push the two blocks together"): one block on each arm's side, facing each
  other; each arm pushes its block towards the middle. Success: the blocks' centres within
  :data:`TOGETHER_DISTANCE`, both near the middle line and on the table.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mowm.agilex.env import DualArmEnv
from mowm.registry import Registry

FOLD_TOLERANCE = 0.045  # m, far corner to near corner in the table plane
TOGETHER_DISTANCE = 0.075  # m between the block centres
BLOCK = 0.04  # m, cube edge


@dataclass(frozen=True)
class Segment:
    """One move of both arms: per arm the fingertip goal (xyz), the gripper's yaw and whether
    it is closed during the move; ``steps`` at least (the expert takes more for long moves)."""

    goals: tuple[tuple[float, float, float], tuple[float, float, float]]
    closed: tuple[bool, bool]
    yaw: tuple[float, float] = (0.0, 0.0)
    steps: int = 1


@dataclass
class Task:
    """A bimanual task; subclasses set ``name``/``instruction`` and the three methods."""

    name: str = ""
    instruction: str = ""
    state: dict[str, Any] = field(default_factory=dict)

    def setup(self, env: DualArmEnv, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def success(self, env: DualArmEnv) -> bool:
        raise NotImplementedError

    def plan(self, env: DualArmEnv) -> list[Segment]:
        raise NotImplementedError


TASKS: Registry[type[Task]] = Registry("dual-arm task")


def _settle(env: DualArmEnv, steps: int) -> None:
    for _ in range(steps):
        env.step(env.target)


@TASKS.register("fold_cloth")
@dataclass
class FoldCloth(Task):
    name: str = "fold_cloth"
    instruction: str = "fold the cloth in half"
    half_size: float = 0.11

    def setup(self, env: DualArmEnv, rng: np.random.Generator) -> None:
        centre = (0.40 + rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), 0.004)
        env.cloth = env.pb.loadSoftBody(
            "cloth_z_up.obj", basePosition=centre, scale=self.half_size, mass=0.3,
            useNeoHookean=0, useBendingSprings=0, useMassSpring=1, springElasticStiffness=40,
            springDampingStiffness=0.1, springDampingAllDirections=1, useSelfCollision=0,
            frictionCoeff=2.0, useFaceContact=1)  # lighter or smoother: the lifted corner
        # drags the whole cloth along (0.04 kg, friction 0.8: the near corner slid 9.0 cm,
        # experiments/agilex_probes.py fold)
        env.pb.changeVisualShape(env.cloth, -1, rgbaColor=(0.9, 0.5, 0.15, 1.0))
        env.pb.changeDynamics(env.table, -1, lateralFriction=1.0)
        _settle(env, 10)
        v = env.cloth_vertices()
        corner = {"far_left": np.argmax(v[:, 0] + v[:, 1]),
                  "far_right": np.argmax(v[:, 0] - v[:, 1]),
                  "near_left": np.argmax(-v[:, 0] + v[:, 1]),
                  "near_right": np.argmax(-v[:, 0] - v[:, 1])}
        self.state = {"corners": {k: int(i) for k, i in corner.items()}, "start": v.copy()}

    def success(self, env: DualArmEnv) -> bool:
        v, c, start = env.cloth_vertices(), self.state["corners"], self.state["start"]
        if any(env.anchors[a] for a in range(2)) or v[:, 2].max() > 0.08:
            return False
        for side in ("left", "right"):
            far, near = c[f"far_{side}"], c[f"near_{side}"]
            if np.linalg.norm(v[far, :2] - v[near, :2]) > FOLD_TOLERANCE:
                return False
            if np.linalg.norm(v[near, :2] - start[near, :2]) > 0.05:
                return False
        return True

    def plan(self, env: DualArmEnv) -> list[Segment]:
        v, c = env.cloth_vertices(), self.state["corners"]
        far = [v[c["far_left"]], v[c["far_right"]]]
        near = [v[c["near_left"]], v[c["near_right"]]]

        def at(points, dz, dx=0.0):
            return tuple(tuple(float(x) for x in p + (dx, 0.0, dz)) for p in points)

        return [
            Segment(at(far, 0.08), (False, False), steps=20),
            Segment(at(far, 0.005), (False, False), steps=10),
            Segment(at(far, 0.005), (True, True), steps=6),
            Segment(at(far, 0.12), (True, True), steps=15),
            Segment(at(near, 0.12, 0.03), (True, True), steps=25),
            Segment(at(near, 0.02, 0.015), (True, True), steps=10),
            Segment(at(near, 0.02, 0.015), (False, False), steps=6),
            Segment(at(near, 0.12, 0.015), (False, False), steps=12),
        ]


@TASKS.register("push_together")
@dataclass
class PushTogether(Task):
    name: str = "push_together"
    instruction: str = "push the two blocks together"

    def setup(self, env: DualArmEnv, rng: np.random.Generator) -> None:
        pb = env.pb
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[BLOCK / 2] * 3)
        x = rng.uniform(0.36, 0.46)  # facing each other: pushed along y they meet
        for name, side, rgba in (("block_left", 1, (0.85, 0.12, 0.12, 1)),
                                 ("block_right", -1, (0.15, 0.3, 0.9, 1))):
            vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[BLOCK / 2] * 3, rgbaColor=rgba)
            pos = (x + rng.uniform(-0.015, 0.015), side * rng.uniform(0.13, 0.19), BLOCK / 2)
            env.objects[name] = pb.createMultiBody(0.1, shape, vis, pos)
            pb.changeDynamics(env.objects[name], -1, lateralFriction=0.6)
        _settle(env, 5)

    def blocks(self, env: DualArmEnv) -> np.ndarray:
        return np.array([env.pb.getBasePositionAndOrientation(env.objects[n])[0]
                         for n in ("block_left", "block_right")])

    def success(self, env: DualArmEnv) -> bool:
        b = self.blocks(env)
        return bool(np.linalg.norm(b[0] - b[1]) < TOGETHER_DISTANCE
                    and np.all(np.abs(b[:, 1]) < 0.06) and np.all(b[:, 2] < BLOCK))

    def plan(self, env: DualArmEnv) -> list[Segment]:
        b = self.blocks(env)
        reach = BLOCK / 2 + 0.022  # block half + half the closed fingers' thickness
        z = BLOCK / 2

        def beside(dy_out: float, h: float):
            return tuple((float(p[0]), float(p[1] + s * dy_out), h)
                         for p, s in zip(b, (1, -1), strict=True))

        end = tuple((float(p[0]), s * (0.022 + reach), z) for p, s in zip(b, (1, -1), strict=True))
        lift = tuple((x, y, 0.12) for x, y, _ in end)
        yaw = (np.pi / 2, np.pi / 2)
        return [
            Segment(beside(reach + 0.04, 0.10), (True, True), yaw, steps=20),
            Segment(beside(reach + 0.02, z), (True, True), yaw, steps=10),
            Segment(end, (True, True), yaw, steps=25),
            Segment(lift, (True, True), yaw, steps=10),
        ]


def make_task(name: str) -> Task:
    """A fresh task object of ``name`` (its state is per episode)."""
    return TASKS.get(name)()


__all__ = ["FoldCloth", "PushTogether", "Segment", "TASKS", "Task", "make_task"]
