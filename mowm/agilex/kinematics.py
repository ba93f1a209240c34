"""Inverse kinematics of one arm of the dual-arm table, on a private kinematic copy.

pybullet's ``calculateInverseKinematics`` solves from the body's current joint values; the
expert must not move the simulated arms to plan, so each :class:`ArmKinematics` loads its own
arm into its own DIRECT client and iterates there (solve, set, measure) until the fingertips
are within tolerance.
"""

from __future__ import annotations

import numpy as np
import pybullet
from pybullet_utils import bullet_client

from mowm.agilex.assets import xarm_urdf
from mowm.agilex.env import ARM_JOINTS, EE_LINK, HOME, TCP_OFFSET

DOWN = (np.pi, 0.0, 0.0)  # gripper pointing down (euler xyz)


class ArmKinematics:
    """IK of an arm whose base stands at ``base`` (world xyz)."""

    def __init__(self, base: tuple[float, float, float]) -> None:
        self.pb = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.uid = self.pb.loadURDF(xarm_urdf("box"), basePosition=base, useFixedBase=True)
        info = [self.pb.getJointInfo(self.uid, j) for j in range(self.pb.getNumJoints(self.uid))]
        self.movable = [i[0] for i in info if i[2] != pybullet.JOINT_FIXED]
        self.lower = [i[8] for i in info if i[2] != pybullet.JOINT_FIXED]
        self.upper = [i[9] for i in info if i[2] != pybullet.JOINT_FIXED]

    def _set(self, q: np.ndarray) -> None:
        for j, v in zip(ARM_JOINTS, q, strict=True):
            self.pb.resetJointState(self.uid, j, float(v))

    def tcp(self, q: np.ndarray) -> np.ndarray:
        """The fingertip centre at arm joints ``q`` [6]."""
        self._set(q)
        s = self.pb.getLinkState(self.uid, EE_LINK, computeForwardKinematics=True)
        rot = np.array(self.pb.getMatrixFromQuaternion(s[5])).reshape(3, 3)
        return np.asarray(s[4]) + rot[:, 2] * TCP_OFFSET

    def solve(self, tcp: np.ndarray, yaw: float = 0.0, seed: np.ndarray | None = None,
              tol: float = 2e-3, iters: int = 8) -> np.ndarray:
        """Arm joints [6] that put the fingertips at ``tcp``, the gripper down at ``yaw``."""
        orn = self.pb.getQuaternionFromEuler((DOWN[0], DOWN[1], yaw))
        rot = np.array(self.pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        ee = np.asarray(tcp, np.float64) - rot[:, 2] * TCP_OFFSET
        q = np.array(HOME if seed is None else seed, np.float64)
        rest = list(HOME) + [0.0] * (len(self.movable) - 6)
        for _ in range(iters):
            self._set(q)
            sol = self.pb.calculateInverseKinematics(
                self.uid, EE_LINK, ee.tolist(), orn, lowerLimits=self.lower,
                upperLimits=self.upper, jointRanges=[u - lo for lo, u in
                                                     zip(self.lower, self.upper, strict=True)],
                restPoses=rest, maxNumIterations=200, residualThreshold=1e-5)
            q = np.asarray(sol[:6], np.float64)
            if np.linalg.norm(self.tcp(q) - tcp) < tol:
                break
        return q


__all__ = ["ArmKinematics", "DOWN"]
