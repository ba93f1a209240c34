"""``mowm bench sim``: measured throughput of the pybullet play table.

Figures (each timed here, on this machine):

* ``physics``: raw ``stepSimulation`` calls per second of the play table;
* ``control``: 30 Hz control steps per second (8 physics steps, IK, the info dict) without
  rendering, driven by random but safe actions (:class:`SafeRandomActions`), and as a fraction
  of the simulator's ceiling measured in the same run (raw stepSimulation/s / 8: pybullet does
  no torch FLOPs, so the matmul ceiling of ``mowm bench peak`` does not bound it);
* ``render``: TinyRenderer frames per second of the static camera for every robot visual
  (mesh, collision, box) at 64, 128 and 200 px, and of the gripper camera and a whole
  static + gripper observation at the default sizes of ``params.sim``;
* ``control+render``: control steps per second with the observations of ``params.sim``, in one
  process and in ``params.data.workers`` processes at once (aggregate);
* ``generate``: frames per second of ``generate()`` on a tiny overlay (one episode per scene,
  few tasks) into a temporary folder, end to end and for the recording phase alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import tempfile
import time
import traceback
from dataclasses import dataclass
from typing import Any

import numpy as np

from mowm.bench.core import Figure, Rate, benchmark, measure_rate, quiet_stdout
from mowm.config import Params
from mowm.sim.env import CONTROL_HZ, PHYSICS_HZ
from mowm.sim.observation import rendered

IMAGE_SIZES = (64, 128, 200)
VISUALS = ("mesh", "collision", "box")
PHYSICS_CHUNK = 50  # stepSimulation calls per timed call
PHYSICS_PER_CONTROL = PHYSICS_HZ // CONTROL_HZ  # stepSimulation calls of one control step
SAFE_BOX = ((-0.2, 0.2), (0.36, 0.52), (0.15, 0.40))  # TCP target box above the free desk (m)
BARRIER_TIMEOUT = 180.0


@dataclass(frozen=True)
class Settings:
    """How long and how often each figure is timed."""

    seconds: float  # wall-clock budget of one timed repeat
    repeats: int
    gen_train_scenes: tuple[str, ...]
    gen_tasks: int

    @classmethod
    def of(cls, quick: bool) -> Settings:
        if quick:
            return cls(seconds=0.15, repeats=1, gen_train_scenes=("A",), gen_tasks=1)
        return cls(seconds=1.0, repeats=3, gen_train_scenes=("A", "B", "C"), gen_tasks=2)


class SafeRandomActions:
    """Random relative actions that keep the TCP target inside :data:`SAFE_BOX` (above the
    desk, in front of the shelf): a random walk whose direction changes every few steps and
    reflects at the box's faces; the gripper toggles every ``grip_every`` steps."""

    def __init__(self, env: Any, seed: int = 0, speed: float = 0.5, grip_every: int = 20):
        self.env = env
        self.rng = np.random.default_rng(seed)
        self.speed = speed
        self.grip_every = grip_every
        self.k = 0
        self.dir = np.zeros(3)
        self.grip = 1.0

    def __call__(self) -> np.ndarray:
        if self.k % 8 == 0:
            d = self.rng.normal(size=3)
            self.dir = d / (np.linalg.norm(d) + 1e-9)
        if self.k % self.grip_every == 0 and self.k:
            self.grip = -self.grip
        self.k += 1
        from mowm.sim.robot import MAX_REL_POS

        target = self.env.robot.target_pos
        step = self.dir * self.speed
        for i, (lo, hi) in enumerate(SAFE_BOX):
            nxt = target[i] + step[i] * MAX_REL_POS
            if nxt < lo or nxt > hi:
                self.dir[i] = -self.dir[i]
                step[i] = -step[i]
        return np.array([*step, 0.0, 0.0, 0.0, self.grip])


def _env(params: Params, scene: str, render: bool, **sim: Any) -> Any:
    """A play table with the options of ``params.sim``, some of them replaced by ``sim``."""
    from mowm.sim.env import EnvConfig, PlayTableEnv

    s = params.sim
    opts = {"image_size": s.image_size, "gripper_camera": s.gripper_camera,
            "gripper_image_size": s.gripper_image_size, "robot_visual": s.robot_visual, **sim}
    return PlayTableEnv(scene, EnvConfig(render=render, **opts), seed=params.base.seed)


def _step_and_look(env: Any, act: Any) -> None:
    """One control step whose images are read (they are rendered when read)."""
    rendered(env.step(act())[0])


def _control_rate(env: Any, st: Settings, seed: int) -> Rate:
    act = SafeRandomActions(env, seed)
    return measure_rate(lambda: _step_and_look(env, act), st.seconds, st.repeats, warmup=5)


# ------------------------------------------------------------------------------- figures
def bench_physics(params: Params, scene: str, st: Settings) -> list[Figure]:
    """(a) raw stepSimulation/s and (b) control steps/s without rendering."""
    env = _env(params, scene, render=False)
    try:
        pb = env.pb

        def chunk() -> None:
            for _ in range(PHYSICS_CHUNK):
                pb.stepSimulation()

        raw = measure_rate(chunk, st.seconds, st.repeats, per_call=PHYSICS_CHUNK)
        env.reset()
        ctrl = _control_rate(env, st, params.base.seed)
    finally:
        env.close()
    # the simulator does no torch FLOPs: its ceiling is the raw physics rate of this run (a
    # control step can at best run at stepSimulation/s / 8)
    ceiling = raw.median / PHYSICS_PER_CONTROL
    return [raw.figure("physics", f"stepSimulation, scene {scene}", "steps/s"),
            ctrl.figure("control", "30 Hz control step (8 physics steps), no rendering",
                        "steps/s"),
            Figure("control", "control step / physics ceiling (stepSimulation/s / 8)",
                   100 * ctrl.median / ceiling, "%", detail={"ceiling_steps_s": ceiling})]


def bench_render(params: Params, scene: str, st: Settings) -> list[Figure]:
    """(c) frames/s of the static camera per robot visual and size, and of the gripper camera
    and a whole observation at the default sizes."""
    figs: list[Figure] = []
    for visual in VISUALS:
        env = _env(params, scene, render=True, robot_visual=visual, gripper_camera=True)
        try:
            figs += _render_figures(env, visual, params, st)
        finally:
            env.close()
    return figs


def _render_figures(env: Any, visual: str, params: Params, st: Settings) -> list[Figure]:
    """The ``render`` figures of one env (robot ``visual``, gripper camera on)."""
    from mowm.sim.camera import Camera, gripper_view, static_view

    s, pb, figs = params.sim, env.pb, []
    for size in IMAGE_SIZES:
        cam = Camera(*static_view(), size)
        r = measure_rate(lambda c=cam: c.render(pb), st.seconds, st.repeats)
        figs.append(r.figure("render", f"static camera {size}px, robot {visual}", "frames/s",
                             size=size, visual=visual))

    def gripper() -> None:
        view, proj = gripper_view(pb, env.robot)
        Camera(view, proj, s.gripper_image_size).render(pb)

    r = measure_rate(gripper, st.seconds, st.repeats)
    figs.append(r.figure("render", f"gripper camera {s.gripper_image_size}px, robot {visual}",
                         "frames/s", size=s.gripper_image_size, visual=visual))
    r = measure_rate(lambda: rendered(env.get_obs()), st.seconds, st.repeats)
    figs.append(r.figure("render", f"obs static {s.image_size}px + gripper "
                         f"{s.gripper_image_size}px, robot {visual}", "obs/s", visual=visual))
    return figs


def _control_worker(params: Params, scene: str, st: Settings, seed: int, barrier: Any,
                    queue: Any) -> None:
    """Worker process of :func:`bench_parallel`: build an env, then time ``st.repeats``
    windows of control steps, each started together with the other workers."""
    try:
        env = _env(params, scene, render=True)
        act = SafeRandomActions(env, seed)
        for _ in range(5):
            env.step(act())
        out = []
        for _ in range(st.repeats):
            barrier.wait(BARRIER_TIMEOUT)
            n, t0 = 0, time.perf_counter()
            while True:
                _step_and_look(env, act)
                n += 1
                dt = time.perf_counter() - t0
                if dt >= st.seconds and n >= 3:
                    break
            out.append((n, dt))
        env.close()
        queue.put(("ok", out))
    except BaseException:
        barrier.abort()
        queue.put(("error", traceback.format_exc()))


def _collect(procs: list[Any], queue: Any) -> list[tuple[str, Any]]:
    """One result per worker; a worker that died without one is an error."""
    import queue as queue_mod

    results: list[tuple[str, Any]] = []
    deadline = time.monotonic() + BARRIER_TIMEOUT + 60
    while len(results) < len(procs):
        try:
            results.append(queue.get(timeout=1.0))
        except queue_mod.Empty:
            dead = [p.exitcode for p in procs if p.exitcode not in (None, 0)]
            if dead or time.monotonic() > deadline:
                raise RuntimeError(f"bench worker died (exit codes {dead}) or timed out") from None
    return results


def bench_parallel(params: Params, scene: str, st: Settings, workers: int) -> list[Figure]:
    """(d) control steps/s with the observations of ``params.sim``: one process, then
    ``workers`` processes stepping at the same time (aggregate)."""
    s = params.sim
    obs = f"static {s.image_size}px" + (f" + gripper {s.gripper_image_size}px"
                                        if s.gripper_camera else "")
    env = _env(params, scene, render=True)
    try:
        single = _control_rate(env, st, params.base.seed)
    finally:
        env.close()
    figs = [single.figure("control+render", f"1 process, {obs}, robot {s.robot_visual}",
                          "steps/s")]
    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(workers), ctx.Queue()
    procs = [ctx.Process(target=_control_worker, daemon=True,
                         args=(params, scene, st, params.base.seed + 1 + i, barrier, queue))
             for i in range(workers)]
    for p in procs:
        p.start()
    try:
        results = _collect(procs, queue)
    finally:
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.terminate()
    errors = [r for kind, r in results if kind == "error"]
    if errors:
        raise RuntimeError(f"bench worker failed:\n{errors[0]}")
    # per repeat: the (steps, seconds) of every worker
    windows = list(zip(*(r for _, r in results), strict=True))
    agg = Rate(tuple(sum(n / dt for n, dt in w) for w in windows),
               sum(n for w in windows for n, _ in w), sum(max(dt for _, dt in w) for w in windows))
    figs.append(agg.figure("control+render", f"{workers} processes, aggregate", "steps/s",
                           workers=workers))
    per = Rate(tuple(r / workers for r in agg.rates), agg.items, agg.seconds)
    figs.append(per.figure("control+render", f"{workers} processes, per process", "steps/s",
                           workers=workers))
    figs.append(Figure("control+render", f"{workers} processes, speed-up over 1",
                       agg.median / single.median, "x", repeats=1,
                       detail={"workers": workers}))
    return figs


def bench_generate(params: Params, st: Settings, workers: int) -> list[Figure]:
    """(e) frames/s of ``generate()`` on a tiny overlay, into a temporary folder."""
    from mowm.data.generate import generate

    with tempfile.TemporaryDirectory(prefix="mowm-bench-") as tmp:
        tiny = dataclasses.replace(params, data=dataclasses.replace(
            params.data, root=f"{tmp}/calvin", train_scenes=st.gen_train_scenes,
            val_scenes=("D",), episodes_per_scene=1, val_episodes_per_scene=1,
            tasks_per_episode=st.gen_tasks, workers=workers))
        t0 = time.perf_counter()
        summary = generate(tiny, workers=workers, progress=False)
        wall = time.perf_counter() - t0
    frames = int(sum(summary["frames"].values()))
    jobs = summary["jobs_run"]
    what = (f"{jobs} episodes ({'+'.join(st.gen_train_scenes)} / D) x {st.gen_tasks} tasks, "
            f"{workers} workers")
    detail = {"frames": frames, "jobs": jobs, "workers": workers, "tasks": st.gen_tasks}
    return [
        Figure("generate", f"end to end (incl. start-up, assembly), {what}", frames / wall,
               "frames/s", detail={**detail, "seconds": round(wall, 2)}),
        Figure("generate", f"recording phase, {what}",
               frames / max(float(summary["seconds"]), 1e-9), "frames/s",
               detail={**detail, "seconds": summary["seconds"]}),
    ]


# ----------------------------------------------------------------------------------- CLI
def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default="A", choices=["A", "B", "C", "D"],
                   help="scene of the physics, render and control figures (default A)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes of the parallel and generate figures (default data.workers)")


@benchmark("sim", "play-table throughput: physics, control, rendering, workers, generation",
           _add_arguments)
def measure(args: argparse.Namespace, params: Params) -> list[Figure]:
    """All figures of ``mowm bench sim`` (pybullet's stdout chatter silenced)."""
    st = Settings.of(bool(getattr(args, "quick", False)))
    scene = getattr(args, "scene", None) or "A"
    workers = int(getattr(args, "workers", None) or params.data.workers)
    if workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    figs: list[Figure] = []
    with quiet_stdout():
        figs += bench_physics(params, scene, st)
        figs += bench_render(params, scene, st)
        figs += bench_parallel(params, scene, st, workers)
        figs += bench_generate(params, st, workers)
    return figs


__all__ = ["SafeRandomActions", "Settings", "bench_generate", "bench_parallel",
           "bench_physics", "bench_render", "measure"]
