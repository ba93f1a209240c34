"""Scripted experts: one closed-loop plan per CALVIN task, from privileged simulator state,
emitting CALVIN relative actions. Plans re-grasp, re-approach or re-push when a step fails.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator

import numpy as np

from mowm.sim.robot import wrap
from mowm.sim.skills import MAX_GRASP, YAW_CENTER, Actions, Skills, closing_yaw

COLOURS = ("red", "blue", "pink")
HOLDING_TASKS = ("place_in_slider", "place_in_drawer", "stack_block")


def _block(task: str) -> str:
    for c in COLOURS:
        if f"_{c}_" in task:
            return f"block_{c}"
    raise ValueError(task)


class Expert(Skills):
    """Plans for every task of the play table."""

    # -- tasks on blocks -----------------------------------------------------------------------
    def rotate(self, name: str, sign: int) -> Actions:
        # grasp at a yaw from which joint 7 can still turn the block by 88 degrees
        ref = YAW_CENTER + (0.45 if sign < 0 else -1.1)
        for _ in range(3):
            p0, yaw0 = self.block_pose(name)
            if not (yield from self.pick(name, lift=0.03, ref=ref, canonical=False)):
                continue
            tcp = self.tcp()
            yield from self.move(tcp, self.yaw() + sign * math.radians(88), grip=-1, speed=0.5,
                                 tol=0.01, max_steps=60, canonical=False)
            z = self.grasp_height(name) - (self.block_pose(name)[0][2] - p0[2]) + 0.004
            yield from self.move((tcp[0], tcp[1], z), grip=-1, speed=0.3, tol=0.01, max_steps=40)
            yield from self.open_gripper(8)
            yield from self.lift_to_safe(grip=1, z=self.tcp()[2] + 0.06)
            turned = wrap(self.block_pose(name)[1] - yaw0) * sign
            if turned > math.radians(62):
                return True
        return False

    def push_to(self, name: str, goal, tol: float = 0.01, max_steps: int = 260,
                stop: Callable[[], bool] | None = None, speed: float = 0.35) -> Actions:
        """Closed-loop point pushing of a block towards ``goal`` (x, y) on the desk: the closed
        fingers stand behind the block on the line through its centre and drive at the centre;
        when the block turns or slides off the line, the pusher re-approaches."""
        goal = np.asarray(goal, dtype=float)
        half = self.block_size(name)[:2] / 2
        z = 0.018
        steps = 0
        engaged = False
        while steps < max_steps:
            b, byaw = self.block_pose(name)
            g = goal - b[:2]
            dist = float(np.linalg.norm(g))
            if dist < tol or (stop is not None and stop()):
                break
            d = g / dist
            rel = math.atan2(d[1], d[0]) - byaw
            extent = half[0] * abs(math.cos(rel)) + half[1] * abs(math.sin(rel))
            behind = b[:2] - d * (extent + 0.016)
            yaw = closing_yaw(math.atan2(d[1], d[0]) + math.pi / 2)
            tcp = self.tcp()
            off = tcp[:2] - behind
            along = float(np.dot(off, d))
            lateral = abs(off[0] * -d[1] + off[1] * d[0])
            if not engaged or lateral > 0.012 or along > 0.015 or along < -0.03:
                yield from self.lift_to_safe(grip=-1, z=max(tcp[2], 0.07))
                yield from self.move((*behind - d * 0.02, 0.07), yaw, grip=-1, tol=0.01, speed=0.5)
                yield from self.move((*behind - d * 0.01, z), yaw, grip=-1, tol=0.01, speed=0.35)
                engaged = True
                steps += 1
                continue
            step = min(speed, dist / 0.02 + 0.05)
            yield self.action_towards(np.array([*(b[:2] + d * 0.01), z]), yaw, -1, speed=step)
            steps += 1
        yield from self.lift_to_safe(grip=-1, z=0.08)
        return True

    def push(self, name: str, sign: int) -> Actions:
        start = self.block_pose(name)[0]
        goal = start[:2] + np.array([sign * 0.135, 0.0])
        yield from self.push_to(name, goal, stop=lambda: (
            (self.block_pose(name)[0][0] - start[0]) * sign > 0.125))
        return (self.block_pose(name)[0][0] - start[0]) * sign > 0.1

    def lift(self, name: str) -> Actions:
        # in the drawer the hand lies along x (the desk's edge is just behind the block), unless
        # the block sits by a side wall, where the fingers would hit the wall
        yield from self.wait_still(name)
        axis = None
        if self._contact_link(name, "plank_link"):  # in the shelf: the hand along y (lid)
            axis = math.pi / 2
            yield from self._clear_lid(float(self.block_pose(name)[0][0]))
        elif self._contact_link(name, "drawer_link"):
            axis = self._drawer_grasp_axis(name)
        return (yield from self.pick(name, lift=0.12, axis=axis))

    def _drawer_grasp_axis(self, name: str) -> float:
        """A closing direction for a block in the open drawer whose fingers stay inside the tray
        and whose hand stays clear of the desk top around the notch (x preferred)."""
        lay = self.env.layout
        b = self.block_pose(name)[0]
        front = lay.desk_front - self._door("base__drawer")
        notch_half = lay.drawer_width / 2 + 0.06
        axes, _ = self.block_axes(name)
        sides = [a for a, length in axes if length <= MAX_GRASP] or [axes[0][0]]

        def clear(angle: float) -> bool:
            c = np.array([math.cos(angle), math.sin(angle)])
            n = np.array([-c[1], c[0]])
            fingers = [b[:2] + k * 0.053 * c for k in (-1, 1)]
            hand = [b[:2] + i * 0.106 * c + j * 0.036 * n for i in (-1, 1) for j in (-1, 1)]
            fingers_in = all(abs(f[0] - lay.drawer_x) < lay.drawer_width / 2 - 0.012
                             and f[1] > front + 0.02 for f in fingers)
            hand_clear = all(h[1] < lay.desk_front - 0.005 or (
                abs(h[0] - lay.drawer_x) < notch_half - 0.005
                and h[1] < lay.desk_front + lay.notch_depth - 0.005) for h in hand)
            return fingers_in and hand_clear

        def off_x(a: float) -> float:
            return abs((a + math.pi / 2) % math.pi - math.pi / 2)

        ok = [a for a in sorted(sides, key=off_x) if clear(a)]
        return ok[0] if ok else min(sides, key=off_x)

    def place_held(self, target_xy, surface_z: float, block_yaw: float | None = None,
                   hand_yaw: float | None = None) -> Actions:
        """Put the held block down with its bottom just above ``surface_z``, turned so that its
        yaw is ``block_yaw`` (mod a half turn), or with the hand at ``hand_yaw``."""
        name = self.held_block()
        if name is None:
            return False
        p, yaw = self.block_pose(name)
        dz = self.tcp()[2] - p[2]
        _, h = self.block_axes(name)
        tyaw = self.yaw() if hand_yaw is None else hand_yaw
        if block_yaw is not None:
            diff = wrap(block_yaw - yaw)
            diff = (diff + math.pi / 2) % math.pi - math.pi / 2
            tyaw = tyaw + diff
        pos = (target_xy[0], target_xy[1], surface_z + h / 2 + 0.008 + dz)
        yield from self.release_at(pos, tyaw)
        return True

    def stack(self) -> Actions:
        for _ in range(3):
            name = self.held_block()
            if name is None:
                return False
            base = self._stack_base(name)
            if base is None:
                return False
            bp, byaw = self.block_pose(base)
            top = bp[2] + self.block_size(base)[2] / 2
            yield from self.place_held(bp[:2], top, byaw)
            if self._on_block(name):
                return True
            if not (yield from self.pick(name, lift=0.12)):
                return False
        return False

    def unstack(self) -> Actions:
        top = next((n for n in self.env.blocks if self._on_block(n)), None)
        if top is None:
            return False
        if not (yield from self.pick(top, lift=0.1)):
            return False
        spot = self.free_spot(exclude=top)
        yield from self.place_held(spot, 0.0, None)
        return True

    # -- furniture -------------------------------------------------------------------------
    def slider(self, direction: str) -> Actions:
        for _ in range(3):
            s0 = self._door("base__slide")
            yield from self._push_lid(direction)
            if abs(self._door("base__slide") - s0) > 0.16:
                return True
        return False

    def _push_lid(self, direction: str) -> Actions:
        """One push of the lid's knob to the end of its travel (``left``: the state grows and
        the lid moves towards -x)."""
        lay = self.env.layout
        s0 = self._door("base__slide")
        goal = lay.slider_range - 0.005 if direction == "left" else 0.005
        sign = -1 if direction == "left" else 1
        knob = np.array([lay.lid_x(s0), lay.knob_y, lay.lid_z + 0.03])
        start = knob - np.array([sign * 0.034, 0, 0])
        end_x = lay.lid_x(goal) - sign * 0.028
        yield from self.push_line(start, (end_x, start[1], start[2]), math.pi)
        yield from self.lift_to_safe(grip=-1)
        return True

    def _lid_span(self) -> tuple[float, float]:
        lay = self.env.layout
        c = lay.lid_x(self._door("base__slide"))
        return c - lay.slider_width / 4, c + lay.slider_width / 4

    def _clear_lid(self, x: float, margin: float = 0.045) -> Actions:
        """Slide the lid on if it still hangs over the hand's way down at ``x`` (a subtask ends
        as soon as the lid has moved far enough for the oracle, often halfway)."""
        lo, hi = self._lid_span()
        if hi < x - margin or lo > x + margin:
            return True
        yield from self._push_lid("left" if (lo + hi) / 2 < x else "right")
        return True

    def drawer(self, direction: str) -> Actions:
        lay = self.env.layout
        for _ in range(3):
            s0 = self._door("base__drawer")
            h = np.array(lay.drawer_handle(s0))
            if direction == "open":
                start = h + np.array([0, 0.033, -0.002])
                goal = min(lay.drawer_range - 0.01, max(0.18, s0 + 0.15))
                end = np.array(lay.drawer_handle(goal)) + np.array([0, 0.033, -0.002])
            else:
                start = h + np.array([0, -0.03, 0.0])
                end = np.array(lay.drawer_handle(0.0)) + np.array([0, -0.016, 0.0])
            yield from self.travel(start + np.array([0, 0, 0.1]), math.pi / 2, grip=-1)
            yield from self.move(start, math.pi / 2, grip=-1, speed=0.3)
            yield from self.move(end, math.pi / 2, grip=-1, speed=0.3, max_steps=90, settle=5)
            p = self.tcp()
            yield from self.move((p[0], p[1] - 0.03 if direction == "close" else p[1], 0.08),
                                 grip=-1, tol=0.02)
            if abs(self._door("base__drawer") - s0) > 0.13:
                return True
        return False

    def button(self) -> Actions:
        lay = self.env.layout
        for _ in range(3):
            led0 = self.env.lights["led"]
            yield from self.travel((lay.button_x, lay.button_y, 0.06), math.pi, grip=-1)
            yield from self.move((lay.button_x, lay.button_y, 0.008), grip=-1, speed=0.3,
                                 max_steps=30, settle=3)
            yield from self.hold(3)
            yield from self.move((lay.button_x, lay.button_y, 0.07), grip=-1, tol=0.01)
            if self.env.lights["led"] != led0:
                return True
        return False

    def switch(self, on: bool) -> Actions:
        lay = self.env.layout
        for _ in range(3):
            s = self.env._joint("base__switch")
            sign = 1 if on else -1
            start = (lay.switch_x + s - sign * 0.036, lay.switch_y, 0.035)
            end = (lay.switch_x + (0.074 if on else 0.006) - sign * 0.032, lay.switch_y, 0.035)
            yield from self.push_line(start, end, math.pi)
            yield from self.lift_to_safe(grip=-1, z=0.1)
            if self.env.lights["lightbulb"] == int(on):
                return True
        return False

    def place_in_slider(self) -> Actions:
        lay = self.env.layout
        lo, hi = self._lid_span()
        side = "left" if (lo + hi) / 2 > lay.slider_x else "right"
        x, y = lay.slider_compartment(side)
        # away from the lid's edge when it stopped halfway; the hand along y, clear of it
        x = max(x, hi + 0.05) if side == "right" else min(x, lo - 0.05)
        return (yield from self.place_held((x, y), lay.plank_z,
                                           hand_yaw=closing_yaw(math.pi / 2)))

    def place_in_drawer(self) -> Actions:
        lay = self.env.layout
        s = self._door("base__drawer")
        # the hand along x, clear of the desk's edge behind the drawer's open part
        return (yield from self.place_held((lay.drawer_x, lay.desk_front - s + 0.07),
                                           lay.drawer_centre(s)[2], hand_yaw=closing_yaw(0.0)))

    def push_into_drawer(self) -> Actions:
        """Slide a desk block in front of the open drawer, then push it off the desk's edge."""
        lay = self.env.layout
        name = next((n for n in self.env.blocks if self._on_table(n)), None)
        if name is None:
            return False
        b = self.block_pose(name)[0]
        if abs(b[0] - lay.drawer_x) > 0.02:
            y = lay.block_region[2] + 0.02  # towards the front: the hand clear of the shelf
            yield from self.push_to(name, (lay.drawer_x, y), tol=0.012, speed=0.55,
                                    stop=lambda: abs(self.block_pose(name)[0][0] - lay.drawer_x)
                                    < 0.015)
        b = self.block_pose(name)[0]
        yield from self.push_to(name, (lay.drawer_x, lay.desk_front - 0.1), speed=0.4,
                                stop=lambda: self.block_pose(name)[0][2] < -0.03)
        return True

    # -- dispatch --------------------------------------------------------------------------
    def plan(self, task: str) -> Generator[np.ndarray, None, bool]:
        """The plan generator of ``task`` (a CALVIN task name).

        A task that does not use the held block first lets go of it (CALVIN's subtasks end the
        moment the oracle reports success, often with the block still in the fingers)."""
        body = self._plan(task)
        if task in HOLDING_TASKS:
            return body
        return self._then(self._let_go(), body)

    def _let_go(self) -> Actions:
        tcp = self.tcp()
        near = any(np.linalg.norm(self.block_pose(n)[0] - tcp) < 0.07 for n in self.env.blocks)
        if near:
            if self.robot.gripper_action < 0:
                yield from self.open_gripper(10)
            p = self.tcp()
            yield from self.move((p[0], p[1], p[2] + 0.05), grip=1, tol=0.015, max_steps=20)
        return True

    @staticmethod
    def _then(first: Actions, second: Actions) -> Actions:
        yield from first
        return (yield from second)

    def _plan(self, task: str) -> Generator[np.ndarray, None, bool]:
        if task.startswith("rotate_"):
            return self.rotate(_block(task), 1 if task.endswith("left") else -1)
        if task.startswith("push_into"):
            return self.push_into_drawer()
        if task.startswith("push_"):
            return self.push(_block(task), 1 if task.endswith("right") else -1)
        if task.startswith("lift_"):
            return self.lift(_block(task))
        table: dict[str, Callable[[], Actions]] = {
            "move_slider_left": lambda: self.slider("left"),
            "move_slider_right": lambda: self.slider("right"),
            "open_drawer": lambda: self.drawer("open"),
            "close_drawer": lambda: self.drawer("close"),
            "turn_on_led": self.button, "turn_off_led": self.button,
            "turn_on_lightbulb": lambda: self.switch(True),
            "turn_off_lightbulb": lambda: self.switch(False),
            "stack_block": self.stack, "unstack_block": self.unstack,
            "place_in_slider": self.place_in_slider, "place_in_drawer": self.place_in_drawer,
        }
        if task not in table:
            raise ValueError(f"no expert for task {task!r}")
        return table[task]()

    # -- helpers ---------------------------------------------------------------------------
    def _door(self, name: str) -> float:
        return self.env._joint(name)

    def _contact_bodies(self, name: str) -> set[tuple[int, int]]:
        uid = self.env.blocks[name]
        return {(c[2], c[4]) for c in self.pb.getContactPoints(bodyA=uid)}

    def _contact_link(self, name: str, link: str) -> bool:
        return (self.env.table, self.env.links[link]) in self._contact_bodies(name)

    def _on_block(self, name: str) -> bool:
        uids = {u for n, u in self.env.blocks.items() if n != name}
        bodies = {b for b, _ in self._contact_bodies(name)}
        return bool(bodies & uids) and self.env.table not in bodies and self.robot.uid not in bodies

    def _on_table(self, name: str) -> bool:
        return (self.env.table, -1) in self._contact_bodies(name)

    def _stack_base(self, held: str) -> str | None:
        prefs = [n for n in ("block_red", "block_pink", "block_blue") if n != held]
        return next((n for n in prefs if self._on_table(n)), None)

    def free_spot(self, exclude: str) -> tuple[float, float]:
        """The desk spot of the block region farthest from every other block."""
        x0, x1, y0, y1 = self.env.layout.block_region
        others = [self.block_pose(n)[0][:2] for n in self.env.blocks if n != exclude]
        best, best_d = (0.0, (y0 + y1) / 2), -1.0
        for x in np.linspace(x0 + 0.03, x1 - 0.03, 9):
            for y in np.linspace(y0, y1, 4):
                d = min(np.linalg.norm(np.array([x, y]) - o) for o in others)
                if d > best_d:
                    best, best_d = (float(x), float(y)), d
        return best
