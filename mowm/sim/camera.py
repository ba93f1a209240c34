"""Cameras of the play table: the static camera over the desk and the gripper camera.

Rendering is pybullet's TinyRenderer (software); it is the cost of the simulator, so images are
small and only rendered when an observation needs them.
"""

from __future__ import annotations

import numpy as np

from mowm.sim.robot import TCP_LINK

STATIC_EYE = (0.0, 0.9, 0.95)
STATIC_TARGET = (0.0, 0.3, -0.04)
STATIC_FOV = 54.0


class Camera:
    """A fixed view and projection that renders ``size`` x ``size`` RGB uint8 images."""

    def __init__(self, view: list[float], proj: list[float], size: int):
        self.view, self.proj, self.size = view, proj, size

    def render(self, pb) -> np.ndarray:
        _, _, rgba, _, _ = pb.getCameraImage(
            self.size, self.size, self.view, self.proj, renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_NO_SEGMENTATION_MASK)
        return np.asarray(rgba, dtype=np.uint8).reshape(self.size, self.size, 4)[..., :3].copy()


def static_view() -> tuple[list[float], list[float]]:
    """View and projection matrices of the static camera (CALVIN's ``rgb_static``)."""
    import pybullet as p

    view = p.computeViewMatrix(STATIC_EYE, STATIC_TARGET, (0, 0, 1))
    proj = p.computeProjectionMatrixFOV(STATIC_FOV, 1.0, 0.05, 3.0)
    return view, proj


def gripper_view(pb, robot) -> tuple[list[float], list[float]]:
    """Camera on the hand looking along the gripper axis (CALVIN's ``rgb_gripper``)."""
    st = pb.getLinkState(robot.uid, TCP_LINK, computeForwardKinematics=True)
    pos, orn = np.array(st[4]), st[5]
    rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
    eye = pos - 0.1 * rot[:, 2] + 0.05 * rot[:, 0]
    target = pos + 0.2 * rot[:, 2]
    view = pb.computeViewMatrix(eye.tolist(), target.tolist(), (-rot[:, 0]).tolist())
    proj = pb.computeProjectionMatrixFOV(75.0, 1.0, 0.01, 2.0)
    return view, proj
