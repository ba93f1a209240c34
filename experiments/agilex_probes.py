"""Probes behind the dual-arm table's choices (mowm.agilex), the figures cited in its docstrings,
the README and the session-13 note:

* ``cloth``: physics steps/s of pybullet's deformable cloth alone (is folding usable?);
* ``render``: ms per 64 px TinyRenderer frame of the two arms with mesh vs box visuals;
* ``fold``: the near corners' slide and the oracle when the expert folds a light, smooth cloth
  (0.04 kg, friction 0.8) against the default (0.3 kg, friction 2.0).

    python experiments/agilex_probes.py cloth render fold
"""

from __future__ import annotations

import sys
import time

import numpy as np
import pybullet as p
import pybullet_data


def cloth() -> None:
    c = p.connect(p.DIRECT)
    p.setAdditionalSearchPath(pybullet_data.getDataPath())
    p.resetSimulation(p.RESET_USE_DEFORMABLE_WORLD)
    p.setGravity(0, 0, -9.81)
    p.loadURDF("plane.urdf")
    p.loadSoftBody("cloth_z_up.obj", basePosition=[0, 0, 0.05], scale=0.25, mass=0.1,
                   useMassSpring=1, useBendingSprings=1, springElasticStiffness=40,
                   springDampingStiffness=0.1, frictionCoeff=0.5, useFaceContact=1)
    p.setTimeStep(1 / 240)
    t, k = time.perf_counter(), 0
    while time.perf_counter() - t < 5:
        p.stepSimulation()
        k += 1
    print(f"cloth: {k / (time.perf_counter() - t):.0f} physics steps/s")
    p.disconnect(c)


def render() -> None:
    from mowm.agilex.assets import xarm_urdf

    for visual in ("mesh", "box"):
        c = p.connect(p.DIRECT)
        p.setAdditionalSearchPath(pybullet_data.getDataPath())
        p.loadURDF("plane.urdf")
        for y in (0.3, -0.3):
            p.loadURDF(xarm_urdf(visual), basePosition=[0, y, 0], useFixedBase=True)
        view = p.computeViewMatrix([0.35, 0, 1.0], [0.35, 0, 0], [1, 0, 0])
        proj = p.computeProjectionMatrixFOV(60, 1, 0.05, 3)
        t = time.perf_counter()
        for _ in range(10):
            p.getCameraImage(64, 64, view, proj, renderer=p.ER_TINY_RENDERER)
        print(f"render {visual}: {100 * (time.perf_counter() - t):.1f} ms per 64 px frame")
        p.disconnect(c)


def fold() -> None:
    from mowm.agilex.env import DualArmConfig, DualArmEnv
    from mowm.agilex.expert import expert_actions
    from mowm.agilex.tasks import make_task

    env = DualArmEnv(DualArmConfig(render=False))
    for mass, fric in ((0.04, 0.8), (0.3, 2.0)):
        orig = env.pb.loadSoftBody

        def load(*a, _m=mass, _f=fric, _o=orig, **k):
            return _o(*a, **{**k, "mass": _m, "frictionCoeff": _f})

        env.pb.loadSoftBody = load
        task = make_task("fold_cloth")
        env.clear()
        task.setup(env, np.random.default_rng(0))
        env.pb.loadSoftBody = orig
        near = env.cloth_vertices()[task.state["corners"]["near_left"]].copy()
        for a in expert_actions(env, task.plan(env)):
            env.step(a)
        for _ in range(10):
            env.step(env.target)
        slid = np.linalg.norm(env.cloth_vertices()[task.state["corners"]["near_left"], :2]
                              - near[:2])
        print(f"fold: mass {mass} kg, friction {fric}: near corner slid {100 * slid:.1f} cm, "
              f"success {task.success(env)}")


if __name__ == "__main__":
    for name in sys.argv[1:] or ["cloth", "render", "fold"]:
        {"cloth": cloth, "render": render, "fold": fold}[name]()
