"""The embedded dual-arm table: two 6-joint arms with grippers, three cameras, 14-d joint control.

The stand-in for the paper's AgileX platform (4.1) that needs no robot: two xArm6 arms with
parallel grippers (pybullet_data; 6 joints + a gripper each, as the Piper) side by side on a
table, left arm (+y) first, facing +x. An action is 14 absolute joint targets, per arm 6 joint
angles (rad) and the gripper's drive angle (0 open .. :data:`GRIPPER_CLOSED` closed), held
for one control step of ``physics_hz / control_hz`` physics steps (30 Hz control, as the paper's
AgileX runs). The observation has ``qpos`` (the measured 14 values) and, when rendering, the
cameras of AgileX's rig: ``cam_high`` (top-down over the table) and ``cam_left_wrist`` /
``cam_right_wrist`` (on each gripper, looking along it).

The world is pybullet's deformable world, so a task may add a cloth (:mod:`.tasks`). A closed
gripper holds a cloth vertex by a soft-body anchor (created when the fingertips close within
:data:`GRASP_RADIUS` of a vertex, removed when it opens): pybullet's grippers cannot pinch its
cloth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet
import pybullet_data
from pybullet_utils import bullet_client

from mowm.agilex.assets import xarm_urdf

ARM_JOINTS = (1, 2, 3, 4, 5, 6)
GRIPPER_JOINTS = (8, 9, 10, 11, 12, 13)  # the drive joint and its five mimics (same target)
EE_LINK = 7  # the gripper's base
TCP_OFFSET = 0.17  # m from the gripper base to between the fingertips, along its z axis
GRIPPER_CLOSED = 0.85
GRASP_RADIUS = 0.035
BASES = ((0.0, 0.3, 0.0), (0.0, -0.3, 0.0))  # left arm first
HOME = (0.0, -0.2, -0.9, 0.0, 1.1, 0.0)  # gripper down in front of each base
CAMERAS = ("cam_high", "cam_left_wrist", "cam_right_wrist")
JOINTS = 14


@dataclass(frozen=True)
class DualArmConfig:
    """The table's options (``agilex`` params)."""

    image_size: int = 64
    robot_visual: str = "box"
    control_hz: int = 30
    physics_hz: int = 240
    render: bool = True


class DualArmEnv:
    """Two arms, a task's objects (:mod:`.tasks`) and the cameras."""

    def __init__(self, cfg: DualArmConfig = DualArmConfig()) -> None:
        if cfg.physics_hz % cfg.control_hz:
            raise ValueError(f"agilex: physics_hz {cfg.physics_hz} is not a multiple of "
                             f"control_hz {cfg.control_hz}")
        self.cfg = cfg
        self.pb = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.substeps = cfg.physics_hz // cfg.control_hz
        self.anchors: list[dict[int, int]] = [{}, {}]  # per arm: cloth vertex -> constraint id
        self.cloth: int | None = None
        self.objects: dict[str, int] = {}
        self._urdf = xarm_urdf(cfg.robot_visual)
        self.clear()

    def clear(self) -> None:
        """An empty table: the arms at :data:`HOME`, no task objects."""
        pb = self.pb
        pb.resetSimulation(pybullet.RESET_USE_DEFORMABLE_WORLD)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath())
        pb.setGravity(0, 0, -9.81)
        pb.setTimeStep(1.0 / self.cfg.physics_hz)
        self.table = pb.loadURDF("plane.urdf")
        self.arms = [pb.loadURDF(self._urdf, basePosition=b, useFixedBase=True) for b in BASES]
        self.cloth, self.objects, self.anchors = None, {}, [{}, {}]
        self.target = np.zeros(JOINTS)
        for a in range(2):
            self.target[7 * a:7 * a + 6] = HOME
        self.reset_joints(self.target)

    def reset_joints(self, q: np.ndarray) -> None:
        """Teleport both arms to joint values ``q`` [14] and hold them there."""
        for a, uid in enumerate(self.arms):
            for j, v in zip(ARM_JOINTS, q[7 * a:7 * a + 6], strict=True):
                self.pb.resetJointState(uid, j, float(v))
            for j in GRIPPER_JOINTS:
                self.pb.resetJointState(uid, j, float(q[7 * a + 6]))
        self.target = np.asarray(q, np.float64).copy()
        self._drive()

    # -- control -----------------------------------------------------------------------
    def _drive(self) -> None:
        pb = self.pb
        for a, uid in enumerate(self.arms):
            q = self.target[7 * a:7 * a + 7]
            pb.setJointMotorControlArray(uid, ARM_JOINTS, pybullet.POSITION_CONTROL,
                                         targetPositions=list(q[:6]), forces=[150.0] * 6,
                                         positionGains=[0.1] * 6)
            grip = float(np.clip(q[6], 0.0, GRIPPER_CLOSED))
            pb.setJointMotorControlArray(uid, GRIPPER_JOINTS, pybullet.POSITION_CONTROL,
                                         targetPositions=[grip] * 6, forces=[10.0] * 6)

    def step(self, action: np.ndarray) -> dict[str, np.ndarray]:
        """Hold the 14 joint targets for one control step; returns the observation."""
        action = np.asarray(action, np.float64)
        if action.shape != (JOINTS,) or not np.all(np.isfinite(action)):
            raise ValueError(f"a dual-arm action is {JOINTS} finite joint targets, got "
                             f"{action.shape}")
        self.target = action.copy()
        self._drive()
        for _ in range(self.substeps):
            self.pb.stepSimulation()
        self._update_grasps()
        return self.observe()

    def qpos(self) -> np.ndarray:
        """The measured 14 joint values (per arm 6 joints, then the gripper drive joint)."""
        out = []
        for uid in self.arms:
            states = self.pb.getJointStates(uid, [*ARM_JOINTS, GRIPPER_JOINTS[0]])
            out += [s[0] for s in states]
        return np.array(out, np.float64)

    def tcp(self, arm: int) -> tuple[np.ndarray, np.ndarray]:
        """The fingertip centre of ``arm`` (world xyz) and its gripper's orientation (xyzw)."""
        s = self.pb.getLinkState(self.arms[arm], EE_LINK, computeForwardKinematics=True)
        rot = np.array(self.pb.getMatrixFromQuaternion(s[5])).reshape(3, 3)
        return np.asarray(s[4]) + rot[:, 2] * TCP_OFFSET, np.asarray(s[5])

    def gripper_closed(self, arm: int) -> bool:
        return bool(self.target[7 * arm + 6] > GRIPPER_CLOSED / 2)

    # -- cloth grasps ---------------------------------------------------------------------
    def cloth_vertices(self) -> np.ndarray:
        """[V, 3] world positions of the cloth's simulated vertices."""
        if self.cloth is None:
            return np.zeros((0, 3))
        _, pos = self.pb.getMeshData(self.cloth, -1, flags=pybullet.MESH_DATA_SIMULATION_MESH)
        return np.asarray(pos, np.float64)

    def _update_grasps(self) -> None:
        if self.cloth is None:
            return
        verts = None
        for arm in range(2):
            held = self.anchors[arm]
            if not self.gripper_closed(arm):
                for cid in held.values():
                    self.pb.removeConstraint(cid)
                held.clear()
            elif not held:
                verts = self.cloth_vertices() if verts is None else verts
                d = np.linalg.norm(verts - self.tcp(arm)[0], axis=1)
                v = int(np.argmin(d))
                if d[v] < GRASP_RADIUS:
                    held[v] = self.pb.createSoftBodyAnchor(self.cloth, v, self.arms[arm],
                                                           EE_LINK)

    # -- cameras -----------------------------------------------------------------------
    def render(self) -> dict[str, np.ndarray]:
        """The three cameras' RGB images [S, S, 3] uint8 (TinyRenderer)."""
        s = self.cfg.image_size
        proj = self.pb.computeProjectionMatrixFOV(50, 1.0, 0.02, 3.0)
        # top-down over the workspace, the arms' bases at the image's lower corners
        views = {"cam_high": self.pb.computeViewMatrix([0.30, 0.0, 0.75], [0.36, 0.0, 0.0],
                                                       [1.0, 0.0, 0.0])}
        for arm, name in enumerate(CAMERAS[1:]):
            tip, orn = self.tcp(arm)
            rot = np.array(self.pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
            eye = tip - rot[:, 2] * 0.10 + rot[:, 0] * 0.09  # on the gripper's back, beside it
            views[name] = self.pb.computeViewMatrix(eye, tip + rot[:, 2] * 0.05, rot[:, 0])
        out = {}
        for name in CAMERAS:
            img = self.pb.getCameraImage(s, s, views[name], proj,
                                         renderer=pybullet.ER_TINY_RENDERER)[2]
            out[name] = np.asarray(img, np.uint8).reshape(s, s, 4)[:, :, :3].copy()
        return out

    def observe(self) -> dict[str, np.ndarray]:
        obs: dict[str, np.ndarray] = {"qpos": self.qpos()}
        if self.cfg.render:
            obs.update(self.render())
        return obs

    def close(self) -> None:
        try:
            self.pb.disconnect()
        except pybullet.error:
            pass


__all__ = ["CAMERAS", "DualArmConfig", "DualArmEnv", "GRIPPER_CLOSED", "JOINTS"]
