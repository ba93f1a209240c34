"""The CALVIN-protocol play table: a pybullet Franka Panda at a desk with a sliding door, a
drawer, a button that toggles a green LED, a switch that toggles a lightbulb and three blocks.

The interface is calvin_env's, so an evaluator written for CALVIN runs on it unchanged:
``reset(robot_obs=None, scene_obs=None) -> obs``, ``step(action) -> (obs, 0, False, info)``,
``get_info()``, ``obs = {"rgb_obs": {"rgb_static", "rgb_gripper"}, "robot_obs", "scene_obs"}``.
``rgb_obs`` is a :class:`~mowm.sim.observation.LazyImages`: a camera is rendered when it is
read (before the next ``step``), so steps whose images nobody reads cost no rendering.
Physics at 240 Hz, control at 30 Hz; deterministic for a given seed and action sequence.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet
from pybullet_utils import bullet_client

from mowm.sim import assets
from mowm.sim.camera import Camera, gripper_view, static_view
from mowm.sim.observation import LazyImages
from mowm.sim.robot import Panda
from mowm.sim.scenes import Layout, get_layout

PHYSICS_HZ = 240
CONTROL_HZ = 30
BLOCK_NAMES = tuple(b.name for b in assets.BLOCKS)
DOORS = {"base__slide": "slide_link", "base__drawer": "drawer_link"}
BUTTON_TRIGGER = 0.008
SWITCH_TRIGGER = 0.04
SETTLE_STEPS = 12
FLOOR_Z = -0.64


@dataclass(frozen=True)
class EnvConfig:
    """Rendering and robot options of the play table."""

    image_size: int = 64
    gripper_camera: bool = False
    gripper_image_size: int = 64
    robot_visual: str = "collision"
    render: bool = True


class PlayTableEnv:
    """One play-table scene in its own pybullet client.

    ``seed`` is kept for calvin_env's signature: the env itself draws nothing at random (start
    states come from the caller, e.g. :func:`mowm.sim.states.scene_obs_for_state`)."""

    def __init__(self, scene: str | Layout = "A", config: EnvConfig | None = None, seed: int = 0):
        self.layout = scene if isinstance(scene, Layout) else get_layout(scene)
        self.cfg = config or EnvConfig()
        self.seed = seed
        self.pb = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.tick = 0  # advances whenever the simulation does (observations' images expire)
        self.static_cam = Camera(*static_view(), self.cfg.image_size)
        self.reset()

    # -- construction helpers ------------------------------------------------------------
    def _build(self) -> None:
        """(Re)build the world from scratch: every episode starts in a fresh simulation, so it
        never depends on what the client simulated before (contact caches, solver warm starts,
        which ``restoreState`` does not fully reset)."""
        pb = self.pb
        pb.resetSimulation()
        pb.setPhysicsEngineParameter(fixedTimeStep=1.0 / PHYSICS_HZ, numSolverIterations=100,
                                     deterministicOverlappingPairs=1)
        pb.setGravity(0, 0, -9.81)
        self.table = pb.loadURDF(assets.table_urdf(self.layout), useFixedBase=True)
        self.links = {"base_link": -1}
        self.joints: dict[str, int] = {}
        for j in range(pb.getNumJoints(self.table)):
            info = pb.getJointInfo(self.table, j)
            self.links[info[12].decode()] = j
            self.joints[info[1].decode()] = j
        self._apply_texture()
        floor = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=(2, 2, 0.01))
        floor_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=(2, 2, 0.01),
                                         rgbaColor=(0.55, 0.55, 0.57, 1))
        pb.createMultiBody(0, floor, floor_vis, basePosition=(0, 0, FLOOR_Z - 0.01))
        self.robot = Panda(pb, assets.panda_urdf(self.cfg.robot_visual))
        self.blocks = {}
        for spec in assets.BLOCKS:
            self.blocks[spec.name] = pb.loadURDF(assets.block_urdf(spec), (0, 0.4, 0.05))
        self.lights = {"lightbulb": 0, "led": 0}
        self._button_down = False
        self._set_friction()

    def _apply_texture(self) -> None:
        tex = assets.desk_texture(self.layout)
        if tex is not None:
            tid = self.pb.loadTexture(tex)
            self.pb.changeVisualShape(self.table, -1, textureUniqueId=tid)

    def _set_friction(self) -> None:
        """Joint friction (velocity motors at zero speed) and springs for the button."""
        pb = self.pb
        for name, force in (("base__slide", 3.0), ("base__drawer", 3.0), ("base__switch", 2.0)):
            pb.setJointMotorControl2(self.table, self.joints[name], pb.VELOCITY_CONTROL,
                                     targetVelocity=0, force=force)
        pb.setJointMotorControl2(self.table, self.joints["base__button"], pb.POSITION_CONTROL,
                                 targetPosition=0.0, force=3.0, positionGain=0.2)

    # -- protocol ------------------------------------------------------------------------
    def reset(self, robot_obs: np.ndarray | None = None, scene_obs: np.ndarray | None = None):
        """Reset to the given CALVIN ``robot_obs`` (15,) / ``scene_obs`` (24,), or the neutral
        robot and a default scene."""
        self.tick += 1
        self._build()
        self.robot.reset(robot_obs)
        if scene_obs is None:
            scene_obs = self.default_scene_obs()
        self._set_scene(np.asarray(scene_obs, dtype=float))
        for _ in range(SETTLE_STEPS):  # let contacts form (the oracle reads them)
            self.pb.stepSimulation()
            self._update_lights()
        return self.get_obs()

    def step(self, action):
        """Apply one 30 Hz action (8 physics steps); returns ``(obs, 0, False, info)``."""
        self.tick += 1
        self.last_abs_action = self.robot.apply_action(action)
        for _ in range(PHYSICS_HZ // CONTROL_HZ):
            self.pb.stepSimulation()
            self._update_lights()
        return self.get_obs(), 0, False, self.get_info()

    def get_obs(self) -> dict:
        cams = {}
        if self.cfg.render:
            cams["rgb_static"] = lambda: self.static_cam.render(self.pb)
            if self.cfg.gripper_camera:
                cams["rgb_gripper"] = self._render_gripper
        rgb = LazyImages(cams, lambda: self.tick, self.tick)
        return {"rgb_obs": rgb, "robot_obs": self.robot.robot_obs(), "scene_obs": self.scene_obs()}

    def _render_gripper(self) -> np.ndarray:
        view, proj = gripper_view(self.pb, self.robot)
        return Camera(view, proj, self.cfg.gripper_image_size).render(self.pb)

    def get_info(self) -> dict:
        """calvin_env's info dict: ``robot_info`` and ``scene_info``."""
        pb = self.pb
        pos, orn = self.robot.tcp_pose()
        robot_info = {
            "tcp_pos": pos, "tcp_orn": orn, "gripper_opening_width": self.robot.gripper_width(),
            "arm_joint_states": self.robot.joint_positions(),
            "gripper_action": self.robot.gripper_action, "uid": self.robot.uid,
            "contacts": tuple(pb.getContactPoints(bodyA=self.robot.uid)),
        }
        movable = {}
        for name, uid in self.blocks.items():
            p, q = pb.getBasePositionAndOrientation(uid)
            v, w = pb.getBaseVelocity(uid)
            movable[name] = {"uid": uid, "current_pos": np.array(p), "current_orn": np.array(q),
                             "current_lin_vel": np.array(v), "current_ang_vel": np.array(w),
                             "contacts": tuple(pb.getContactPoints(bodyA=uid))}

        def joint(n: str) -> dict:
            return {"uid": self.table, "joint_index": self.joints[n],
                    "current_state": self._joint(n)}

        def control(n: str, light: str) -> dict:  # calvin_env's Button/Switch.get_info
            return {"joint_state": self._joint(n), "logical_state": int(self.lights[light])}

        doors = {n: joint(n) for n in DOORS}
        scene_info = {
            "fixed_objects": {"table": {"uid": self.table, "links": dict(self.links),
                                        "contacts": tuple(pb.getContactPoints(bodyA=self.table))}},
            "movable_objects": movable,
            "doors": doors,
            "buttons": {"base__button": control("base__button", "led")},
            "switches": {"base__switch": control("base__switch", "lightbulb")},
            "lights": {n: {"uid": self.table, "logical_state": s} for n, s in self.lights.items()},
        }
        return {"robot_info": robot_info, "scene_info": scene_info}

    def close(self) -> None:
        try:
            self.pb.disconnect()
        except pybullet.error:
            pass

    # -- scene state ---------------------------------------------------------------------
    def _joint(self, name: str) -> float:
        return float(self.pb.getJointState(self.table, self.joints[name])[0])

    def scene_obs(self) -> np.ndarray:
        """CALVIN's scene_obs: slider, drawer, button, switch, lightbulb, green light, then
        red, blue, pink block pos (3) + euler (3)."""
        out = [self._joint("base__slide"), self._joint("base__drawer"),
               self._joint("base__button"), self._joint("base__switch"),
               float(self.lights["lightbulb"]), float(self.lights["led"])]
        for name in BLOCK_NAMES:
            p, q = self.pb.getBasePositionAndOrientation(self.blocks[name])
            out += list(p) + list(self.pb.getEulerFromQuaternion(q))
        return np.array(out, dtype=np.float64)

    def default_scene_obs(self) -> np.ndarray:
        """Closed drawer, slider right, lights off, blocks spread on the desk."""
        lay = self.layout
        x0, x1, y0, y1 = lay.block_region
        out = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        for i, spec in enumerate(assets.BLOCKS):
            out += [x0 + (x1 - x0) * (i + 0.5) / 3, (y0 + y1) / 2, spec.size[2] / 2, 0, 0, 0]
        return np.array(out)

    def _set_scene(self, s: np.ndarray) -> None:
        pb = self.pb
        if s.shape != (24,):
            raise ValueError(f"scene_obs must have shape (24,), got {s.shape}")
        for name, val in (("base__slide", s[0]), ("base__drawer", s[1]), ("base__button", s[2]),
                          ("base__switch", s[3])):
            pb.resetJointState(self.table, self.joints[name], float(val))
        self.lights["lightbulb"] = int(s[3] > SWITCH_TRIGGER)
        self.lights["led"] = int(round(s[5]))
        self._button_down = s[2] > BUTTON_TRIGGER
        for i, name in enumerate(BLOCK_NAMES):
            p = s[6 + 6 * i: 9 + 6 * i]
            q = pb.getQuaternionFromEuler(s[9 + 6 * i: 12 + 6 * i].tolist())
            pb.resetBasePositionAndOrientation(self.blocks[name], p.tolist(), q)
            pb.resetBaseVelocity(self.blocks[name], (0, 0, 0), (0, 0, 0))
        self._recolour_lights()

    def _update_lights(self) -> None:
        """Button: the LED toggles when the button goes down past its trigger; switch: the
        lightbulb is on while the switch is past its trigger (CALVIN's semantics)."""
        down = self._joint("base__button") > BUTTON_TRIGGER
        changed = False
        if down and not self._button_down:
            self.lights["led"] = 1 - self.lights["led"]
            changed = True
        self._button_down = down
        bulb = int(self._joint("base__switch") > SWITCH_TRIGGER)
        if bulb != self.lights["lightbulb"]:
            self.lights["lightbulb"] = bulb
            changed = True
        if changed:
            self._recolour_lights()

    def _recolour_lights(self) -> None:
        pb = self.pb
        led = (0.1, 0.95, 0.2, 1) if self.lights["led"] else (0.1, 0.15, 0.1, 1)
        bulb = (1.0, 0.95, 0.3, 1) if self.lights["lightbulb"] else (0.25, 0.25, 0.22, 1)
        pb.changeVisualShape(self.table, self.links["led_link"], rgbaColor=led)
        pb.changeVisualShape(self.table, self.links["light_link"], rgbaColor=bulb)


__all__ = ["PlayTableEnv", "EnvConfig", "BLOCK_NAMES", "CONTROL_HZ", "PHYSICS_HZ"]
