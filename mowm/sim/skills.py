"""Motion skills of the scripted expert: closed-loop TCP moves, grasps and pushes that emit
CALVIN relative actions.

Every skill is a generator that reads the privileged simulator state after each step and
yields the next 7-d relative action; a skill returns True when its post-condition holds.
"""

from __future__ import annotations

import math
from collections.abc import Generator

import numpy as np

from mowm.sim.robot import MAX_REL_ORN, MAX_REL_POS, wrap

Actions = Generator[np.ndarray, None, bool]

SAFE_Z = 0.27
MAX_GRASP = 0.064  # widest block side the open fingers (72 mm apart) take with margin
YAW_CENTER = 3 * math.pi / 4  # TCP yaw (gripper down) at which joint 7 sits mid-range (q7 = 0)
SPEED = 0.6  # fraction of the maximal relative step (0.6 * 2 cm per control step)
TURN_SPEED = 0.8  # fraction of the maximal relative turn (0.8 * 0.05 rad per control step)
DOWN = (math.pi, 0.0)


def unwrap_yaw(yaw: float) -> float:
    """The yaw in [YAW_CENTER - pi, YAW_CENTER + pi): joint 7's reachable yaws lie inside it, so
    moving between two such yaws never crosses the joint limit."""
    lo = YAW_CENTER - math.pi
    return float((yaw - lo) % (2 * math.pi) + lo)


def canonical_yaw(yaw: float) -> float:
    """The gripper is symmetric under a half turn: the equivalent yaw nearest mid-range."""
    lo = YAW_CENTER - math.pi / 2
    return float((yaw - lo) % math.pi + lo)


def closing_yaw(axis_angle: float, ref: float = YAW_CENTER) -> float:
    """TCP yaw whose finger-closing axis lies along ``axis_angle`` (mod pi), nearest ``ref``.

    The Panda's fingers close along the TCP frame's axis at angle ``yaw - pi/2``."""
    base = axis_angle + math.pi / 2
    cands = [base + k * math.pi for k in range(-4, 5)]
    return float(min(cands, key=lambda c: abs(c - ref)))


class Skills:
    """Skills bound to one :class:`~mowm.sim.env.PlayTableEnv`."""

    def __init__(self, env):
        self.env = env
        self.pb = env.pb

    @property
    def robot(self):
        """The env's robot (a reset rebuilds the world, and the robot with it)."""
        return self.env.robot

    # -- primitives ------------------------------------------------------------------------
    def action_towards(self, pos, yaw: float, grip: int, speed: float = SPEED) -> np.ndarray:
        """One relative action moving the target pose towards (pos, yaw) by at most ``speed``."""
        r = self.robot
        d = (np.asarray(pos, dtype=float) - r.target_pos) / MAX_REL_POS
        n = np.abs(d).max()
        if n > speed:
            d = d * (speed / n)
        o = np.array([wrap(DOWN[0] - r.target_orn[0]), wrap(DOWN[1] - r.target_orn[1]),
                      yaw - unwrap_yaw(r.target_orn[2])]) / MAX_REL_ORN
        o = np.clip(o, -TURN_SPEED, TURN_SPEED)
        return np.concatenate([d, o, [float(grip)]])

    def tcp(self) -> np.ndarray:
        return self.robot.tcp_pose()[0]

    def yaw(self) -> float:
        """The commanded TCP yaw, unwrapped (see :func:`unwrap_yaw`)."""
        return unwrap_yaw(float(self.robot.target_orn[2]))

    def move(self, pos, yaw: float | None = None, grip: int | None = None, tol: float = 0.006,
             max_steps: int = 120, speed: float = SPEED, settle: int = 25,
             canonical: bool = True) -> Actions:
        """Drive the TCP to ``pos`` (and ``yaw``); True once within ``tol`` of it.

        ``yaw`` is taken modulo a half turn (the fingers are symmetric) unless ``canonical`` is
        False, as when a held block must turn by a given angle."""
        yaw = self.yaw() if yaw is None else (canonical_yaw(yaw) if canonical else unwrap_yaw(yaw))
        grip = self.robot.gripper_action if grip is None else grip
        pos = np.asarray(pos, dtype=float)
        for _ in range(max_steps):
            yield self.action_towards(pos, yaw, grip, speed)
            at_target = np.abs(self.robot.target_pos - pos).max() < 1e-4
            if at_target and self._reached(pos, yaw, tol):
                return True
        for _ in range(settle):
            if self._reached(pos, yaw, tol):
                return True
            yield self.action_towards(pos, yaw, grip, speed)
        return False

    def _reached(self, pos: np.ndarray, yaw: float, tol: float) -> bool:
        pose, orn = self.robot.tcp_pose()
        yaw_err = abs(float(wrap(orn[2] - yaw)))
        target_yaw_err = abs(float(wrap(self.robot.target_orn[2] - yaw)))
        return bool(np.linalg.norm(pose - pos) < tol and yaw_err < 0.05 and target_yaw_err < 1e-3)

    def hold(self, steps: int, grip: int | None = None) -> Actions:
        """Keep the pose for ``steps`` steps (e.g. while the fingers close)."""
        grip = self.robot.gripper_action if grip is None else grip
        for _ in range(steps):
            yield self.action_towards(self.robot.target_pos, self.yaw(), grip)
        return True

    def lift_to_safe(self, grip: int | None = None, z: float = SAFE_Z) -> Actions:
        """Straight up to the travel height, keeping x, y."""
        p = self.tcp()
        target = np.array([p[0], p[1], max(z, p[2])])
        return (yield from self.move(target, grip=grip, tol=0.02))

    def travel(self, pos, yaw: float, grip: int | None = None, z: float = SAFE_Z,
               canonical: bool = True) -> Actions:
        """Up to the travel height, across, then down to ``pos``."""
        yield from self.lift_to_safe(grip, z)
        above = np.array([pos[0], pos[1], max(z, pos[2])])
        yield from self.move(above, yaw, grip, tol=0.02, speed=SPEED, canonical=canonical)
        return (yield from self.move(pos, yaw, grip, speed=0.4, canonical=canonical))

    def open_gripper(self, steps: int = 10) -> Actions:
        return (yield from self.hold(steps, grip=1))

    def close_gripper(self, steps: int = 14) -> Actions:
        return (yield from self.hold(steps, grip=-1))

    # -- state queries ---------------------------------------------------------------------
    def block_pose(self, name: str) -> tuple[np.ndarray, float]:
        p, q = self.pb.getBasePositionAndOrientation(self.env.blocks[name])
        return np.array(p), float(self.pb.getEulerFromQuaternion(q)[2])

    def block_size(self, name: str) -> np.ndarray:
        from mowm.sim.assets import BLOCKS

        return np.array(next(b.size for b in BLOCKS if b.name == name))

    def holding(self, name: str) -> bool:
        """Both fingers touch the block."""
        uid = self.env.blocks[name]
        links = {c[3] for c in self.pb.getContactPoints(bodyA=self.robot.uid, bodyB=uid)}
        return {9, 10} <= links

    def held_block(self) -> str | None:
        for name in self.env.blocks:
            if self.holding(name):
                return name
        return None

    # -- grasping --------------------------------------------------------------------------
    def block_axes(self, name: str) -> tuple[list[tuple[float, float]], float]:
        """The block's two most horizontal box axes as (angle in the xy-plane, side length),
        and its height along the most vertical axis (also right for a block on its side)."""
        _, q = self.pb.getBasePositionAndOrientation(self.env.blocks[name])
        rot = np.array(self.pb.getMatrixFromQuaternion(q)).reshape(3, 3)
        size = self.block_size(name)
        up = int(np.argmax(np.abs(rot[2])))
        axes = [(math.atan2(rot[1, i], rot[0, i]), float(size[i])) for i in range(3) if i != up]
        return axes, float(size[up])

    def grasp_yaw(self, name: str, ref: float = YAW_CENTER, axis: float | None = None) -> float:
        """TCP yaw that closes the fingers across a side of the block that fits between them:
        the narrow side, or, when ``axis`` (a preferred closing direction) is given, the
        fitting side closest to it. Among the equivalent yaws, the one nearest ``ref``."""
        axes, _ = self.block_axes(name)
        axes.sort(key=lambda a: a[1])
        sides = [a for a, length in axes if length <= MAX_GRASP] or [axes[0][0]]
        if axis is not None:
            def dist(a: float) -> float:
                return abs((a - axis + math.pi / 2) % math.pi - math.pi / 2)
            return closing_yaw(min(sides, key=dist), ref)
        return closing_yaw(sides[0], ref)

    def grasp_height(self, name: str) -> float:
        """TCP height of a grasp: the block's middle, fingertips clear of a shelf's rim."""
        p, _ = self.block_pose(name)
        _, h = self.block_axes(name)
        bottom = p[2] - h / 2
        return float(max(p[2], bottom + 0.014, bottom + self.env.layout.shelf_rim + 0.014))

    def pick(self, name: str, lift: float = 0.12, tries: int = 3, ref: float = YAW_CENTER,
             canonical: bool = True, axis: float | None = None) -> Actions:
        """Grasp ``name`` from above and lift it by ``lift``; re-grasps on failure."""
        for _ in range(tries):
            yield from self.wait_still(name)
            p, _ = self.block_pose(name)
            yaw = self.grasp_yaw(name, ref, axis)
            yield from self.open_gripper(2)
            yield from self.travel((p[0], p[1], p[2] + 0.08), yaw, grip=1, canonical=canonical)
            p, _ = self.block_pose(name)  # it may have moved meanwhile: aim again
            yaw = self.grasp_yaw(name, ref, axis)
            yield from self.move((p[0], p[1], p[2] + 0.08), yaw, grip=1, tol=0.01,
                                 canonical=canonical)
            yield from self.move((p[0], p[1], self.grasp_height(name)), yaw, grip=1, speed=0.3,
                                 canonical=canonical)
            yield from self.close_gripper()
            if not self.holding(name):
                yield from self.open_gripper()
                yield from self.lift_to_safe(grip=1)
                continue
            start = self.block_pose(name)[0][2]
            target = self.tcp() + np.array([0, 0, lift])
            yield from self.move(target, grip=-1, speed=0.35, tol=0.01)
            if self.holding(name) and self.block_pose(name)[0][2] > start + lift / 2:
                return True
            yield from self.open_gripper()
            yield from self.lift_to_safe(grip=1)
        return False

    def wait_still(self, name: str, max_steps: int = 30) -> Actions:
        """Hold the pose until the block has come to rest (e.g. after a fall)."""
        for _ in range(max_steps):
            v, w = self.pb.getBaseVelocity(self.env.blocks[name])
            if np.linalg.norm(v) < 0.01 and np.linalg.norm(w) < 0.1:
                return True
            yield self.action_towards(self.robot.target_pos, self.yaw(), self.robot.gripper_action)
        return False

    def release_at(self, pos, yaw: float) -> Actions:
        """Carry the held block to ``pos`` (TCP position), open, and retreat upwards."""
        yield from self.travel(pos, yaw, grip=-1)
        yield from self.open_gripper(12)
        p = self.tcp()
        yield from self.move((p[0], p[1], p[2] + 0.08), grip=1, tol=0.015, speed=0.4)
        return True

    # -- contact skills --------------------------------------------------------------------
    def push_line(self, start, end, yaw: float, speed: float = 0.35) -> Actions:
        """Closed gripper: descend at ``start`` and push along a straight line to ``end``."""
        start = np.asarray(start, dtype=float)
        yield from self.travel(start + np.array([0, 0, 0.06]), yaw, grip=-1)
        yield from self.move(start, yaw, grip=-1, speed=0.3)
        yield from self.move(end, yaw, grip=-1, speed=speed, max_steps=90, settle=5)
        return True
