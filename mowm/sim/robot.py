"""The Franka Panda of the play table: IK control of the TCP and the gripper, CALVIN's action
conventions and its 15-d ``robot_obs``.

Actions (CALVIN): relative ``[dx, dy, dz, droll, dpitch, dyaw, gripper]`` in [-1, 1], scaled by
``MAX_REL_POS`` (0.02 m, i.e. a displacement times 50) and ``MAX_REL_ORN`` (0.05 rad, times 20)
and added to the previous *target* pose; or absolute ``((x, y, z), (roll, pitch, yaw), gripper)``.
Gripper +1 opens, -1 closes.
"""

from __future__ import annotations

import math

import numpy as np

MAX_REL_POS = 0.02
MAX_REL_ORN = 0.05
ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
TCP_LINK = 11
ARM_FORCES = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
NEUTRAL_JOINTS = (0.0, -0.25, 0.0, -2.2, 0.0, 1.95, math.pi / 4)
GRIPPER_FORCE = 40.0
MAX_WIDTH = 0.08


def wrap(a: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


class Panda:
    """IK-driven Panda on a bullet client ``pb``."""

    def __init__(self, pb, urdf: str, base_pos=(0.0, 0.0, 0.0), base_yaw: float = math.pi / 2):
        self.pb = pb
        orn = pb.getQuaternionFromEuler((0, 0, base_yaw))
        self.uid = pb.loadURDF(urdf, base_pos, orn, useFixedBase=True,
                               flags=pb.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT)
        info = [pb.getJointInfo(self.uid, j) for j in ARM_JOINTS]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])
        for j in FINGER_JOINTS:
            pb.changeDynamics(self.uid, j, lateralFriction=2.0, spinningFriction=0.01,
                              frictionAnchor=True)
        self.target_pos = np.zeros(3)
        self.target_orn = np.zeros(3)
        self.gripper_action = 1
        self.reset()

    # -- state ---------------------------------------------------------------------------
    def reset(self, robot_obs: np.ndarray | None = None) -> None:
        """Set joints from a CALVIN ``robot_obs`` (15,) or to the neutral pose."""
        pb = self.pb
        if robot_obs is None:
            joints, width, grip = np.array(NEUTRAL_JOINTS), MAX_WIDTH, 1
        else:
            robot_obs = np.asarray(robot_obs, dtype=float)
            joints, width, grip = robot_obs[7:14], float(robot_obs[6]), int(robot_obs[14])
        for j, q in zip(ARM_JOINTS, joints, strict=False):
            pb.resetJointState(self.uid, j, float(q))
        for j in FINGER_JOINTS:
            pb.resetJointState(self.uid, j, width / 2)
        self.gripper_action = 1 if grip >= 0 else -1
        pos, orn = self.tcp_pose()
        self.target_pos, self.target_orn = pos, orn
        self._command(joints)
        self._command_gripper()

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """TCP position and euler orientation (xyz, as pybullet's getEulerFromQuaternion)."""
        st = self.pb.getLinkState(self.uid, TCP_LINK, computeForwardKinematics=True)
        return np.array(st[4]), np.array(self.pb.getEulerFromQuaternion(st[5]))

    def joint_positions(self) -> np.ndarray:
        return np.array([s[0] for s in self.pb.getJointStates(self.uid, ARM_JOINTS)])

    def gripper_width(self) -> float:
        return float(sum(s[0] for s in self.pb.getJointStates(self.uid, FINGER_JOINTS)))

    def robot_obs(self) -> np.ndarray:
        """CALVIN's robot_obs: tcp pos (3), tcp euler (3), gripper width (1), arm joints (7),
        gripper action (1)."""
        pos, orn = self.tcp_pose()
        return np.concatenate([pos, orn, [self.gripper_width()], self.joint_positions(),
                               [float(self.gripper_action)]]).astype(np.float64)

    # -- actions -------------------------------------------------------------------------
    def apply_action(self, action) -> np.ndarray:
        """Apply a relative 7-d or an absolute (pos, orn, gripper) action; returns the absolute
        action (target pos 3, target euler 3, gripper 1) it resolved to."""
        if isinstance(action, (tuple, list)) and len(action) == 3:
            pos = np.asarray(action[0], dtype=float)
            orn = np.asarray(action[1], dtype=float)
            grip = float(np.asarray(action[2]).reshape(-1)[0])
            if orn.shape == (4,):
                orn = np.array(self.pb.getEulerFromQuaternion(orn))
        else:
            a = np.asarray(action, dtype=float).reshape(-1)
            if a.shape != (7,):
                raise ValueError(
                    f"action must be 7-d relative or (pos, orn, gripper); got {a.shape}")
            a = np.clip(a, -1.0, 1.0)
            pos = self.target_pos + a[:3] * MAX_REL_POS
            orn = wrap(self.target_orn + a[3:6] * MAX_REL_ORN)
            grip = a[6]
        self.target_pos, self.target_orn = pos, np.asarray(wrap(orn))
        self.gripper_action = 1 if grip > 0 else -1
        quat = self.pb.getQuaternionFromEuler(self.target_orn.tolist())
        joints = self.pb.calculateInverseKinematics(
            self.uid, TCP_LINK, self.target_pos.tolist(), quat,
            lowerLimits=self.lower.tolist() + [0, 0],
            upperLimits=self.upper.tolist() + [0.04, 0.04],
            jointRanges=(self.upper - self.lower).tolist() + [0.04, 0.04],
            restPoses=list(NEUTRAL_JOINTS) + [0.02, 0.02], maxNumIterations=50,
            residualThreshold=1e-4)
        self._command(np.asarray(joints[:7]))
        self._command_gripper()
        return np.concatenate([self.target_pos, self.target_orn, [float(self.gripper_action)]])

    def _command(self, joints: np.ndarray) -> None:
        self.pb.setJointMotorControlArray(
            self.uid, list(ARM_JOINTS), self.pb.POSITION_CONTROL,
            targetPositions=[float(q) for q in joints], forces=list(ARM_FORCES),
            positionGains=[0.2] * 7)

    def _command_gripper(self) -> None:
        w = MAX_WIDTH / 2 if self.gripper_action > 0 else 0.0
        self.pb.setJointMotorControlArray(
            self.uid, list(FINGER_JOINTS), self.pb.POSITION_CONTROL, targetPositions=[w, w],
            forces=[GRIPPER_FORCE] * 2, positionGains=[0.05] * 2)
